"""Schema-driven fuzz test of the error contract (docs/limits.md).

Every field is found by walking the published JSON Schema (``uamopt schema``), the
settings rules of every backend (:func:`uamopt.backends.settings.accepted`) and the
study schema, plus every value that a shipped file states (so the family-specific
``[problem]`` tables are covered too): a field added to any of them is fuzzed without
an edit here. Each field gets NaN, +-inf, booleans, a negative number, zero, huge
numbers and wrong types. The CLI runs in-process (``uamopt.cli.main``) so the test
stays a few seconds per thousand cases.

Contract checked on every case: exit status 0 or 2 (never a traceback, never another
status); on 2 exactly one line on stderr, naming the file; values that no field
admits (NaN, +-inf, 1e300, 10**18, a table, a wrong-typed value) always give 2. For
a sample of refused cases the command that reads the file runs too and must refuse
the same way, leaving nothing in ``--out``.
"""

from __future__ import annotations

import contextlib
import copy
import io
import json
import math
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

from uamopt import cli, scenario
from uamopt.backends import get as get_backend
from uamopt.backends.settings import accepted
from uamopt.study.spec import StudySpec

ROOT = Path(__file__).resolve().parents[1]
INSTANCES = sorted(p for p in (ROOT / "problems").glob("*/*.toml")
                   if p.parent.name not in ("suites", "studies"))
PROFILES = sorted((ROOT / "solvers").glob("*.toml"))
STUDIES = sorted((ROOT / "problems" / "studies").glob("*.toml"))

NAN, INF = float("nan"), float("inf")
# (label, value, refused whatever the field): a value no field admits must be refused.
BAD_VALUES: list[tuple[str, Any, bool]] = [
    ("nan", NAN, True), ("inf", INF, True), ("-inf", -INF, True),
    ("huge", 1e300, True), ("-huge", -1e300, True), ("huge-int", 10**18, True),
    ("table", {"x": 1}, True), ("true", True, False), ("false", False, False),
    ("negative", -1, False), ("zero", 0, False), ("zero-float", 0.0, False),
    ("string", "x", False), ("empty-list", [], False),
]


# ----------------------------------------------------------------------- running
def run_cli(*args: str) -> tuple[int, str, str]:
    """``uamopt ARGS`` in this process: (exit status, stdout, stderr)."""
    out, err = io.StringIO(), io.StringIO()
    code: Any = 0
    try:
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
            cli.main(list(args))
    except SystemExit as exc:
        code = exc.code
    return (code if isinstance(code, int) else (0 if code is None else 1)), out.getvalue(), err.getvalue()


def assert_refused(code: int, err: str, where: str, file: Path | None = None) -> None:
    assert code == 2, f"{where}: exit {code}, stderr {err!r}"
    assert err.count("\n") == 1 and err.endswith("\n"), f"{where}: not one line: {err!r}"
    assert "Traceback" not in err, where
    if file is not None:
        assert str(file) in err, f"{where}: the message does not name the file: {err!r}"


# ------------------------------------------------------------------- the fields
def _resolve(node: dict[str, Any], defs: dict[str, Any]) -> dict[str, Any]:
    while "$ref" in node:
        node = {**defs[node["$ref"].split("/")[-1]], **{k: v for k, v in node.items() if k != "$ref"}}
    return node


def schema_leaves(node: dict[str, Any], defs: dict[str, Any],
                  path: tuple[Any, ...] = ()) -> Iterator[tuple[tuple[Any, ...], dict[str, Any]]]:
    """(path, schema) of every value field; arrays of numbers yield their first element,
    arrays of objects the fields of their first item."""
    node = _resolve(node, defs)
    options = [o for o in node.get("anyOf", []) if o.get("type") != "null"]
    if options:
        for o in options:
            yield from schema_leaves({**o, "default": node.get("default")}, defs, path)
        return
    if node.get("type") == "object" and "properties" in node:
        for key, sub in node["properties"].items():
            yield from schema_leaves(sub, defs, (*path, key))
        return
    if node.get("type") == "object":  # an open table (problem): covered by file_leaves
        return
    if node.get("type") == "array":
        items = node.get("items") or (node.get("prefixItems") or [{}])[0]
        items = _resolve(items, defs)
        if items.get("type") == "object" or "anyOf" in items:
            yield from schema_leaves(items, defs, (*path, 0))
        else:
            yield (*path, 0), {**items, "array_default": node.get("default")}
        return
    yield path, node


