"""Solver settings profiles: TOML files in ``solvers/`` (schema ``uamopt.solver/1``).

A profile names a backend, the problem families it is meant for, and settings::

    schema = "uamopt.solver/1"
    name = "pso-high"            # optional; default: the file stem
    backend = "pso"
    families = ["p1", "p4"]      # optional; default: every family of the backend
    description = "..."          # optional
    [settings]
    particles = 100

Strict: unknown top-level keys, an unknown backend, a family the backend does not
solve, setting names the backend does not know and settings of the wrong type or out of
range (:mod:`uamopt.backends.settings`: names, types and ranges) are
:class:`~uamopt.errors.InputError` naming the file and the field. Using a profile on a
problem of a family it does not list is an InputError too (field ``families``).

:func:`resolve` turns a ``--solver`` value into (backend, settings, label): a backend
name (its defaults), a path to a ``.toml`` profile, or a profile name found in a
``solvers/`` directory (the current directory's, then the repository's).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from uamopt._toml import read_toml, require_schema
from uamopt.backends import registry
from uamopt.backends.settings import check_settings
from uamopt.errors import InputError

SCHEMA = "uamopt.solver/1"
_KEYS = ("schema", "name", "backend", "families", "description", "settings")
# The repository's solvers/ ships inside the package as uamopt/data/solvers (a symlink in
# the source tree, real files in a wheel), so profile names resolve in any install.
REPO_SOLVERS = Path(__file__).resolve().parents[1] / "data" / "solvers"


@dataclass(frozen=True)
class Profile:
    name: str
    backend: str
    families: tuple[str, ...]
    settings: dict[str, Any] = field(default_factory=dict)
    description: str = ""
    file: str | None = None

    def check_family(self, family: str) -> None:
        """InputError unless this profile is meant for ``family``."""
        if family not in self.families:
            raise InputError(f"profile {self.name!r} is for {', '.join(self.families)} "
                             f"problems, not {family!r}", file=self.file, field="families")


def from_mapping(data: dict[str, Any], *, source: str = "<mapping>",
                 name: str | None = None) -> Profile:
    """Validate a parsed profile table."""
    require_schema(data, SCHEMA, source)
    for key in data:
        if key not in _KEYS:
            raise InputError(f"unknown key (known: {', '.join(_KEYS)})", file=source, field=key)
    if "backend" not in data or not isinstance(data["backend"], str):
        raise InputError("required: the backend name", file=source, field="backend")
    known = registry.names()
    if data["backend"] not in known:
        raise InputError(f"unknown backend {data['backend']!r}; known: {', '.join(known)}",
                         file=source, field="backend")
    b = registry.get(data["backend"])
    fams = data.get("families", list(b.families))
    if not isinstance(fams, list) or not all(isinstance(f, str) for f in fams) or not fams:
        raise InputError("expected a non-empty list of family names", file=source,
                         field="families")
    for f in fams:
        if f not in b.families:
            raise InputError(f"backend {b.name!r} does not solve {f!r} problems (it solves: "
                             f"{', '.join(b.families)})", file=source, field="families")
    settings = check_settings(b, data.get("settings", {}), file=source)
    for key in ("name", "description"):
        if key in data and not isinstance(data[key], str):
            raise InputError("expected a string", file=source, field=key)
    return Profile(name=data.get("name", name or Path(source).stem), backend=b.name,
                   families=tuple(fams), settings=dict(settings),
                   description=data.get("description", ""), file=source)


def load(path: str | Path) -> Profile:
    """Load and validate one profile file."""
    p = Path(path)
    data = read_toml(p, expected="a solver profile (TOML)")
    return from_mapping(data, source=str(p), name=p.stem)


def search_dirs() -> list[Path]:
    """Where profile names are looked up: ./solvers, then the repository's solvers/."""
    out: list[Path] = []
    for d in (Path.cwd() / "solvers", REPO_SOLVERS):
        if d.is_dir() and d.resolve() not in [o.resolve() for o in out]:
            out.append(d)
    return out


def available() -> list[str]:
    """Profile names found in :func:`search_dirs`."""
    return sorted({p.stem for d in search_dirs() for p in d.glob("*.toml")})


def resolve(spec: str | Path | Profile, family: str
            ) -> tuple[registry.Backend, dict[str, Any], str]:
    """(backend, settings, label) for a ``--solver`` value (or a loaded profile) and a
    problem family.

    Backend names win over profile names; a profile name or file must fit ``family``.
    """
    if isinstance(spec, Profile):
        return _of_profile(spec, family)
    spec = str(spec)
    known = registry.names()
    if spec in known:
        b = registry.get(spec, family)
        return b, dict(b.defaults), spec
    path = Path(spec)
    if not (spec.endswith(".toml") or path.is_file()):
        for d in search_dirs():
            if (d / f"{spec}.toml").is_file():
                path = d / f"{spec}.toml"
                break
        else:
            raise InputError(f"unknown solver {spec!r}; known backends: {', '.join(known)}; "
                             f"profiles: {', '.join(available()) or '(none)'}",
                             field="--solver")
    return _of_profile(load(path), family)


def _of_profile(prof: Profile, family: str) -> tuple[registry.Backend, dict[str, Any], str]:
    prof.check_family(family)
    b = registry.get(prof.backend, family)
    return b, {**b.defaults, **prof.settings}, prof.name
