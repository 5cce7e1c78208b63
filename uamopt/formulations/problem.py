"""The family-specific ``[problem]`` table of an instance: validation shared by the
formulation modules (typed keys with defaults, known keys, horizons, per-aircraft values)."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np
from numpy.typing import NDArray
from pydantic import StrictBool, StrictStr

from uamopt.errors import InputError
from uamopt.scenario import MAX_HORIZON_STEPS, Int, Point, Real, check, shown

MAX_HORIZON = MAX_HORIZON_STEPS
FloatArray = NDArray[np.float64]
# The same number rules as every schema field (uamopt.scenario: finite, strictly typed).
_KINDS = {"float": Real, "int": Int, "bool": StrictBool, "str": StrictStr, "point": Point}


def problem_table(
    scenario: Any, spec: Mapping[str, tuple[str, Any]]
) -> dict[str, Any]:
    """Validate ``scenario.problem`` against ``spec`` = {key: (kind, default)}.

    kind is one of float, int, bool, str, point (a pair of numbers, metres). Unknown
    keys and wrong types raise InputError with ``field="problem.KEY"``. Returns the
    table with defaults filled in (points as tuples of float).
    """
    table = dict(scenario.problem)
    out: dict[str, Any] = {}
    for key in table:
        if key not in spec:
            raise InputError(
                f"unknown key (known: {', '.join(sorted(spec))})", field=f"problem.{key}"
            )
    for key, (kind, default) in spec.items():
        if key not in table:
            out[key] = default
            continue
        out[key] = check(_KINDS[kind], table[key], f"problem.{key}")
    return out


def per_aircraft(value: Any, m: int, key: str) -> FloatArray:
    """One finite value per aircraft (``m``) from a number or a list of ``m`` numbers."""
    if not isinstance(value, (list, tuple)) and not isinstance(value, (int, float)) or (
            isinstance(value, bool)):
        raise InputError(f"expected a number or a list of numbers, got {shown(value)}",
                         field=f"problem.{key}")
    arr = np.asarray(check(Real if isinstance(value, (int, float)) else list[Real], value,
                           f"problem.{key}"), dtype=float)
    if arr.ndim == 0:
        arr = np.full(m, float(arr))
    if arr.shape != (m,):
        raise InputError(f"expected a number or {m} numbers (one per aircraft), got "
                         f"{arr.size}", field=f"problem.{key}")
    if not np.all(np.isfinite(arr)):
        raise InputError("values must be finite", field=f"problem.{key}")
    return arr


def check_horizon(value: Any, key: str = "horizon_steps") -> int:
    """Validate a horizon length [steps] from a problem table."""
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
        raise InputError(f"expected an integer number of steps, got {value!r}",
                         field=f"problem.{key}")
    if not 1 <= int(value) <= MAX_HORIZON:
        raise InputError(f"must be between 1 and {MAX_HORIZON}, got {value}",
                         field=f"problem.{key}")
    return int(value)


def check_keys(table: dict[str, Any], allowed: dict[str, str]) -> None:
    """InputError for the first key of ``table`` that ``allowed`` does not list."""
    for key in table:
        if key not in allowed:
            raise InputError(f"unknown key; known: {', '.join(sorted(allowed))}",
                             field=f"problem.{key}")
