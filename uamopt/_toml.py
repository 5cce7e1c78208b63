"""TOML in and out, once: read a file, check its schema line, turn a pydantic error into
a one-line :class:`~uamopt.errors.InputError`, and write a mapping back as TOML."""

from __future__ import annotations

import json
import math
import stat
import sys
from pathlib import Path
from typing import Any

from pydantic import ValidationError

from uamopt.errors import InputError

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib


def shown(value: Any, limit: int = 60) -> str:
    """A value as a message shows it: repr (control characters escaped), cut to ``limit``."""
    text = repr(value)
    return text if len(text) <= limit else text[: limit - 3] + "..."


MAX_FILE_BYTES = 16 * 2**20  # an input file (TOML); the largest shipped one is ~2 kB


def read_toml(path: str | Path, expected: str = "a TOML file") -> dict[str, Any]:
    """Parse a TOML file; a missing, unreadable or malformed file is an :class:`InputError`.

    Only regular files are read (a FIFO would block, ``/dev/zero`` never end), at most
    :data:`MAX_FILE_BYTES`. ``expected`` names the kind of file in the message.
    """
    p = Path(path)
    src = shown(str(p), 300)[1:-1] if not str(p).isprintable() else str(p)
    try:
        st = p.stat()
    except FileNotFoundError:
        raise InputError("no such file", file=src) from None
    except OSError as exc:  # a name over 255 bytes, a loop of symlinks, no permission
        raise InputError(f"cannot read: {exc.strerror or exc}", file=src) from None
    if stat.S_ISDIR(st.st_mode):
        raise InputError(f"is a directory, expected {expected}", file=src)
    if not stat.S_ISREG(st.st_mode):
        raise InputError(f"not a regular file, expected {expected}", file=src)
    try:
        with p.open("rb") as fh:
            raw = fh.read(MAX_FILE_BYTES + 1)
    except OSError as exc:  # e.g. no read permission
        raise InputError(f"cannot read: {exc.strerror or exc}", file=src) from None
    if len(raw) > MAX_FILE_BYTES:
        raise InputError(f"larger than the limit of {MAX_FILE_BYTES // 2**20} MiB for an input "
                         "file (docs/limits.md)", file=src)
    try:
        return tomllib.loads(raw.decode("utf-8"))
    except UnicodeDecodeError:
        raise InputError("not a text file (expected TOML)", file=src) from None
    except tomllib.TOMLDecodeError as exc:
        raise InputError(f"not valid TOML: {exc}", file=src) from None
    except RecursionError:
        raise InputError("not valid TOML here: arrays or tables nested too deeply",
                         file=src) from None


def field_path(loc: tuple[Any, ...]) -> str:
    """A pydantic error location as a dotted field path (validator frames left out)."""
    return ".".join(str(p) for p in loc if not str(p).startswith("function-"))


def require_schema(data: dict[str, Any], expected: str, source: str) -> None:
    """The file's schema line must name ``expected`` (every uamopt TOML file has one)."""
    if "schema" not in data:
        raise InputError(f"missing schema line, expected schema = \"{expected}\"",
                         file=source, field="schema")
    if data["schema"] != expected:
        raise InputError(f"unknown schema {data['schema']!r}, expected schema = \"{expected}\"",
                         file=source, field="schema")


def input_error(exc: ValidationError, source: str) -> InputError:
    """The one conversion of a pydantic error into a one-line :class:`InputError`:
    the first error's field path and message (cross-field messages carry their own path
    before the first colon), and how many more there are."""
    err = exc.errors()[0]
    path = field_path(err["loc"])
    msg = err["msg"].removeprefix("Value error, ")
    if ": " in msg and not path:
        path, msg = msg.split(": ", 1)
    elif ": " in msg and msg.split(": ", 1)[0].replace(".", "").replace("_", "").isalnum():
        head, rest = msg.split(": ", 1)
        path, msg = (f"{path}.{head}" if path else head), rest
    if err["type"] not in ("value_error", "extra_forbidden", "missing"):
        msg += f", got {shown(err.get('input'))}"
    more = len(exc.errors()) - 1
    if more:
        msg += f" (and {more} more error{'s' if more > 1 else ''})"
    if err["type"] == "extra_forbidden":
        msg = "unknown key"
    return InputError(msg, file=source, field=path or None)


def value(v: Any) -> str:
    """One TOML value: floats by their shortest exact repr (NaN/inf as TOML spells them)."""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        if math.isnan(v):
            return "nan"
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        return repr(v)  # shortest repr round-trips exactly
    if isinstance(v, int):
        return str(v)
    if isinstance(v, str):
        return json.dumps(v)
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{" + ", ".join(f"{k} = {value(e)}" for k, e in v.items()) + "}"
    raise TypeError(f"cannot write {type(v).__name__} to TOML")


def dumps(data: dict[str, Any]) -> str:
    """TOML text of a mapping (scalars, arrays, tables, arrays of tables; None: absent)."""
    lines: list[str] = []
    tables: list[tuple[str, dict[str, Any]]] = []
    aot: list[tuple[str, list[dict[str, Any]]]] = []
    for k, v in data.items():
        if v is None:
            continue
        if isinstance(v, dict):
            tables.append((k, v))
        elif isinstance(v, list) and v and all(isinstance(x, dict) for x in v):
            aot.append((k, v))
        else:
            lines.append(f"{k} = {value(v)}")

    def emit(prefix: str, tbl: dict[str, Any]) -> None:
        scal = {k: v for k, v in tbl.items() if v is not None and not isinstance(v, dict)
                and not (isinstance(v, list) and v and all(isinstance(x, dict) for x in v))}
        lines.append(f"\n[{prefix}]")
        lines.extend(f"{k} = {value(v)}" for k, v in scal.items())
        for k, v in tbl.items():
            if isinstance(v, dict):
                emit(f"{prefix}.{k}", v)
            elif isinstance(v, list) and v and all(isinstance(x, dict) for x in v):
                for row in v:
                    lines.append(f"\n[[{prefix}.{k}]]")
                    lines.extend(f"{kk} = {value(vv)}" for kk, vv in row.items()
                                 if vv is not None)

    for k, v in tables:
        emit(k, v)
    for k, rows in aot:
        for row in rows:
            lines.append(f"\n[[{k}]]")
            lines.extend(f"{kk} = {value(vv)}" for kk, vv in row.items() if vv is not None)
    return "\n".join(lines) + "\n"
