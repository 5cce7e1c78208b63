"""OSQP backend: the OSQP Python API directly (``setup`` once per model, then
``update(q=, l=, u=)`` and a warm-started ``solve``).

Any model offering ``qp() -> (P, q, A, l, u)`` with a fixed sparsity pattern (the
``cpf_qp`` family) can be solved. The OSQP object is cached on the model
(``model.solver_cache``) keyed by the settings, so a receding-horizon loop pays for
the factorisation once. Settings names are OSQP's own (``eps_abs``, ``polishing``, ...).
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np

from uamopt.backends.registry import Backend, register
from uamopt.errors import InputError
from uamopt.result import Result, Status

# Polishing with a small regularisation (delta) and a few refinement steps makes the
# returned point the exact solution of the active-set KKT system: the CPF QP's
# accelerations are weakly determined (cost curvature ~ w dt^2), so the ADMM iterate
# alone differs from an interior-point solution by ~1e-5 m/s^2.
DEFAULTS: dict[str, Any] = {
    "eps_abs": 1e-6,
    "eps_rel": 1e-6,
    "max_iter": 20000,
    "polishing": True,
    "delta": 1e-10,
    "polish_refine_iter": 20,
    "eps_prim_inf": 1e-4,  # OSQP's own defaults, listed so profiles may set them
    "eps_dual_inf": 1e-4,
    "warm_starting": True,
    "verbose": False,
}

# Every other OSQP setting is accepted by its OSQP name (the registry entry lists them).
EXTRA_SETTINGS = frozenset({
    "rho", "sigma", "alpha", "scaling", "adaptive_rho", "adaptive_rho_interval",
    "adaptive_rho_tolerance", "adaptive_rho_fraction", "check_termination",
    "scaled_termination", "time_limit", "linsys_solver", "check_dualgap"})

# OSQP status (osqp.SolverStatus names) -> Status
STATUS_MAP: dict[str, Status] = {
    "OSQP_SOLVED": Status.OPTIMAL,
    "OSQP_SOLVED_INACCURATE": Status.FEASIBLE,
    "OSQP_MAX_ITER_REACHED": Status.ITERATION_LIMIT,
    "OSQP_PRIMAL_INFEASIBLE": Status.INFEASIBLE,
    "OSQP_PRIMAL_INFEASIBLE_INACCURATE": Status.INFEASIBLE,
    "OSQP_DUAL_INFEASIBLE": Status.UNBOUNDED,
    "OSQP_DUAL_INFEASIBLE_INACCURATE": Status.UNBOUNDED,
    "OSQP_TIME_LIMIT_REACHED": Status.TIME_LIMIT,
    "OSQP_NON_CVX": Status.NUMERICAL_ERROR,
}


def map_status(status_val: int) -> Status:
    """OSQP's integer status onto :class:`Status` (anything unknown is ERROR)."""
    import osqp

    try:
        name = osqp.SolverStatus(status_val).name
    except ValueError:
        return Status.ERROR
    return BACKEND.status_of(name)


def full_settings(settings: dict[str, Any] | None) -> dict[str, Any]:
    s = dict(DEFAULTS)
    s.update(settings or {})
    s.pop("solver", None)  # tolerated for symmetry with the cvxpy backend
    return s


def settings_key(s: dict[str, Any]) -> str:
    return "osqp:" + repr(sorted(s.items()))


def setup_solver(P: Any, q: np.ndarray, A: Any, lo: np.ndarray, up: np.ndarray,
           s: dict[str, Any]) -> Any:
    """A set-up OSQP object; an unknown or bad setting is an InputError."""
    import osqp

    solver = osqp.OSQP()
    try:
        solver.setup(P, q, A, lo, up, **s)
    except (TypeError, ValueError) as exc:
        raise InputError(f"bad OSQP setting: {exc}", field="settings") from None
    return solver


def finite_or_error(x: np.ndarray, status: Status) -> tuple[np.ndarray, Status]:
    """``x`` with non-finite entries set to 0; a claimed success becomes NUMERICAL_ERROR."""
    if not np.all(np.isfinite(x)):
        x = np.nan_to_num(x, nan=0.0, posinf=0.0, neginf=0.0)
        if status.success:
            status = Status.NUMERICAL_ERROR
    return x, status


def solve(model: Any, settings: dict[str, Any] | None = None) -> Result:
    """Solve ``model.qp()`` with OSQP; reuse the cached solver if the model was seen
    (raw result)."""
    if not hasattr(model, "qp"):
        raise InputError(f"the osqp backend needs a QP model (family {model.family!r} has none)",
                         field="--solver")
    s = full_settings(settings)
    P, q, A, lo, up = model.qp()
    cache = getattr(model, "solver_cache", None)
    key = settings_key(s)
    t0 = time.perf_counter()
    solver = cache.get(key) if cache is not None else None
    if solver is None:
        solver = setup_solver(P, q, A, lo, up, s)
        if cache is not None:
            cache[key] = solver
        setup_s = time.perf_counter() - t0
    else:
        solver.update(q=q, l=lo, u=up)
        setup_s = 0.0
    res = solver.solve(raise_error=False)  # a failed solve is a Status, not an error
    wall = time.perf_counter() - t0
    info = res.info
    status = map_status(int(info.status_val))
    x = np.asarray(res.x, dtype=float) if res.x is not None else np.full(q.size, np.nan)
    x, status = finite_or_error(x, status)
    result = Result(
        x=x, fun=float("nan"), status=status, nit=int(info.iter), solve_time_s=wall,
        backend="osqp", settings=s,
        message=f"osqp: {info.status}",
        extras=dict(osqp_status=info.status, obj_val=float(info.obj_val),
                    setup_time_s=setup_s, osqp_solve_time_s=float(info.solve_time),
                    polish_status=int(info.status_polish), prim_res=float(info.prim_res),
                    dual_res=float(info.dual_res), y=np.asarray(res.y)),
    )
    return result


BACKEND = register(Backend(
    name="osqp", families=("cpf_qp",), run=solve, defaults=DEFAULTS,
    description="OSQP (ADMM) QP solver, setup once per model, update vectors, warm start",
    extra_settings=EXTRA_SETTINGS, status_map=STATUS_MAP))
