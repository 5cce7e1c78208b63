"""Solver backends, one adapter per solver, and a registry by name.

A backend is a callable ``solve(model, settings: dict) -> Result``. It declares the
problem families it can solve. Register with :func:`register`; look up with :func:`get`.
"""

from __future__ import annotations

import pkgutil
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
# Every module of this package whose name ends in "_" registers one backend on import
# (adding a backend is adding such a file). Imported lazily, so that `uamopt --help`
# does not pay for CasADi and CVXPY.
_MODULES = tuple(m.name for m in pkgutil.iter_modules(__path__) if m.name.endswith("_"))


def register(backend: Backend) -> Backend:
    _REGISTRY[backend.name] = backend
    return backend


def _load_all() -> None:
    for mod in _MODULES:
        import_module(f"uamopt.backends.{mod}")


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
