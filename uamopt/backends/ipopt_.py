"""IPOPT through CasADi ``nlpsol``: solves any model that offers ``casadi_nlp()``.

``casadi_nlp()`` returns ``dict(x, f, g, lbx, ubx, lbg, ubg, x0)`` (CasADi symbols and
numeric bounds), optionally a parameter symbol ``p`` with its current value ``p0``
(``settings["p"]`` overrides), and optionally ``postprocess``, a callable mapping the
NLP solution to the model's ``x`` (P1 wraps angles into [0, 2 pi)). P2/P3 offer ``p``
only from ``casadi_nlp(parametric=True)``; their plain ``casadi_nlp()``, which this
backend calls, has the current parameters substituted, and a new parameter value
drops the model's cached solvers. The numbers are re-read from ``casadi_nlp()`` on
every call. The solver is built once per model and option set and cached on the
model (attribute ``_ipopt_solvers``); a later call only passes new numbers. Warm start: ``settings["x0"]`` (and optionally
``lam_x0`` / ``lam_g0``, e.g. from a previous result's extras), else the NLP's x0.

Status map (``stats()["return_status"]`` -> :class:`~uamopt.result.Status`): see
:data:`STATUS_MAP`; anything else is ERROR. Bounds with ``lbx > ubx`` or
``lbg > ubg`` are reported as INFEASIBLE without calling IPOPT (CasADi would raise).
"""

from __future__ import annotations

import re
import time
from typing import Any

import casadi as ca
import numpy as np

from uamopt.backends.registry import Backend, register
from uamopt.result import Result, Status

DEFAULTS: dict[str, Any] = {
    "max_iter": 3000,
    "tol": 1e-8,
    "acceptable_tol": 1e-6,
    "acceptable_iter": 15,
    "constr_viol_tol": 1e-8,
    "max_cpu_time": 60.0,
    "mu_strategy": "adaptive",
    "linear_solver": "mumps",
    "hessian_approximation": "exact",
    "bound_push": 1e-2,
    "print_level": 0,
}

# IPOPT finds a KKT point: on our non-convex NLPs (P1-P4) that is a local optimum, never a
# certified global one (the lattice backend certifies P4's).
STATUS_MAP: dict[str, Status] = {
    "Solve_Succeeded": Status.LOCALLY_OPTIMAL,
    "Solved_To_Acceptable_Level": Status.FEASIBLE,
    "Feasible_Point_Found": Status.FEASIBLE,
    "Maximum_Iterations_Exceeded": Status.ITERATION_LIMIT,
    "Maximum_CpuTime_Exceeded": Status.TIME_LIMIT,
    "Maximum_WallTime_Exceeded": Status.TIME_LIMIT,
    "Infeasible_Problem_Detected": Status.INFEASIBLE,
    "Diverging_Iterates": Status.UNBOUNDED,
    "Restoration_Failed": Status.NUMERICAL_ERROR,
    "Error_In_Step_Computation": Status.NUMERICAL_ERROR,
    "Search_Direction_Becomes_Too_Small": Status.NUMERICAL_ERROR,
    "Invalid_Number_Detected": Status.NUMERICAL_ERROR,
    "Not_Enough_Degrees_Of_Freedom": Status.ERROR,
    "Invalid_Problem_Definition": Status.ERROR,
    "Invalid_Option": Status.ERROR,
    "User_Requested_Stop": Status.ERROR,
    "Internal_Error": Status.ERROR,
    "Insufficient_Memory": Status.ERROR,
}

# runtime-only keys (not profile settings)
_RUNTIME = ("x0", "lam_x0", "lam_g0", "p")


