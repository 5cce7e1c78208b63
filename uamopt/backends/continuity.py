"""The continuity tie-break of P4 (docs/planning.md): among a slot's optimal points,
on each optimal level of J the point closest to the continuation point, and between
levels the highest capacity with the quantised phases, then the closest.

Used by the ``lattice`` backend on its certified targets and by the planner
(:func:`uamopt.control.planner.continuity_point`) on any backend's solution. Every
function here returns what the vectorised definition returns, bit for bit or the same
choice: :func:`closest_few` and :func:`screen_capacities` are the fast forms for the
few targets a slot has (two or three; a NumPy call costs about 50 float operations),
and :func:`project_levels` / :func:`pick_rows` their cores on Python floats and lists,
which the ``lattice`` backend calls directly (no arrays between its steps).
"""

from __future__ import annotations

import functools
import math
from typing import Any

import numpy as np

from uamopt.libm import scalar_hypot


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


def project_levels(model: Any, ts: list[float], box: tuple[float, float, float, float],
                   point: tuple[float, float], steps: int, tol_m: float, hyp: Any
                   ) -> list[tuple[float, float]]:
    """:func:`closest_on_levels`' operations in float arithmetic, the targets ``ts``
    stepped together (its stop rule: the largest move over all of them), on the box
    ``(lr, la, hr, ha)`` from the point ``(x_r, x_a)``, with the hypotenuse ``hyp`` (of
    two floats, a float): :data:`~uamopt.libm.scalar_hypot` (``np.hypot``'s
    values, the C library's, which the array version calls) gives its values bit for
    bit; ``math.sqrt`` is IEEE-exact as NumPy's is, and the clips are written as
    the comparisons ``min`` / ``max`` (and ``np.minimum`` / ``np.maximum`` on finite
    numbers) make. The box must not be degenerate in x_r (a fixed RIS: the closed form)."""
    lr, la, hr, ha = box
    h1, h2, sc, xb = model._dh_bs, model._dh_ra, model.j_scale, model._xb
    c1, c2 = (h1 * h1) * sc, -(h2 * h2) * sc
    px, pa = point
    k = len(ts)
    u = lr if lr > px else px  # min(max(px, lr), hr), as below
    rs = [hr if hr < u else u] * k
    u = la if la > pa else pa
    avs = [ha if ha < u else u] * k
    sqrt = math.sqrt
    for it in range(steps):
        moved = 0.0
        for i in range(k):
            r, a, t = rs[i], avs[i], ts[i]
            d1, d2 = r - xb, a - r
            q1, q2 = hyp(d1, h1), hyp(d2, h2)
            j = (d1 / q1 - d2 / q2) * sc
            ja = c2 / (q2 * q2 * q2)
            jr = c1 / (q1 * q1 * q1) - ja
            g2 = jr * jr + ja * ja
            e = (t - j) / g2
            qr, qa = r + e * jr, a + e * ja
            nrm = sqrt(g2)
            dr, da = -ja / nrm, jr / nrm
            lam = dr * (px - qr) + da * (pa - qa)
            # max(u, v) is v if v > u else u; min(u, v) is v if v < u else u
            u, v = (lr - qr) / dr, (la - qa) / da
            l_lo = v if v > u else u
            u, v = (hr - qr) / dr, (ha - qa) / da
            u = v if v < u else u
            l_hi = l_lo if l_lo > u else u
            lam = l_lo if l_lo > lam else lam
            lam = l_hi if l_hi < lam else lam
            u = qr + lam * dr
            u = lr if lr > u else u
            rn = hr if hr < u else u
            u = qa + lam * da
            u = la if la > u else u
            an = ha if ha < u else u
            mv = abs(rn - r) + abs(an - a)
            if not mv <= moved:  # the largest move; a NaN stops nothing (np.max's rule)
                moved = mv if mv == mv else math.inf
            rs[i], avs[i] = rn, an
        if it >= 1 and moved <= tol_m:
            break
    out = []
    for r, a, t in zip(rs, avs, ts):  # exactly on the level, as closest_on_levels ends
        xa = model.xa_on_level(r, t)  # its float path equals the array path bit for bit
        if not math.isfinite(xa):
            xa = a
        a = min(max(xa, la), ha)
        if a != xa:  # on an x_a edge: x_r from J(x_r, edge) = t (Newton, J_r > 0)
            for _ in range(3):
                d1, d2 = r - xb, a - r
                q1, q2 = hyp(d1, h1), hyp(d2, h2)
                j = (d1 / q1 - d2 / q2) * sc
                jr = c1 / (q1 * q1 * q1) - c2 / (q2 * q2 * q2)
                r = min(max(r + (t - j) / jr, lr), hr)
        out.append((r, a))
    return out


