"""One result type for every backend, with scipy ``OptimizeResult`` names.

The toolkit judges every backend by the model's own ``evaluate(x)`` (objective and
maximum constraint violation), never by what the backend claims: ``fun`` and
``max_violation`` are always recomputed from ``x`` by :func:`finalize`.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np

#: The one feasibility tolerance: a point whose model violation exceeds it is not a success.
FEAS_TOL = 1e-6


class Status(enum.Enum):
    """Backend-independent outcome. Each backend maps its own codes onto these; studies
    write only these values (``EVALUATED`` and ``CRASHED`` are theirs)."""

    OPTIMAL = "optimal"  # certified: convex problem, or an exact method (lattice)
    LOCALLY_OPTIMAL = "locally_optimal"  # local optimality conditions hold (IPOPT on an NLP)
    FEASIBLE = "feasible"  # a point within tolerance, optimality not certified
    ITERATION_LIMIT = "iteration_limit"
    TIME_LIMIT = "time_limit"
    INFEASIBLE = "infeasible"
    UNBOUNDED = "unbounded"
    NUMERICAL_ERROR = "numerical_error"
    ERROR = "error"
    EVALUATED = "ok"  # a computation with nothing to optimise ran (study kinds channel, simulate)
    CRASHED = "crashed"  # the code raised (a study case, a per-slot backend call)

    @property
    def message(self) -> str:
        return _MESSAGES[self]

    @property
    def success(self) -> bool:
        return self in (Status.OPTIMAL, Status.LOCALLY_OPTIMAL, Status.FEASIBLE,
                        Status.EVALUATED)


_MESSAGES = {
    Status.OPTIMAL: "solved to optimality within tolerance",
    Status.LOCALLY_OPTIMAL: "a local optimum (KKT conditions within tolerance); global "
                            "optimality not certified",
    Status.FEASIBLE: "feasible point found; optimality not certified",
    Status.ITERATION_LIMIT: "stopped at the iteration limit",
    Status.TIME_LIMIT: "stopped at the time limit",
    Status.INFEASIBLE: "the problem is infeasible",
    Status.UNBOUNDED: "the problem is unbounded",
    Status.NUMERICAL_ERROR: "the solver hit a numerical difficulty",
    Status.ERROR: "the solver failed",
    Status.EVALUATED: "computed (an evaluation, nothing to certify)",
    Status.CRASHED: "the code raised an exception",
}


class Model(Protocol):
    """What every formulation offers to backends and to the toolkit."""

    name: str
    family: str

    def evaluate(self, x: np.ndarray) -> tuple[float, float]:
        """(objective, maximum constraint violation >= 0) at x."""
        ...


@dataclass(frozen=True)
class Result:
    x: np.ndarray
    fun: float
    status: Status
    nit: int = 0
    solve_time_s: float = 0.0
    backend: str = ""
    settings: dict[str, Any] = field(default_factory=dict)
    max_violation: float = 0.0
    message: str = ""
    extras: dict[str, Any] = field(default_factory=dict)

    @property
    def success(self) -> bool:
        return self.status.success

    # scipy's OptimizeResult is a dict: ``res["x"]``, ``"fun" in res``, ``res.keys()``
    _KEYS = ("x", "fun", "success", "status", "message", "nit", "solve_time_s", "backend",
             "settings", "max_violation", "extras")

    def keys(self) -> tuple[str, ...]:
        """The names ``res[...]`` accepts (scipy ``OptimizeResult`` style)."""
        return self._KEYS

    def __getitem__(self, key: str) -> Any:
        if key not in self._KEYS:
            raise KeyError(key)
        return getattr(self, key)

    def __contains__(self, key: object) -> bool:
        return key in self._KEYS

    def to_dict(self) -> dict[str, Any]:
        return {
            "backend": self.backend,
            "status": self.status.value,
            "success": self.success,
            "message": self.message or self.status.message,
            "fun": float(self.fun),
            "max_violation": float(self.max_violation),
            "solve_time_s": float(self.solve_time_s),
            "nit": int(self.nit),
            "x": np.asarray(self.x, dtype=float).ravel().tolist(),
        }


def finalize(model: Model, result: Result, feas_tol: float = FEAS_TOL) -> Result:
    """Recompute objective and violation from the model; demote a claimed success
    whose point violates the constraints beyond ``feas_tol``."""
    fun, viol = model.evaluate(np.asarray(result.x, dtype=float))
    status = result.status
    if status.success and viol > feas_tol:
        status = (Status.INFEASIBLE if status in (Status.OPTIMAL, Status.LOCALLY_OPTIMAL)
                  else Status.ERROR)
    msg = result.message or status.message
    return _replaced(result, fun=float(fun), max_violation=float(viol), status=status,
                     message=msg)


def _replaced(result: Result, **changes: Any) -> Result:
    """``dataclasses.replace(result, **changes)`` without its per-field machinery (3.6 us
    against 0.7 us, of a lattice slot's ~100 us): Result has no ``__post_init__`` and no
    init-only fields, so its fields copied with ``changes`` make the same object."""
    new = object.__new__(type(result))
    d = new.__dict__
    d.update(result.__dict__)
    d.update(changes)
    return new