def _solver(model: Any, opts: dict[str, Any]) -> tuple[Any, float]:
    """(nlpsol, build time [s]) cached on the model per option set."""
    key = tuple(sorted(opts.items()))
    cache = getattr(model, "_ipopt_solvers", None)
    if cache is None:
        cache = {}
        object.__setattr__(model, "_ipopt_solvers", cache)  # works on frozen dataclasses
    if key not in cache:
        t0 = time.perf_counter()
        nlp = model.casadi_nlp()
        ipopt_opts = {**opts, "sb": "yes"}  # no banner
        # CasADi function names: a letter, then letters, digits, single underscores
        label = re.sub(r"_+", "_", re.sub(r"[^A-Za-z0-9]", "_", str(getattr(model, "name", ""))))
        solver = ca.nlpsol(
            f"ipopt_{label.strip('_') or 'model'}", "ipopt",
            {k: nlp[k] for k in ("x", "f", "g", "p") if k in nlp},
            {"ipopt": ipopt_opts, "print_time": False, "error_on_fail": False},
        )
        cache[key] = (solver, time.perf_counter() - t0)
    return cache[key]


def solve(model: Any, settings: dict[str, Any] | None = None) -> Result:
    """Solve ``model.casadi_nlp()`` with IPOPT (raw result); see module docstring for
    settings."""
    settings = dict(settings or {})
    runtime = {k: settings.pop(k) for k in _RUNTIME if k in settings}
    opts = {**DEFAULTS, **settings}
    opts["print_level"] = int(opts.get("print_level", 0))
    solver, build_s = _solver(model, opts)
    # numbers (bounds, x0, parameter value p0) are re-read on every call: the cached
    # solver holds only the symbols
    nlp = model.casadi_nlp()
    post = nlp.get("postprocess", lambda x: np.asarray(x, dtype=float))
    x0 = np.asarray(runtime.get("x0", nlp["x0"]), dtype=float).ravel()
    lbx, ubx = np.asarray(nlp["lbx"], float), np.asarray(nlp["ubx"], float)
    lbg, ubg = np.asarray(nlp["lbg"], float), np.asarray(nlp["ubg"], float)
    shown = {k: v for k, v in opts.items() if k != "print_level"}
    if np.any(lbx > ubx) or np.any(lbg > ubg):
        # Contradictory bounds: infeasible by inspection (CasADi would raise).
        x = post(np.clip(x0, np.minimum(lbx, ubx), np.maximum(lbx, ubx)))
        res = Result(x=x, fun=np.nan, status=Status.INFEASIBLE, backend="ipopt",
                     settings=shown, message="contradictory bounds (lower > upper)",
                     extras={"return_status": "Contradictory_Bounds", "build_time_s": build_s})
        return res
    args: dict[str, Any] = {"x0": np.clip(x0, lbx, ubx), "lbx": lbx, "ubx": ubx,
                            "lbg": lbg, "ubg": ubg}
    if "p" in nlp:
        args["p"] = np.asarray(runtime.get("p", nlp.get("p0")), dtype=float).ravel()
    for k in ("lam_x0", "lam_g0"):
        if k in runtime:
            args[k] = np.asarray(runtime[k], dtype=float)
    t0 = time.perf_counter()
    try:
        sol = solver(**args)
        stats = solver.stats()
    except RuntimeError as exc:  # evaluation errors inside CasADi
        res = Result(x=post(args["x0"]), fun=np.nan, status=Status.ERROR, backend="ipopt",
                     settings=shown, solve_time_s=time.perf_counter() - t0,
                     message=f"CasADi error: {' '.join(str(exc).split())[:200]}")
        return res
    elapsed = time.perf_counter() - t0
    rs = str(stats.get("return_status", "unknown"))
    status = BACKEND.status_of(rs)
    x = post(np.asarray(sol["x"], dtype=float).ravel())
    extras: dict[str, Any] = {
        "return_status": rs,
        "build_time_s": build_s,
        "lam_x": np.asarray(sol["lam_x"], dtype=float).ravel(),
        "lam_g": np.asarray(sol["lam_g"], dtype=float).ravel(),
        "ipopt_objective": float(sol["f"]),
    }
    res = Result(x=x, fun=float(sol["f"]), status=status, nit=int(stats.get("iter_count", 0)),
                 solve_time_s=elapsed, backend="ipopt", settings=shown,
                 message=f"IPOPT: {rs}", extras=extras)
    return res


BACKEND = register(Backend(
    name="ipopt",
    families=("p1", "p2", "p3", "p4"),
    run=solve,
    defaults=dict(DEFAULTS),
    description="IPOPT interior point (CasADi nlpsol), local NLP solver",
    status_map=STATUS_MAP,
))