def closest_on_one_level(model: Any, t: float, lo: np.ndarray, hi: np.ndarray,
                         point: np.ndarray, steps: int, tol_m: float) -> tuple[float, float]:
    """The ``lattice`` backend's point for a single target: :func:`closest_on_levels`'
    operations with ``math.hypot`` (which can differ from the C library's in the last
    bit; kept so that recorded flights stay the same)."""
    box = (float(lo[0]), float(lo[1]), float(hi[0]), float(hi[1]))
    return project_levels(model, [float(t)], box, (float(point[0]), float(point[1])), steps,
                          tol_m, math.hypot)[0]


#: up to this many targets :func:`closest_few` beats :func:`closest_on_levels` (a NumPy
#: call costs about as much as 50 float operations; an iteration is ~55 calls)
FEW_TARGETS = 8


def closest_few(model: Any, targets: Any, lo: np.ndarray, hi: np.ndarray, point: np.ndarray,
                steps: int = 50, tol_m: float = 1e-7) -> np.ndarray:
    """:func:`closest_on_levels` for a few targets, bit for bit, in float arithmetic."""
    ts = [float(v) for v in np.asarray(targets, dtype=float).ravel()]
    if float(hi[0]) <= float(lo[0]):  # fixed RIS: the closed form
        return closest_on_levels(model, np.array(ts), lo, hi, point, steps, tol_m)
    box = (float(lo[0]), float(lo[1]), float(hi[0]), float(hi[1]))
    return np.array(project_levels(model, ts, box, (float(point[0]), float(point[1])), steps,
                                   tol_m, scalar_hypot)).reshape(-1, 2)


@functools.lru_cache(maxsize=16)
def _uniform_levels(resolution_rad: float) -> bool:
    """Whether 2 pi / resolution is a whole number of levels (the paper's resolutions):
    then the rounded phase of column u is the nearest multiple of the resolution."""
    q = 2.0 * math.pi / resolution_rad
    return abs(q - round(q)) < 1e-9 * max(1.0, q)


