r"""``lattice``: the exact P4 solver, a certificate of P4's global optimum.

P4's objective depends on the decision only through ``J(x_r, x_a)``, and
``f(J) = (1/n) sum_u dist(u J, xi Z)^2`` is 0 exactly on the lattice ``J in xi Z``
(docs/assumptions.md A17). On the feasible set, which is a box ``[lr, hr] x [la, ha]``
(the reachable set, forward flight C3, optional airspace end), ``J`` is strictly
increasing in ``x_r``
and strictly decreasing in ``x_a``, so its range is ``[J(lr, ha), J(hr, la)]``.

Algorithm (no 1-D searches; the work per slot does not grow with the range):

1. If the feasible box is empty: INFEASIBLE (no solver call needed).
2. Targets: every lattice value ``k xi`` in the range (objective 0). If there is
   none, the exact global minimisers of ``f`` over the range: ``f`` is piecewise
   quadratic in ``J`` with breakpoints ``J = (m + 1/2) xi / u``; each piece's
   minimiser is ``xi sum_u u n_u / sum_u u^2`` clipped to the piece, so the minimum
   is among the breakpoints, the range ends and those minimisers (exact). With
   ``xi = 1 / c`` for an integer c (every resolution pi / k) the pieces repeat with
   period ``xi`` in J: a table of one period's pieces and their minima
   (:func:`_period_table`, once per panel size) names the few pieces that can hold
   the minimum, and only their candidates are computed, by the enumeration's own
   operations (:func:`_table_minimisers`); otherwise every piece is enumerated in one
   array (:func:`_enumerated_minimisers`). The range ends are box corners.
3. Tie-break among the optimal points (documented, deterministic; docs/planning.md;
   :mod:`uamopt.backends.continuity`): on each target's level curve, the point
   closest (Euclidean) to the continuation point ``model.nominal`` (where the
   previous goals' references put the pair at the due time; without previous goals,
   the coasting point) - the continuity rule. The closest point is found by
   projecting onto the tangent line of the level curve within the box until converged
   (two or three steps for a metre-sized box: the curve's radius of curvature, ~ the
   pair's distance, dwarfs it), then put exactly on the level by the closed form
   ``x_a(x_r)`` (:meth:`~uamopt.formulations.p4.P4Model.xa_on_level`). A stationary
   RIS has one point per target (closed form).
4. Between targets (several lattice values reachable, or two minimisers of ``f``
   mirrored about a half-lattice value, i.e. several phase configurations on the
   optimal set): the highest capacity with the quantised phases (interference
   included), capacities within ``tie_rtol`` (relative) tie, and among those the
   closest to the continuation point. With one target no capacity is needed.

Status: OPTIMAL (the objective value is the global minimum: 0 on the lattice, or the
exact minimum of ``f`` over the reachable range), or INFEASIBLE.
"""

from __future__ import annotations

import bisect
import functools
import math
import time
from typing import Any

import numpy as np

from uamopt.backends.continuity import (
    FEW_TARGETS,
    closest_on_levels,
    pick_rows,
    project_levels,
)
from uamopt.backends.registry import Backend, known_settings, register
from uamopt.io import mbps
from uamopt.libm import scalar_hypot
from uamopt.result import Result, Status

_EPS = float(np.finfo(float).eps)

DEFAULTS: dict[str, Any] = {
    "tie_rtol": 1e-3,  # capacities of different targets within this relative gap tie
    "max_steps": 50,  # tangent projections (all targets at once) until converged
    "tol_m": 1e-7,  # convergence of the projection [m] (the point lands on the level exactly)
}


