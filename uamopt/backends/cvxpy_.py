"""CVXPY backend: the QP modelled in CVXPY with Parameters (DPP), so re-solves reuse
the compiled problem; solved with CLARABEL (default) or OSQP (setting ``solver``).

A model offering ``cvxpy_model()`` (``cpf_qp``) is stated in its own readable CVXPY
form, independent of the matrix assembly, which makes this backend a cross-check of
the ``osqp`` one. Otherwise the generic form ``min 1/2 x'Px + q'x, l <= Ax <= u`` is
built from ``qp()`` with ``q, l, u`` as Parameters (infinite bounds replaced by a large
finite one). Settings other than ``solver`` are passed to the solver by its own names.
"""

from __future__ import annotations

import time
import warnings
from typing import Any

import numpy as np

from uamopt.backends.registry import Backend, register
from uamopt.errors import InputError
from uamopt.result import Result, Status

DEFAULTS: dict[str, Any] = {"solver": "CLARABEL"}
# Settings besides `solver` go to the chosen solver by its own names, only those on
# the allow-list of uamopt.backends.settings.CVXPY_OPTIONS (none names a file).
BIG = 1e7


# CVXPY's status strings (cvxpy.OPTIMAL, ...) -> Status; None or anything else is ERROR
STATUS_MAP: dict[str, Status] = {
    "optimal": Status.OPTIMAL,
    "optimal_inaccurate": Status.FEASIBLE,
    "infeasible": Status.INFEASIBLE,
    "infeasible_inaccurate": Status.INFEASIBLE,
    "unbounded": Status.UNBOUNDED,
    "unbounded_inaccurate": Status.UNBOUNDED,
    "user_limit": Status.ITERATION_LIMIT,
    "solver_error": Status.ERROR,
}


def _options(settings: Any) -> dict[str, Any]:
    """{option: type} a profile may pass to the chosen CVXPY solver (the allow-list)."""
    from uamopt.backends.settings import CVXPY_OPTIONS

    return CVXPY_OPTIONS.get(str(settings.get("solver", DEFAULTS["solver"])).upper(), {})


class _Generic:
    """``min 1/2 x'Px + q'x, l <= Ax <= u`` with q, l, u Parameters."""

    def __init__(self, model: Any):
        import cvxpy as cp

        P, q, A, lo, up = model.qp()
        self.model = model
        self.x = cp.Variable(q.size)
        self.q = cp.Parameter(q.size)
        self.l = cp.Parameter(lo.size)
        self.u = cp.Parameter(up.size)
        Ps = (P + P.T) / 2 if (P != P.T).nnz else P  # CVXPY wants the full symmetric P
        self.problem = cp.Problem(
            cp.Minimize(0.5 * cp.quad_form(self.x, Ps, assume_PSD=True) + self.q @ self.x),
            [A @ self.x >= self.l, A @ self.x <= self.u])

    def set_params(self) -> None:
        _, q, _, lo, up = self.model.qp()
        self.q.value = q
        self.l.value = np.maximum(lo, -BIG)
        self.u.value = np.minimum(up, BIG)

    def x_vector(self) -> np.ndarray:
        return np.asarray(self.x.value, dtype=float)


def solve(model: Any, settings: dict[str, Any] | None = None) -> Result:
    """Solve the model's QP through CVXPY; the compiled problem is cached on the model
    (raw result)."""
    import cvxpy as cp

    from uamopt.backends.settings import check_settings

    s = dict(DEFAULTS)
    s.update(check_settings(_BACKEND, dict(settings or {})))  # the allow-list, also from Python
    solver_name = str(s.pop("solver")).upper()
    if not (hasattr(model, "cvxpy_model") or hasattr(model, "qp")):
        raise InputError(f"the cvxpy backend needs a QP model (family {model.family!r})",
                         field="--solver")
    cache = getattr(model, "solver_cache", None)
    t0 = time.perf_counter()
    form = cache.get("cvxpy") if cache is not None else None
    if form is None:
        form = model.cvxpy_model() if hasattr(model, "cvxpy_model") else _Generic(model)
        if cache is not None:
            cache["cvxpy"] = form
    form.set_params()
    # CVXPY reports doubts ("Solution may be inaccurate ...") as UserWarnings printed on
    # stderr; they belong to this result: its message says them, nothing is printed.
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            form.problem.solve(solver=solver_name, **s)
            status = _BACKEND.status_of(form.problem.status)
        except cp.error.SolverError as exc:
            status, msg = Status.ERROR, f"cvxpy: {exc}"
        else:
            msg = f"cvxpy/{solver_name}: {form.problem.status}"
    warned = list(dict.fromkeys(" ".join(str(w.message).split()) for w in caught))
    if warned:
        msg += "; cvxpy warned: " + " / ".join(warned)
    wall = time.perf_counter() - t0
    x = form.x_vector() if status.success else np.zeros(model.nx)
    stats = form.problem.solver_stats
    result = Result(
        x=x, fun=float("nan"), status=status,
        nit=int(getattr(stats, "num_iters", 0) or 0) if stats else 0,
        solve_time_s=wall, backend="cvxpy", settings={"solver": solver_name, **s},
        message=msg,
        extras=dict(cvxpy_status=form.problem.status, solver=solver_name, warnings=warned,
                    solver_time_s=float(getattr(stats, "solve_time", 0.0) or 0.0)
                    if stats else 0.0,
                    compile_time_s=float(form.problem.compilation_time or 0.0)),
    )
    return result


_BACKEND = register(Backend(
    name="cvxpy", families=("cpf_qp",), run=solve, defaults=DEFAULTS,
    description="CVXPY (DPP Parameters) with CLARABEL or OSQP; cross-check of osqp",
    passthrough=_options, status_map=STATUS_MAP))