def screen_capacities(model: Any, X: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
    """Capacities [bit/s] of the rows of X as :meth:`~uamopt.formulations.p4.P4Model.
    capacity_batch` defines them (rounded phases, interference), with a bound on their
    difference from it; None where this shortcut does not apply.

    The same link budget for the K rows (a slot's optimal targets, two or three): with
    uniform levels the rounded phase of column u is the multiple of the resolution
    nearest to ``-psi u``, and ``psi u / Delta = u J / xi`` (the P4 objective's column
    terms), so the RIS sum is ``sum_u exp(j Delta (t_u - rint(t_u)))``, ``t_u = u J / xi``:
    one array operation over the columns of all rows, no levels, no complex columns;
    the distances and path losses per row in float arithmetic. None (the caller uses
    ``capacity_batch``) for non-uniform levels or a column within 1e-9 of a rounding
    tie, where the quantiser's own round-off decides. The bound covers both
    computations' round-off (about 1e-14 relative) many times over."""
    scr = _screen_rows(model, np.asarray(X, dtype=float).reshape(-1, 2).tolist())
    return None if scr is None else (np.array(scr[0]), np.array(scr[1]))


def _screen_rows(model: Any, rows: list[Any]) -> tuple[list[float], list[float]] | None:
    """:func:`screen_capacities` of ``rows`` [(x_r, x_a), ...] (Python floats), as lists."""
    res = float(model.resolution_rad)
    if not _uniform_levels(res):
        return None
    (h_r, h_a, xb, hb, beta, dmin, n, a1, a2, ad, direct, noise0, power, scale,
     inter) = model.link_constants()
    hyp, sc = math.hypot, model.j_scale
    geo, js = [], []
    for xr, xa in rows:  # distances BS -> RIS, RIS -> aircraft, BS -> aircraft
        q1, q2, q3 = hyp(xr - xb, h_r - hb), hyp(xa - xr, h_a - h_r), hyp(xa - xb, h_a - hb)
        js.append(((xr - xb) / q1 - (xa - xr) / q2) * sc)
        geo.append((q1, q2, q3, xr, xa))
    t = model._w_col * np.array(js)  # u J / xi, u = 1..n-1 (u = 0 adds exp(0) = 1)
    t -= np.rint(t)
    if not np.abs(t).max() < 0.5 - 1e-9:  # a (near) tie: the quantiser decides
        return None
    t *= res
    s_re, s_im = np.cos(t).sum(axis=0).tolist(), np.sin(t).sum(axis=0).tolist()
    caps, errs = [], []
    for (q1, q2, q3, xr, xa), re, im in zip(geo, s_re, s_im):
        d2 = max(q2, dmin)
        amp = n * beta / math.sqrt(max(q1, dmin) ** a1 * d2 ** a2)  # n |a|
        h_re = direct / math.sqrt(max(q3, dmin) ** ad) + amp * (1.0 + re)
        h_im = amp * im
        h2 = h_re * h_re + h_im * h_im
        noise = noise0
        if inter is not None:  # direct + non-coherent RIS interference
            ix, ih, ipow = inter
            d_ik, d_ii = max(hyp(xa - ix, h_a - ih), dmin), max(hyp(xr - ix, h_r - ih), dmin)
            noise += ipow * (beta / d_ik ** a2
                             + model.params.n_elements * beta / d_ii ** a2 * beta / d2 ** a2)
        cap = math.log1p(h2 * power / noise) * scale
        caps.append(cap)
        # |h| to ~1e-13 n^2 |a| absolute (n exponentials of phases good to ~1e-14, J to a
        # few ulps), the rest to ~1e-15 relative; the capacity's relative error is at
        # most the signal's (d log(1+s) / log(1+s) <= ds / s)
        errs.append(cap * (8e-13 * n * amp / math.sqrt(h2) + 1e-12))
    return caps, errs


def _array_max(v: list[float]) -> float:
    """``np.max`` of a few floats: NaN if any is NaN (Python's ``max`` skips a NaN that
    is not first)."""
    m = max(v)
    return m if all(x == x for x in v) else math.nan


def pick_between(model: Any, X: np.ndarray, point: np.ndarray, tie_rtol: float = 1e-3
                 ) -> tuple[int, float]:
    """The rule between several optimal targets' points X [K, 2] (docs/planning.md):
    the highest capacity with the quantised phases (interference included), capacities
    within ``tie_rtol`` (relative) tie, among those the closest to ``point``. Returns
    (row, its capacity [bit/s]).

    The capacities come from :func:`screen_capacities` when its bound decides every
    row's side of the tie threshold, else from ``capacity_batch`` itself: the same
    choice either way (the rule in float arithmetic: NumPy's max, comparisons and
    hypot on the same numbers; the first of equal distances)."""
    rows = np.asarray(X, dtype=float).reshape(-1, 2).tolist()
    return pick_rows(model, rows, (float(point[0]), float(point[1])), tie_rtol)


def pick_rows(model: Any, rows: list[Any], point: tuple[float, float], tie_rtol: float = 1e-3
              ) -> tuple[int, float]:
    """:func:`pick_between` on ``rows`` [(x_r, x_a), ...] and ``point`` (x_r, x_a) as
    Python floats (the ``lattice`` backend's targets are lists)."""
    scr = _screen_rows(model, rows)
    cap = None
    if scr is not None:
        cap = scr[0]
        best = max(cap)
        thr = best - abs(best) * tie_rtol
        if min(abs(ci - thr) for ci in cap) <= 3.0 * _array_max(scr[1]):
            cap = None  # a row within round-off of the threshold: the exact capacities
    if cap is None:
        cap = model.capacity_batch(np.array(rows, dtype=float).reshape(-1, 2)).tolist()
    best = max(cap)
    thr = best - abs(best) * tie_rtol
    px, py = point
    pick, near = 0, math.inf
    for i, (ci, (xr, xa)) in enumerate(zip(cap, rows)):
        if ci >= thr:  # in the tie
            d = scalar_hypot(xr - px, xa - py)  # np.hypot's value
            if d < near:
                pick, near = i, d
    return pick, cap[pick]
