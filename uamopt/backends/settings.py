"""Type and range of every solver setting, checked when a profile or a study is loaded.

A setting is accepted only by name: the backend's ``defaults``, the names its registry
entry lists in ``extra_settings``, and the options its ``passthrough`` allows for the
chosen solver (``cvxpy``: an allow-list per CVXPY solver, no blanket pass-through: a
data file must not reach options such as SCS's
``write_data_filename`` that name paths). Each value is validated with the number
rules of instance files (:mod:`uamopt.scenario`: finite, strictly typed); a setting
with no rule below is typed by its default (a float default takes any finite real, an
int default an integer, a bool default a boolean, a str default a string).
"""

from __future__ import annotations

import ctypes.util
import functools
from typing import Annotated, Any, Literal

from pydantic import Field, StrictBool, StrictStr

from uamopt.errors import InputError
from uamopt.scenario import Int, NonNegFloat, NonNegInt, PosFloat, PosInt, Real, Seed, check, shown

MAX_ITER = 10_000_000  # iteration budgets: beyond this a run is not what was meant
MaxIter = Annotated[NonNegInt, Field(le=MAX_ITER)]
PosIter = Annotated[PosInt, Field(le=MAX_ITER)]
Tol = Annotated[NonNegFloat, Field(lt=1)]
Relax = Annotated[Real, Field(gt=0, lt=2)]  # ADMM over-relaxation alpha in (0, 2)


RULES: dict[str, dict[str, Any]] = {
    "pso": {
        "particles": Annotated[PosInt, Field(le=100_000)],
        "iterations": PosIter,
        "w": Annotated[Real, Field(ge=-10, le=10)],
        "c1": Annotated[NonNegFloat, Field(le=10)],
        "c2": Annotated[NonNegFloat, Field(le=10)],
        "seed": Seed,
        "velocity_clamp": Annotated[PosFloat, Field(le=1)],
    },
    "lattice": {
        "grid": Annotated[Int, Field(ge=2, le=100_000)],
        "tie_rtol": Tol,
    },
    "ipopt": {
        "max_iter": MaxIter,
        "tol": PosFloat,
        "acceptable_tol": PosFloat,
        "acceptable_iter": MaxIter,
        "constr_viol_tol": PosFloat,
        "max_cpu_time": PosFloat,
        "mu_strategy": Literal["adaptive", "monotone"],
        "hessian_approximation": Literal["exact", "limited-memory"],
        "bound_push": PosFloat,
        "print_level": Annotated[Int, Field(ge=0, le=12)],
        # linear_solver: see _ipopt_linear_solvers (only what is installed)
    },
    "osqp": {
        "eps_abs": NonNegFloat, "eps_rel": NonNegFloat, "eps_prim_inf": NonNegFloat,
        "eps_dual_inf": NonNegFloat, "max_iter": PosIter, "delta": PosFloat,
        "polish_refine_iter": MaxIter, "rho": PosFloat, "sigma": PosFloat, "alpha": Relax,
        "scaling": Annotated[NonNegInt, Field(le=1000)], "adaptive_rho_interval": MaxIter,
        "adaptive_rho_tolerance": Annotated[Real, Field(ge=1)],
        "adaptive_rho_fraction": Annotated[PosFloat, Field(le=1)],
        "check_termination": MaxIter, "time_limit": NonNegFloat,
        "linsys_solver": Literal["qdldl"],
        "adaptive_rho": StrictBool, "scaled_termination": StrictBool, "check_dualgap": StrictBool,
    },
    "daqp": {
        "primal_tol": Annotated[PosFloat, Field(lt=1)], "dual_tol": Annotated[PosFloat, Field(lt=1)],
        "iter_limit": PosIter, "warm_start": StrictBool,
        "max_kkt_cache": Annotated[PosInt, Field(le=1_000_000)],
        "seed_min": Annotated[PosInt, Field(le=1_000_000)],
        "blas_threads": Annotated[NonNegInt, Field(le=1024)],
    },
}
RULES["osqp-blocks"] = RULES["osqp"]

