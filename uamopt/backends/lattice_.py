r"""``lattice``: the exact P4 solver, a certificate of P4's global optimum.

P4's objective depends on the decision only through ``J(x_r, x_a)``, and
``f(J) = (1/n) sum_u dist(u J, xi Z)^2`` is 0 exactly on the lattice ``J in xi Z``
(docs/assumptions.md A17). On the feasible set, which is a box ``[lr, hr] x [la, ha]``
(the reachable set, forward flight C3, optional airspace end), ``J`` is strictly
increasing in ``x_r``
and strictly decreasing in ``x_a``, so its range is ``[J(lr, ha), J(hr, la)]``.

Algorithm (vectorised: no Python loop over candidates, no 1-D searches):

1. If the feasible box is empty: INFEASIBLE (no solver call needed).
2. Targets: every lattice value ``k xi`` in the range (objective 0). If there is
   none, the exact global minimisers of ``f`` over the range: ``f`` is piecewise
   quadratic in ``J`` with breakpoints ``J = (m + 1/2) xi / u``; each piece's
   minimiser is ``xi sum_u u n_u / sum_u u^2`` clipped to the piece (all of them
   enumerated in one array), so this is exact too. The range ends are box corners.
3. Tie-break among the optimal points (documented, deterministic; docs/planning.md):
   on each target's level curve, the point closest (Euclidean) to the continuation
   point ``model.nominal`` (where the previous goals' references put the pair at the
   due time; without previous goals, the coasting point) - the continuity rule. The
   closest point is found for all targets at once by projecting onto the tangent line
   of the level curve within the box until converged (two or three steps for a
   metre-sized box: the curve's radius of curvature, ~ the pair's distance, dwarfs
   it; :func:`closest_on_levels`), then put exactly on the level by
   the closed form ``x_a(x_r)`` (:meth:`~uamopt.formulations.p4.P4Model.xa_on_level`).
   A stationary RIS has one point per target (closed form).
4. Between targets (several lattice values reachable, i.e. several phase
   configurations on the optimal set): the highest capacity with the quantised phases
   (interference included), capacities within ``tie_rtol`` (relative) tie, and among
   those the closest to the continuation point. With one target no capacity is needed.

Status: OPTIMAL (the objective value is the global minimum: 0 on the lattice, or the
exact minimum of ``f`` over the reachable range), or INFEASIBLE.
"""

from __future__ import annotations

import math
import time
from typing import Any

import numpy as np

from uamopt.backends.registry import Backend, known_settings, register
from uamopt.io import mbps
from uamopt.result import Result, Status

DEFAULTS: dict[str, Any] = {
    "tie_rtol": 1e-3,  # capacities of different targets within this relative gap tie
    "max_steps": 50,  # tangent projections (all targets at once) until converged
    "tol_m": 1e-7,  # convergence of the projection [m] (the point lands on the level exactly)
}


def exact_minimisers(model: Any, a: float, b: float) -> tuple[np.ndarray, float]:
    """Global minimisers of f(J) on [a, b] (exact, piecewise-quadratic enumeration)."""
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
    # each piece's minimiser, clipped to the piece (zero-length pieces are harmless)
    lo_p, hi_p = pts[:-1], pts[1:]
    nn = np.floor(np.multiply.outer(0.5 * (lo_p + hi_p), w) + 0.5)  # n_u on each piece
    jstar = np.minimum(np.maximum(nn @ w * (1.0 / model._w2), lo_p), hi_p)
    c = np.concatenate([pts, jstar])
    f = model.objective_of_j(c)
    fmin = float(f.min())
    sel = c[f <= fmin * (1 + 1e-12) + 1e-300]
    return (np.unique(sel) if sel.size > 1 else sel), fmin


