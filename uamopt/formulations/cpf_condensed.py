r"""The CPF QP condensed onto each aircraft's inputs (accelerations and slacks).

:class:`~uamopt.formulations.cpf_qp.CpfQp` states the QP in full space: per aircraft
``13 N`` variables (states, accelerations, slacks, auxiliary residuals) and ``16-18 N``
rows, most of them equalities (the ZOH dynamics, the residual rows of present terms)
or free rows (the residual rows of absent terms). This module derives, *numerically
from that model's own matrices and bounds*, the equivalent QP over the inputs only:

* the equality rows ``A_E z = b_E`` determine the dependent variables ``z_D`` (states,
  residuals of present terms) from the inputs ``u``:
  ``z_D = A_ED^{-1} (b_E - A_EU u)``;
* variables in no equality and no inequality row (residuals of absent terms) decouple
  and sit at their own minimiser ``-q_j / P_jj``;
* so ``z = T u + Z_b b_E + Z_q q`` and the QP becomes
  ``min 1/2 u'Hu + f'u  s.t.  lo <= C u <= up`` with ``H = T'PT``,
  ``f = T'q + T'P Z_b b_E``, ``C = A_I T``, ``lo/up = l_I/u_I - A_I Z_b b_E``.

Nothing about the fields is restated here (one home per fact): a term added to the
full-space model (a cost on the change of acceleration, a time-varying goal reference)
reaches the condensed QP through ``P, A, q, l, u``. The only structural fact used is
which block variables are inputs (:data:`~uamopt.formulations.cpf_qp.INPUTS`).

Which rows are equalities, inequalities or free depends on the aircraft (leader /
follower / consensus / goal present or not): aircraft with the same row types form a
*pattern group* and share one dense ``H`` and ``C``; only ``f, lo, up`` differ, computed
for the whole group by two matrix products (:meth:`CondensedCpf.refresh`).

The QP policy does not write the full-space ``q, l, u`` at all. For fixed presence
flags they are affine in a few dozen step parameters per aircraft (``CpfQp.theta``),
so each pattern's ``f, lo, up`` are affine maps of those parameters
(:meth:`CondensedCpf.param_maps`), found by probing the model's own ``assemble`` at
unit vectors, not restated. :class:`CpfInputQp` is that QP as a model of its own, over
the inputs only, judged by the full model's field-by-field evaluation.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from uamopt.formulations.cpf_qp import FLAGS, INPUTS, X_PARAMS, CpfBatch, CpfQp
from uamopt.physics.kinematics import double_integrator_step

__all__ = ["CondensedCpf", "CpfInputQp", "Pattern", "Group", "ParamMaps"]

FloatArray = NDArray[np.float64]
FREE, INEQ, EQ = 0, 1, 2
_ZERO = 1e-14  # structural zero test on derived matrices (entries are O(dt^2) or more)


def row_types(lo: FloatArray, up: FloatArray) -> NDArray[np.int8]:
    """FREE / INEQ / EQ of every row from its bounds (``[..., rows]``)."""
    eq = lo == up
    free = (lo == -np.inf) & (up == np.inf)
    t = eq.view(np.int8) * np.int8(EQ - INEQ) + np.int8(INEQ)
    t[free] = FREE
    return t


@dataclass
class Pattern:
    """The condensed QP of one row-type pattern (shared by every aircraft that has it).

    Attributes:
        eq, ineq: block row indices of the equality and kept inequality rows.
        inputs: block variable indices of ``u`` (in order).
        T, Zb: ``[nb, nu]``, ``[nb, ne]``: ``z = T u + Zb b_E + (R part)``.
        r_idx, r_inv: decoupled variables and ``1 / P_jj`` (``z_j = -q_j / P_jj``).
        H: ``[nu, nu]`` dense Hessian; C: ``[nc, nu]`` dense constraint matrix.
        Fb: ``[nu, ne]`` (``f = q T + b_E Fb'``); Gb: ``[nc, ne]`` (bound shift).
        kkt: cache of KKT inverses keyed by working set (filled by solvers).
    """

    key: bytes
    eq: NDArray[np.int64]
    ineq: NDArray[np.int64]
    inputs: NDArray[np.int64]
    T: FloatArray
    Zb: FloatArray
    r_idx: NDArray[np.int64]
    r_inv: FloatArray
    H: FloatArray
    C: FloatArray
    Fb: FloatArray
    Gb: FloatArray
    kkt: dict[bytes, Any] = field(default_factory=dict)

    @property
    def nu(self) -> int:
        return int(self.inputs.size)

    @property
    def nc(self) -> int:
        return int(self.ineq.size)


@dataclass
class Group:
    """The aircraft of one pattern at the current step, with their condensed data."""

    pattern: Pattern
    members: NDArray[np.int64]  # aircraft indices
    f: FloatArray  # [Mg, nu]
    lo: FloatArray  # [Mg, nc]
    up: FloatArray  # [Mg, nc]
    bE: FloatArray | None = None  # [Mg, ne] equality right-hand sides (to expand u back to z)
    qR: FloatArray | None = None  # [Mg, |R|] linear cost of the decoupled variables


@dataclass
class ParamMaps:
    """One pattern's condensed data as affine maps of the step parameters.

    ``th = [1, theta_rel[cols]]`` (``theta_rel``: the model's ``theta`` with positions
    along x taken relative to the aircraft's own, :meth:`CondensedCpf.relative_params`);
    then ``[f | lo[var_lo] | up[var_up]] = th @ M`` and the other bounds are the
    constants ``lo0``, ``up0`` (infinite where the row is one-sided).
    """

    pattern: Pattern
    cols: NDArray[np.int64]  # columns of [1, theta] used (0 = the constant)
    M: FloatArray  # [|cols|, nu + |var_lo| + |var_up|]
    var_lo: NDArray[np.int64]
    var_up: NDArray[np.int64]
    lo0: FloatArray  # [nc]
    up0: FloatArray  # [nc]
    wmaps: dict[bytes, Any] = field(default_factory=dict)  # per working set (solvers)


class CondensedCpf:
    """Condensed view of a :class:`~uamopt.formulations.cpf_qp.CpfQp` (same ``x``).

    Call :meth:`refresh` after every ``model.update(batch)``; then :attr:`groups` holds
    the per-pattern QPs and :meth:`expand` maps per-aircraft inputs back to the model's
    full-space ``x`` (so the model's own ``evaluate`` judges the result).
    """

    def __init__(self, model: Any):
        self.model = model
        P, A = model.block_matrices()
        self.P = np.asarray(P.todense(), dtype=float)
        self.A = np.asarray(A.todense(), dtype=float)
        if np.abs(self.P - self.P.T).max() > 1e-12 * max(1.0, np.abs(self.P).max()):
            # an upper-triangle-only P (OSQP's convention) would condense to the wrong H
            raise ValueError("condensation: block_matrices() must return the full, "
                             "symmetric P_b")
        self.nb, self.mb = self.P.shape[0], self.A.shape[0]
        self.inputs = np.asarray(model.block_inputs(), dtype=np.int64)
        self.patterns: dict[bytes, Pattern] = {}
        self.groups: list[Group] = []
        self.m = int(model.m)
        # random weights: a pattern's hash (every group is checked exactly against it)
        self._w = np.random.default_rng(12345).uniform(1.0, 2.0, self.mb)
        self._is_input = np.zeros(self.nb, dtype=bool)
        self._is_input[self.inputs] = True
        self._pmaps: dict[int, ParamMaps] = {}
        # columns of [1, theta] that are positions along x (shifted by the own x0)
        cols = []
        for k in X_PARAMS:
            j = model.params[k]
            cols += list(range(j.start, j.stop)) if isinstance(j, slice) else [j]
        self._x_cols = 1 + np.asarray(cols, dtype=np.int64)
        self._x0_col = 1 + int(model.params["x0"])

    # ------------------------------------------------------------------ patterns
    def pattern(self, types: NDArray[np.int8]) -> Pattern:
        """The (cached) condensation for one row-type vector ``[mb]``."""
        key = types.tobytes()
        pat = self.patterns.get(key)
        if pat is None:
            pat = self.patterns[key] = self._condense(types, key)
        return pat

    def _condense(self, types: NDArray[np.int8], key: bytes) -> Pattern:
        P, A, U = self.P, self.A, self.inputs
        eq = np.flatnonzero(types == EQ)
        ineq_all = np.flatnonzero(types == INEQ)
        in_eq = np.any(A[eq] != 0.0, axis=0)
        D = np.flatnonzero(in_eq & ~self._is_input)
        R = np.flatnonzero(~in_eq & ~self._is_input)
        if np.any(A[np.ix_(eq, U)] != 0) and D.size == 0:
            raise ValueError("condensation: equality rows without dependent variables")
        if D.size != eq.size:
            raise ValueError(f"condensation: {eq.size} equality rows for {D.size} dependent "
                             "variables; the inputs do not determine the states")
        keep_r = np.setdiff1d(np.arange(self.nb), R)
        if (np.any(A[np.ix_(ineq_all, R)] != 0) or np.any(P[np.ix_(R, keep_r)] != 0)
                or np.any(np.diag(P)[R] <= 0)):
            raise ValueError("condensation: a variable outside every active row is coupled "
                             "or has no curvature")
        AED = A[np.ix_(eq, D)]
        try:
            AED_inv = np.linalg.inv(AED)
        except np.linalg.LinAlgError:
            raise ValueError("condensation: singular dependence of the states on the "
                             "inputs") from None
        nb, nu = self.nb, U.size
        T = np.zeros((nb, nu))
        T[U, np.arange(nu)] = 1.0
        T[D] = -AED_inv @ A[np.ix_(eq, U)]
        Zb = np.zeros((nb, eq.size))
        Zb[D] = AED_inv
        T[np.abs(T) < _ZERO] = 0.0
        Zb[np.abs(Zb) < _ZERO] = 0.0
        C = A[ineq_all] @ T
        keep = np.any(np.abs(C) > _ZERO, axis=1)  # rows on inputs at all
        ineq = ineq_all[keep]
        C = C[keep]
        H = T.T @ P @ T
        H = 0.5 * (H + H.T)
        return Pattern(key=key, eq=eq, ineq=ineq, inputs=U, T=T, Zb=Zb, r_idx=R,
                       r_inv=1.0 / np.diag(P)[R], H=H, C=C, Fb=T.T @ P @ Zb,
                       Gb=A[ineq] @ Zb)

    # ------------------------------------------------------------------- refresh
    def refresh(self) -> list[Group]:
        """Group the aircraft by pattern and compute ``f, lo, up`` of every group."""
        md = self.model
        m, nb, mb = self.m, self.nb, self.mb
        q = md.q.reshape(m, nb)
        lo = md.l.reshape(m, mb)
        up = md.u.reshape(m, mb)
        types = row_types(lo, up)
        code = types.astype(float) @ self._w  # a hash, checked below
        uniq, inv = np.unique(code, return_inverse=True)
        order = np.argsort(inv, kind="stable")
        bounds = np.searchsorted(inv[order], np.arange(uniq.size + 1))
        groups = []
        for g in range(uniq.size):
            mem = order[bounds[g]:bounds[g + 1]]
            t0 = types[mem[0]]
            same = np.all(types[mem] == t0, axis=1)
            while not np.all(same):  # hash collision: split off the exact matches
                groups.append(self._group(t0, mem[same], q, lo, up))
                mem = mem[~same]
                t0 = types[mem[0]]
                same = np.all(types[mem] == t0, axis=1)
            groups.append(self._group(t0, mem, q, lo, up))
        self.groups = groups
        return groups

    def _group(self, types: NDArray[np.int8], mem: NDArray[np.int64], q: FloatArray,
               lo: FloatArray, up: FloatArray) -> Group:
        pat = self.pattern(types)
        qg, log, upg = q[mem], lo[mem], up[mem]
        bE = log[:, pat.eq]
        f = qg @ pat.T + bE @ pat.Fb.T
        shift = bE @ pat.Gb.T
        return Group(pattern=pat, members=mem, f=f, lo=log[:, pat.ineq] - shift,
                     up=upg[:, pat.ineq] - shift, bE=bE, qR=qg[:, pat.r_idx])

    # ------------------------------------------------------ parametric refresh
    def relative_params(self) -> FloatArray:
        """``[1, theta]`` ``[M, p + 1]`` of the model's step, positions along x relative
        to each aircraft's own (``x0`` becomes 0): the condensed QP depends on them only
        through differences (checked per pattern), and relative values keep the affine
        maps free of the cancellation of absolute positions (1e6 m at 10,000 aircraft)."""
        md = self.model
        th = np.empty((self.m, md.theta.shape[1] + 1))
        th[:, 0] = 1.0
        th[:, 1:] = md.theta
        th[:, self._x_cols] -= md.theta[:, self._x0_col - 1, None]
        return th

    def pattern_codes(self) -> NDArray[np.int64]:
        """One integer per aircraft from its presence flags (bit j: ``FLAGS[j]``)."""
        return self.model.flags.astype(np.int64) @ (1 << np.arange(len(FLAGS)))

    def refresh_params(self) -> list[Group]:
        """:meth:`refresh` from the step parameters (``model.set_step``), through each
        pattern's affine maps (:meth:`param_maps`): no full-space ``q, l, u``."""
        th = self.relative_params()
        code = self.pattern_codes()
        order = np.argsort(code, kind="stable")
        cuts = np.flatnonzero(np.diff(code[order])) + 1
        groups = []
        for mem in np.split(order, cuts):
            pm = self.param_maps(int(code[mem[0]]))
            nu, nl = pm.pattern.nu, pm.var_lo.size
            out = th[np.ix_(mem, pm.cols)] @ pm.M
            lo = np.empty((mem.size, pm.lo0.size))
            lo[:] = pm.lo0
            lo[:, pm.var_lo] = out[:, nu:nu + nl]
            up = np.empty_like(lo)
            up[:] = pm.up0
            up[:, pm.var_up] = out[:, nu + nl:]
            groups.append(Group(pattern=pm.pattern, members=mem, f=out[:, :nu], lo=lo, up=up))
        self.groups = groups
        return groups

    def param_maps(self, code: int) -> ParamMaps:
        """The (cached) affine maps of the pattern with presence flags ``code``."""
        pm = self._pmaps.get(code)
        if pm is None:
            pm = self._pmaps[code] = self._param_maps(code)
        return pm

    def _param_maps(self, code: int) -> ParamMaps:
        """Probe the model's own ``assemble`` at ``theta = 0`` and at every unit vector
        (exact: it is affine for fixed flags), check that on a random point, then
        condense the maps like :meth:`refresh` condenses one step's ``q, l, u``."""
        md = self.model
        p = md.theta.shape[1]
        flags = np.array([(code >> j) & 1 for j in range(len(FLAGS))], dtype=bool)
        check = np.random.default_rng(code).uniform(-50.0, 50.0, (1, p))
        th = np.vstack([np.zeros((1, p)), np.eye(p), check])
        q, lo, up, _, _ = md.assemble(th, np.broadcast_to(flags, (p + 2, flags.size)))

        def affine(v: FloatArray) -> FloatArray:
            """``[1, theta] @ result = v`` (constant row first; 0 where infinite)."""
            c0 = v[0]
            inf = ~np.isfinite(c0)
            if np.any(~np.isfinite(v) != inf) or np.any(v[:, inf] != c0[inf]):
                raise ValueError("condensation: which bounds are infinite depends on more "
                                 "than the presence flags")
            c0f = np.where(inf, 0.0, c0)
            lin = np.where(inf, 0.0, v[1:p + 1] - c0f)
            pred = c0f + check[0] @ lin
            err = np.abs(np.where(inf, 0.0, v[-1]) - pred)
            if np.any(err > 1e-9 * (1.0 + np.abs(pred))):
                raise ValueError("condensation: q, l, u are not affine in the step "
                                 "parameters for fixed presence flags")
            return np.vstack([c0, lin])

        Q, L, U = affine(q), affine(lo), affine(up)
        types = row_types(L[0], U[0])
        if np.any(row_types(lo[-1], up[-1]) != types):
            raise ValueError("condensation: row types depend on more than the presence flags")
        pat = self.pattern(types)
        BE = L[:, pat.eq]
        F = Q @ pat.T + BE @ pat.Fb.T
        shift = BE @ pat.Gb.T
        LO = L[:, pat.ineq] - shift
        UP = U[:, pat.ineq] - shift
        lin = np.hstack([F[1:], np.where(np.isfinite(LO[0]), LO[1:], 0.0),
                         np.where(np.isfinite(UP[0]), UP[1:], 0.0)])
        shift_x = np.zeros(p)
        shift_x[self._x_cols - 1] = 1.0
        if np.abs(shift_x @ lin).max(initial=0.0) > 1e-9 * max(1.0, np.abs(lin).max()):
            raise ValueError("condensation: the QP depends on absolute x positions")
        var_lo = np.flatnonzero(np.isfinite(LO[0]) & np.any(LO[1:] != 0.0, axis=0))
        var_up = np.flatnonzero(np.isfinite(UP[0]) & np.any(UP[1:] != 0.0, axis=0))
        full = np.hstack([F, LO[:, var_lo], UP[:, var_up]])
        used = np.any(full[1:] != 0.0, axis=1)
        used[self._x0_col - 1] = False  # x0 is 0 in relative_params
        cols = np.concatenate([[0], 1 + np.flatnonzero(used)])
        return ParamMaps(pattern=pat, cols=cols, M=np.ascontiguousarray(full[cols]),
                         var_lo=var_lo, var_up=var_up, lo0=LO[0].copy(), up0=UP[0].copy())

    # -------------------------------------------------------------------- expand
    def expand(self, inputs: dict[int, FloatArray]) -> FloatArray:
        """Full-space ``x`` of the model from each group's inputs ``{group index: [Mg, nu]}``."""
        z = np.zeros((self.m, self.nb))
        for gi, g in enumerate(self.groups):
            u = inputs[gi]
            pat = g.pattern
            if g.bE is None or g.qR is None:
                raise ValueError("expand: groups from refresh() (the full-space data) only")
            zg = u @ pat.T.T + g.bE @ pat.Zb.T
            zg[:, pat.r_idx] = -g.qR * pat.r_inv
            z[g.members] = zg
        return z.reshape(-1)


class CpfInputQp:
    """The CPF QP over each aircraft's inputs only (the QP policy's model for ``daqp``).

    The same QP as :class:`~uamopt.formulations.cpf_qp.CpfQp`, whose step parameters it
    uses (``CpfQp.set_step``; no full-space ``q, l, u`` are written), condensed per
    presence pattern through affine maps (:meth:`CondensedCpf.refresh_params`). Its
    variable ``x`` is ``[M, 4 N]``: ``a_x, a_y, s_f, s_r`` at every step (the block
    order of :data:`~uamopt.formulations.cpf_qp.INPUTS`), in physical units.
    :meth:`evaluate` flies the inputs through the exact ZOH dynamics
    (:func:`~uamopt.physics.kinematics.double_integrator_step`) and judges the states
    with the full model's own ``evaluate_physical`` (objective and every inequality row;
    the dynamics hold by construction).
    """

    family = "cpf_qp"

    def __init__(self, scenario: Any, m: int, *, horizon_steps: int | None = None,
                 goal_weight: float | None = None, name: str = "cpf_qp_inputs"):
        self.full = CpfQp(scenario, m, horizon_steps=horizon_steps, goal_weight=goal_weight,
                          name=name)
        self.name, self.m, self.n, self.par = name, self.full.m, self.full.n, self.full.par
        self.cond = CondensedCpf(self.full)
        self.nx = self.m * len(INPUTS) * self.n
        self.lower = np.full(self.nx, -np.inf)
        self.upper = np.full(self.nx, np.inf)
        self.x0 = np.zeros(self.nx)
        self.solver_cache: dict[str, Any] = {}

    def update(self, batch: CpfBatch) -> None:
        """The step's parameters (vectorised; the condensed data follow per pattern)."""
        self.full.set_step(batch)

    def unpack(self, x: Any) -> dict[str, FloatArray]:
        """Named physical ``[M, N]`` arrays: the inputs and the states they produce."""
        b = self.full.batch
        if b is None:
            raise RuntimeError("CpfInputQp.update(batch) must be called first")
        u = np.moveaxis(np.asarray(x, dtype=float).reshape(self.m, len(INPUTS), self.n),
                        1, 0).copy()  # [4, M, N]: a_x, a_y, s_f, s_r
        # the state [x, h, vx, vy] as [4, M] rows, flown step by step
        pos, vel = b.pos.T, b.vel.T
        traj = np.empty((self.n, 4, self.m))
        for k in range(self.n):
            pos, vel = double_integrator_step(pos, vel, u[:2, :, k], self.par.dt)
            traj[k, :2], traj[k, 2:] = pos, vel
        st = np.moveaxis(traj, 0, 2).copy()  # [4, M, N]
        v = dict(zip(("x", "h", "vx", "vy"), st, strict=True))
        v.update(zip(("ax", "ay", "sf", "sr"), u, strict=True))
        return v

    def evaluate(self, x: Any) -> tuple[float, float]:
        """(objective, maximum violation) from the physical quantities (the full model's
        field-by-field evaluation, on the states the inputs fly; the dynamics are not
        constraints of this model, they hold by construction)."""
        return self.full.evaluate_physical(self.unpack(x), dynamics=False)

    def first_accelerations(self, x: Any) -> FloatArray:
        """Accelerations ``[M, 2]`` of the first step [m/s^2]: what to apply."""
        u = np.asarray(x, dtype=float).reshape(self.m, len(INPUTS), self.n)
        return u[:, :2, 0].copy()

    def slacks(self, x: Any) -> FloatArray:
        """Separation slacks ``[M, N, 2]`` (front, rear) [m]."""
        u = np.asarray(x, dtype=float).reshape(self.m, len(INPUTS), self.n)
        return np.moveaxis(u[:, 2:], 1, 2).copy()
