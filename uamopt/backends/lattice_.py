r"""``lattice``: the exact P4 solver, a certificate of P4's global optimum.

P4's objective depends on the decision only through ``J(x_r, x_a)``, and
``f(J) = (1/n) sum_u dist(u J, xi Z)^2`` is 0 exactly on the lattice ``J in xi Z``
(docs/assumptions.md A17). On the feasible set, which is a box ``[lr, hr] x [la, ha]`` (reach C1,
forward flight C3, optional airspace end), ``J`` is strictly increasing in ``x_r``
and strictly decreasing in ``x_a``, so its range is ``[J(lr, ha), J(hr, la)]``.

Algorithm:

1. If the feasible box is empty: INFEASIBLE (no solver call needed).
2. Targets: every lattice value ``k xi`` in the range (objective 0). If there is
   none, the exact global minimisers of ``f`` over the range: ``f`` is piecewise
   quadratic in ``J`` with breakpoints ``J = (m + 1/2) xi / u``; each piece's
   minimiser is ``xi sum_u u n_u / sum_u u^2`` clipped to the piece (all of them
   enumerated, vectorised), so this is exact too ("best boundary point").
3. Each target's level set in the box is one monotone curve. Its end points come
   from 1-D root finding (``brentq``) on the box edges, its interior from the closed
   form ``x_a(x_r)`` (:meth:`~uamopt.formulations.p4.P4Model.xa_on_level`), sampled at
   ``grid`` points. A stationary RIS has one point per target.
4. Tie-break, documented and deterministic: the highest capacity with the
   quantised phases (the paper's nearest rounding at the scenario's resolution,
   channel module, interference included), refined by a bounded 1-D search along the
   best curve; capacities within ``tie_rtol`` (relative) of the best tie, and among
   those the least Euclidean deviation from the nominal positions (each aircraft at
   its layer speed) wins.

Status: OPTIMAL (the objective value is the global minimum: 0 on the lattice, or the
exact minimum of ``f`` over the reachable range), or INFEASIBLE.
"""

from __future__ import annotations

import math
import time
from typing import Any

import numpy as np
from scipy.optimize import brentq, minimize_scalar

from uamopt.backends import Backend, register
from uamopt.result import Result, Status, finalize

DEFAULTS: dict[str, Any] = {
    "grid": 257,  # samples per level curve for the capacity tie-break
    "tie_rtol": 1e-9,  # capacities within this relative gap tie
    "refine": True,  # bounded 1-D refinement of the capacity along the best curve
}


def exact_minimisers(model: Any, a: float, b: float) -> tuple[np.ndarray, float]:
    """Global minimisers of f(J) on [a, b] (exact, piecewise-quadratic enumeration)."""
    xi, n = model.xi, model.n_columns
    u = np.arange(1, n, dtype=float)
    br = [np.array([a, b])]
    for uu in u:  # per column: breakpoints (m + 1/2) xi / u inside [a, b]
        m = np.arange(math.ceil(uu * a / xi - 0.5), math.floor(uu * b / xi - 0.5) + 1)
        br.append((m + 0.5) * xi / uu)
    pts = np.unique(np.clip(np.concatenate(br), a, b))
    cand = [pts]
    if pts.size > 1:
        mid = 0.5 * (pts[:-1] + pts[1:])
        nn = np.floor(mid[:, None] * u / xi + 0.5)  # n_u on each piece
        jstar = xi * (nn @ u) / np.sum(u * u)
        cand.append(np.clip(jstar, pts[:-1], pts[1:]))
    cand = np.concatenate(cand)
    f = model.objective_of_j(cand)
    fmin = float(f.min())
    sel = np.unique(cand[f <= fmin * (1 + 1e-12) + 1e-300])
    return sel, fmin


def _curve(model: Any, target: float, lo: np.ndarray, hi: np.ndarray, grid: int):
    """Points of {J = target} in the box [lo, hi] as (x_r samples [m], x_a [m])."""
    (lr, la), (hr, ha) = lo, hi

    def j(r: float, a: float) -> float:
        return float(model.j_of(r, a))
    if hr - lr <= 0.0:  # fixed RIS (stationary or no reach): one point, if any
        xa = model.xa_on_level(np.array([lr]), target)
        ok = np.isfinite(xa) & (xa >= la - 1e-9) & (xa <= ha + 1e-9)
        return np.array([lr])[ok], np.clip(xa[ok], la, ha)
    if j(hr, la) < target or j(lr, ha) > target:
        return np.zeros(0), np.zeros(0)
    r_lo = lr if j(lr, la) >= target else brentq(lambda r: j(r, la) - target, lr, hr,
                                                 xtol=1e-13, rtol=1e-15)
    r_hi = hr if j(hr, ha) <= target else brentq(lambda r: j(r, ha) - target, lr, hr,
                                                 xtol=1e-13, rtol=1e-15)
    if r_lo > r_hi:
        r_lo = r_hi = 0.5 * (r_lo + r_hi)
    xr = np.linspace(r_lo, r_hi, grid) if r_hi > r_lo else np.array([r_lo])
    xa = model.xa_on_level(xr, target)
    ok = np.isfinite(xa)
    return xr[ok], np.clip(xa[ok], la, ha)