@functools.lru_cache(maxsize=8)
def _period_table(n: int) -> tuple[Any, ...]:
    """The pieces of ``F(t) = sum_{u=1}^{n-1} (u t - n_u)^2``, ``n_u`` the integer nearest
    to ``u t``, over one period ``t in [0, 1)`` (``F`` is 1-periodic: ``t + 1`` moves every
    ``n_u`` by ``u``). Breakpoints: the distinct fractions ``(k + 1/2) / u``, sorted
    (``fr``), each with one of its ``(u, k)`` (as ``k + 1/2`` and ``u``); piece ``g`` runs from ``fr[g]`` to ``fr[g + 1]`` (the last to
    ``1 + fr[0]``), with ``A0[g] = sum_u u n_u`` and its minimum ``F_min[g]`` (an array,
    twice over; the rest are lists). Cached per n; do not modify."""
    u = np.arange(1, n, dtype=np.int64)
    uu = np.repeat(u, u)
    kk = np.arange(uu.size) - np.repeat(np.cumsum(u) - u, u)
    val = (kk + 0.5) / uu
    order = np.lexsort((uu, val))  # by value, then the smallest u first
    val, uu, kk = val[order], uu[order], kk[order]
    # equal fractions are equal floats (one correctly rounded quotient of the same rational)
    first = np.ones(val.size, dtype=bool)
    first[1:] = val[1:] != val[:-1]
    fr, rep_u, rep_k = val[first], uu[first], kk[first]
    right = np.append(fr[1:], fr[0] + 1.0)
    t_mid = 0.5 * (fr + right)  # far from every half-integer of u t: rint is exact
    uf = u.astype(float)
    nn = np.rint(t_mid[:, None] * uf)
    s2 = float(uf @ uf)
    a0 = nn @ uf
    t_st = np.minimum(np.maximum(a0 / s2, fr), right)
    f_min = np.einsum("ij,ij->i", t_st[:, None] * uf - nn, t_st[:, None] * uf - nn)
    kh = rep_k + 0.5  # (k + 1/2) of each fraction
    f_min = np.concatenate([f_min, f_min])
    f_min.flags.writeable = False
    # the scan reads F_min as an array; the few pieces' ends are computed from lists
    return fr.tolist(), kh.tolist(), rep_u.astype(float).tolist(), a0.tolist(), f_min, s2


def _table_minimisers(model: Any, a: float, b: float) -> tuple[np.ndarray, float] | None:
    """:func:`exact_minimisers` from :func:`_period_table`, the same candidates bit for
    bit, without a pass over the pieces; None where it does not apply.

    It applies when the column weights are ``u c`` for an integer ``c = 1 / xi`` (the
    model's ``_w_step``; every resolution pi / k) and neither range end is within
    1e-9 (in ``t = c J``) of a breakpoint. Then, with ``t = c J``: a breakpoint's value
    ``(m + 1/2) / w_u`` is the same float for every (u, m) of its fraction; piece p's
    ``sum_u n_u w_u = c (A0 + P S2)`` (period P, ``S2 = sum u^2``) is an exact integer,
    so the clipped minimiser is the enumeration's; and ``F`` is ``f n / xi^2``. Only the
    two end pieces and the interior pieces whose ``F_min`` is within 1e-9 of the least
    interior one (which is attained in the range, so the global minimum is at most
    that) can hold a point within 1e-12 of the minimum: f is evaluated on those."""
    fast = _table_list(model, a, b)
    return None if fast is None else (np.array(fast[0]), fast[1])


