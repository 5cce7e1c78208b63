r"""P2 (paper Sec. IV-B): the full-horizon, multi-aircraft trajectory problem as one
CasADi NLP.

Decision: states ``(x, h, v_x, v_y)`` of every aircraft at steps ``k = 1..N`` and the
accelerations ``(a_x, a_y)`` held during steps ``k = 0..N-1`` (exact zero-order-hold
double integrator, step ``dt = time.dt_s``). The initial state is the NLP parameter
``p`` (``[x0 | h0 | vx0 | vy0]``, each ``[M]``), so one ``nlpsol`` serves every start.

Objective, summed over aircraft and steps ``k = 1..N`` (P2):

* ``w1 (d_pre - d_safe(v_x))^2`` for every aircraft with a preceding one in its layer;
* ``w2 ((v_x - v_layer)^2 + v_y^2)``;
* ``- w3 C`` for every RIS pair: capacity [Mbit/s] of the high-layer aircraft served
  through its low-layer partner's RIS with the optimal continuous phases ``theta*``
  (C1 is then satisfied and every cascaded term is co-phased with the direct one, so
  ``|h| = h_direct + L sqrt(beta/d1^a1) sqrt(beta/d2^a2)``; no interference term);
* ``w_goal sqrt(||s - s_goal||^2 + eps^2)`` (the paper's unsquared norm, smoothed by
  ``eps = goal_smoothing_m`` so IPOPT sees a smooth function).

Constraints: C2 ``x_pre - x >= d_safe(v_x)`` between same-layer neighbours, the order
fixed by the initial order (one-way flight, no overtaking); C3 ``h = n H``; C5
``||s_k - s_{k-1}|| <= v_max dt``; ``||a|| <= a_max``; ``v_x >= 0`` (forward flight).
C4 (``v_2 > v_1 > v_0``) concerns the expected speeds and is checked by the scenario.

RIS pairing: ``problem.ris_pairs = [[low, high], ...]`` (indices into the aircraft
list), or by default *rank pairing*: the j-th low-layer aircraft by initial ``x`` serves
the j-th high-layer aircraft by initial ``x`` (low = layer 1, high = the top layer).
"""

from __future__ import annotations

from typing import Any

import casadi as ca
import numpy as np
from numpy.typing import NDArray

from uamopt.errors import InputError
from uamopt.formulations.problem import check_horizon, check_keys, per_aircraft
from uamopt.params import channel_params_from as channel_params
from uamopt.params import safety_params
from uamopt.physics import channel as chan
from uamopt.physics.channel import ChannelParams
from uamopt.physics.safety import horizontal_safe_distance
from uamopt.scenario import Int, NonNegFloat, check

DEFAULT_BACKEND = "ipopt"  # what `uamopt solve` uses without --solver

#: the weights P2 and P3 share (P3 reads them from here)
WEIGHT_KEYS = {
    "w1": "separation-tracking weight [1/m^2] (default cpf.w_attr)",
    "w2": "speed-tracking weight [1/(m/s)^2] (default cpf.w_stab)",
    "w3": "capacity weight [1/(Mbit/s)] (default 0.01)",
}

PROBLEM_KEYS = {
    "horizon_steps": "number of steps N (default 10)",
    **WEIGHT_KEYS,
    "w_goal": "goal-distance weight [1/m] (default 1.0, the paper's unweighted term)",
    "goal_offset_m": "goal x = initial x + offset [m], at the layer height; absent: no goal",
    "goal_smoothing_m": "eps of the smoothed norm sqrt(d^2 + eps^2) [m] (default 1.0)",
    "ris_pairs": "list of [low_index, high_index] RIS pairs (default: rank pairing)",
}

FloatArray = NDArray[np.float64]


