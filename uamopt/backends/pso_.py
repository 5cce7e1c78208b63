"""Particle swarm (the paper's Alg. 1 baseline), vectorised over the swarm.

Generic: solves any model with box bounds ``lower`` / ``upper`` and a batched
``evaluate_batch(X[n, d]) -> (fun[n], violation[n])`` (P1, P4; a model without it is
evaluated row by row through ``evaluate``, slowly). Global-best PSO with inertia:

    v <- w v + c1 r1 (p_best - x) + c2 r2 (g_best - x),   |v| <= velocity_clamp * width
    x <- clip(x + v, lower, upper)   and v <- 0 where x was clipped

Bounds by clipping onto the box, never wrap-around (a waypoint must not teleport), and
a clipped particle loses that velocity component ("absorbing wall") so it does not
keep pressing on the bound. Constraints by Deb's feasibility rules: a feasible point
beats an infeasible one; two feasible points compare by objective; two infeasible
ones by violation. Randomness only from ``numpy.random.default_rng(seed)``: same seed,
same result. ``extras["history"]`` is the global best objective after the
initialisation and after each iteration (``history_violation`` its violation).

Status: FEASIBLE (a feasible point, optimality not certified) or ITERATION_LIMIT with
the message "no feasible point found" when the best point violates the constraints.
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np

from uamopt.backends.registry import Backend, known_settings, register
from uamopt.result import Result, Status

DEFAULTS: dict[str, Any] = {
    "particles": 30,
    "iterations": 50,
    "w": 0.7298,  # Clerc-Kennedy constriction values
    "c1": 1.49618,
    "c2": 1.49618,
    "seed": 0,
    "velocity_clamp": 0.5,  # fraction of the box width per coordinate
    "init_x0": True,  # one particle starts at the model's nominal x0
}

_FEAS_TOL = 1e-12


def _batch(model: Any):
    if hasattr(model, "evaluate_batch"):
        return model.evaluate_batch

    def rowwise(X: np.ndarray) -> tuple[np.ndarray, np.ndarray]:  # slow path
        out = np.array([model.evaluate(x) for x in X], dtype=float).reshape(-1, 2)
        return out[:, 0], out[:, 1]

    return rowwise


def _key_into(K: np.ndarray, f: Any, v: Any) -> np.ndarray:
    """Deb's rules as a lexicographic key, written into the complex array K in place:
    real part the violation (0 within ``_FEAS_TOL``, and for NaN), imaginary part the
    objective if feasible (NaN counts as +inf) and 0 if not. NumPy orders complex
    numbers lexicographically (real part first), so ``<`` and ``argmin`` on K are Deb's
    rules in one call each: a feasible point beats an infeasible one, two feasible
    points compare by objective, two infeasible ones by violation."""
    infeasible = np.greater(v, _FEAS_TOL)
    Kr, Ki = K.real, K.imag
    Kr.fill(0.0)
    np.copyto(Kr, v, where=infeasible)
    np.fmin(f, np.inf, out=Ki)  # NaN -> +inf, every other value unchanged
    np.copyto(Ki, 0.0, where=infeasible)
    return K


def _keys(f: Any, v: Any) -> np.ndarray:
    f = np.asarray(f, dtype=float)
    return _key_into(np.empty(f.shape, dtype=complex), f, v)


def minimize(evaluate_batch, lower, upper, settings: dict[str, Any] | None = None,
             x0: np.ndarray | None = None) -> dict[str, Any]:
    """The swarm itself on a batched function; returns x, fun, violation, history."""
    s = {**DEFAULTS, **(settings or {})}
    n, iters = int(s["particles"]), int(s["iterations"])
    w, c1, c2 = float(s["w"]), float(s["c1"]), float(s["c2"])
    lo, hi = np.asarray(lower, dtype=float), np.asarray(upper, dtype=float)
    lo, hi = np.minimum(lo, hi), np.maximum(lo, hi)  # an empty box collapses, P is judged
    width = hi - lo
    rng = np.random.default_rng(s["seed"])
    d = lo.size
    X = lo + rng.random((n, d)) * width
    if s["init_x0"] and x0 is not None:
        X[0] = np.clip(np.asarray(x0, dtype=float), lo, hi)
    vmax = float(s["velocity_clamp"]) * width
    V0 = rng.uniform(-1.0, 1.0, (n, d)) * vmax
    R = rng.random((iters, 2, n, d))  # all draws at once: one generator call

    # Everything the loop needs is allocated here, once: at 30 x 2 the cost of a NumPy
    # call is its overhead, so the loop is written as few whole-array calls, in place,
    # without broadcasting (a broadcast costs several times a same-shape operation).
    # E = [V, P - X, G - X] and COEF[it] = [w, c1 r1, c2 r2], so that
    # V <- w V + c1 r1 (P - X) + c2 r2 (G - X) is one subtract, one multiply, two adds
    # (the same operations in the same order as the formula: same values).
    E = np.empty((3, n, d))
    V, E1, E2, E_diff = E[0], E[1], E[2], E[1:]
    V[...] = V0
    COEF = np.empty((iters, 3, n, d))
    COEF[:, 0] = w
    np.multiply(c1, R[:, 0], out=COEF[:, 1])
    np.multiply(c2, R[:, 1], out=COEF[:, 2])
    PG = np.empty((2, n, d))  # [P, G repeated per particle]
    P, GF = PG[0], PG[1]
    LO, HI = np.broadcast_to(lo, (n, d)).copy(), np.broadcast_to(hi, (n, d)).copy()
    VMAX = np.broadcast_to(vmax, (n, d)).copy()
    NVMAX = -VMAX
    XN = np.empty((n, d))
    clipped = np.empty((n, d), dtype=bool)
    NK = np.empty(n, dtype=complex)  # Deb keys of the new points (see _key_into)
    NKr, NKi = NK.real, NK.imag

    f, v = evaluate_batch(X)
    P[...] = X
    PK = _key_into(np.empty(n, dtype=complex), f, v)  # personal-best keys
    g = int(PK.argmin())  # the first of the best
    gf, gv, gk = float(f[g]), float(v[g]), PK[g]
    GF[...] = P[g]
    hist, hist_v = np.full(iters + 1, gf), np.full(iters + 1, gv)
    imp2 = np.empty((n, d), dtype=bool)
    # local names: at this size even the attribute lookups show
    sub, mul, add, mx, mn, ne, gt, lt, fmin, copyto = (
        np.subtract, np.multiply, np.add, np.maximum, np.minimum, np.not_equal,
        np.greater, np.less, np.fmin, np.copyto)
    for it in range(iters):
        sub(PG, X, out=E_diff)  # E = [V, P - X, G - X]
        mul(E, COEF[it], out=E)  # [w V, c1 r1 (P - X), c2 r2 (G - X)]
        add(V, E1, out=V)
        add(V, E2, out=V)
        mx(V, NVMAX, out=V)
        mn(V, VMAX, out=V)
        add(X, V, out=XN)
        X = mx(XN, LO)  # a fresh array: evaluate_batch may keep what it is given
        mn(X, HI, out=X)
        ne(X, XN, out=clipped)
        V[clipped] = 0.0  # absorbing wall: drop the clipped component
        f, v = evaluate_batch(X)
        infeasible = gt(v, _FEAS_TOL)  # _key_into(NK, f, v), inline
        NKr.fill(0.0)
        copyto(NKr, v, where=infeasible)
        fmin(f, np.inf, out=NKi)
        copyto(NKi, 0.0, where=infeasible)
        imp = lt(NK, PK)  # Deb's rules, strictly better
        copyto(PK, NK, where=imp)
        imp2[...] = imp[:, None]
        copyto(P, X, where=imp2)
        g = int(PK.argmin())
        # The global best is the least personal-best key; it can only become strictly
        # better through a particle that improved now, so its point and values are
        # this iteration's (no personal-best objective / violation arrays needed).
        if PK[g] < gk:
            gf, gv, gk = float(f[g]), float(v[g]), PK[g]
            GF[...] = X[g]
            hist[it + 1:], hist_v[it + 1:] = gf, gv
    return {"x": GF[0].copy(), "fun": gf, "violation": gv, "nit": iters,
            "nfev": n * (iters + 1), "history": hist, "history_violation": hist_v}


def solve(model: Any, settings: dict[str, Any] | None = None) -> Result:
    """PSO on ``model`` (needs lower, upper, evaluate_batch or evaluate; x0 optional);
    raw result."""
    s = known_settings(DEFAULTS, settings)
    t0 = time.perf_counter()
    out = minimize(_batch(model), model.lower, model.upper, s, getattr(model, "x0", None))
    elapsed = time.perf_counter() - t0
    feasible = out["violation"] <= _FEAS_TOL
    status = Status.FEASIBLE if feasible else Status.ITERATION_LIMIT
    msg = "PSO: best feasible point at the iteration budget" if feasible else \
        "PSO: no feasible point found within the iteration budget"
    res = Result(x=out["x"], fun=out["fun"], status=status, nit=out["nit"],
                 solve_time_s=elapsed, backend="pso", settings=s, message=msg,
                 extras={"history": out["history"],
                         "history_violation": out["history_violation"],
                         "nfev": out["nfev"]})
    return res


register(Backend(
    name="pso",
    families=("p1", "p4"),
    run=solve,
    defaults=dict(DEFAULTS),
    description="particle swarm (paper Alg. 1), seeded, Deb's feasibility rules",
))
