"""DAQP on the condensed CPF QP, with warm-started working sets, batched per pattern.

The batched CPF QP (:mod:`uamopt.formulations.cpf_qp`) is condensed onto each
aircraft's accelerations and slacks (:mod:`uamopt.formulations.cpf_condensed`); the
aircraft of one row-type pattern share a dense Hessian ``H`` and constraint matrix
``C``. Each aircraft keeps its *working set* ``W`` (which rows are active, at which
bound) from the previous step. A step then goes:

1. **Batched warm path.** Aircraft of one pattern with the same ``W`` share one KKT
   matrix ``[[H, C_W'], [C_W, 0]]``; its inverse is cached per (pattern, ``W``), so
   their solutions are one matrix product for the whole bucket. Each solution is
   *certified*: every row within its bounds and every multiplier of the right sign
   (``primal_tol``, ``dual_tol``), i.e. the KKT conditions of the QP hold, so the point
   is the QP's optimum, not an approximation. Python pays once per bucket.
2. **DAQP** (a dual active-set solver, Arnström, Bemporad & Axehill 2022) for the
   aircraft whose working set changed, warm-started with the old ``W`` through DAQP's
   ``sense`` flags; its final active set (signs of its multipliers) becomes the
   aircraft's new ``W``. Where several aircraft of a pattern fail, the first one's new
   ``W`` is tried on the others first (one product), so a cold start costs a few DAQP
   calls per pattern, not one per aircraft.

On the QP policy's model (:class:`~uamopt.formulations.cpf_condensed.CpfInputQp`) stage 1
never forms ``f, lo, up``: for one (pattern, ``W``) the KKT point, its multipliers and
every row's distance to its bounds are affine in the aircraft's step parameters, so the
bucket's certificate is one product with a matrix cached per (pattern, ``W``)
(:func:`_param_map`); each aircraft's (pattern, ``W``) is kept as an integer id between
steps, so the buckets are one sort. Only the aircraft that fail get ``f, lo, up``.

The slacks have no curvature, so ``H`` is only positive semidefinite: DAQP's automatic
proximal regularisation handles it, and the KKT matrices are regular at every optimum
whose active rows are independent. The result is expanded back to the full-space ``x``
and judged by the model's own ``evaluate`` (:func:`uamopt.backends.solve`).
docs/cpf-qp.md (Condensed form and DAQP) compares DAQP with proxsuite and the others.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Any

import numpy as np

from uamopt.backends.registry import Backend, register, worst
from uamopt.blas import blas_threads
from uamopt.errors import InputError
from uamopt.result import Result, Status

__all__ = ["solve", "DEFAULTS"]

DEFAULTS: dict[str, Any] = {
    "primal_tol": 1e-9,  # row violation accepted for a certified point [row units]
    "dual_tol": 1e-9,  # multiplier sign tolerance, relative to max(1, |f|)
    "iter_limit": 2000,  # DAQP iterations per aircraft
    "warm_start": True,  # reuse each aircraft's working set from the previous solve
    "max_kkt_cache": 512,  # KKT inverses kept per pattern (each <= 80 x 80 floats)
    "seed_min": 8,
    "blas_threads": 1,  # OpenBLAS threads during the solve (0: unchanged; uamopt.blas)  # try a fresh working set on the other failures if this many are left
}
_BIG = 1e30  # DAQP's infinity

# DAQP exit flags (docs: parameters) -> Status
STATUS_MAP: dict[int, Status] = {
    1: Status.OPTIMAL, 2: Status.OPTIMAL, -1: Status.INFEASIBLE, -2: Status.NUMERICAL_ERROR,
    -3: Status.UNBOUNDED, -4: Status.ITERATION_LIMIT, -5: Status.NUMERICAL_ERROR,
    -6: Status.NUMERICAL_ERROR, -7: Status.TIME_LIMIT, -8: Status.ERROR}


@dataclass
class _State:
    cond: Any  # CondensedCpf
    ws: np.ndarray  # [M, mb] int8 working set over the block rows: +1 upper, -1 lower
    # parametric path (CpfInputQp): each aircraft's (pattern code, working set) as one id
    key: np.ndarray | None = None  # [M] int64 id, -1: to be looked up
    key_code: np.ndarray | None = None  # [M] pattern code the id was made for
    ids: dict[tuple[int, bytes], int] | None = None
    sets: list[tuple[int, np.ndarray]] | None = None  # id -> (code, W over pattern rows)


@dataclass
class _Counts:
    kkt: int = 0  # certified from the cached working set
    seeded: int = 0  # certified from another aircraft's new working set
    daqp: int = 0  # solved by DAQP
    daqp_iter: int = 0
    unverified: int = 0  # DAQP points whose working set did not certify
    kkt_built: int = 0


def _settings(settings: dict[str, Any] | None) -> dict[str, Any]:
    s = dict(DEFAULTS)
    for k, v in (settings or {}).items():
        if k not in DEFAULTS:
            raise InputError(f"unknown daqp setting {k!r}; known: {', '.join(sorted(DEFAULTS))}",
                             field="settings")
        s[k] = v
    return s


def _kkt(pat: Any, w: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
    """(inverse KKT matrix, active rows, their signs) of working set ``w`` [nc], or None
    if the KKT matrix is singular (dependent active rows, or a flat direction left)."""
    act = np.flatnonzero(w)
    nu, na = pat.nu, act.size
    if na > nu:
        return None
    K = np.zeros((nu + na, nu + na))
    K[:nu, :nu] = pat.H
    Ca = pat.C[act]
    K[:nu, nu:] = Ca.T
    K[nu:, :nu] = Ca
    try:
        Kinv = np.linalg.inv(K)
    except np.linalg.LinAlgError:
        return None
    if not np.all(np.isfinite(Kinv)) or np.abs(K @ Kinv - np.eye(nu + na)).max() > 1e-8:
        return None
    return Kinv, act, w[act].astype(float)


def _certify(pat: Any, kk: tuple[np.ndarray, np.ndarray, np.ndarray], f: np.ndarray,
             lo: np.ndarray, up: np.ndarray, s: dict[str, Any]) -> tuple[np.ndarray, np.ndarray]:
    """Solutions ``[B, nu]`` for one working set and whether each satisfies the KKT
    conditions of its QP (rows ``[B, nc]`` bounds)."""
    Kinv, act, sgn = kk
    nu = pat.nu
    bw = np.where(sgn > 0, up[:, act], lo[:, act])
    sol = np.hstack([-f, bw]) @ Kinv  # Kinv is symmetric
    u, lam = sol[:, :nu], sol[:, nu:]
    cu = u @ pat.C.T
    with np.errstate(invalid="ignore"):
        pv = np.maximum(cu - up, lo - cu) / (1.0 + np.abs(cu))
    ok = pv.max(axis=1, initial=-np.inf) <= s["primal_tol"]
    scale = np.maximum(1.0, np.abs(f).max(axis=1))
    if act.size:
        ok &= (lam * sgn).min(axis=1) >= -s["dual_tol"] * scale
    return u, ok


@dataclass
class _ParamMap:
    """One (pattern, working set): the KKT point and its certificate as affine maps of
    the pattern's parameters ``th`` (:class:`~uamopt.formulations.cpf_condensed.ParamMaps`).

    ``th @ M = [u | margins]``: the inputs, then one margin per condition of the KKT
    certificate, each ``>= 0`` when it holds with the *absolute* tolerances (a multiplier
    of an active row: ``lam * sign + dual_tol``; an inactive row's distance to a finite
    bound: ``+ primal_tol``, or for a constant bound ``+ primal_tol (1 + |bound|)``).
    Those imply the relative tolerances of :func:`_certify`; where one fails,
    :func:`_certify_params` applies the relative ones exactly (``CU``: the row values of
    the rows with bounds that move; ``F``: the linear cost, for ``max(1, |f|)``).
    """

    M: np.ndarray
    nu: int
    na: int
    var_s: np.ndarray  # margin columns (after the multipliers) of rows with moving bounds
    var_of: np.ndarray  # their column in CU
    CU: np.ndarray


def _param_map(pm: Any, kk: tuple[np.ndarray, np.ndarray, np.ndarray],
               s: dict[str, Any]) -> _ParamMap:
    Kinv, act, sgn = kk
    pat = pm.pattern
    nu, nc = pat.nu, pat.nc
    F = pm.M[:, :nu]
    LO = np.zeros((pm.cols.size, nc))
    LO[0] = pm.lo0
    LO[:, pm.var_lo] = pm.M[:, nu:nu + pm.var_lo.size]
    UP = np.zeros((pm.cols.size, nc))
    UP[0] = pm.up0
    UP[:, pm.var_up] = pm.M[:, nu + pm.var_lo.size:]
    BW = np.where(sgn > 0, UP[:, act], LO[:, act])
    S = np.hstack([-F, BW]) @ Kinv  # Kinv is symmetric
    inact = np.setdiff1d(np.arange(nc), act)
    moving = np.isin(inact, pm.var_lo) | np.isin(inact, pm.var_up)
    CU = S[:, :nu] @ pat.C[inact].T
    lam = S[:, nu:] * sgn
    lam[0] += s["dual_tol"]
    cols, var_s, var_of = [lam], [], []
    j = act.size
    for bound, sign in ((UP, 1.0), (LO, -1.0)):
        fin = np.flatnonzero(np.isfinite(bound[0, inact]))
        marg = sign * (bound[:, inact[fin]] - CU[:, fin])
        b0 = np.abs(bound[0, inact[fin]])
        marg[0] += s["primal_tol"] * np.where(moving[fin], 1.0, 1.0 + b0)
        cols.append(marg)
        mv = np.flatnonzero(moving[fin])
        var_s.append(j + mv)
        var_of.append(fin[mv])
        j += fin.size
    M = np.hstack([S[:, :nu], *cols])
    return _ParamMap(M=np.ascontiguousarray(M), nu=nu, na=act.size,
                     var_s=np.concatenate(var_s), var_of=np.concatenate(var_of), CU=CU)


def _certify_params(pm: Any, wm: _ParamMap, th: np.ndarray, s: dict[str, Any]
                    ) -> tuple[np.ndarray, np.ndarray]:
    """:func:`_certify` from the parameters ``th`` ``[B, |cols|]``, as one product and
    one test; the relative tolerances (rows: ``primal_tol (1 + |row|)``, for constant
    bounds ``(1 + |bound|)``, the same at the bound up to ``primal_tol^2``; multipliers:
    ``dual_tol max(1, |f|)``) only where the absolute ones fail."""
    out = th @ wm.M
    nu, na = wm.nu, wm.na
    marg = out[:, nu:]
    ok = np.all(marg >= 0.0, axis=1)
    if not np.all(ok):
        bad = np.flatnonzero(~ok)
        mb, tb = marg[bad], th[bad]
        cu = tb @ wm.CU[:, wm.var_of]
        rel = mb.copy()
        rel[:, wm.var_s] += s["primal_tol"] * np.abs(cu)
        if na:
            f = tb @ pm.M[:, :nu]
            rel[:, :na] += s["dual_tol"] * (np.maximum(1.0, np.abs(f).max(axis=1)) - 1.0)[:, None]
        ok[bad] = np.all(rel >= 0.0, axis=1)
    return out[:, :nu], ok


def _hash(w: np.ndarray, weights: np.ndarray) -> np.ndarray:
    return w.astype(float) @ weights[: w.shape[1]]


class _Solver:
    def __init__(self, st: _State, s: dict[str, Any]):
        self.st, self.s = st, s
        self.c = _Counts()
        self.status: list[Status] = []
        self._w: np.ndarray | None = None  # hash weights of working sets (group())

    def kkt(self, pat: Any, w: np.ndarray) -> Any:
        key = w.tobytes()
        if key not in pat.kkt:
            if len(pat.kkt) >= self.s["max_kkt_cache"]:
                pat.kkt.clear()
            pat.kkt[key] = _kkt(pat, w)
            self.c.kkt_built += 1
        return pat.kkt[key]

    def group(self, g: Any) -> np.ndarray:
        pat, s = g.pattern, self.s
        mg, nu = g.members.size, pat.nu
        W = self.st.ws[g.members][:, pat.ineq] if s["warm_start"] else \
            np.zeros((mg, pat.nc), dtype=np.int8)
        U = np.zeros((mg, nu))
        done = np.zeros(mg, dtype=bool)
        # 1. buckets of equal working sets: one product each
        if self._w is None:
            self._w = np.random.default_rng(7).uniform(1.0, 2.0, size=(self.st.ws.shape[1],))
        h = _hash(W, self._w)
        uniq, inv = np.unique(h, return_inverse=True)
        for b in range(uniq.size):
            idx = np.flatnonzero(inv == b)
            w0 = W[idx[0]]
            idx = idx[np.all(W[idx] == w0, axis=1)]  # exact (hash collisions stay undone)
            kk = self.kkt(pat, w0)
            if kk is None:
                continue
            u, ok = _certify(pat, kk, g.f[idx], g.lo[idx], g.up[idx], s)
            U[idx[ok]] = u[ok]
            done[idx[ok]] = True
        self.c.kkt += int(done.sum())
        self.rest(pat, g.f, g.lo, g.up, W, U, done)
        ws = np.zeros((mg, self.st.ws.shape[1]), dtype=np.int8)
        ws[:, pat.ineq] = W
        self.st.ws[g.members] = ws
        return U

    def rest(self, pat: Any, f: np.ndarray, lo: np.ndarray, up: np.ndarray, W: np.ndarray,
             U: np.ndarray, done: np.ndarray) -> None:
        """2. DAQP for the aircraft not ``done`` (rows of ``f, lo, up, W, U``; ``U`` and
        ``W`` are written); while many are left, each new working set is tried on the
        others first (one product), until it misses several times in a row."""
        todo = np.flatnonzero(~done)
        misses = 0
        while todo.size:
            i = todo[0]
            U[i], W[i] = self.daqp(pat, f[i], lo[i], up[i], W[i])
            done[i] = True
            rest = todo[1:]
            if rest.size >= self.s["seed_min"] and misses < 3:
                kk = self.kkt(pat, W[i])
                if kk is not None:
                    u, ok = _certify(pat, kk, f[rest], lo[rest], up[rest], self.s)
                    hit = rest[ok]
                    U[hit], W[hit] = u[ok], W[i]
                    done[hit] = True
                    self.c.seeded += int(ok.sum())
                    misses = 0 if ok.any() else misses + 1
            todo = np.flatnonzero(~done)

    # ------------------------------------------------- parametric path (CpfInputQp)
    def _key(self, code: int, w: np.ndarray) -> int:
        st = self.st
        assert st.ids is not None and st.sets is not None
        k = (code, w.tobytes())
        i = st.ids.get(k)
        if i is None:
            i = st.ids[k] = len(st.sets)
            st.sets.append((code, w.copy()))
        return i

    def solve_params(self, cond: Any) -> np.ndarray:
        """Every aircraft's inputs ``[M, nu]`` from the step parameters: buckets of equal
        (pattern, working set) certified by one product each from the parameters
        (:func:`_param_map`), DAQP for the rest as in :meth:`group`."""
        st, s = self.st, self.s
        m = st.ws.shape[0]
        if st.key is None or not s["warm_start"] or len(st.sets or ()) > max(4 * m, 1 << 16):
            # (re)start the ids; a long flight's retired working sets are dropped here
            st.key = np.full(m, -1, dtype=np.int64)
            st.key_code = np.full(m, -1, dtype=np.int64)
            st.ids, st.sets = {}, []
        assert st.key_code is not None and st.sets is not None
        th = cond.relative_params()
        codes = cond.pattern_codes()
        for i in np.flatnonzero((st.key_code != codes) | (st.key < 0)):
            pm = cond.param_maps(int(codes[i]))
            w = st.ws[i, pm.pattern.ineq] if s["warm_start"] else \
                np.zeros(pm.pattern.nc, dtype=np.int8)
            st.key[i] = self._key(int(codes[i]), w)
        st.key_code = codes.copy()
        U = np.zeros((m, cond.inputs.size))
        done = np.zeros(m, dtype=bool)
        order = np.argsort(st.key, kind="stable")
        cuts = np.flatnonzero(np.diff(st.key[order])) + 1
        for idx in np.split(order, cuts):
            code, w = st.sets[int(st.key[idx[0]])]
            pm = cond.param_maps(code)
            wm = self.param_map(pm, w)
            if wm is None:
                continue
            u, ok = _certify_params(pm, wm, th[np.ix_(idx, pm.cols)], s)
            U[idx[ok]] = u[ok]
            done[idx[ok]] = True
        self.c.kkt += int(done.sum())
        left = np.flatnonzero(~done)
        for code in np.unique(codes[left]):
            mem = left[codes[left] == code]
            pm = cond.param_maps(int(code))
            pat, nu, nl = pm.pattern, pm.pattern.nu, pm.var_lo.size
            out = th[np.ix_(mem, pm.cols)] @ pm.M
            lo = np.empty((mem.size, pat.nc))
            lo[:] = pm.lo0
            lo[:, pm.var_lo] = out[:, nu:nu + nl]
            up = np.empty_like(lo)
            up[:] = pm.up0
            up[:, pm.var_up] = out[:, nu + nl:]
            W = np.stack([st.sets[int(k)][1] for k in st.key[mem]])
            Ug = np.zeros((mem.size, nu))
            self.rest(pat, out[:, :nu], lo, up, W, Ug, np.zeros(mem.size, dtype=bool))
            U[mem] = Ug
            ws = np.zeros((mem.size, st.ws.shape[1]), dtype=np.int8)
            ws[:, pat.ineq] = W
            st.ws[mem] = ws
            st.key[mem] = [self._key(int(code), W[j]) for j in range(mem.size)]
        return U

    def param_map(self, pm: Any, w: np.ndarray) -> Any:
        key = w.tobytes() + np.array([self.s["primal_tol"], self.s["dual_tol"]], dtype=float).tobytes()
        if key not in pm.wmaps:
            if len(pm.wmaps) >= self.s["max_kkt_cache"]:
                pm.wmaps.clear()
            kk = self.kkt(pm.pattern, w)
            pm.wmaps[key] = None if kk is None else _param_map(pm, kk, self.s)
        return pm.wmaps[key]

    def _kkt_holds(self, pat: Any, x: np.ndarray, lam: np.ndarray, f: np.ndarray,
                   lo: np.ndarray, up: np.ndarray) -> bool:
        """DAQP's own point and multipliers checked against the KKT conditions."""
        cx = pat.C @ x
        scale = max(1.0, float(np.abs(f).max()))
        with np.errstate(invalid="ignore"):
            pv = np.max(np.maximum(cx - up, lo - cx) / (1.0 + np.abs(cx)), initial=-np.inf)
            # a multiplier may only push against a bound the point sits on
            slack_up = (up - cx) > 1e-7 * (1.0 + np.abs(cx))
            slack_lo = (cx - lo) > 1e-7 * (1.0 + np.abs(cx))
        stat = np.abs(pat.H @ x + f + pat.C.T @ lam).max()
        tol = self.s["dual_tol"] * scale
        dual = np.all(lam[slack_up] <= tol) and np.all(lam[slack_lo] >= -tol)
        return bool(pv <= 10 * self.s["primal_tol"] and stat <= 1e-7 * scale and dual)

    def daqp(self, pat: Any, f: np.ndarray, lo: np.ndarray, up: np.ndarray,
             w: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        import daqp

        sense = np.where(w != 0, 1 + 2 * (w < 0), 0).astype(np.int32)
        x, _fv, flag, info = daqp.solve(
            pat.H, f, pat.C, np.minimum(up, _BIG), np.maximum(lo, -_BIG), sense,
            primal_tol=min(1e-6, 10 * self.s["primal_tol"]), iter_limit=int(self.s["iter_limit"]))
        self.c.daqp += 1
        self.c.daqp_iter += int(info["iterations"])
        lam = np.asarray(info["lam"], dtype=float)
        w_new = np.sign(lam).astype(np.int8)
        st = STATUS_MAP.get(int(flag), Status.ERROR)
        x = np.asarray(x, dtype=float)
        if st.success and not self._kkt_holds(pat, x, lam, f, lo, up):
            # DAQP stops at its own (scaled) tolerance; polish: the exact KKT point of its
            # final working set, certified like the warm path's
            kk = self.kkt(pat, w_new)
            if kk is not None:
                u, ok = _certify(pat, kk, f[None], lo[None], up[None], self.s)
                if ok[0]:
                    return u[0], w_new
            self.c.unverified += 1
            st = Status.FEASIBLE
        self.status.append(st)
        if not np.all(np.isfinite(x)):
            x = np.zeros_like(f)
        return x, w_new


def _state(model: Any, inputs_model: bool) -> _State:
    from uamopt.formulations.cpf_condensed import CondensedCpf

    cache = model.solver_cache
    st = cache.get("daqp")
    if st is None:
        cond = model.cond if inputs_model else CondensedCpf(model)
        st = cache["daqp"] = _State(cond=cond, ws=np.zeros((model.m, cond.mb), dtype=np.int8))
    return st


def solve(model: Any, settings: dict[str, Any] | None = None) -> Result:
    """Solve the batched CPF QP aircraft by aircraft on its condensed form (raw result).

    A full-space :class:`~uamopt.formulations.cpf_qp.CpfQp` is condensed from its
    ``q, l, u`` and the answer expanded back to its ``x``; a
    :class:`~uamopt.formulations.cpf_condensed.CpfInputQp` (the QP policy's model) is
    condensed from its step parameters and answered in its own ``x`` (the inputs).
    """
    from uamopt.formulations.cpf_condensed import CpfInputQp

    inputs_model = isinstance(model, CpfInputQp)
    if not inputs_model and not (hasattr(model, "block_matrices")
                                 and hasattr(model, "solver_cache")):
        raise InputError(f"the daqp backend solves cpf_qp models (family {model.family!r})",
                         field="--solver")
    s = _settings(settings)
    if not inputs_model:
        model.qp()  # raises if the model has no step data yet
    t0 = time.perf_counter()
    with blas_threads(int(s["blas_threads"])):
        st = _state(model, inputs_model)
        sol = _Solver(st, s)
        if inputs_model:
            x = sol.solve_params(st.cond).reshape(-1)
            assert st.key_code is not None
            n_patterns = int(np.unique(st.key_code).size)
        else:
            groups = st.cond.refresh()
            inputs = {gi: sol.group(g) for gi, g in enumerate(groups)}
            x = st.cond.expand(inputs)
            n_patterns = len(groups)
    status = worst(sol.status)
    c = sol.c
    result = Result(
        x=x, fun=float("nan"), status=status, nit=c.daqp_iter,
        solve_time_s=time.perf_counter() - t0, backend="daqp", settings=s,
        message=(f"daqp: {c.kkt} warm, {c.seeded} seeded, {c.daqp} DAQP solves, "
                 f"{c.unverified} not certified; {n_patterns} patterns"),
        extras=dict(n_warm=c.kkt, n_seeded=c.seeded, n_daqp=c.daqp, n_unverified=c.unverified,
                    n_kkt_built=c.kkt_built, n_patterns=n_patterns),
    )
    return result


register(Backend(
    name="daqp",
    families=("cpf_qp",),
    run=solve,
    defaults=DEFAULTS,
    description="condensed per-aircraft CPF QP: cached working sets batched per pattern, "
                "DAQP (dual active set) where the working set changes",
    status_map=STATUS_MAP,
))