def file_leaves(data: Any, path: tuple[Any, ...] = ()) -> Iterator[tuple[Any, ...]]:
    """Path of every scalar a file states (list elements by index)."""
    if isinstance(data, dict):
        for k, v in data.items():
            yield from file_leaves(v, (*path, k))
    elif isinstance(data, list):
        for k, v in enumerate(data[:2]):  # two elements cover 'first' and 'a later one'
            yield from file_leaves(v, (*path, k))
    else:
        yield path


def put(data: dict[str, Any], path: tuple[Any, ...], value: Any,
        array_default: Any = None) -> dict[str, Any]:
    """A copy of ``data`` with ``value`` at ``path`` (tables and lists made as needed)."""
    out = copy.deepcopy(data)
    node: Any = out
    for k, (part, nxt) in enumerate(zip(path, path[1:])):
        if isinstance(part, int):
            while len(node) <= part:
                node.append({} if not isinstance(nxt, int) else [])
            node = node[part]
            continue
        if isinstance(nxt, int):
            if not isinstance(node.get(part), list):
                default = array_default if k == len(path) - 2 else None
                node[part] = list(default) if default else [{}] if not isinstance(nxt, int) else []
        elif not isinstance(node.get(part), dict):
            node[part] = {}
        node = node[part]
    last = path[-1]
    if isinstance(last, int):
        while len(node) <= last:
            node.append(0.0)
    node[last] = value
    return out


def toml_value(v: Any) -> str:
    """A value as TOML text (inline tables; nan and inf are TOML's own spellings)."""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        return "nan" if math.isnan(v) else ("inf" if v > 0 else "-inf") if math.isinf(v) else repr(v)
    if isinstance(v, str):
        return json.dumps(v)
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(toml_value(e) for e in v) + "]"
    if isinstance(v, dict):
        return "{" + ", ".join(f"{json.dumps(str(k))} = {toml_value(e)}" for k, e in v.items()) + "}"
    raise TypeError(type(v))


def write(path: Path, data: dict[str, Any]) -> Path:
    path.write_text("".join(f"{json.dumps(str(k))} = {toml_value(v)}\n" for k, v in data.items()))
    return path


def _allows(kind: dict[str, Any], value: Any) -> bool:
    """Whether a value of this Python type can be valid for the field at all."""
    t = kind.get("type")
    if isinstance(value, bool):
        return t == "boolean" or kind.get("const") in (True, False)
    if isinstance(value, str):
        return t == "string" or "enum" in kind or "const" in kind
    if isinstance(value, list):
        return t == "array"
    return t in ("number", "integer") or t is None


# ------------------------------------------------------------------ the cases
SCHEMA = scenario.json_schema()
DEFS = SCHEMA.get("$defs", {})
LEAVES = [(p, k) for p, k in schema_leaves(SCHEMA, DEFS) if p[0] != "schema"]


def test_schema_walk_finds_every_section() -> None:
    """The walk reaches every field of every section (a check of the walker itself)."""
    found = {p for p, _ in LEAVES}
    for name, field in scenario.Scenario.model_fields.items():
        key = field.alias or name
        if key in ("schema", "problem"):
            continue
        assert any(p[0] == key for p in found), key
    assert ("ris", "n_elements") in found and ("aircraft", "list", 0, "x_m") in found
    assert ("layers", "heights_m", 0) in found and ("interference", "power_dbm") in found


def _instance_cases() -> list[tuple[Path, tuple[Any, ...], dict[str, Any]]]:
    """Every schema field on one shipped file (rotating), every stated value on its own."""
    cases = []
    for k, (path, kind) in enumerate(LEAVES):
        cases.append((INSTANCES[k % len(INSTANCES)], path, kind))
    for f in INSTANCES:
        data = scenario.read_toml(f)
        for path in file_leaves(data):
            if path[0] == "schema":
                continue
            kind = dict(next((k for p, k in LEAVES if p == path
                              or p == tuple(0 if isinstance(x, int) else x for x in path)), {}))
            cases.append((f, path, kind))
    return cases


