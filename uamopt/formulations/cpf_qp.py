r"""The composite potential field (paper Sec. IV-B, eqs. F_attr ... F_total) as a
receding-horizon QP, for a whole batch of aircraft at once.

Size: over 500 lines on purpose: the matrix form and the CVXPY statement of the same QP
must agree row for row, so they live side by side.

Per aircraft, over ``N`` steps of ``dt`` with the exact zero-order-hold double
integrator (horizontal ``x``, vertical ``h``), decision = accelerations ``a_0..a_{N-1}``
and the states they produce. Each field becomes a cost on the state it depends on
(docs/assumptions.md A18: the stable field on velocity, the others on position; the QP does not mix
gradients, the dynamics link them), summed over the predicted states ``k = 1..N``:

* attractive  ``w_attr (x_pre(k) - x_k - d_safe,i)^2`` (two-sided; the paper's field
  is 0 inside ``d_safe``, but there the separation constraint already acts);
* stable      ``w_stab ((v_x,k - v_ref,k)^2 + v_y,k^2)``, ``v_ref,k`` the layer speed, or for
  an aircraft tracking a goal reference the reference's speed at step ``k``
  (``CpfBatch.speed_ref``);
* layer       ``w_layer (h_k - h_layer)^2`` (the assigned layer, not the nearest one);
* goal        ``w_goal ||s_k - s_goal,k||^2`` along the horizon or at ``k = N`` only;
  ``s_goal,k`` is the fixed goal (the paper) or, for a goal as a reference in time, where
  the reference is at step ``k`` (``CpfBatch.goal_x_ref``; docs/planning.md);
* consensus   ``consensus_gain ||v_k - v_bar||^2``, ``v_bar`` the neighbours' mean
  velocity (the paper's ``sum_j (v_i - v_j) = m_i (v_i - v_bar)``; a fixed weight keeps
  ``P`` constant, so the count ``m_i`` is not in the weight);
* effort      ``qp_w_accel ||a_k||^2`` (0 by default: not in the paper);
* comfort     ``qp_w_daccel ||a_k - a_{k-1}||^2`` for ``k = 0..N-1``, ``a_{-1}`` the
  acceleration applied at the previous step (``CpfBatch.accel_prev``; not in the paper):
  couples consecutive steps, so ``P`` is no longer diagonal (stored full, symmetric);
* repulsive   replaced by the constraints ``x_pre(k) - x_k >= d_safe,i - s_f,k`` and
  ``x_k - x_fol(k) >= d_safe,fol - s_r,k`` with slacks ``s >= 0`` priced
  ``qp_slack_penalty * s`` (exact l1 penalty: the QP is always feasible, and the slack
  is zero whenever separation is attainable and the penalty exceeds the multiplier).

Neighbours are predicted at constant velocity, ``x_pre(k) = x_pre + v_pre k dt``;
``d_safe`` is the car-following separation at the *follower's current* speed (constant
over the horizon, so the constraint stays linear). Bounds: ``0 <= v_x <= v_max`` and
the acceleration in an inner polyhedron of ``||a|| <= a_max`` (``box`` or ``octagon``).

Fixed sparsity, vectors only. A term that may be absent (no preceding aircraft, no
neighbour, no goal) is written ``e = (C z) - r`` with an auxiliary variable ``e``
priced ``w e^2``; the row ``C z - e`` has bounds ``[r, r]`` when the term is active and
``(-inf, inf)`` when not (then ``e = 0`` costs nothing). So ``P`` and ``A`` never change;
:meth:`CpfQp.update` only rewrites ``q``, ``l``, ``u`` (numpy, no loop over aircraft).

Variable layout (``x`` vector): the QP variable is the deviation ``x = z - z_ref`` of
the physical variables ``z`` from a reference (coasting position ``x0 + vx0 t``, layer
height, layer speed; 0 for the rest), for the solvers' sake (:meth:`CpfQp.physical`).
``z`` is aircraft-major, then step ``k = 0..N-1``, then the
13 entries of :data:`VARS` (``x, h, vx, vy`` is the state after step ``k``; ``ax, ay``
the acceleration held during step ``k``). The QP is block diagonal, one block per aircraft.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import scipy.sparse as sp
from numpy.typing import ArrayLike, NDArray

from uamopt.errors import InputError
from uamopt.formulations.problem import check_horizon, check_keys, per_aircraft
from uamopt.params import safety_params
from uamopt.physics.safety import horizontal_safe_distance, layer_neighbours

DEFAULT_BACKEND = "osqp"  # what `uamopt solve` uses without --solver

__all__ = [
    "VARS",
    "INPUTS",
    "FLAGS",
    "CpfBatch",
    "CpfQp",
    "make_batch",
    "build",
    "PROBLEM_KEYS",
]

VARS = ("x", "h", "vx", "vy", "ax", "ay", "sf", "sr", "ea", "ecx", "ecy", "egx", "egh")
_V = {name: j for j, name in enumerate(VARS)}
NV = len(VARS)
#: The decision inputs of a block: every other variable is fixed by the dynamics or a
#: residual row (formulations/cpf_condensed.py eliminates them).
INPUTS = ("ax", "ay", "sf", "sr")
_INF = np.inf
#: Presence flags of the optional terms (columns of ``CpfQp.flags``): with them fixed,
#: ``q, l, u`` are affine in the step parameters (:meth:`CpfQp.assemble`).
FLAGS = ("front", "rear", "consensus", "goal")
#: Step parameters of one aircraft (columns of ``CpfQp.theta``): one value each, then
#: one per predicted step (``v_t``: stable-field speed target, ``goal_x``: goal x).
SCALAR_PARAMS = ("x0", "h0", "vx0", "vy0", "h_l", "v_l", "ax_prev", "ay_prev",
                 "front_x", "front_vx", "d_own", "rear_x", "rear_vx", "d_rear",
                 "cons_vx", "cons_vy", "goal_h")
STEP_PARAMS = ("v_t", "goal_x")
#: The parameters that are positions along x (absolute [m]): in deviation coordinates
#: the QP sees only their differences, so a common shift leaves q, l, u unchanged.
X_PARAMS = ("x0", "front_x", "rear_x", "goal_x")

FloatArray = NDArray[np.float64]


# --------------------------------------------------------------------------- inputs
@dataclass(frozen=True)
class CpfBatch:
    """Inputs of one CPF step for ``M`` aircraft (structure of arrays).

    ``NaN`` marks "absent".

    Attributes:
        pos: ``[M, 2]`` own position ``(x_m, h_m)``.
        vel: ``[M, 2]`` own velocity ``(vx, vy)`` [m/s]; ``0 <= vx <= v_max`` keeps the QP
            feasible (zero acceleration is then feasible).
        layer: ``[M]`` int, assigned layer index (target height and speed).
        front_x, front_vx: ``[M]`` preceding aircraft position [m] and speed [m/s].
        rear_x, rear_vx: ``[M]`` following aircraft position [m] and speed [m/s].
        consensus_v: ``[M, 2]`` neighbours' mean velocity [m/s] (NaN: no neighbour).
        goal: ``[M, 2]`` goal position ``(x_m, h_m)`` from the large time scale (NaN: none).
        goal_x_ref: optional ``[M, N]`` goal x at each predicted step [m] (a goal as a
            reference in time; rows of aircraft without one are ignored).
        speed_ref: optional ``[M, N]`` stable-field speed target per step [m/s] (NaN: the
            layer speed).
        accel_prev: optional ``[M, 2]`` acceleration applied at the previous step
            [m/s^2] (None: zero).
    """

    pos: FloatArray
    vel: FloatArray
    layer: NDArray[np.int64]
    front_x: FloatArray
    front_vx: FloatArray
    rear_x: FloatArray
    rear_vx: FloatArray
    consensus_v: FloatArray
    goal: FloatArray
    goal_x_ref: FloatArray | None = None
    speed_ref: FloatArray | None = None
    accel_prev: FloatArray | None = None

    @property
    def m(self) -> int:
        return int(self.pos.shape[0])


def _nan0(a: ArrayLike) -> FloatArray:
    """``a`` with NaN ("absent") as 0: ``np.nan_to_num`` for arrays without infinities, at
    a fraction of its call cost (the QP policy calls it several times per step)."""
    a = np.asarray(a, dtype=float)
    return np.where(np.isnan(a), 0.0, a)


def _as(a: ArrayLike | None, shape: tuple[int, ...], name: str) -> FloatArray:
    if a is None:
        return np.full(shape, np.nan)
    out = np.asarray(a, dtype=float)
    try:
        out = np.broadcast_to(out, shape).astype(float)
    except ValueError:
        raise ValueError(f"{name}: shape {np.shape(a)}, expected {shape}") from None
    return out


def make_batch(
    pos: ArrayLike,
    vel: ArrayLike,
    layer: ArrayLike,
    *,
    goal: ArrayLike | None = None,
    consensus_range_m: float = 300.0,
    front: ArrayLike | None = None,
    rear: ArrayLike | None = None,
) -> CpfBatch:
    """Build a :class:`CpfBatch` from the traffic arrays (vectorised, O(M log M)).

    Neighbours: the nearest aircraft ahead / behind in the same layer
    (:func:`uamopt.physics.safety.layer_neighbours`), unless ``front`` / ``rear`` index
    arrays (``-1`` = none) are given (e.g. P2's fixed order). Consensus: mean velocity
    of the other same-layer aircraft within ``consensus_range_m`` [m] along ``x``.
    """
    p = np.asarray(pos, dtype=float).reshape(-1, 2)
    m = p.shape[0]
    v = _as(vel, (m, 2), "vel")
    lay = np.asarray(layer, dtype=np.int64).reshape(m)
    if front is None or rear is None:
        f_idx, r_idx = layer_neighbours(p[:, 0], lay)
    else:
        f_idx = np.asarray(front, dtype=np.int64)
        r_idx = np.asarray(rear, dtype=np.int64)
    has_f, has_r = f_idx >= 0, r_idx >= 0
    front_x = np.where(has_f, p[f_idx, 0], np.nan)
    front_vx = np.where(has_f, v[f_idx, 0], np.nan)
    rear_x = np.where(has_r, p[r_idx, 0], np.nan)
    rear_vx = np.where(has_r, v[r_idx, 0], np.nan)

    # Window sums over a (layer, x) sort: a key that separates layers by more than the
    # window, then two searchsorted calls and one cumulative sum.
    cons = np.full((m, 2), np.nan)
    if m > 1:
        span = float(np.ptp(p[:, 0])) + 2.0 * consensus_range_m + 1.0
        key = lay * span + (p[:, 0] - p[:, 0].min())
        order = np.argsort(key, kind="stable")
        ks = key[order]
        lo = np.searchsorted(ks, key - consensus_range_m, side="left")
        hi = np.searchsorted(ks, key + consensus_range_m, side="right")
        csum = np.vstack([np.zeros((1, 2)), np.cumsum(v[order], axis=0)])
        count = hi - lo - 1  # minus the aircraft itself
        total = csum[hi] - csum[lo] - v
        with np.errstate(invalid="ignore", divide="ignore"):
            cons = np.where(count[:, None] > 0, total / np.maximum(count, 1)[:, None], np.nan)
    g = _as(goal, (m, 2), "goal")
    return CpfBatch(p.copy(), v, lay, front_x, front_vx, rear_x, rear_vx, cons, g)


# ---------------------------------------------------------------------------- model
@dataclass(frozen=True)
class _Params:
    n: int
    dt: float
    heights: FloatArray
    speeds: FloatArray
    a_max: float
    v_max: float
    w_attr: float
    w_stab: float
    w_layer: float
    w_goal: float
    w_cons: float
    w_accel: float
    w_daccel: float
    rho: float
    accel_set: str
    goal_mode: str
    safety: dict[str, float]


def _params(scenario: Any, horizon_steps: int | None = None,
            goal_weight: float | None = None) -> _Params:
    c = scenario.cpf
    return _Params(
        n=int(horizon_steps if horizon_steps is not None else c.horizon_steps),
        dt=float(scenario.time.dt_s),
        heights=np.asarray(scenario.layers.heights_m, dtype=float),
        speeds=np.asarray(scenario.layers.speeds_mps, dtype=float),
        a_max=float(scenario.dynamics.a_max_mps2),
        v_max=float(scenario.dynamics.v_max_mps),
        w_attr=c.w_attr, w_stab=c.w_stab, w_layer=c.w_layer,
        w_goal=c.w_goal if goal_weight is None else float(goal_weight),
        w_cons=c.consensus_gain, w_accel=c.qp_w_accel, w_daccel=c.qp_w_daccel,
        rho=c.qp_slack_penalty,
        accel_set=c.qp_accel_set, goal_mode=c.qp_goal,
        safety=safety_params(scenario),
    )


def _accel_limits(par: _Params) -> tuple[float, float | None]:
    """The inner polyhedron of ``||a|| <= a_max``: ``|a_x|, |a_y| <= amax`` and, for the
    octagon, ``|a_x +- a_y| <= adiag`` (``None`` for the box)."""
    if par.accel_set == "box":
        return par.a_max / np.sqrt(2.0), None
    c8 = par.a_max * np.cos(np.pi / 8.0)
    return c8, np.sqrt(2) * c8


class CpfQp:
    """Batched CPF QP ``min 1/2 x'Px + q'x  s.t.  l <= Ax <= u`` for ``M`` aircraft.

    Build once (``P``, ``A`` fixed, CSC); per step call :meth:`update` with a
    :class:`CpfBatch`, solve with a backend (``daqp``, ``osqp``, ``osqp-blocks``,
    ``cvxpy``), and read the accelerations to apply with :meth:`first_accelerations`.
    """

    family = "cpf_qp"

    def __init__(self, scenario: Any, m: int, *, horizon_steps: int | None = None,
                 goal_weight: float | None = None, name: str = "cpf_qp"):
        if m < 1:
            raise ValueError(f"need at least one aircraft, got m={m}")
        self.name = name
        self.m = int(m)
        # goal_weight: the goal term's weight (default cpf.w_goal); the QP policy passes
        # planning.qp_w_track when goals are references in time
        self.par = _params(scenario, horizon_steps, goal_weight)
        self.n = self.par.n
        self.params: dict[str, Any] = {k: j for j, k in enumerate(SCALAR_PARAMS)}
        self.param_names = list(SCALAR_PARAMS)
        for k in STEP_PARAMS:
            j = len(self.param_names)
            self.params[k] = slice(j, j + self.n)
            self.param_names += [f"{k}[{i}]" for i in range(self.n)]
        self._build_block()
        eye = sp.identity(self.m, format="csc")
        self._P = sp.kron(eye, self._Pb, format="csc")
        self._A = sp.kron(eye, self._Ab, format="csc")
        self._P.sort_indices()
        self._A.sort_indices()
        self.nx = self.m * self.nvb
        self.nc = self.m * self.ncb
        self.q = np.zeros(self.nx)
        self.l = np.zeros(self.nc)
        self.u = np.zeros(self.nc)
        self.constant = 0.0
        self.batch: CpfBatch | None = None
        self.theta = np.zeros((self.m, len(self.param_names)))
        self.flags = np.zeros((self.m, len(FLAGS)), dtype=bool)
        self._assembled = False
        self.lower = np.full(self.nx, -np.inf)  # bounds live in A; kept for the Model API
        self.upper = np.full(self.nx, np.inf)
        self.x0 = np.zeros(self.nx)
        # Solver objects cached by backends (setup once per model): name -> object.
        self.solver_cache: dict[str, Any] = {}

    @property
    def row_index(self) -> dict[str, int]:
        """Row name (``dx``, ..., ``aax``, ``aay``) -> its index within one step of an
        aircraft's block: row ``name`` of step ``k`` of aircraft ``i`` is
        ``i * ncb + k * nrs + row_index[name]``."""
        return self._rows

    # ----------------------------------------------------------------- structure
    def _build_block(self) -> None:
        n, dt, par = self.n, self.par.dt, self.par
        self.nvb = n * NV
        rows = ["dx", "dh", "dvx", "dvy", "ta", "tcx", "tcy", "tgx", "tgh", "sf", "sr",
                "bsf", "bsr", "bvx", "aax", "aay"]
        if par.accel_set == "octagon":
            rows += ["aap", "aam"]
        self._rows = {r: j for j, r in enumerate(rows)}
        self.nrs = len(rows)
        self.ncb = n * self.nrs
        ri, ci, vv = [], [], []

        def put(k: int, row: str, var: str, val: float, k_var: int | None = None) -> None:
            kv = k if k_var is None else k_var
            ri.append(k * self.nrs + self._rows[row])
            ci.append(kv * NV + _V[var])
            vv.append(val)

        for k in range(n):
            # x_k = x_{k-1} + dt vx_{k-1} + dt^2/2 ax_k (k = 0: initial state goes to l = u)
            put(k, "dx", "x", 1.0)
            put(k, "dx", "ax", -0.5 * dt * dt)
            put(k, "dh", "h", 1.0)
            put(k, "dh", "ay", -0.5 * dt * dt)
            put(k, "dvx", "vx", 1.0)
            put(k, "dvx", "ax", -dt)
            put(k, "dvy", "vy", 1.0)
            put(k, "dvy", "ay", -dt)
            if k > 0:
                put(k, "dx", "x", -1.0, k - 1)
                put(k, "dx", "vx", -dt, k - 1)
                put(k, "dh", "h", -1.0, k - 1)
                put(k, "dh", "vy", -dt, k - 1)
                put(k, "dvx", "vx", -1.0, k - 1)
                put(k, "dvy", "vy", -1.0, k - 1)
            for row, state, e in (("ta", "x", "ea"), ("tcx", "vx", "ecx"), ("tcy", "vy", "ecy"),
                                  ("tgx", "x", "egx"), ("tgh", "h", "egh")):
                put(k, row, state, 1.0)
                put(k, row, e, -1.0)
            put(k, "sf", "x", 1.0)
            put(k, "sf", "sf", -1.0)
            put(k, "sr", "x", -1.0)
            put(k, "sr", "sr", -1.0)
            put(k, "bsf", "sf", 1.0)
            put(k, "bsr", "sr", 1.0)
            put(k, "bvx", "vx", 1.0)
            put(k, "aax", "ax", 1.0)
            put(k, "aay", "ay", 1.0)
            if par.accel_set == "octagon":
                put(k, "aap", "ax", 1.0)
                put(k, "aap", "ay", 1.0)
                put(k, "aam", "ax", 1.0)
                put(k, "aam", "ay", -1.0)
        self._Ab = sp.csc_matrix((vv, (ri, ci)), shape=(self.ncb, self.nvb))
        w = np.zeros(NV)
        w[_V["ea"]] = par.w_attr
        w[_V["vx"]] = w[_V["vy"]] = par.w_stab
        w[_V["h"]] = par.w_layer
        w[_V["egx"]] = w[_V["egh"]] = par.w_goal
        w[_V["ecx"]] = w[_V["ecy"]] = par.w_cons
        w[_V["ax"]] = w[_V["ay"]] = par.w_accel
        # Full symmetric P (OSQP takes its upper triangle). Explicit zeros (zero weights)
        # are dropped: the weights are fixed at build time. The comfort term
        # w_d sum_k ||a_k - a_{k-1}||^2 adds 2 w_d (4 w_d for k < N-1: a_k is in two
        # differences) on the acceleration diagonal and -2 w_d between steps k-1, k.
        Pb = sp.diags(np.tile(2.0 * w, n), format="csc")
        wd = par.w_daccel
        if wd > 0:
            rr, cc, vv2 = [], [], []
            for k in range(n):
                for var in ("ax", "ay"):
                    j = k * NV + _V[var]
                    rr.append(j)
                    cc.append(j)
                    vv2.append(2.0 * wd * (2.0 if k < n - 1 else 1.0))
                    if k > 0:
                        i0 = (k - 1) * NV + _V[var]
                        rr += [i0, j]
                        cc += [j, i0]
                        vv2 += [-2.0 * wd, -2.0 * wd]
            Pb = Pb + sp.csc_matrix((vv2, (rr, cc)), shape=Pb.shape)
        self._Pb = sp.csc_matrix(Pb)
        self._Pb.eliminate_zeros()
        # Constant bound template (slacks, speed, acceleration): copied at each update.
        lo = np.zeros((n, self.nrs))
        up = np.zeros((n, self.nrs))
        r = self._rows
        lo[:, r["bsf"]] = lo[:, r["bsr"]] = 0.0
        up[:, r["bsf"]] = up[:, r["bsr"]] = _INF
        lo[:, r["bvx"]], up[:, r["bvx"]] = 0.0, par.v_max
        amax, adiag = _accel_limits(par)
        lo[:, r["aax"]] = lo[:, r["aay"]] = -amax
        up[:, r["aax"]] = up[:, r["aay"]] = amax
        if adiag is not None:
            lo[:, r["aap"]] = lo[:, r["aam"]] = -adiag
            up[:, r["aap"]] = up[:, r["aam"]] = adiag
        self._lo_t, self._up_t = lo, up

    # -------------------------------------------------------------------- update
    def update(self, batch: CpfBatch) -> None:
        """Set ``q``, ``l``, ``u`` for a new step (vectorised over aircraft and steps):
        :meth:`set_step` (the step parameters), then :meth:`assemble`."""
        self.set_step(batch)
        q, lo, up, zr, constant = self.assemble(self.theta, self.flags)
        self.q = q.reshape(-1)
        self.l = lo.reshape(-1)
        self.u = up.reshape(-1)
        self.z_ref = zr.reshape(-1)
        self.constant = constant
        # Feasible start: zero acceleration (coast), zero slack where separated.
        self.x0 = self._coast(batch) - self.z_ref
        self._assembled = True

    def set_step(self, batch: CpfBatch) -> None:
        """The step's parameters without the full-space vectors: ``theta`` ``[M, p]``
        (columns :attr:`params`), the presence ``flags`` ``[M, 4]`` (:data:`FLAGS`) and
        what :meth:`evaluate_physical` needs. :meth:`update` adds ``q, l, u``; the
        condensed model (formulations/cpf_condensed.py) needs only this."""
        if batch.m != self.m:
            raise ValueError(f"batch has {batch.m} aircraft, model was built for {self.m}")
        par, n, dt, m, c = self.par, self.n, self.par.dt, self.m, self.params
        if np.any(batch.layer < 0) or np.any(batch.layer >= par.heights.size):
            raise ValueError("layer: index outside the scenario's layers")
        h_l = par.heights[batch.layer]
        v_l = par.speeds[batch.layer]
        vx0 = batch.vel[:, 0]
        kt = dt * np.arange(1, n + 1)  # prediction times [s]
        v_t = np.broadcast_to(v_l[:, None], (m, n))
        if batch.speed_ref is not None:
            sref = np.asarray(batch.speed_ref, dtype=float)
            v_t = np.where(np.isfinite(sref), sref, v_t)
        a_prev = np.zeros((m, 2)) if batch.accel_prev is None else \
            _nan0(np.asarray(batch.accel_prev, dtype=float))
        has_f = np.isfinite(batch.front_x)
        has_r = np.isfinite(batch.rear_x)
        has_c = np.isfinite(batch.consensus_v[:, 0])
        has_g = np.isfinite(batch.goal[:, 0])
        g_x = np.broadcast_to(_nan0(batch.goal[:, :1]), (m, n))
        if batch.goal_x_ref is not None:
            g_x = _nan0(np.asarray(batch.goal_x_ref, dtype=float))
        th = np.empty((m, len(self.param_names)))
        th[:, c["x0"]], th[:, c["h0"]] = batch.pos[:, 0], batch.pos[:, 1]
        th[:, c["vx0"]], th[:, c["vy0"]] = vx0, batch.vel[:, 1]
        th[:, c["h_l"]], th[:, c["v_l"]] = h_l, v_l
        th[:, c["ax_prev"]], th[:, c["ay_prev"]] = a_prev[:, 0], a_prev[:, 1]
        th[:, c["front_x"]] = np.where(has_f, batch.front_x, 0.0)
        th[:, c["front_vx"]] = _nan0(batch.front_vx)
        th[:, c["d_own"]] = horizontal_safe_distance(np.maximum(vx0, 0.0), **par.safety)
        th[:, c["rear_x"]] = np.where(has_r, batch.rear_x, 0.0)
        th[:, c["rear_vx"]] = _nan0(batch.rear_vx)
        th[:, c["d_rear"]] = horizontal_safe_distance(
            np.maximum(th[:, c["rear_vx"]], 0.0), **par.safety)
        th[:, c["cons_vx"]] = _nan0(batch.consensus_v[:, 0])
        th[:, c["cons_vy"]] = _nan0(batch.consensus_v[:, 1])
        th[:, c["goal_h"]] = _nan0(batch.goal[:, 1])
        th[:, c["v_t"]] = v_t
        th[:, c["goal_x"]] = g_x
        self.theta = th
        self.flags = np.column_stack([has_f, has_r, has_c, has_g])
        # x_k <= x_pre(k) - d_safe,i and x_k >= x_fol(k) + d_safe,fol
        tgt_f = th[:, c["front_x"], None] + th[:, c["front_vx"], None] * kt \
            - th[:, c["d_own"], None]
        tgt_r = th[:, c["rear_x"], None] + th[:, c["rear_vx"], None] * kt \
            + th[:, c["d_rear"], None]
        steps = np.ones(n, dtype=bool) if par.goal_mode == "horizon" else \
            (np.arange(n) == n - 1)
        self.batch = batch
        self._assembled = False
        self._cache = dict(
            h_l=h_l, v_l=v_l, tgt_f=tgt_f, tgt_r=tgt_r,
            af=np.broadcast_to(has_f[:, None], (m, n)),
            ar=np.broadcast_to(has_r[:, None], (m, n)),
            ac=np.broadcast_to(has_c[:, None], (m, n)),
            ag=has_g[:, None] & steps[None, :], v_t=v_t, g_x=g_x, a_prev=a_prev)

    def assemble(self, theta: FloatArray, flags: NDArray[np.bool_]
                 ) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray, float]:
        """``(q [m, nvb], l [m, ncb], u [m, ncb], z_ref [m, nvb], constant)`` of ``m``
        blocks with step parameters ``theta`` ``[m, p]`` and ``flags`` ``[m, 4]``.

        For fixed flags, ``q``, ``l``, ``u`` are affine in ``theta`` (the one nonlinear
        parameter, ``d_safe`` at the current speed, is a column of its own); the
        condensed form derives its per-pattern maps from this function.
        """
        par, n, dt, r, c = self.par, self.n, self.par.dt, self._rows, self.params
        m = theta.shape[0]
        kt = dt * np.arange(1, n + 1)  # prediction times [s]
        x0, h0, vx0, vy0 = (theta[:, c[k]] for k in ("x0", "h0", "vx0", "vy0"))
        h_l, v_l = theta[:, c["h_l"]], theta[:, c["v_l"]]
        v_t = theta[:, c["v_t"]]
        has_f, has_r, has_c, has_g = (flags[:, j, None] for j in range(len(FLAGS)))

        q = np.zeros((m, n, NV))
        q[:, :, _V["vx"]] = -2.0 * par.w_stab * v_t
        q[:, :, _V["h"]] = (-2.0 * par.w_layer * h_l)[:, None]
        q[:, :, _V["sf"]] = q[:, :, _V["sr"]] = par.rho
        constant = float(par.w_stab * np.sum(v_t**2) + n * np.sum(par.w_layer * h_l**2))
        if par.w_daccel > 0:
            a_prev = theta[:, [c["ax_prev"], c["ay_prev"]]]
            q[:, 0, _V["ax"]] = -2.0 * par.w_daccel * a_prev[:, 0]
            q[:, 0, _V["ay"]] = -2.0 * par.w_daccel * a_prev[:, 1]
            constant += float(par.w_daccel * np.sum(a_prev**2))

        lo = np.broadcast_to(self._lo_t, (m, n, self.nrs)).copy()
        up = np.broadcast_to(self._up_t, (m, n, self.nrs)).copy()
        # dynamics: initial state enters the first step's right-hand side
        rhs = np.zeros((m, n, 4))
        rhs[:, 0, 0] = x0 + dt * vx0
        rhs[:, 0, 1] = h0 + dt * vy0
        rhs[:, 0, 2] = vx0
        rhs[:, 0, 3] = vy0
        for j, name in enumerate(("dx", "dh", "dvx", "dvy")):
            lo[:, :, r[name]] = up[:, :, r[name]] = rhs[:, :, j]

        tgt_f = theta[:, c["front_x"], None] + theta[:, c["front_vx"], None] * kt \
            - theta[:, c["d_own"], None]  # x_k <= x_pre(k) - d_safe,i
        tgt_r = theta[:, c["rear_x"], None] + theta[:, c["rear_vx"], None] * kt \
            + theta[:, c["d_rear"], None]  # x_k >= x_fol(k) + d_safe,fol

        def track(row: str, active: np.ndarray, target: np.ndarray) -> None:
            lo[:, :, r[row]] = np.where(active, target, -_INF)
            up[:, :, r[row]] = np.where(active, target, _INF)

        track("ta", has_f, tgt_f)
        track("tcx", has_c, theta[:, c["cons_vx"], None])
        track("tcy", has_c, theta[:, c["cons_vy"], None])
        steps = np.ones(n, dtype=bool) if par.goal_mode == "horizon" else \
            (np.arange(n) == n - 1)
        ag = has_g & steps[None, :]
        track("tgx", ag, theta[:, c["goal_x"]])
        track("tgh", ag, theta[:, c["goal_h"], None])
        lo[:, :, r["sf"]] = -_INF
        up[:, :, r["sf"]] = np.where(has_f, tgt_f, _INF)
        lo[:, :, r["sr"]] = -_INF
        up[:, :, r["sr"]] = np.where(has_r, -tgt_r, _INF)

        # Deviation coordinates x = z - z_ref (z physical): A and P are unchanged by an
        # affine shift, only q, l, u move. Absolute positions (1e3 m) would otherwise
        # swamp the solvers' relative tolerances, and the accelerations are only weakly
        # determined (cost curvature ~ w dt^2), so they would wander by 1e-3 m/s^2.
        zr = np.zeros((m, n, NV))
        zr[:, :, _V["x"]] = x0[:, None] + vx0[:, None] * kt
        zr[:, :, _V["h"]] = h_l[:, None]
        zr[:, :, _V["vx"]] = v_l[:, None]
        zb = zr.reshape(m, -1)
        qb = q.reshape(m, -1)
        az = (self._Ab @ zb.T).T
        pz = (self._Pb @ zb.T).T
        constant += float(0.5 * np.sum(zb * pz) + np.sum(qb * zb))
        return qb + pz, lo.reshape(m, -1) - az, up.reshape(m, -1) - az, zb, constant

    def _coast(self, batch: CpfBatch) -> FloatArray:
        n, dt = self.n, self.par.dt
        kt = dt * np.arange(1, n + 1)
        z = np.zeros((self.m, n, NV))
        z[:, :, _V["x"]] = batch.pos[:, :1] + batch.vel[:, :1] * kt
        z[:, :, _V["h"]] = batch.pos[:, 1:] + batch.vel[:, 1:] * kt
        z[:, :, _V["vx"]] = batch.vel[:, :1]
        z[:, :, _V["vy"]] = batch.vel[:, 1:]
        return z.reshape(-1)

    # ----------------------------------------------------------------- accessors
    def qp(self) -> tuple[sp.csc_matrix, FloatArray, sp.csc_matrix, FloatArray, FloatArray]:
        """``(P, q, A, l, u)`` of ``min 1/2 x'Px + q'x, l <= Ax <= u`` (``P`` full,
        symmetric). ``P`` and ``A`` are the same objects at every step."""
        self._need_update()
        return self._P, self.q, self._A, self.l, self.u

    def block_matrices(self) -> tuple[sp.csc_matrix, sp.csc_matrix]:
        """``(P_b, A_b)`` of one aircraft: ``P = kron(I_M, P_b)``, ``A = kron(I_M, A_b)``."""
        return self._Pb, self._Ab

    def block_inputs(self) -> list[int]:
        """Indices in a block of the :data:`INPUTS` variables (step-major)."""
        return [k * NV + _V[v] for v in INPUTS for k in range(self.n)]

    def _need_update(self) -> None:
        if not self._assembled:
            raise RuntimeError("CpfQp.update(batch) must be called before solving")

    def physical(self, x: ArrayLike) -> FloatArray:
        """Physical variables ``z = x + z_ref`` (m, m/s, m/s^2) from a QP solution ``x``."""
        self._need_update()
        return np.asarray(x, dtype=float) + self.z_ref

    def unpack(self, x: ArrayLike) -> dict[str, FloatArray]:
        """Split a QP solution into named physical ``[M, N]`` arrays (keys: :data:`VARS`)."""
        z = self.physical(x).reshape(self.m, self.n, NV)
        return {name: z[:, :, j] for j, name in enumerate(VARS)}

    def first_accelerations(self, x: ArrayLike) -> FloatArray:
        """Accelerations ``[M, 2]`` ``(a_x, a_y)`` [m/s^2] of the first step: what to apply."""
        z = self.physical(x).reshape(self.m, self.n, NV)
        return z[:, 0, [_V["ax"], _V["ay"]]].copy()

    def slacks(self, x: ArrayLike) -> FloatArray:
        """Separation slacks ``[M, N, 2]`` (front, rear) [m]; 0 means separated."""
        z = self.physical(x).reshape(self.m, self.n, NV)
        return z[:, :, [_V["sf"], _V["sr"]]].copy()

    def qp_objective(self, x: ArrayLike) -> float:
        """``1/2 x'Px + q'x + constant`` (equals :meth:`evaluate`'s objective at a
        point satisfying the auxiliary-variable rows)."""
        xv = np.asarray(x, dtype=float)
        return float(0.5 * xv @ (self._P @ xv) + self.q @ xv + self.constant)

    # ------------------------------------------------------------------ evaluate
    def evaluate(self, x: ArrayLike) -> tuple[float, float]:
        """(objective, maximum constraint violation) from the physical quantities.

        Written from the field definitions and the dynamics, not from ``P, q, A``, so it
        checks the matrix assembly too. Violations are absolute, in the row's unit
        (m, m/s, m/s^2).
        """
        self._need_update()
        return self.evaluate_physical(self.unpack(x))

    def evaluate_physical(self, v: dict[str, FloatArray], *,
                          dynamics: bool = True) -> tuple[float, float]:
        """:meth:`evaluate` on named physical ``[M, N]`` arrays (keys of :data:`VARS`;
        without the auxiliary ``e*`` keys their rows are not checked: the condensed
        model has no such variables). ``dynamics=False`` skips the dynamics rows, for
        states that were flown from the inputs by the ZOH step itself (they hold by
        construction). Needs :meth:`set_step` only."""
        b, par, c = self.batch, self.par, self._cache
        if b is None:
            raise RuntimeError("CpfQp.set_step(batch) must be called before evaluating")
        dt = par.dt
        X, H, VX, VY, AX, AY = (v[k] for k in ("x", "h", "vx", "vy", "ax", "ay"))
        SF, SR = v["sf"], v["sr"]

        # objective, field by field
        attr = np.where(c["af"], (X - c["tgt_f"]) ** 2, 0.0)
        stab = (VX - c["v_t"]) ** 2 + VY**2
        layer = (H - c["h_l"][:, None]) ** 2
        gx = c["g_x"]
        th, j = self.theta, self.params
        gh = th[:, j["goal_h"], None]  # the batch's, NaN as 0 (set_step)
        goal = np.where(c["ag"], (X - gx) ** 2 + (H - gh) ** 2, 0.0)
        cvx, cvy = th[:, j["cons_vx"], None], th[:, j["cons_vy"], None]
        cons = np.where(c["ac"], (VX - cvx) ** 2 + (VY - cvy) ** 2, 0.0)
        fun = (par.w_attr * attr.sum() + par.w_stab * stab.sum() + par.w_layer * layer.sum()
               + par.w_goal * goal.sum() + par.w_cons * cons.sum()
               + par.w_accel * (AX**2 + AY**2).sum() + par.rho * (SF.sum() + SR.sum()))
        ap = c["a_prev"]
        dax = np.diff(np.hstack([ap[:, :1], AX]), axis=1)
        day = np.diff(np.hstack([ap[:, 1:], AY]), axis=1)
        fun += par.w_daccel * float((dax**2 + day**2).sum())
        # auxiliary variables of inactive terms must be zero, active ones the residual
        e_res = [] if "ea" not in v else [
            np.where(c["af"], v["ea"] - (X - c["tgt_f"]), v["ea"]),
            np.where(c["ac"], v["ecx"] - (VX - cvx), v["ecx"]),
            np.where(c["ac"], v["ecy"] - (VY - cvy), v["ecy"]),
            np.where(c["ag"], v["egx"] - (X - gx), v["egx"]),
            np.where(c["ag"], v["egh"] - (H - gh), v["egh"]),
        ]
        viol = [float(np.abs(r).max()) for r in e_res]
        # dynamics from the initial state: step 0 from (pos, vel), then step to step
        h2 = 0.5 * dt * dt
        for P_, V_, A_, p0, v0 in ((X, VX, AX, b.pos[:, 0], b.vel[:, 0]),
                                   (H, VY, AY, b.pos[:, 1], b.vel[:, 1])) if dynamics else ():
            viol.append(float(np.abs(P_[:, 0] - (p0 + dt * v0 + h2 * A_[:, 0])).max()))
            viol.append(float(np.abs(V_[:, 0] - (v0 + dt * A_[:, 0])).max()))
            if self.n > 1:
                viol.append(float(np.abs(P_[:, 1:] - (P_[:, :-1] + dt * V_[:, :-1]
                                                      + h2 * A_[:, 1:])).max()))
                viol.append(float(np.abs(V_[:, 1:] - (V_[:, :-1] + dt * A_[:, 1:])).max()))
        viol.append(np.where(c["af"], X - SF - c["tgt_f"], 0.0).max(initial=0.0))
        viol.append(np.where(c["ar"], c["tgt_r"] - X - SR, 0.0).max(initial=0.0))
        viol += [-SF.min(), -SR.min(), -VX.min(), VX.max() - par.v_max]
        amax, adiag = _accel_limits(par)
        viol += [AX.max() - amax, -AX.min() - amax, AY.max() - amax, -AY.min() - amax]
        if adiag is not None:
            for d in (AX + AY, AX - AY):
                viol += [d.max() - adiag, -d.min() - adiag]
        return float(fun), float(max(0.0, *viol))

    # -------------------------------------------------------------- CVXPY model
    def cvxpy_model(self) -> CpfCvxpy:
        """An independent CVXPY statement of the same QP (named variables, DPP)."""
        return CpfCvxpy(self)


class CpfCvxpy:
    """The CPF QP written in CVXPY with named ``[M, N]`` variables and Parameters.

    Not generated from ``P, A``: the dynamics and every field are written out again, in
    deviation variables (``Xd = x - x0 - vx0 t``, ``Hd = h - h_layer``,
    ``VXd = vx - v_layer``, ``VY = vy``) derived by hand, so agreement with the matrix
    model checks its assembly and its generic shift. Masked quadratics are expanded,
    ``c e^2 - 2 c r e`` with ``c`` a non-negative Parameter, to stay DPP. Absent
    separation bounds become ``BIG`` (finite: interior-point solvers dislike infinite
    bounds).
    """

    BIG = 1e7

    def __init__(self, model: CpfQp):
        import cvxpy as cp

        self.model = model
        m, n, par = model.m, model.n, model.par
        dt = par.dt
        names = ("xd", "hd", "vxd", "vy", "ax", "ay", "sf", "sr")
        self.vars = {k: cp.Variable((m, n), name=k) for k in names}
        Xd, Hd, VXd, VY, AX, AY, SF, SR = (self.vars[k] for k in names)
        P: dict[str, Any] = {}

        def par_(name: str, shape: tuple[int, ...], nonneg: bool = False) -> Any:
            P[name] = cp.Parameter(shape, name=name, nonneg=nonneg)
            return P[name]

        hd0, vxd0, vy0 = par_("hd0", (m, 1)), par_("vxd0", (m, 1)), par_("vy0", (m, 1))
        cx, vl = par_("cx", (m, 1)), par_("vl", (m, 1))  # dt (v_layer - vx0), v_layer
        sd = par_("sd", (m, n))  # stable-field target minus the layer speed
        apx, apy = par_("apx", (m, 1)), par_("apy", (m, 1))  # previous acceleration
        ca_, ra_ = par_("ca", (m, n), True), par_("ra", (m, n))  # attr: c and c*r
        cc_, rcx, rcy = par_("cc", (m, n), True), par_("rcx", (m, n)), par_("rcy", (m, n))
        cg_, rgx, rgh = par_("cg", (m, n), True), par_("rgx", (m, n)), par_("rgh", (m, n))
        uf, lr = par_("uf", (m, n)), par_("lr", (m, n))
        self.params = P
        ones = np.ones((1, n))
        cost = (
            cp.sum(cp.multiply(ca_, cp.square(Xd))) - 2 * cp.sum(cp.multiply(ra_, Xd))
            + par.w_stab * (cp.sum_squares(VXd - sd) + cp.sum_squares(VY))
            + par.w_layer * cp.sum_squares(Hd)
            + cp.sum(cp.multiply(cg_, cp.square(Xd)) + cp.multiply(cg_, cp.square(Hd)))
            - 2 * cp.sum(cp.multiply(rgx, Xd) + cp.multiply(rgh, Hd))
            + cp.sum(cp.multiply(cc_, cp.square(VXd)) + cp.multiply(cc_, cp.square(VY)))
            - 2 * cp.sum(cp.multiply(rcx, VXd) + cp.multiply(rcy, VY))
            + par.rho * (cp.sum(SF) + cp.sum(SR))
        )
        if par.w_accel > 0:
            cost = cost + par.w_accel * (cp.sum_squares(AX) + cp.sum_squares(AY))
        if par.w_daccel > 0:
            dax = cp.hstack([AX[:, :1] - apx, AX[:, 1:] - AX[:, :-1]]) if n > 1 else AX - apx
            day = cp.hstack([AY[:, :1] - apy, AY[:, 1:] - AY[:, :-1]]) if n > 1 else AY - apy
            cost = cost + par.w_daccel * (cp.sum_squares(dax) + cp.sum_squares(day))

        def prev(var: Any, first: Any) -> Any:
            return cp.hstack([first, var[:, :-1]]) if n > 1 else first

        zero = np.zeros((m, 1))
        cons = [
            Xd == prev(Xd, zero) + dt * prev(VXd, vxd0) + 0.5 * dt * dt * AX + cx @ ones,
            Hd == prev(Hd, hd0) + dt * prev(VY, vy0) + 0.5 * dt * dt * AY,
            VXd == prev(VXd, vxd0) + dt * AX,
            VY == prev(VY, vy0) + dt * AY,
            Xd - SF <= uf,
            Xd + SR >= lr,
            SF >= 0, SR >= 0, VXd + vl @ ones >= 0, VXd + vl @ ones <= par.v_max,
        ]
        amax, adiag = _accel_limits(par)
        cons += [cp.abs(AX) <= amax, cp.abs(AY) <= amax]
        if adiag is not None:
            cons += [cp.abs(AX + AY) <= adiag, cp.abs(AX - AY) <= adiag]
        self.problem = cp.Problem(cp.Minimize(cost), cons)
        assert self.problem.is_dpp()

    def _refs(self) -> tuple[FloatArray, CpfBatch, dict[str, Any]]:
        md = self.model
        md._need_update()
        b = md.batch
        assert b is not None
        kt = md.par.dt * np.arange(1, md.n + 1)
        xr = b.pos[:, :1] + b.vel[:, :1] * kt  # coasting reference [M, N]
        return xr, b, md._cache

    def set_params(self) -> None:
        """Copy the model's current step inputs into the Parameters."""
        xr, b, c = self._refs()
        par, P = self.model.par, self.params
        vl, hl = c["v_l"][:, None], c["h_l"][:, None]
        P["hd0"].value = b.pos[:, 1:] - hl
        P["vxd0"].value = b.vel[:, :1] - vl
        P["vy0"].value = b.vel[:, 1:].copy()
        P["cx"].value = par.dt * (vl - b.vel[:, :1])
        P["vl"].value = vl
        P["sd"].value = c["v_t"] - vl
        P["apx"].value = c["a_prev"][:, :1].copy()
        P["apy"].value = c["a_prev"][:, 1:].copy()
        ca_ = np.where(c["af"], par.w_attr, 0.0)
        P["ca"].value = ca_
        P["ra"].value = ca_ * np.where(c["af"], c["tgt_f"] - xr, 0.0)
        cc_ = np.where(c["ac"], par.w_cons, 0.0)
        P["cc"].value = cc_
        P["rcx"].value = cc_ * (np.nan_to_num(b.consensus_v[:, :1]) - vl)
        P["rcy"].value = cc_ * np.nan_to_num(b.consensus_v[:, 1:])
        cg_ = np.where(c["ag"], par.w_goal, 0.0)
        P["cg"].value = cg_
        P["rgx"].value = cg_ * (c["g_x"] - xr)
        P["rgh"].value = cg_ * (np.nan_to_num(b.goal[:, 1:]) - hl)
        P["uf"].value = np.where(c["af"], c["tgt_f"] - xr, self.BIG)
        P["lr"].value = np.where(c["ar"], c["tgt_r"] - xr, -self.BIG)

    def x_vector(self) -> FloatArray:
        """The solution in the matrix model's layout (``x = z - z_ref``; auxiliary
        variables recomputed from the states)."""
        xr, b, c = self._refs()
        md = self.model
        val = {k: np.asarray(v.value, dtype=float) for k, v in self.vars.items()}
        z = np.zeros((md.m, md.n, NV))
        X = z[:, :, _V["x"]] = val["xd"] + xr
        H = z[:, :, _V["h"]] = val["hd"] + c["h_l"][:, None]
        VX = z[:, :, _V["vx"]] = val["vxd"] + c["v_l"][:, None]
        VY = z[:, :, _V["vy"]] = val["vy"]
        for k in ("ax", "ay", "sf", "sr"):
            z[:, :, _V[k]] = val[k]
        z[:, :, _V["ea"]] = np.where(c["af"], X - c["tgt_f"], 0.0)
        z[:, :, _V["ecx"]] = np.where(c["ac"], VX - np.nan_to_num(b.consensus_v[:, :1]), 0.0)
        z[:, :, _V["ecy"]] = np.where(c["ac"], VY - np.nan_to_num(b.consensus_v[:, 1:]), 0.0)
        z[:, :, _V["egx"]] = np.where(c["ag"], X - c["g_x"], 0.0)
        z[:, :, _V["egh"]] = np.where(c["ag"], H - np.nan_to_num(b.goal[:, 1:]), 0.0)
        return z.reshape(-1) - md.z_ref


# ------------------------------------------------------------------- instances
PROBLEM_KEYS = {
    "horizon_steps": "QP horizon N [steps]; default cpf.horizon_steps",
    "goal_offset_m": "goal x = initial x + offset [m] (scalar or one per aircraft); "
                     "goal height = the layer's; absent = no goal field",
    "height_offset_m": "initial height offset from the layer [m] (scalar or per aircraft)",
    "vertical_speed_mps": "initial vertical speed [m/s] (scalar or per aircraft)",
}


def build(scenario: Any) -> CpfQp:
    """A CpfQp for the scenario's initial aircraft, updated with their initial state.

    Initial state: the scenario's aircraft at their layer height (+ ``height_offset_m``),
    speed ``(speed_mps, vertical_speed_mps)``; neighbours and consensus from
    :func:`make_batch`; goals from ``goal_offset_m``.
    """
    table = dict(scenario.problem)
    check_keys(table, PROBLEM_KEYS)
    horizon = check_horizon(table["horizon_steps"]) if "horizon_steps" in table else None
    x, layer, speed = scenario.initial_aircraft()
    m = x.size
    if m == 0:
        raise InputError("no aircraft: the CPF QP needs at least one", field="aircraft")
    h = np.asarray(scenario.layers.heights_m, dtype=float)[layer]
    h = h + (per_aircraft(table["height_offset_m"], m, "height_offset_m")
             if "height_offset_m" in table else 0.0)
    vy = (per_aircraft(table["vertical_speed_mps"], m, "vertical_speed_mps")
          if "vertical_speed_mps" in table else np.zeros(m))
    goal = None
    if "goal_offset_m" in table:
        off = per_aircraft(table["goal_offset_m"], m, "goal_offset_m")
        goal = np.column_stack([x + off, np.asarray(scenario.layers.heights_m)[layer]])
    model = CpfQp(scenario, m, horizon_steps=horizon, name=scenario.name)
    model.update(make_batch(np.column_stack([x, h]), np.column_stack([speed, vy]), layer,
                            goal=goal, consensus_range_m=scenario.cpf.consensus_range_m))
    return model
