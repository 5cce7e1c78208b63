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
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

__all__ = ["CondensedCpf", "Pattern", "Group"]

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
    bE: FloatArray  # [Mg, ne] equality right-hand sides (to expand u back to z)
    qR: FloatArray  # [Mg, |R|] linear cost of the decoupled variables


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

    # -------------------------------------------------------------------- expand
    def expand(self, inputs: dict[int, FloatArray]) -> FloatArray:
        """Full-space ``x`` of the model from each group's inputs ``{group index: [Mg, nu]}``."""
        z = np.zeros((self.m, self.nb))
        for gi, g in enumerate(self.groups):
            u = inputs[gi]
            pat = g.pattern
            zg = u @ pat.T.T + g.bE @ pat.Zb.T
            zg[:, pat.r_idx] = -g.qR * pat.r_inv
            z[g.members] = zg
        return z.reshape(-1)