INSTANCE_CASES = _instance_cases()


def test_every_field_of_every_instance_file(tmp_path: Path) -> None:
    n_refused = 0
    for j, (f, path, kind) in enumerate(INSTANCE_CASES):
        base = scenario.read_toml(f)
        for label, value, always in BAD_VALUES:
            where = f"{f.relative_to(ROOT)} {'.'.join(map(str, path))} = {label}"
            bad = write(tmp_path / f"{j}-{label}.toml",
                        put(base, path, value, kind.get("array_default")))
            code, _, err = run_cli("validate", str(bad))
            if always or (kind and not _allows(kind, value)):
                assert_refused(code, err, where, bad)
            else:
                assert code in (0, 2), f"{where}: exit {code}: {err}"
                if code == 2:
                    assert_refused(code, err, where, bad)
            n_refused += code == 2
    assert n_refused > len(INSTANCE_CASES) * 6  # at least the always-refused values


def _reader(f: Path, out: Path) -> list[str]:
    """The command that reads an instance file of this family, writing under ``out``."""
    fam = scenario.load(f).family
    if fam == "scenario":
        return ["simulate", "--no-progress", "--out", str(out)]
    if fam == "netcalc":
        return ["delay-bounds", "--quick", "--out", str(out)]
    return ["solve", "--json"]


@pytest.mark.parametrize("label,value", [("nan", NAN), ("inf", INF), ("true", True),
                                         ("huge", 1e300)])