def capacity_mbps_casadi(ris_x: Any, ris_h: Any, ac_x: Any, ac_h: Any,
                         cp: chan.ChannelParams) -> Any:
    """Capacity [Mbit/s] with optimal continuous phases, as a CasADi expression.

    ``|h| = h_direct + L beta / sqrt(d1^a1 d2^a2)`` (theta* co-phases all terms);
    distances are not clamped (the layers keep them >= H > min_distance_m).
    """
    bx, bh = cp.bs_position
    d1 = ca.sqrt((ris_x - bx) ** 2 + (ris_h - bh) ** 2)
    d2 = ca.sqrt((ac_x - ris_x) ** 2 + (ac_h - ris_h) ** 2)
    dk = ca.sqrt((ac_x - bx) ** 2 + (ac_h - bh) ** 2)
    direct = ca.sqrt(cp.beta / dk**cp.alpha_bs_direct) * cp.direct_amplitude_factor
    ris = cp.n_elements * cp.beta / ca.sqrt(d1**cp.alpha_bs_ris * d2**cp.alpha_ris_ac)
    snr = (direct + ris) ** 2 * cp.tx_power_w / cp.noise_power_w
    return cp.bandwidth_hz * ca.log(1 + snr) / np.log(2.0) / 1e6


def capacity_mbps(ris_xy: Any, ac_xy: Any, cp: chan.ChannelParams) -> FloatArray:
    """Capacity [Mbit/s] with optimal continuous phases, from the physics module."""
    return chan.data_rate(None, ris_xy, ac_xy, cp, scheme="continuous") / 1e6


def rank_pairs(x: FloatArray, layer: NDArray[np.int64], low: int, high: int
               ) -> list[tuple[int, int]]:
    """Default pairing: j-th low-layer aircraft by x serves the j-th high-layer one."""
    lo = np.flatnonzero(layer == low)
    hi = np.flatnonzero(layer == high)
    lo, hi = lo[np.argsort(x[lo], kind="stable")], hi[np.argsort(x[hi], kind="stable")]
    return [(int(a), int(b)) for a, b in zip(lo, hi, strict=False)]  # extra ones unpaired


def check_pairs(value: Any, layer: NDArray[np.int64], low: int, high: int, key: str
                ) -> list[tuple[int, int]]:
    m = layer.size
    if not isinstance(value, (list, tuple)) or not all(
            isinstance(p, (list, tuple)) and len(p) == 2 for p in value):
        raise InputError("expected a list of [low_index, high_index] pairs",
                         field=f"problem.{key}")
    pairs = [(check(Int, a, f"problem.{key}"), check(Int, b, f"problem.{key}")) for a, b in value]
    for a, b in pairs:
        if not (0 <= a < m and 0 <= b < m):
            raise InputError(f"index outside 0..{m - 1}", field=f"problem.{key}")
        if layer[a] != low or layer[b] != high:
            raise InputError(f"pair [{a}, {b}] must be (layer {low}, layer {high})",
                             field=f"problem.{key}")
    if len({a for a, _ in pairs}) < len(pairs) or len({b for _, b in pairs}) < len(pairs):
        raise InputError("an aircraft appears in two pairs", field=f"problem.{key}")
    return pairs


def weight(table: dict[str, Any], key: str, default: float) -> float:
    return float(check(NonNegFloat, table.get(key, default), f"problem.{key}"))


class SharedParams:
    """The parameters P2 and P3 share (set by :func:`shared_params`)."""

    dt: float
    w1: float
    w2: float
    w3: float
    a_max: float
    v_max: float
    safety: dict[str, float]
    chan: ChannelParams


def shared_params(model: SharedParams, scenario: Any, table: dict[str, Any]) -> None:
    """Set what P2 and P3 share: ``dt``, the weights ``w1, w2, w3`` (defaults
    cpf.w_attr, cpf.w_stab, 0.01), ``a_max``, ``v_max``, ``safety`` and ``chan``."""
    model.dt = float(scenario.time.dt_s)
    model.w1 = weight(table, "w1", scenario.cpf.w_attr)
    model.w2 = weight(table, "w2", scenario.cpf.w_stab)
    model.w3 = weight(table, "w3", 0.01)
    model.a_max = float(scenario.dynamics.a_max_mps2)
    model.v_max = float(scenario.dynamics.v_max_mps)
    model.safety = safety_params(scenario)
    model.chan = channel_params(scenario)


