"""Study files (``schema = "uamopt.study/1"``): instances x a parameter grid x seeds x backends.

A study file is TOML::

    schema = "uamopt.study/1"
    name = "p4-resolutions"
    kind = "solve"                       # "solve" | "simulate" | "channel"
    instances = ["../p4/airborne-pi3.toml"]   # relative to this file
    seeds = [0, 1]
    backends = ["pso", "lattice"]        # kind = "solve" only
    repeat = 1                           # run each case this many times (timings)

    [grid]                               # dotted scenario field path -> values
    "ris.resolution_xi" = [1.0, 0.5]

    [settings.pso]                       # optional, per backend, over its defaults
    max_iter = 50

Everything is checked when the file is loaded, before any case runs or anything is
written: unknown keys, an unknown backend (the message lists the known ones), a
backend that does not solve an instance's family, an empty grid list, a grid path that
is not a scenario field, and every grid point applied to every instance must give a
valid scenario. Errors are :class:`~uamopt.errors.InputError` naming the study file
and the field.

What the case seed means, per kind:

* ``solve``: the backend's ``seed`` setting, when the backend has one (deterministic
  backends ignore it; it still makes distinct cases).
* ``simulate``: the simulator's seed.
* ``channel``: the aircraft generator's ``seed`` (the jitter of initial positions).
"""

from __future__ import annotations

import copy
import hashlib
import itertools
import json
import types
import typing
from dataclasses import dataclass
from pathlib import Path
from typing import Annotated, Any, Final, Literal

from pydantic import BaseModel, ConfigDict, Field, ValidationError

from uamopt import scenario as scenario_mod
from uamopt._toml import input_error, read_toml, require_schema
from uamopt.errors import InputError
from uamopt.scenario import PosInt, Seed

STUDY_SCHEMA: Final = "uamopt.study/1"
Kind = Literal["solve", "simulate", "channel"]
# Fields that identify an instance rather than parameterise it: sweeping them is a mistake.
_NOT_SWEEPABLE = {"schema", "family", "preset"}
# Cases (instances x grid points x seeds x backends x repeat) are counted from the
# sizes before the grid is expanded (docs/limits.md).
MAX_STUDY_CASES = 100_000
MAX_REPEAT = 1_000


class StudySpec(BaseModel):
    """The validated content of a study file (paths as written, relative to the file)."""

    model_config = ConfigDict(extra="forbid", frozen=True, populate_by_name=True)

    schema_: Literal["uamopt.study/1"] = Field(STUDY_SCHEMA, alias="schema")
    name: Annotated[str, Field(min_length=1)]
    description: str = ""
    kind: Kind
    instances: Annotated[tuple[str, ...], Field(min_length=1)]
    grid: dict[str, tuple[Any, ...]] = Field(default_factory=dict)
    seeds: Annotated[tuple[Seed, ...], Field(min_length=1, max_length=MAX_STUDY_CASES)] = (0,)
    backends: tuple[str, ...] = ()
    repeat: Annotated[PosInt, Field(le=MAX_REPEAT)] = 1
    settings: dict[str, dict[str, Any]] = Field(default_factory=dict)


@dataclass(frozen=True)
class Instance:
    """One instance of a study: as written in the file, resolved, hashed and loaded."""

    label: str  # as written in the study file
    path: Path
    sha256: str  # of the file's bytes: part of the study's identity
    scenario: scenario_mod.Scenario


@dataclass(frozen=True)
class Study:
    """A loaded, fully validated study. ``study_id`` is its identity (see :func:`study_id`)."""

    spec: StudySpec
    file: Path
    instances: tuple[Instance, ...]
    study_id: str

    @property
    def grid_fields(self) -> tuple[str, ...]:
        return tuple(self.spec.grid)

    def grid_points(self) -> list[tuple[tuple[str, Any], ...]]:
        """The grid's Cartesian product, in file order; one empty point if no grid."""
        keys = list(self.spec.grid)
        return [tuple(zip(keys, vals, strict=True)) for vals in itertools.product(*self.spec.grid.values())]


# ------------------------------------------------------------------------- helpers
def canonical_json(obj: Any) -> str:
    """Stable JSON text for hashing: sorted keys, no whitespace, tuples as lists."""
    return json.dumps(obj, sort_keys=True, separators=(",", ":"), ensure_ascii=True)


def sha256_text(text: str) -> str:
    return hashlib.sha256(text.encode("utf-8")).hexdigest()


def _flatten_grid(grid: Any, prefix: str = "") -> dict[str, Any]:
    """``[grid]`` with quoted dotted keys stays as is; unquoted ``ris.resolution_xi = [...]``
    is a nested table in TOML, flattened back to the dotted path here."""
    if not isinstance(grid, dict):
        return {prefix: grid}
    out: dict[str, Any] = {}
    for k, v in grid.items():
        path = f"{prefix}.{k}" if prefix else str(k)
        if isinstance(v, dict):
            out.update(_flatten_grid(v, path))
        else:
            out[path] = v
    return out


