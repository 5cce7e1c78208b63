"""The backend registry: one :class:`Backend` entry per solver, found by name.

An entry carries the adapter ``run(model, settings) -> Result`` (the solver's *raw*
result: its point, its status mapped onto :class:`~uamopt.result.Status`, what it
measured; it never judges the point), the defaults, the extra and pass-through setting
names, the status map and the feasibility tolerance. :meth:`Backend.solve` is the one
place a raw result is judged (:func:`uamopt.result.finalize`, once, at ``feas_tol``);
:func:`uamopt.backends.solve` resolves names and profiles and ends there.
"""

from __future__ import annotations

import pkgutil
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass, field
from importlib import import_module
from pathlib import Path
from typing import Any

from uamopt.errors import InputError
from uamopt.result import FEAS_TOL, Result, Status, finalize

SolveFn = Callable[[Any, dict[str, Any]], Result]
#: A solver's own outcome code (a name or a number) -> :class:`Status`; unknown: ERROR.
StatusMap = Mapping[Any, Status]


@dataclass(frozen=True)
class Backend:
    """One registry entry.

    ``run``: the adapter (raw :class:`Result`); ``defaults``: its settings;
    ``extra_settings``: further setting names it accepts by the solver's own names
    (types from :mod:`uamopt.backends.settings`); ``passthrough``: for a backend that
    drives several solvers (``cvxpy``), ``settings -> {option: type}`` of the options
    passed through to the chosen one; ``status_map``: the solver's codes onto
    :class:`Status` (:meth:`status_of`); ``feas_tol``: the violation above which
    :func:`solve` demotes a claimed success.
    """

    name: str
    families: tuple[str, ...]
    run: SolveFn
    defaults: dict[str, Any]
    description: str = ""
    extra_settings: frozenset[str] = frozenset()
    passthrough: Callable[[Mapping[str, Any]], dict[str, Any]] | None = None
    status_map: StatusMap = field(default_factory=dict)
    feas_tol: float = FEAS_TOL

    def status_of(self, code: Any) -> Status:
        """The solver's outcome ``code`` as a :class:`Status` (unknown codes: ERROR)."""
        return self.status_map.get(code, Status.ERROR)

    def solve(self, model: Any, settings: Mapping[str, Any] | None = None) -> Result:
        """Run the adapter with ``settings`` over the defaults and judge its point by the
        model's own ``evaluate``: the one call of :func:`~uamopt.result.finalize`."""
        raw = self.run(model, {**self.defaults, **(settings or {})})
        return finalize(model, raw, self.feas_tol)


#: Outcomes from worst to best: a batch's status is the worst of its parts'.
SEVERITY = (Status.CRASHED, Status.ERROR, Status.NUMERICAL_ERROR, Status.INFEASIBLE, Status.UNBOUNDED,
            Status.TIME_LIMIT, Status.ITERATION_LIMIT, Status.FEASIBLE,
            Status.LOCALLY_OPTIMAL, Status.EVALUATED, Status.OPTIMAL)


def worst(statuses: Iterable[Status], default: Status = Status.OPTIMAL) -> Status:
    """The worst of ``statuses`` (:data:`SEVERITY`); ``default`` if there are none."""
    return min(statuses, key=SEVERITY.index, default=default)


def known_settings(defaults: Mapping[str, Any],
                   settings: Mapping[str, Any] | None) -> dict[str, Any]:
    """``defaults`` overridden by ``settings``; a name not in ``defaults`` is an
    InputError (field ``settings.NAME``)."""
    s = {**defaults, **(settings or {})}
    if len(s) == len(defaults):  # every name is a default's (the usual case, no sets)
        return s
    unknown = sorted(set(s) - set(defaults))
    if unknown:
        raise InputError(f"unknown setting (known: {', '.join(sorted(defaults))})",
                         field=f"settings.{unknown[0]}")
    return s


_REGISTRY: dict[str, Backend] = {}
# Every module of this package whose name ends in "_" registers one backend on import
# (adding a backend is adding such a file). Imported lazily, so that `uamopt --help`
# does not pay for CasADi and CVXPY.
_MODULES = tuple(m.name for m in pkgutil.iter_modules([str(Path(__file__).parent)])
                 if m.name.endswith("_"))


def register(backend: Backend) -> Backend:
    _REGISTRY[backend.name] = backend
    return backend


def _load_all() -> None:
    for mod in _MODULES:
        import_module(f"uamopt.backends.{mod}")


def names() -> list[str]:
    _load_all()
    return sorted(_REGISTRY)


def _load(name: str) -> None:
    """Import the module of backend ``name`` (``osqp-blocks``: ``osqp_blocks_.py``), or
    every module when that one does not register it: a command that names its backend
    does not pay for importing the other solvers (CasADi, OSQP's SciPy)."""
    if name in _REGISTRY:
        return
    mod = name.replace("-", "_") + "_"
    if mod in _MODULES:
        import_module(f"uamopt.backends.{mod}")
    if name not in _REGISTRY:
        _load_all()


def get(name: str, family: str | None = None) -> Backend:
    """The backend called ``name``; an unknown name is an error listing the known ones."""
    _load(name)
    if name not in _REGISTRY:
        raise InputError(f"unknown solver {name!r}; known: {', '.join(sorted(_REGISTRY))}",
                         field="--solver")
    b = _REGISTRY[name]
    if family is not None and family not in b.families:
        raise InputError(
            f"solver {name!r} does not solve {family!r} problems (it solves: "
            f"{', '.join(b.families)})", field="--solver")
    return b
