"""Check written output files against the data dictionary ``docs/outputs.md``.

Generic on purpose: every CSV header, JSON key path and JSON Lines key under an output
folder must be listed in the section of ``docs/outputs.md`` named after the file, so a
new column fails the tests until it is documented.
"""

from __future__ import annotations

import csv
import json
import re
from collections.abc import Iterator
from pathlib import Path
from typing import Any

DICTIONARY = Path(__file__).resolve().parents[1] / "docs" / "outputs.md"
TABLE_FILES = (".csv", ".json", ".jsonl")


def documented() -> dict[str, set[str]]:
    """File-name pattern -> documented column / key patterns, from ``### `name``` sections."""
    out: dict[str, set[str]] = {}
    current: set[str] | None = None
    for line in DICTIONARY.read_text(encoding="utf-8").splitlines():
        if line.startswith("#"):
            names = re.findall(r"`([^`]+)`", line) if line.startswith("### ") else []
            current = set()
            for n in names:
                out.setdefault(n, current)
            if not names:
                current = None
        elif current is not None and line.startswith("| `"):
            first = line.split("|")[1]
            cols = re.findall(r"`([^`]+)`", first)
            # "`a.b`, `.c`": a leading dot continues the previous name's parent
            for i, c in enumerate(cols):
                if c.startswith(".") and i:
                    c = cols[0].rsplit(".", 1)[0] + c
                current.add(c)
    return out


#: unit (as written in the dictionary's unit column) -> the ending every name with that
#: unit carries (docs/outputs.md, "Units": one unit per quantity, named by its suffix)
UNIT_SUFFIX = {"s": "_s", "pair-s": "_s", "m": "_m", "m/s": "_mps", "m/s²": "_mps2",
               "m/s³": "_mps3", "Mb/s": "_mbps", "Mb": "_mb", "steps": "_steps",
               "bytes": "bytes"}
#: units without a suffix: no unit, or a unit stated elsewhere (a swept field, a model)
NO_SUFFIX = {"–", "", "field units", "model units", "rad/π", "field's unit",
             "as in `metrics.json`", "see below"}
#: endings reserved for their unit: a name ending so must have that unit
RESERVED = {"_s": {"s", "pair-s"}, "_m": {"m"}, "_mps": {"m/s"}, "_mps2": {"m/s²"},
            "_mps3": {"m/s³"}, "_mbps": {"Mb/s"}, "_mb": {"Mb"}}


def unit_rows(text: str | None = None) -> list[tuple[str, list[str], list[str]]]:
    """(section, names, units) of every table row of the dictionary (units: the unit
    cell split at ", ": one per name, or one for all names)."""
    text = DICTIONARY.read_text(encoding="utf-8") if text is None else text
    rows, section = [], None
    for line in text.splitlines():
        if line.startswith("#"):
            section = line.strip("# ") if line.startswith("### ") else None
        elif section is not None and line.startswith("| `"):
            cells = line.split("|")
            names = re.findall(r"`([^`]+)`", cells[1])
            for i, c in enumerate(names):
                if c.startswith(".") and i:
                    names[i] = names[0].rsplit(".", 1)[0] + c
            units = cells[2].strip().split(", ")
            rows.append((section, names, units))
    return rows


def unit_problems(text: str | None = None) -> list[str]:
    """``section: name: problem`` for every entry whose name does not carry its unit:
    a unit outside the table (``ms``, ``bit/s``), a name without its unit's suffix
    (``t_ls`` in s), or a unit suffix on a name of another unit (``x_m`` in s)."""
    problems = []
    for section, names, units in unit_rows(text):
        for i, name in enumerate(names):
            unit = units[i] if len(units) == len(names) else units[0]
            if len(units) not in (1, len(names)) or name.endswith(("*", "}")):
                continue  # a composite value (a list of numbers), or any name
            # the unit may sit on a parent: time_to_restore_s.mean
            parts = name.replace("[]", "").split(".")
            if unit not in UNIT_SUFFIX and unit not in NO_SUFFIX:
                problems.append(f"{section}: {name}: unit {unit!r} is not in the unit table")
            elif unit in UNIT_SUFFIX and not any(
                    q.endswith(UNIT_SUFFIX[unit]) or (unit == "steps" and q.startswith("n_"))
                    for q in parts):
                problems.append(f"{section}: {name}: in {unit} but does not end in "
                                f"{UNIT_SUFFIX[unit]}")
            else:
                # the longest reserved ending decides: ``_mps2`` before ``_s``
                end = max((e for e in RESERVED if parts[-1].endswith(e)), key=len, default=None)
                if end is not None and unit not in RESERVED[end] and unit in NO_SUFFIX - {""}:
                    problems.append(f"{section}: {name}: ends in {end} but its unit is {unit!r}")
    return problems


def key_paths(obj: Any, prefix: str = "") -> Iterator[str]:
    """Dotted key paths of the leaves of a JSON value (``[]`` for list-of-object elements)."""
    if isinstance(obj, dict):
        if not obj and prefix:
            yield prefix
        for k, v in obj.items():
            yield from key_paths(v, f"{prefix}.{k}" if prefix else str(k))
    elif isinstance(obj, list) and obj and all(isinstance(v, dict) for v in obj):
        for v in obj:
            yield from key_paths(v, prefix + "[]")
    else:
        yield prefix


def columns(path: Path) -> set[str]:
    """Column names (CSV) or key paths (JSON, JSON Lines) written in ``path``."""
    if path.suffix == ".csv":
        with path.open(encoding="utf-8", newline="") as fh:
            return set(next(csv.reader(fh), []))
    if path.suffix == ".json":
        return set(key_paths(json.loads(path.read_text(encoding="utf-8"))))
    return {k for line in path.read_text(encoding="utf-8").splitlines() if line.strip()
            for k in key_paths(json.loads(line))}


def _glob(pattern: str) -> re.Pattern[str]:
    """``*`` is any text; everything else literal (``[Mb/s]``, ``[]`` are names, not sets)."""
    return re.compile(".*".join(re.escape(part) for part in pattern.split("*")) + r"\Z")


def _expand(patterns: set[str], doc: dict[str, set[str]], depth: int = 0) -> set[str]:
    """``prefix{section}`` stands for ``prefix`` + each name documented in ``section``
    (``metric.{metrics.json}``: every metric of a simulation, prefixed)."""
    out: set[str] = set()
    for p in patterns:
        m = re.fullmatch(r"(.*)\{([^}]+)\}(.*)", p)
        if m and depth < 3:
            sub = _expand(doc.get(m[2], set()), doc, depth + 1)
            out |= {m[1] + s + m[3] for s in sub}
        else:
            out.add(p)
    return out


def _match(name: str, patterns: set[str]) -> bool:
    return any(_glob(p).match(name) for p in patterns)


def undocumented(out_dir: Path) -> list[str]:
    """``file: column`` for every written column or key not in the data dictionary (and
    ``file: (no section)`` for a file with no section)."""
    doc = documented()
    problems = []
    for f in sorted(out_dir.rglob("*")):
        if f.suffix not in TABLE_FILES or not f.is_file():
            continue
        rel = f.relative_to(out_dir).as_posix()
        sections = [pats for name, pats in doc.items()
                    if _glob(name).match(f.name) or _glob(name).match(rel)
                    or _glob("*/" + name).match(rel)]
        if not sections:
            problems.append(f"{rel}: (no section in docs/outputs.md)")
            continue
        pats = _expand(set().union(*sections), doc)
        problems += [f"{rel}: {c}" for c in sorted(columns(f)) if not _match(c, pats)]
    return problems