def _submodel(annotation: Any) -> type[BaseModel] | None:
    """The pydantic section class behind a field annotation (through Optional/Annotated)."""
    if isinstance(annotation, type) and issubclass(annotation, BaseModel):
        return annotation
    origin = typing.get_origin(annotation)
    if origin in (typing.Union, types.UnionType, Annotated):
        for arg in typing.get_args(annotation):
            found = _submodel(arg)
            if found is not None:
                return found
    return None


def check_field_path(path: str) -> str | None:
    """Why ``path`` is not a sweepable scenario field (None when it is).

    ``problem.*`` paths are checked per instance (the table is family-specific)."""
    parts = path.split(".")
    if any(not p for p in parts):
        return "not a dotted field path"
    if parts[0] in _NOT_SWEEPABLE:
        return f"'{parts[0]}' identifies an instance and cannot be swept"
    model: type[BaseModel] | None = scenario_mod.Scenario
    for depth, part in enumerate(parts):
        if model is None:
            return f"'{'.'.join(parts[:depth])}' is a value, not a section"
        by_name = {(f.alias or n): f for n, f in model.model_fields.items()}
        if part not in by_name:
            where = ".".join(parts[:depth]) or "the scenario"
            known = ", ".join(sorted(by_name))
            return f"not a scenario field ({where} has: {known})"
        if depth == 0 and part == "problem":
            return None if len(parts) > 1 else "give a key of the [problem] table, e.g. problem.KEY"
        model = _submodel(by_name[part].annotation)
    if model is not None:
        return "is a section; sweep one of its fields"
    return None


def apply_overrides(data: dict[str, Any], overrides: typing.Iterable[tuple[str, Any]]) -> dict[str, Any]:
    """A deep copy of ``data`` with each dotted path set to its value (missing or None
    sections become tables, e.g. ``interference.power_dbm`` without an interferer)."""
    out = copy.deepcopy(data)
    for path, value in overrides:
        node = out
        *head, last = path.split(".")
        for part in head:
            if not isinstance(node.get(part), dict):
                node[part] = {}
            node = node[part]
        node[last] = copy.deepcopy(value)
    return out


def instance_mapping(sc: scenario_mod.Scenario) -> dict[str, Any]:
    """A JSON-able mapping of a scenario that :func:`uamopt.scenario.from_mapping` accepts."""
    data = sc.model_dump(by_alias=True, mode="json")
    # A None optional section would reject overrides into it; absent means the default.
    return {k: v for k, v in data.items() if v is not None}


def study_id(spec: StudySpec, instance_sha: typing.Sequence[str]) -> str:
    """Identity of a study: the hash of its validated spec and its instances' contents.

    A results folder belongs to exactly one identity; editing the study file in a way
    that changes its meaning, or editing an instance file, makes a different study."""
    return sha256_text(canonical_json({"spec": spec.model_dump(mode="json", by_alias=True),
                                       "instances": list(instance_sha)}))


# ------------------------------------------------------------------------- loading
def _known_backends() -> list[str]:
    from uamopt import backends

    return backends.names()


def load_study(path: str | Path) -> Study:
    """Load and fully validate a study file; raises :class:`InputError` on bad input."""
    p = Path(path)
    src = str(p)
    raw = read_toml(p, expected="a study file (TOML)")
    require_schema(raw, STUDY_SCHEMA, src)
    if "grid" in raw:
        if not isinstance(raw["grid"], dict):
            raise InputError("expected a table of field path = [values]", file=src, field="grid")
        raw["grid"] = _flatten_grid(raw["grid"])
        for key, vals in raw["grid"].items():
            if not isinstance(vals, list):
                raise InputError("expected a list of values", file=src, field=f"grid.{key}")
    try:
        spec = StudySpec.model_validate(raw)
    except ValidationError as exc:
        raise input_error(exc, src) from None

    _check_lists(spec, src)
    _check_size(spec, src)
    instances = tuple(_load_instance(p.parent, label, k, src) for k, label in enumerate(spec.instances))
    _check_kind(spec, instances, src)
    _check_grid(spec, instances, src)
    sid = study_id(spec, [i.sha256 for i in instances])
    return Study(spec=spec, file=p, instances=instances, study_id=sid)


def _check_size(spec: StudySpec, src: str) -> None:
    n = len(spec.instances) * len(spec.seeds) * max(1, len(spec.backends)) * spec.repeat
    for vals in spec.grid.values():
        n *= len(vals)
    if n > MAX_STUDY_CASES:
        raise InputError(f"{n:,} cases (instances x grid points x seeds x backends x repeat), "
                         f"above the limit of {MAX_STUDY_CASES:,} (docs/limits.md)",
                         file=src, field="grid" if spec.grid else "seeds")