# cvxpy: per CVXPY solver, the options a profile may pass (by that solver's names).
# Never verbose (it prints to stdout), never anything that names a file.
CVXPY_OPTIONS: dict[str, dict[str, Any]] = {
    "CLARABEL": {
        "max_iter": MaxIter, "time_limit": PosFloat, "tol_gap_abs": NonNegFloat,
        "tol_gap_rel": NonNegFloat, "tol_feas": NonNegFloat, "tol_infeas_abs": NonNegFloat,
        "tol_infeas_rel": NonNegFloat, "tol_ktratio": NonNegFloat,
        "equilibrate_enable": StrictBool, "direct_solve_method": Literal["qdldl"],
    },
    "OSQP": {
        "eps_abs": NonNegFloat, "eps_rel": NonNegFloat, "eps_prim_inf": NonNegFloat,
        "eps_dual_inf": NonNegFloat, "max_iter": PosIter, "polish": StrictBool,
        "polishing": StrictBool, "rho": PosFloat, "sigma": PosFloat, "alpha": Relax,
        "adaptive_rho": StrictBool, "scaling": Annotated[NonNegInt, Field(le=1000)],
        "time_limit": NonNegFloat, "warm_start": StrictBool, "warm_starting": StrictBool,
    },
    "SCS": {
        "max_iters": PosIter, "eps_abs": NonNegFloat, "eps_rel": NonNegFloat,
        "eps_infeas": NonNegFloat, "alpha": Relax, "scale": PosFloat, "normalize": StrictBool,
        "adaptive_scale": StrictBool, "acceleration_lookback": Annotated[Int, Field(ge=-1000, le=1000)],
        "time_limit_secs": NonNegFloat,
    },
    "HIGHS": {"time_limit": PosFloat},
    "DAQP": {"primal_tol": NonNegFloat, "dual_tol": NonNegFloat, "iter_limit": PosIter},
    "PROXQP": {"eps_abs": NonNegFloat, "eps_rel": NonNegFloat, "max_iter": PosIter},
}


@functools.cache
def ipopt_linear_solvers() -> tuple[str, ...]:
    """IPOPT linear solvers usable here: MUMPS (in CasADi's IPOPT), and the HSL solvers
    only when an HSL library can be found (without one IPOPT ends the process)."""
    hsl = any(ctypes.util.find_library(n) for n in ("hsl", "coinhsl"))
    return ("mumps", "ma27", "ma57", "ma77", "ma86", "ma97") if hsl else ("mumps",)


def _by_default(default: Any) -> Any:
    if isinstance(default, bool):
        return StrictBool
    if isinstance(default, int):
        return Int
    if isinstance(default, float):
        return Real
    if isinstance(default, str):
        return StrictStr
    return Any


def accepted(backend: Any, settings: dict[str, Any] | None = None) -> dict[str, Any]:
    """{name: type} of every setting ``backend`` accepts (cvxpy: for the chosen solver)."""
    rules = RULES.get(backend.name, {})
    names = set(backend.defaults) | set(backend.extra_settings) | set(rules)
    out = {n: rules.get(n, _by_default(backend.defaults.get(n))) for n in sorted(names)}
    if backend.name == "ipopt":
        out["linear_solver"] = Literal[ipopt_linear_solvers()]
    if backend.passthrough is not None:
        out.update(backend.passthrough(settings or {}))
    return out


def cvxpy_solvers() -> list[str]:
    """CVXPY solvers a profile may name: installed and on the allow-list."""
    import cvxpy as cp

    return [s for s in CVXPY_OPTIONS if s in cp.installed_solvers()]


def check_settings(backend: Any, settings: dict[str, Any], *, file: str | None = None,
                   prefix: str = "settings") -> dict[str, Any]:
    """``settings`` validated for ``backend`` (names and values), or an InputError
    naming ``file`` and ``prefix.NAME``."""
    if not isinstance(settings, dict):
        raise InputError("expected a table of settings", file=file, field=prefix)
    rules = accepted(backend, settings)
    out: dict[str, Any] = {}
    for key, value in settings.items():
        if key not in rules:
            raise InputError(f"unknown setting for backend {backend.name!r} (known: "
                             f"{', '.join(rules)})", file=file, field=f"{prefix}.{key}")
        out[key] = check(rules[key], value, f"{prefix}.{key}", file=file)
    if backend.name == "cvxpy" and "solver" in out:
        known = cvxpy_solvers()
        if str(out["solver"]).upper() not in known:
            raise InputError(f"CVXPY solver {shown(out['solver'])} is not installed or not "
                             f"supported; supported: {', '.join(known)}", file=file,
                             field=f"{prefix}.solver")
    return out
