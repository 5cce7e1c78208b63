"""Solver backends, one adapter per solver, a registry by name, and the one entry point.

Adding a backend is adding one module ``NAME_.py`` here that registers a
:class:`~uamopt.backends.registry.Backend` (docs/extending.md). :func:`solve` is the way
to solve: a backend or profile name, a profile file, a loaded profile or a registry
entry, settings over the defaults, and the point judged by the model's own ``evaluate``
exactly once (:meth:`Backend.solve <uamopt.backends.registry.Backend.solve>`).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from uamopt.backends.registry import (
    SEVERITY,
    Backend,
    SolveFn,
    StatusMap,
    get,
    known_settings,
    names,
    register,
    worst,
)
from uamopt.result import Result

__all__ = ["SEVERITY", "Backend", "SolveFn", "StatusMap", "get", "known_settings", "names",
           "register", "solve", "worst"]


def solve(model: Any, solver: Any, settings: Mapping[str, Any] | None = None) -> Result:
    """Solve ``model`` and judge the point by the model's own ``evaluate``, once.

    ``solver``: a :class:`Backend` (no look-up: the hot path of the QP policy), a backend
    or profile name, a profile file, or a :class:`~uamopt.backends.profiles.Profile` (a
    name or a profile must fit ``model.family``); ``settings`` override the backend's
    defaults and the profile's. Returns ``finalize(model, raw, backend.feas_tol)``.
    """
    if isinstance(solver, Backend):
        return solver.solve(model, settings)
    from uamopt.backends import profiles

    b, base, _label = profiles.resolve(solver, model.family)
    return b.solve(model, {**base, **(settings or {})})