def _table_list(model: Any, a: float, b: float) -> tuple[list[float], float] | None:
    """:func:`_table_minimisers` with the minimisers as a sorted list of floats."""
    c = model._w_step
    if c is None:
        return None
    fr_list, kh, ru, a0, f_min, s2 = _period_table(model.n_columns)
    n_g = len(fr_list)
    ta, tb = a * c, b * c
    pa, pb = math.floor(ta), math.floor(tb)
    ga = pa * n_g + bisect.bisect_left(fr_list, ta - pa)  # first breakpoint above a
    gb = pb * n_g + bisect.bisect_right(fr_list, tb - pb)  # first breakpoint above b
    for t, g in ((ta, ga), (ta, ga - 1), (tb, gb), (tb, gb - 1)):
        if abs(t - (g // n_g + fr_list[g % n_g])) <= 1e-9:
            return None  # an end (nearly) on a breakpoint: which columns' count it is rounding
    if gb - ga <= 1:  # one piece [a, b] or two around one breakpoint
        pieces = [ga - 1, gb - 1] if gb > ga else [ga - 1]
    else:
        # the pieces between two breakpoints inside: ga .. gb - 2 (F_min twice over, so
        # that up to a period of them is one slice)
        n_in, g0 = gb - 1 - ga, ga % n_g
        fi = f_min[g0:g0 + n_in] if n_in <= n_g else f_min[np.arange(ga, gb - 1) % n_g]
        keep = (fi <= float(fi.min()) * (1.0 + 1e-9) + 1e-12).nonzero()[0].tolist()
        pieces = [ga - 1, *[g + ga for g in keep], gb - 1]
    # each piece's ends and clipped minimiser, by the enumeration's own (exact or
    # correctly rounded) operations, here in float arithmetic on a handful of pieces;
    # the weight of column u, u / xi, is exactly c u (what _w_step certifies)
    inv_w2 = 1.0 / model._w2
    lo_l, hi_l, st_l = [], [], []
    for p in pieces:
        per, loc = divmod(p, n_g)
        lo = (kh[loc] + per * ru[loc]) / (c * ru[loc])
        per_n, loc_n = divmod(p + 1, n_g)
        hi = (kh[loc_n] + per_n * ru[loc_n]) / (c * ru[loc_n])
        lo_l.append(lo)
        hi_l.append(hi)
        st_l.append((a0[loc] + per * s2) * c * inv_w2)  # sum_u n_u w_u / W2, the sum exact
    lo_l[0], hi_l[-1] = a, b
    cl = lo_l + hi_l + [min(max(v, lo), hi) for v, lo, hi in zip(st_l, lo_l, hi_l)]
    fl = model.objective_of_j(np.array(cl)).tolist()
    fmin = min(fl)
    if not all(v == v for v in fl):  # np.min's NaN, and no candidate passes below
        return [], math.nan
    thr = fmin * (1 + 1e-12) + 1e-300
    return _distinct_list([c for c, v in zip(cl, fl) if v <= thr]), fmin


def _distinct_list(sel: list[float]) -> list[float]:
    """:func:`_distinct` on a list: the same values in the same order."""
    if len(sel) == 2:
        lo, hi = sel
        return sel[:1] if lo == hi else [lo, hi] if lo < hi else [hi, lo]
    return np.unique(sel).tolist() if len(sel) > 1 else sel


def _distinct(sel: np.ndarray) -> np.ndarray:
    """``np.unique(sel)`` for more than one value (two, the mirror ties, without its
    overhead); ``sel`` itself for one."""
    if sel.size == 2:
        lo, hi = sel.tolist()
        return sel[:1] if lo == hi else np.array([lo, hi] if lo < hi else [hi, lo])
    return np.unique(sel) if sel.size > 1 else sel


def exact_minimisers(model: Any, a: float, b: float) -> tuple[np.ndarray, float]:
    """Global minimisers of f(J) on [a, b] (exact, piecewise-quadratic enumeration).

    Candidates: the breakpoints, the range ends and each piece's clipped minimiser.
    On piece p, ``f = (xi^2 / n) F`` with ``F(J) = W2 J^2 - 2 A_p J + B_p``,
    ``A_p = sum_u n_u u / xi`` (the product the minimiser needs anyway) and
    ``B_p = sum_u n_u^2`` (integers, exact), so every candidate's F costs a few
    operations on P numbers instead of f's n - 1 columns each; f itself is evaluated
    only on the candidates within F's round-off bound of the smallest F (a superset
    of the candidates within 1e-12 of the minimum: the same selection).
    :func:`_table_minimisers` gives the same without a pass over the pieces where it
    applies (every resolution pi / k, no range end on a breakpoint)."""
    fast = _table_minimisers(model, a, b)
    if fast is not None:
        return fast
    return _enumerated_minimisers(model, a, b)


def _minimiser_list(model: Any, a: float, b: float) -> list[float]:
    """The minimisers of :func:`exact_minimisers` as a sorted list (the solver's path)."""
    fast = _table_list(model, a, b)
    return fast[0] if fast is not None else _enumerated_minimisers(model, a, b)[0].tolist()


def _enumerated_minimisers(model: Any, a: float, b: float) -> tuple[np.ndarray, float]:
    """:func:`exact_minimisers` by enumerating every piece of [a, b]."""
    w = model._w_col[:, 0]  # u / xi for the columns u = 1..n-1 (u = 0 adds an exact 0)
    # breakpoints (m + 1/2) xi / u = (m + 1/2) / w inside [a, b], every column at once
    m_lo = np.ceil(w * a - 0.5)
    cnt = (np.floor(w * b - 0.5) - m_lo + 1).astype(np.int64)
    np.maximum(cnt, 0, out=cnt)
    csum = np.cumsum(cnt)
    nb = int(csum[-1])
    pts = np.empty(nb + 2)
    pts[0], pts[-1] = a, b
    if nb:
        mm = np.repeat(m_lo - (csum - cnt), cnt) + np.arange(nb)
        inner = pts[1:-1]
        np.divide(mm + 0.5, np.repeat(w, cnt), out=inner)
        np.minimum(np.maximum(inner, a, out=inner), b, out=inner)
        inner.sort()
    # each piece's n_u and minimiser, clipped to the piece (zero-length pieces are harmless)
    lo_p, hi_p = pts[:-1], pts[1:]
    nn = (0.5 * (lo_p + hi_p))[:, None] * w
    nn += 0.5
    np.floor(nn, out=nn)  # n_u on each piece
    w2 = model._w2
    a_p = nn @ w
    cand = np.empty((3, nb + 1))  # each piece's two ends and its minimiser
    cand[0], cand[1] = lo_p, hi_p
    np.minimum(np.maximum(a_p * (1.0 / w2), lo_p, out=cand[2]), hi_p, out=cand[2])
    b_p = np.einsum("ij,ij->i", nn, nn)
    big = cand * w2
    big -= 2.0 * a_p
    big *= cand
    big += b_p  # F of every candidate
    f_lo = float(big.min())
    # round-off of F: a few ulps of its largest term, and of A_p (n - 1 products)
    m_abs = max(abs(a), abs(b))
    err = 256.0 * _EPS * (w2 * m_abs * m_abs + 2.0 * m_abs * float(np.abs(a_p).max())
                          + float(b_p.max()))
    c = cand[big <= f_lo + 2.0 * err + 4e-12 * abs(f_lo)]
    f = model.objective_of_j(c)
    fmin = float(f.min())
    sel = c[f <= fmin * (1 + 1e-12) + 1e-300]
    return _distinct(sel), fmin


def solve(model: Any, settings: dict[str, Any] | None = None) -> Result:
    """Exact P4 (needs a :class:`~uamopt.formulations.p4.P4Model`); raw result."""
    s = known_settings(DEFAULTS, settings)
    t0 = time.perf_counter()
    lr, la, hr, ha = model._box_floats  # the feasible box (model.feasible_box) as floats
    if lr > hr or la > ha:
        x = np.clip(model.x0, model.lower, model.upper)
        res = Result(x=x, fun=np.nan, status=Status.INFEASIBLE, backend="lattice", settings=s,
                     solve_time_s=time.perf_counter() - t0,
                     message="P4 infeasible: no forward move within reach and airspace",
                     extras={"certificate": "empty feasible box"})
        return res
    j_min, j_max = model.j_point(lr, ha), model.j_point(hr, la)
    xi = model.xi
    k = range(math.ceil(j_min / xi - 1e-12), math.floor(j_max / xi + 1e-12) + 1)
    if len(k):
        tl = [min(max(float(i) * xi, j_min), j_max) for i in k]
        cert = "lattice point reachable (objective 0)"
    else:
        tl = _minimiser_list(model, j_min, j_max)
        cert = "no lattice point reachable: exact minimum of f over the reachable J range"
    c = model.nominal
    point = (float(c[0]), float(c[1]))
    box = (lr, la, hr, ha)
    steps, tol = int(s["max_steps"]), float(s["tol_m"])
    if len(tl) == 1:  # the usual case: one optimal curve, no capacity needed
        t1 = tl[0]
        if t1 >= j_max:
            x = np.array([hr, la])
        elif t1 <= j_min:
            x = np.array([lr, ha])
        else:
            x = np.array(project_levels(model, [t1], box, point, steps, tol, math.hypot)[0])
        res = Result(x=x, fun=0.0, status=Status.OPTIMAL, nit=0,
                     solve_time_s=time.perf_counter() - t0, backend="lattice", settings=s,
                     message=f"lattice: {cert}",
                     extras={"certificate": cert, "J_range": (j_min, j_max), "targets_J": [t1],
                             "n_candidates": 1, "J_target": t1})
        return res
    rows: list[Any] = [(hr, la) if t >= j_max else (lr, ha) if t <= j_min else None
                       for t in tl]  # the range ends are the box corners (exact)
    inner = [i for i, r in enumerate(rows) if r is None]
    if len(inner) == 1:  # one level: the single-target projection (closest_on_one_level)
        rows[inner[0]] = project_levels(model, [tl[inner[0]]], box, point, steps, tol,
                                        math.hypot)[0]
    elif inner:
        ts = [tl[i] for i in inner]
        if len(inner) <= FEW_TARGETS and not hr <= lr:  # closest_few's float path
            pts = project_levels(model, ts, box, point, steps, tol, scalar_hypot)
        else:
            lo, hi = model.feasible_box()
            pts = closest_on_levels(model, np.array(ts), lo, hi, c, steps, tol).tolist()
        for i, p in zip(inner, pts):
            rows[i] = p
    extras: dict[str, Any] = {"certificate": cert, "J_range": (j_min, j_max),
                              "targets_J": tl, "n_candidates": len(tl)}
    pick, cap = pick_rows(model, rows, point, float(s["tie_rtol"]))
    extras["capacity_mbps"] = float(mbps(cap))
    x = np.array(rows[pick], dtype=float)
    extras["J_target"] = tl[pick]
    res = Result(x=x, fun=0.0, status=Status.OPTIMAL, nit=0,
                 solve_time_s=time.perf_counter() - t0, backend="lattice", settings=s,
                 message=f"lattice: {cert}", extras=extras)
    return res


register(Backend(
    name="lattice",
    families=("p4",),
    run=solve,
    defaults=dict(DEFAULTS),
    description="exact P4: lattice J = k xi (closed form on the level curves), "
                "continuity tie-break (certified)",
))
