"""Suite files (``schema = "uamopt.suite/1"``): a named list of instance files.

A suite groups instances for a benchmark run; paths are relative to the suite file.
``uamopt validate SUITE`` checks the suite and every instance it lists.
"""

from __future__ import annotations

from pathlib import Path

from pydantic import BaseModel, ConfigDict, Field, ValidationError

from uamopt._toml import input_error, read_toml, require_schema
from uamopt.errors import InputError

SCHEMA = "uamopt.suite/1"


class Suite(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True, populate_by_name=True)

    schema_: str = Field(alias="schema")
    name: str
    description: str = ""
    files: tuple[str, ...] = Field(min_length=1)


def is_suite(path: Path) -> bool:
    """True when the file's schema line names a suite (cheap peek, no validation)."""
    try:
        return read_toml(path).get("schema") == SCHEMA
    except InputError:
        return False


def load(path: str | Path, _within: tuple[Path, ...] = ()) -> list[Path]:
    """The instance files of a suite, resolved; each must exist. A listed suite expands
    into its own instances; a suite that lists itself, directly or through others, is
    an error (it would never end)."""
    p = Path(path)
    data = read_toml(p, expected="a suite file (TOML)")
    require_schema(data, SCHEMA, str(p))
    try:
        suite = Suite.model_validate(data)
    except ValidationError as exc:
        raise input_error(exc, str(p)) from None
    out = []
    for k, rel in enumerate(suite.files):
        f = (p.parent / rel).resolve()
        if not f.is_file():
            raise InputError(f"listed file {rel!r} does not exist", file=str(p),
                             field=f"files.{k}")
        if is_suite(f):
            chain = (*_within, p.resolve())
            if f in chain:
                raise InputError(f"listed suite {rel!r} lists this suite again (a cycle)",
                                 file=str(p), field=f"files.{k}")
            out.extend(load(f, chain))
            continue
        out.append(f)
    return out