def solve(model: Any, settings: dict[str, Any] | None = None) -> Result:
    """Exact P4 (needs a :class:`~uamopt.formulations.p4.P4Model`)."""
    s = {**DEFAULTS, **(settings or {})}
    t0 = time.perf_counter()
    lo, hi = model.feasible_box()
    if np.any(lo > hi):
        x = np.clip(model.x0, model.lower, model.upper)
        res = Result(x=x, fun=np.nan, status=Status.INFEASIBLE, backend="lattice", settings=s,
                     solve_time_s=time.perf_counter() - t0,
                     message="P4 infeasible: no forward move within reach and airspace",
                     extras={"certificate": "empty feasible box"})
        return finalize(model, res)
    j_min, j_max = float(model.j_of(lo[0], hi[1])), float(model.j_of(hi[0], lo[1]))
    xi = model.xi
    k = np.arange(math.ceil(j_min / xi - 1e-12), math.floor(j_max / xi + 1e-12) + 1)
    if k.size:
        targets, cert = np.clip(k * xi, j_min, j_max), "lattice point reachable (objective 0)"
    else:
        targets, _ = exact_minimisers(model, j_min, j_max)
        cert = "no lattice point reachable: exact minimum of f over the reachable J range"

    pts, owner = [], []
    for i, t in enumerate(targets):
        xr, xa = _curve(model, float(t), lo, hi, int(s["grid"]))
        pts.append(np.stack([xr, xa], axis=-1))
        owner.append(np.full(xr.size, i))
    X = np.concatenate(pts) if pts else np.zeros((0, 2))
    own = np.concatenate(owner) if owner else np.zeros(0, int)
    if X.shape[0] == 0:  # cannot happen for a non-empty box; keep a safe answer
        X, own = np.array([np.clip(model.x0, lo, hi)]), np.zeros(1, int)
    cap = model.capacity_batch(X)
    b = int(np.argmax(cap))
    if s["refine"] and hi[0] > lo[0]:
        # bounded search for the capacity maximum along the best curve, between the
        # neighbouring samples of the best one
        t = float(targets[own[b]])
        same = np.flatnonzero(own == own[b])
        pos = int(np.searchsorted(same, b))
        a_ = X[same[max(pos - 1, 0)], 0]
        b_ = X[same[min(pos + 1, same.size - 1)], 0]
        if b_ > a_:
            def neg_cap(r: float) -> float:
                xa = float(np.clip(model.xa_on_level(np.array([r]), t)[0], lo[1], hi[1]))
                return -float(model.capacity_batch(np.array([[r, xa]]))[0])
            opt = minimize_scalar(neg_cap, bounds=(a_, b_), method="bounded",
                                  options={"xatol": 1e-6})
            r = float(opt.x)
            xa = float(np.clip(model.xa_on_level(np.array([r]), t)[0], lo[1], hi[1]))
            X = np.vstack([X, [r, xa]])
            own = np.append(own, own[b])
            cap = np.append(cap, -opt.fun)
    best = cap.max()
    tie = np.flatnonzero(cap >= best - abs(best) * float(s["tie_rtol"]))
    dev = np.linalg.norm(X[tie] - model.nominal, axis=1)
    pick = int(tie[np.argmin(dev)])
    x = X[pick].copy()
    res = Result(x=x, fun=float(model.objective_batch(x)[0]), status=Status.OPTIMAL, nit=0,
                 solve_time_s=time.perf_counter() - t0, backend="lattice", settings=s,
                 message=f"lattice: {cert}",
                 extras={"certificate": cert, "J_range": (j_min, j_max),
                         "targets_J": targets.tolist(), "J_target": float(targets[own[pick]]),
                         "n_candidates": int(X.shape[0]),
                         "capacity_bps": float(cap[pick])})
    return finalize(model, res)


register(Backend(
    name="lattice",
    families=("p4",),
    solve=solve,
    defaults=dict(DEFAULTS),
    description="exact P4: lattice J = k xi by root finding, capacity tie-break (certified)",
))