def test_reading_commands_refuse_like_validate(tmp_path: Path, label: str, value: Any) -> None:
    """The sampled cases through the real command: refused at load, nothing in --out."""
    for j, (f, path, kind) in enumerate(INSTANCE_CASES[:: max(1, len(INSTANCE_CASES) // 60)]):
        if kind.get("type") == "boolean" and isinstance(value, bool):
            continue
        bad = write(tmp_path / f"{j}.toml", put(scenario.read_toml(f), path, value,
                                                kind.get("array_default")))
        out = tmp_path / f"out{j}"
        args = _reader(f, out)
        code, _, err = run_cli(args[0], str(bad), *args[1:])
        assert_refused(code, err, f"{args[0]} {f.name} {'.'.join(map(str, path))} = {label}", bad)
        assert not out.exists()


# -------------------------------------------------------------- solver profiles
def _setting_kinds(backend_name: str, settings: dict[str, Any]) -> dict[str, Any]:
    from pydantic import TypeAdapter

    return {name: TypeAdapter(tp).json_schema() for name, tp in
            accepted(get_backend(backend_name), settings).items()}


def test_every_setting_of_every_profile(tmp_path: Path) -> None:
    p4 = ROOT / "problems" / "p4" / "airborne-pi3.toml"
    for f in PROFILES:
        base = scenario.read_toml(f)
        kinds = _setting_kinds(base["backend"], base.get("settings", {}))
        assert kinds, f
        for name, kind in kinds.items():
            for label, value, always in BAD_VALUES:
                where = f"{f.name} settings.{name} = {label}"
                data = put(base, ("settings", name), value)
                bad = write(tmp_path / f"{f.stem}-{name}-{label}.toml", data)
                code, _, err = run_cli("validate", str(bad))
                if always or not _allows(kind, value):
                    assert_refused(code, err, where, bad)
                else:
                    assert code in (0, 2), f"{where}: exit {code}: {err}"
                    if code == 2:
                        assert_refused(code, err, where, bad)
        # and through the command that reads it (a profile of another family is refused
        # too, but for its family: the point is that the setting is refused first)
        name = next(iter(kinds))
        bad = write(tmp_path / f"{f.stem}-solve.toml", put(base, ("settings", name), NAN))
        code, out, err = run_cli("solve", str(p4), "--solver", str(bad), "--json")
        assert_refused(code, err, f"solve --solver {f.name} settings.{name} = nan", bad)
        assert out == ""


# ------------------------------------------------------------------- study files
STUDY_SCHEMA = StudySpec.model_json_schema(by_alias=True)


def test_every_field_of_every_study_file(tmp_path: Path) -> None:
    leaves = [(p, k) for p, k in schema_leaves(STUDY_SCHEMA, STUDY_SCHEMA.get("$defs", {}))
              if p[0] != "schema"]
    assert {p[0] for p, _ in leaves} >= {"name", "kind", "instances", "seeds", "repeat"}
    for f in STUDIES:
        raw = scenario.read_toml(f)
        base = copy.deepcopy(raw)
        # the study's own files are relative to it: make them absolute for the copies
        base["instances"] = [str((f.parent / i).resolve()) for i in raw["instances"]]
        paths = [(p, k) for p, k in leaves]
        paths += [(("grid", key, 0), {"type": "number"}) for key in raw.get("grid", {})]
        paths += [(("settings", b, s), k) for b in raw.get("backends", [])
                  if b != "none"  # kind simulate: the flight without a planner
                  for s, k in _setting_kinds(b, {}).items()][:12]
        for path, kind in paths:
            for label, value, always in BAD_VALUES:
                where = f"{f.name} {'.'.join(map(str, path))} = {label}"
                data = put(base, path, value, kind.get("array_default"))
                bad = write(tmp_path / f"{f.stem}-{len(path)}-{label}.toml", data)
                code, _, err = run_cli("validate", str(bad))
                if path[0] == "grid" and isinstance(value, bool) and "scheme" in path[1]:
                    always_here = True
                else:
                    always_here = always or (kind and not _allows(kind, value))
                if always_here:
                    assert_refused(code, err, where, bad)
                else:
                    assert code in (0, 2), f"{where}: exit {code}: {err}"
                    if code == 2:
                        assert_refused(code, err, where, bad)
        # through `uamopt study`: refused at load, no results folder
        bad = write(tmp_path / f"{f.stem}-seed.toml", put(base, ("seeds", 0), -1))
        out = tmp_path / f"{f.stem}-out"
        code, _, err = run_cli("study", str(bad), "--out", str(out), "--no-progress")
        assert_refused(code, err, f"study {f.name} seeds = [-1]", bad)
        assert not out.exists()


def test_values_are_written_as_the_fuzz_intends(tmp_path: Path) -> None:
    """The writer really writes nan / inf and nested tables (else nothing is fuzzed)."""
    f = write(tmp_path / "x.toml", {"a": NAN, "b": -INF, "c": {"d": [1, {"e": True}]}})
    data = scenario.read_toml(f)
    assert math.isnan(data["a"]) and data["b"] == -INF and data["c"] == {"d": [1, {"e": True}]}
    for g in INSTANCES:  # a shipped file written back reads back the same
        assert scenario.read_toml(write(tmp_path / g.name, scenario.read_toml(g))) == \
            scenario.read_toml(g)


def test_accepted_values_run_without_a_traceback(tmp_path: Path) -> None:
    """Values that validate accepts (zero, negative) must also run: `solve --json` of the
    optimisation families ends with exit 0 or 1 and one valid JSON object, or refuses
    with exit 2 and one line; never a traceback."""
    ran = 0
    for j, (f, path, kind) in enumerate(INSTANCE_CASES):
        if f.parent.name not in ("p1", "p4", "cpf_qp", "p3") or j % 3:
            continue
        base = scenario.read_toml(f)
        for label, value in (("zero", 0), ("negative", -1), ("zero-float", 0.0)):
            bad = write(tmp_path / f"{j}-{label}.toml",
                        put(base, path, value, kind.get("array_default")))
            if run_cli("validate", str(bad))[0] != 0:
                continue
            where = f"solve {f.relative_to(ROOT)} {'.'.join(map(str, path))} = {label}"
            code, out, err = run_cli("solve", str(bad), "--json")
            if code == 2:
                assert_refused(code, err, where, bad)
                continue
            assert code in (0, 1), f"{where}: exit {code}: {err[-500:]}"
            json.loads(out)
            ran += 1
    assert ran > 20