def _j_and_grad(model: Any, r: np.ndarray, a: np.ndarray
                ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(J, dJ/dx_r, dJ/dx_a) in closed form: d/dx (x / hypot(x, h)) = h^2 / hypot^3."""
    h1, h2, sc = model._dh_bs, model._dh_ra, model.j_scale
    d1, d2 = r - model._xb, a - r
    q1, q2 = np.hypot(d1, h1), np.hypot(d2, h2)
    j = (d1 / q1 - d2 / q2) * sc
    ja = (-(h2 * h2) * sc) / (q2 * q2 * q2)
    jr = ((h1 * h1) * sc) / (q1 * q1 * q1) - ja
    return j, jr, ja


def closest_on_levels(model: Any, targets: np.ndarray, lo: np.ndarray, hi: np.ndarray,
                      point: np.ndarray, steps: int = 50, tol_m: float = 1e-7) -> np.ndarray:
    """For each target J value, the point of ``{J = target}`` in the box ``[lo, hi]``
    closest to ``point`` ([K, 2]; targets must lie in the box's J range).

    Tangent-line projections, all targets at once, until no point moves by more than
    ``tol_m`` [m] (at most ``steps``): the error shrinks by about (distance to the
    curve) / (its radius of curvature) per step, so a metre-sized box needs two or
    three and a 100 m box (the whole acceleration set over 5 s) a dozen."""
    t = np.asarray(targets, dtype=float)
    (lr, la), (hr, ha) = lo, hi
    if hr <= lr:  # fixed RIS: one point per target, closed form
        xa = np.clip(model.xa_on_level(np.full(t.size, lr), t), la, ha)
        return np.column_stack([np.full(t.size, lr), xa])
    r = np.full(t.size, min(max(point[0], lr), hr))
    a = np.full(t.size, min(max(point[1], la), ha))
    for it in range(steps):
        # tangent line {J(p) + grad J (q - p) = t} through the foot q of the Newton step,
        # direction d = (-J_a, J_r) (both > 0: the level curve rises); closest point to
        # `point` on the line's segment inside the box
        j, jr, ja = _j_and_grad(model, r, a)
        g2 = jr * jr + ja * ja
        e = (t - j) / g2
        qr, qa = r + e * jr, a + e * ja
        nrm = np.sqrt(g2)
        dr, da = -ja / nrm, jr / nrm
        lam = dr * (point[0] - qr) + da * (point[1] - qa)
        l_lo = np.maximum((lr - qr) / dr, (la - qa) / da)
        l_hi = np.minimum((hr - qr) / dr, (ha - qa) / da)
        lam = np.minimum(np.maximum(lam, l_lo), np.maximum(l_hi, l_lo))
        r_new = np.minimum(np.maximum(qr + lam * dr, lr), hr)
        a_new = np.minimum(np.maximum(qa + lam * da, la), ha)
        moved = float(np.max(np.abs(r_new - r) + np.abs(a_new - a)))
        r, a = r_new, a_new
        if it >= 1 and moved <= tol_m:  # converged (linearly, at the rate d / R)
            break
    # exactly on the level: x_a from the closed form; where that leaves the box the
    # point is on an x_a edge, and x_r solves J(x_r, edge) = t (Newton, J_r > 0)
    xa = model.xa_on_level(r, t)
    xa = np.where(np.isfinite(xa), xa, a)
    a = np.clip(xa, la, ha)
    out = a != xa
    if np.any(out):
        for _ in range(3):
            j, jr, _ja = _j_and_grad(model, r, a)
            r = np.where(out, np.clip(r + (t - j) / jr, lr, hr), r)
    return np.column_stack([r, a])


def _closest_on_level_1(model: Any, t: float, lo: np.ndarray, hi: np.ndarray,
                        point: np.ndarray, steps: int, tol_m: float) -> tuple[float, float]:
    """:func:`closest_on_levels` for a single target in float arithmetic (the same
    operations; a NumPy call on one element costs ~50 times a float operation)."""
    lr, la, hr, ha = float(lo[0]), float(lo[1]), float(hi[0]), float(hi[1])
    h1, h2, sc, xb = model._dh_bs, model._dh_ra, model.j_scale, model._xb
    px, pa = float(point[0]), float(point[1])

    def jg(r: float, a: float) -> tuple[float, float, float]:
        d1, d2 = r - xb, a - r
        q1, q2 = math.hypot(d1, h1), math.hypot(d2, h2)
        ja = -(h2 * h2) * sc / (q2 * q2 * q2)
        return (d1 / q1 - d2 / q2) * sc, (h1 * h1) * sc / (q1 * q1 * q1) - ja, ja

    r, a = min(max(px, lr), hr), min(max(pa, la), ha)
    for it in range(steps):
        j, jr, ja = jg(r, a)
        g2 = jr * jr + ja * ja
        e = (t - j) / g2
        qr, qa = r + e * jr, a + e * ja
        nrm = math.sqrt(g2)
        dr, da = -ja / nrm, jr / nrm
        lam = dr * (px - qr) + da * (pa - qa)
        l_lo = max((lr - qr) / dr, (la - qa) / da)
        l_hi = max(min((hr - qr) / dr, (ha - qa) / da), l_lo)
        lam = min(max(lam, l_lo), l_hi)
        r_new = min(max(qr + lam * dr, lr), hr)
        a_new = min(max(qa + lam * da, la), ha)
        moved = abs(r_new - r) + abs(a_new - a)
        r, a = r_new, a_new
        if it >= 1 and moved <= tol_m:
            break
    xa = model.xa_on_level(r, t)
    if not math.isfinite(xa):
        xa = a
    a = min(max(xa, la), ha)
    if a != xa:  # on an x_a edge: x_r from J(x_r, edge) = t
        for _ in range(3):
            j, jr, _ja = jg(r, a)
            r = min(max(r + (t - j) / jr, lr), hr)
    return r, a


def solve(model: Any, settings: dict[str, Any] | None = None) -> Result:
    """Exact P4 (needs a :class:`~uamopt.formulations.p4.P4Model`); raw result."""
    s = known_settings(DEFAULTS, settings)
    t0 = time.perf_counter()
    lo, hi = model.feasible_box()
    if lo[0] > hi[0] or lo[1] > hi[1]:
        x = np.clip(model.x0, model.lower, model.upper)
        res = Result(x=x, fun=np.nan, status=Status.INFEASIBLE, backend="lattice", settings=s,
                     solve_time_s=time.perf_counter() - t0,
                     message="P4 infeasible: no forward move within reach and airspace",
                     extras={"certificate": "empty feasible box"})
        return res
    lr, la, hr, ha = float(lo[0]), float(lo[1]), float(hi[0]), float(hi[1])
    j_min, j_max = model.j_point(lr, ha), model.j_point(hr, la)
    xi = model.xi
    k = range(math.ceil(j_min / xi - 1e-12), math.floor(j_max / xi + 1e-12) + 1)
    if len(k):
        targets = np.array([min(max(float(i) * xi, j_min), j_max) for i in k])
        cert = "lattice point reachable (objective 0)"
    else:
        targets, _ = exact_minimisers(model, j_min, j_max)
        cert = "no lattice point reachable: exact minimum of f over the reachable J range"
    c = model.nominal
    if targets.size == 1:  # the usual case: one optimal curve, no capacity needed
        t1 = float(targets[0])
        if t1 >= j_max:
            x = np.array([hr, la])
        elif t1 <= j_min:
            x = np.array([lr, ha])
        else:
            x = np.array(_closest_on_level_1(model, t1, lo, hi, c, int(s["max_steps"]),
                                             float(s["tol_m"])))
        res = Result(x=x, fun=0.0, status=Status.OPTIMAL, nit=0,
                     solve_time_s=time.perf_counter() - t0, backend="lattice", settings=s,
                     message=f"lattice: {cert}",
                     extras={"certificate": cert, "J_range": (j_min, j_max), "targets_J": [t1],
                             "n_candidates": 1, "J_target": t1})
        return res
    # the range ends are the corners themselves (exact, no projection needed)
    top, bottom = targets >= j_max, targets <= j_min
    inner = ~(top | bottom)
    X = np.empty((targets.size, 2))
    X[top] = (hi[0], lo[1])
    X[bottom] = (lo[0], hi[1])
    if inner.sum() == 1:
        X[inner] = _closest_on_level_1(model, float(targets[inner][0]), lo, hi, c,
                                       int(s["max_steps"]), float(s["tol_m"]))
    elif inner.any():
        X[inner] = closest_on_levels(model, targets[inner], lo, hi, c, int(s["max_steps"]),
                                     float(s["tol_m"]))
    extras: dict[str, Any] = {"certificate": cert, "J_range": (j_min, j_max),
                              "targets_J": targets.tolist(), "n_candidates": int(len(X))}
    pick = 0
    if len(X) > 1:
        cap = model.capacity_batch(X)
        best = cap.max()
        tie = np.flatnonzero(cap >= best - abs(best) * float(s["tie_rtol"]))
        pick = int(tie[np.argmin(np.hypot(X[tie, 0] - c[0], X[tie, 1] - c[1]))])
        extras["capacity_mbps"] = float(mbps(cap[pick]))
    x = X[pick].copy()
    extras["J_target"] = float(targets[pick])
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
