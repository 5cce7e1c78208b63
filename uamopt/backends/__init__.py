"""Solver backends, one adapter per solver, and a registry by name.

A backend is a callable ``solve(model, settings: dict) -> Result``. It declares the
problem families it can solve. Register with :func:`register`; look up with :func:`get`.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from importlib import import_module
from typing import Any

from uamopt.errors import InputError
from uamopt.result import Result

SolveFn = Callable[[Any, dict[str, Any]], Result]


@dataclass(frozen=True)
class Backend:
    name: str
    families: tuple[str, ...]
    solve: SolveFn
    defaults: dict[str, Any]
    description: str = ""


_REGISTRY: dict[str, Backend] = {}
# Modules that register backends on import; imported lazily so that `uamopt --help`
# does not pay for CasADi and CVXPY.
_MODULES = ("ipopt_", "osqp_", "osqp_blocks_", "cvxpy_", "pso_", "lattice_", "daqp_")


def register(backend: Backend) -> Backend:
    _REGISTRY[backend.name] = backend
    return backend


def _load_all() -> None:
    for mod in _MODULES:
        try:
            import_module(f"uamopt.backends.{mod}")
        except ModuleNotFoundError as exc:  # a backend module not written yet
            if exc.name != f"uamopt.backends.{mod}":
                raise


def names() -> list[str]:
    _load_all()
    return sorted(_REGISTRY)


def get(name: str, family: str | None = None) -> Backend:
    """The backend called ``name``; an unknown name is an error listing the known ones."""
    _load_all()
    if name not in _REGISTRY:
        raise InputError(f"unknown solver {name!r}; known: {', '.join(sorted(_REGISTRY))}",
                         field="--solver")
    b = _REGISTRY[name]
    if family is not None and family not in b.families:
        raise InputError(
            f"solver {name!r} does not solve {family!r} problems (it solves: "
            f"{', '.join(b.families)})", field="--solver")
    return b