def _check_lists(spec: StudySpec, src: str) -> None:
    for field, values in (("instances", spec.instances), ("seeds", spec.seeds),
                          ("backends", spec.backends)):
        dup = [v for v in dict.fromkeys(values) if list(values).count(v) > 1]
        if dup:
            raise InputError(f"{dup[0]!r} is listed twice", file=src, field=field)
    for key, vals in spec.grid.items():
        if len(vals) == 0:
            raise InputError("empty list of values (a grid axis needs at least one)",
                             file=src, field=f"grid.{key}")
        texts = [canonical_json(v) for v in vals]
        if len(set(texts)) != len(texts):
            raise InputError("a value is listed twice", file=src, field=f"grid.{key}")
        why = check_field_path(key)
        if why is not None:
            raise InputError(why, file=src, field=f"grid.{key}")


def _load_instance(base: Path, label: str, k: int, src: str) -> Instance:
    path = (base / label).resolve()
    if not path.is_file():
        raise InputError(f"no such instance file {label!r} (looked at {path})",
                         file=src, field=f"instances.{k}")
    sc = scenario_mod.load(path)  # its own errors name the instance file
    return Instance(label=label, path=path,
                    sha256=hashlib.sha256(path.read_bytes()).hexdigest(), scenario=sc)


def _check_kind(spec: StudySpec, instances: tuple[Instance, ...], src: str) -> None:
    if spec.kind != "solve":
        if spec.backends and spec.kind != "simulate":
            raise InputError("backends are only for kind = 'solve' or 'simulate' (this study "
                             f"is {spec.kind!r})", file=src, field="backends")
        if spec.settings:
            raise InputError("settings are only for kind = 'solve'", file=src, field="settings")
        if spec.backends:  # simulate: each backend is the P4 planner of the large slots
            # ("none": the same flight without a planner, the twin of a rate gain)
            _check_backends(spec, ("p4",), src, allow_none=spec.kind == "simulate")
        if spec.kind == "channel" and "aircraft.generator.seed" in spec.grid:
            raise InputError("the channel kind sets the generator seed from 'seeds'; "
                             "sweep it there", file=src, field="grid.aircraft.generator.seed")
        return
    if not spec.backends:
        raise InputError("kind = 'solve' needs at least one backend", file=src, field="backends")
    from uamopt import backends as backends_mod
    from uamopt import formulations
    from uamopt.backends.settings import check_settings

    for inst in instances:
        fam = inst.scenario.family
        if fam not in formulations.FAMILIES:
            _check_backends(spec, (), src)  # an unknown backend is the clearer message
            raise InputError(f"instance {inst.label!r} is a {fam!r} file with no optimisation "
                             f"model; solvable families: {', '.join(formulations.FAMILIES)}",
                             file=src, field="instances")
    _check_backends(spec, tuple(dict.fromkeys(i.scenario.family for i in instances)), src)
    for name, table in spec.settings.items():
        if name not in spec.backends:
            raise InputError(f"settings for {name!r}, which is not in backends",
                             file=src, field=f"settings.{name}")
        check_settings(backends_mod.get(name), table, file=src, prefix=f"settings.{name}")


def _check_backends(spec: StudySpec, families: tuple[str, ...], src: str,
                    allow_none: bool = False) -> None:
    """Every backend is known and solves every family in ``families``."""
    from uamopt import backends as backends_mod

    known = _known_backends()
    for j, name in enumerate(spec.backends):
        if allow_none and name == "none":
            continue
        if name not in known:
            raise InputError(f"unknown backend {name!r}; known: {', '.join(known) or '(none)'}",
                             file=src, field=f"backends.{j}")
        b = backends_mod.get(name)
        for fam in families:
            if fam not in b.families:
                raise InputError(f"backend {name!r} does not solve {fam!r} problems "
                                 f"(it solves: {', '.join(b.families)})",
                                 file=src, field=f"backends.{j}")


def _check_grid(spec: StudySpec, instances: tuple[Instance, ...], src: str) -> None:
    """Every grid point on every instance must be a valid scenario: fail now, not mid-study."""
    keys = list(spec.grid)
    for inst in instances:
        base = instance_mapping(inst.scenario)
        for key in keys:
            if key.startswith("problem."):
                top = key.split(".")[1]
                if top not in base.get("problem", {}):
                    raise InputError(
                        f"instance {inst.label!r} has no problem.{top} (a problem parameter is "
                        f"swept only where the instance states it)", file=src, field=f"grid.{key}")
        for vals in itertools.product(*spec.grid.values()):
            point = list(zip(keys, vals, strict=True))
            try:
                scenario_mod.from_mapping(apply_overrides(base, point), source=inst.label)
            except InputError as exc:
                shown = ", ".join(f"{k} = {canonical_json(v)}" for k, v in point)
                field = f"grid.{exc.field}" if exc.field in spec.grid else "grid"
                raise InputError(f"grid point ({shown}) gives an invalid instance {inst.label!r}: "
                                 f"{exc.field + ': ' if exc.field else ''}{exc.detail}",
                                 file=src, field=field) from None
