"""``uamopt switching``'s files (:mod:`uamopt.study.switching`), each written atomically:

* ``decisions.csv``: one row per decision state (:data:`uamopt.study.switching.COLUMNS`);
* ``summary.json``: means over the states, how often the MILP's choice beat Alg. 3, and
  the command's inputs.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

from uamopt.io import atomic_write_csv, atomic_write_json
from uamopt.study.switching import COLUMNS, summarise

__all__ = ["write_switching"]


def _cell(v: Any) -> Any:
    return "" if v is None or (isinstance(v, float) and math.isnan(v)) else v


def write_switching(out: Path, rows: list[dict[str, Any]], inputs: dict[str, Any]) -> list[Path]:
    """Write ``decisions.csv`` and ``summary.json`` into ``out`` (created); returns the paths."""
    out.mkdir(parents=True, exist_ok=True)
    return [
        atomic_write_csv(out / "decisions.csv", COLUMNS,
                         ([_cell(r.get(c)) for c in COLUMNS] for r in rows)),
        atomic_write_json(out / "summary.json", {**inputs, "summary": summarise(rows)}),
    ]