def dsafe(speed: Any, safety: dict[str, float]) -> Any:
    """``d_safe`` of :func:`~uamopt.physics.safety.horizontal_safe_distance` as an
    expression (CasADi symbols allowed; no validation)."""
    B, b, t1, t2 = (safety[k] for k in ("B", "b", "t1", "t2"))
    return (B - b) / (2 * B * b) * speed**2 + speed * (t1 + t2)


class P2Model(SharedParams):
    """P2 as a CasADi NLP; :meth:`casadi_nlp` gives the problem, :meth:`evaluate` the
    model's own numpy check (written from physics, not from the CasADi graph)."""

    family = "p2"

    def __init__(self, scenario: Any):
        table = dict(scenario.problem)
        check_keys(table, PROBLEM_KEYS)
        self.name = scenario.name
        self.n = check_horizon(table.get("horizon_steps", 10))
        shared_params(self, scenario, table)
        self.w_goal = weight(table, "w_goal", 1.0)
        self.eps = weight(table, "goal_smoothing_m", 1.0)
        if self.eps <= 0:
            raise InputError("must be > 0", field="problem.goal_smoothing_m")
        x0, layer, v0 = scenario.initial_aircraft()
        self.m = m = x0.size
        self.layer = layer
        heights = np.asarray(scenario.layers.heights_m, dtype=float)
        self.h_layer = heights[layer]
        self.v_layer = np.asarray(scenario.layers.speeds_mps, dtype=float)[layer]
        self.p0 = np.concatenate([x0, self.h_layer, v0, np.zeros(m)])
        top = heights.size - 1
        if "ris_pairs" in table:
            self.pairs = check_pairs(table["ris_pairs"], layer, 1, top, "ris_pairs")
        else:
            self.pairs = rank_pairs(x0, layer, 1, top)
        self.goal = None
        if "goal_offset_m" in table:
            off = per_aircraft(table["goal_offset_m"], m, "goal_offset_m")
            self.goal = np.column_stack([x0 + off, self.h_layer])
        # fixed same-layer order from the initial positions: pre[i] is ahead of i
        order = np.lexsort((x0, layer))
        same = layer[order[1:]] == layer[order[:-1]]
        self.follow = order[:-1][same]  # followers
        self.lead = order[1:][same]  # their preceding aircraft
        gap0 = x0[self.lead] - x0[self.follow]
        if np.any(gap0 <= 0):
            raise InputError("two aircraft of one layer start at the same x", field="aircraft")
        self._build()

    # --------------------------------------------------------------- layout
    def split(self, w: Any) -> dict[str, Any]:
        """Named ``[M, N]`` blocks of a decision vector (numpy or CasADi)."""
        m, n = self.m, self.n
        out = {}
        for j, name in enumerate(("x", "h", "vx", "vy", "ax", "ay")):
            blk = w[j * m * n:(j + 1) * m * n]
            out[name] = (blk.reshape(m, n) if isinstance(blk, np.ndarray)
                         else ca.reshape(blk, n, m).T)
        return out

    def _build(self) -> None:
        m, n, dt = self.m, self.n, self.dt
        w = ca.SX.sym("w", 6 * m * n)
        p = ca.SX.sym("p", 4 * m)
        v = self.split(w)
        X, H, VX, VY, AX, AY = (v[k] for k in ("x", "h", "vx", "vy", "ax", "ay"))
        x0, h0, vx0, vy0 = (p[j * m:(j + 1) * m] for j in range(4))
        Xp = ca.horzcat(x0, X[:, :-1])
        Hp = ca.horzcat(h0, H[:, :-1])
        VXp = ca.horzcat(vx0, VX[:, :-1])
        VYp = ca.horzcat(vy0, VY[:, :-1])
        f = 0
        g, lbg, ubg = [], [], []

        def add(expr: Any, lo: float, hi: float) -> None:
            e = ca.vec(expr)
            g.append(e)
            lbg.append(np.full(e.shape[0], lo))
            ubg.append(np.full(e.shape[0], hi))

        half = 0.5 * dt * dt
        add(X - (Xp + dt * VXp + half * AX), 0.0, 0.0)
        add(H - (Hp + dt * VYp + half * AY), 0.0, 0.0)
        add(VX - (VXp + dt * AX), 0.0, 0.0)
        add(VY - (VYp + dt * AY), 0.0, 0.0)
        if self.follow.size:
            fi, li = self.follow.tolist(), self.lead.tolist()
            gap = X[li, :] - X[fi, :]
            ds = dsafe(VX[fi, :], self.safety)
            f += self.w1 * ca.sumsqr(gap - ds)
            add(gap - ds, 0.0, np.inf)  # C2
        f += self.w2 * (ca.sumsqr(VX - ca.repmat(ca.DM(self.v_layer), 1, n)) + ca.sumsqr(VY))
        for lo_i, hi_i in self.pairs:
            cap = capacity_mbps_casadi(X[lo_i, :], H[lo_i, :], X[hi_i, :], H[hi_i, :],
                                       self.chan)
            f -= self.w3 * ca.sum2(cap)
        if self.goal is not None:
            dgx = X - ca.repmat(ca.DM(self.goal[:, 0]), 1, n)
            dgh = H - ca.repmat(ca.DM(self.goal[:, 1]), 1, n)
            f += self.w_goal * ca.sum1(ca.sum2(ca.sqrt(dgx**2 + dgh**2 + self.eps**2)))
        add(H - ca.repmat(ca.DM(self.h_layer), 1, n), 0.0, 0.0)  # C3
        add((X - Xp) ** 2 + (H - Hp) ** 2, -np.inf, (self.v_max * dt) ** 2)  # C5
        add(AX**2 + AY**2, -np.inf, self.a_max**2)
        self._w, self._p, self._f = w, p, f
        self._g = ca.vertcat(*g)
        self._lbg, self._ubg = np.concatenate(lbg), np.concatenate(ubg)
        lbx = np.full(6 * m * n, -np.inf)
        ubx = np.full(6 * m * n, np.inf)
        sl = slice(2 * m * n, 3 * m * n)  # vx block: forward flight, |vx| <= v_max
        lbx[sl], ubx[sl] = 0.0, self.v_max
        self.lower, self.upper = lbx, ubx
        self.x0 = self.coast(self.p0)
        self._fg = ca.Function("p2_fg", [w, p], [f, self._g])

    def coast(self, p0: FloatArray) -> FloatArray:
        """Zero-acceleration trajectory from initial state ``p0`` (a start point)."""
        m, n, dt = self.m, self.n, self.dt
        t = dt * np.arange(1, n + 1)
        x0, h0, vx0, vy0 = (p0[j * m:(j + 1) * m] for j in range(4))
        blocks = [x0[:, None] + vx0[:, None] * t, h0[:, None] + vy0[:, None] * t,
                  np.repeat(vx0[:, None], n, 1), np.repeat(vy0[:, None], n, 1),
                  np.zeros((m, n)), np.zeros((m, n))]
        return np.concatenate([b.reshape(-1) for b in blocks])

    def casadi_nlp(self, parametric: bool = False) -> dict[str, Any]:
        """``dict(x, f, g, lbx, ubx, lbg, ubg, x0)`` with the initial state substituted.

        ``parametric=True``: ``f`` and ``g`` keep the parameter ``p`` (initial state) and
        the dict adds ``p`` and its current value ``p0``; pass ``{'x', 'f', 'g', 'p'}``
        to ``nlpsol`` and ``p=p0`` at each call to reuse one solver for every start.
        """
        return nlp_dict(self, parametric)

    def set_initial_state(self, x0: Any, h0: Any, vx0: Any, vy0: Any) -> None:
        """New initial state (arrays ``[M]``); a parametric nlpsol can be reused."""
        self.p0 = np.concatenate([np.asarray(a, dtype=float).reshape(self.m)
                                  for a in (x0, h0, vx0, vy0)])
        self.x0 = self.coast(self.p0)
        drop_solver_cache(self)

    def casadi_fg(self, w: FloatArray) -> tuple[float, FloatArray]:
        """``f`` and ``g`` from the CasADi graph at ``w`` (for checking ``evaluate``)."""
        f, g = self._fg(w, self.p0)
        return float(f), np.asarray(g).ravel()

    # ------------------------------------------------------------- evaluate
    def evaluate(self, w: Any) -> tuple[float, float]:
        """(objective, max violation) in numpy from physics (channel, safety)."""
        m, dt = self.m, self.dt
        v = self.split(np.asarray(w, dtype=float).ravel())
        X, H, VX, VY, AX, AY = (v[k] for k in ("x", "h", "vx", "vy", "ax", "ay"))
        x0, h0, vx0, vy0 = (self.p0[j * m:(j + 1) * m, None] for j in range(4))
        Xp, Hp = np.hstack([x0, X[:, :-1]]), np.hstack([h0, H[:, :-1]])
        VXp, VYp = np.hstack([vx0, VX[:, :-1]]), np.hstack([vy0, VY[:, :-1]])
        viol = [np.abs(X - Xp - dt * VXp - 0.5 * dt * dt * AX).max(),
                np.abs(H - Hp - dt * VYp - 0.5 * dt * dt * AY).max(),
                np.abs(VX - VXp - dt * AX).max(), np.abs(VY - VYp - dt * AY).max(),
                np.abs(H - self.h_layer[:, None]).max(),
                (np.hypot(X - Xp, H - Hp) - self.v_max * dt).max(initial=0.0),
                (np.hypot(AX, AY) - self.a_max).max(initial=0.0),
                (-VX).max(initial=0.0), (VX - self.v_max).max(initial=0.0)]
        f = self.w2 * float(np.sum((VX - self.v_layer[:, None]) ** 2 + VY**2))
        if self.follow.size:
            gap = X[self.lead] - X[self.follow]
            ds = horizontal_safe_distance(np.maximum(VX[self.follow], 0.0), **self.safety)
            f += self.w1 * float(np.sum((gap - ds) ** 2))
            viol.append((ds - gap).max(initial=0.0))
        for lo_i, hi_i in self.pairs:
            cap = capacity_mbps(np.stack([X[lo_i], H[lo_i]], -1),
                                np.stack([X[hi_i], H[hi_i]], -1), self.chan)
            f -= self.w3 * float(np.sum(cap))
        if self.goal is not None:
            d2 = (X - self.goal[:, :1]) ** 2 + (H - self.goal[:, 1:]) ** 2
            f += self.w_goal * float(np.sum(np.sqrt(d2 + self.eps**2)))
        return float(f), float(max(0.0, *viol))


def nlp_dict(model: Any, parametric: bool) -> dict[str, Any]:
    """The NLP dict of a model with ``_w, _p, _f, _g`` (shared by P2 and P3)."""
    f, g = model._f, model._g
    if not parametric:
        f = ca.substitute(f, model._p, ca.DM(model.p0))
        g = ca.substitute(g, model._p, ca.DM(model.p0))
    out = dict(x=model._w, f=f, g=g, lbx=model.lower, ubx=model.upper, lbg=model._lbg,
               ubg=model._ubg, x0=model.x0)
    if parametric:
        out.update(p=model._p, p0=model.p0)
    return out


def drop_solver_cache(model: Any) -> None:
    """A new parameter value invalidates solvers built from a substituted NLP (the
    ipopt backend caches them on the model as ``_ipopt_solvers``)."""
    if hasattr(model, "_ipopt_solvers"):
        del model._ipopt_solvers


def build(scenario: Any) -> P2Model:
    """The P2 NLP of an instance (``family = "p2"``)."""
    return P2Model(scenario)
