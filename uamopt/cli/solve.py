"""``uamopt solve`` and ``uamopt compare``: one instance, one or several solvers.

Both load the instance (:func:`uamopt.scenario.load`), build its model once
(:func:`uamopt.formulations.build`) and judge every result by the model's own
``evaluate``, once (:func:`uamopt.backends.solve`).

Exit status: 0 every solve succeeded (status optimal or feasible); 1 a solver ran
but did not succeed (infeasible, iteration limit, ...: the status is reported, not a
crash); bad input (unknown solver, bad profile, bad file) raises
:class:`~uamopt.errors.InputError`, which the app reports as one line, exit 2.

``--solver`` takes a backend name (its defaults), a profile name from ``solvers/`` or
a path to a profile ``.toml`` (:func:`uamopt.backends.profiles.resolve`). Without it the
family's default is used (``DEFAULT_BACKEND`` of its formulation module).
"""

from __future__ import annotations

import json
import statistics
from pathlib import Path
from typing import Any

import numpy as np

from uamopt import backends, formulations
from uamopt import scenario as scenario_mod
from uamopt.backends import profiles
from uamopt.cli.common import EXIT_FAILED, EXIT_OK
from uamopt.errors import InputError
from uamopt.io import stdout_to_stderr
from uamopt.progress import progress_bar
from uamopt.result import FEAS_TOL, Result


def _jsonable(v: Any) -> Any:
    if isinstance(v, (bool, int, float, str)) or v is None:
        return v
    if isinstance(v, np.generic):
        return v.item()
    if isinstance(v, np.ndarray) and v.size <= 64:
        return v.tolist()
    if isinstance(v, (list, tuple)) and len(v) <= 64:
        return [_jsonable(e) for e in v]
    return None  # large arrays (histories, multipliers) stay out of the summary


def _row(problem: str, family: str, label: str, res: Result, model: Any) -> dict[str, Any]:
    d = res.to_dict()
    row: dict[str, Any] = {"problem": problem, "family": family, "solver": label, **d}
    report = model.report(res.x) if hasattr(model, "report") else {}
    row["capacity_mbps"] = report.get("capacity_mbps")
    extras = {k: _jsonable(v) for k, v in {**res.extras, **report}.items()}
    row["extras"] = {k: v for k, v in extras.items() if v is not None}
    return row


def _load(file: str | Path) -> tuple[Any, Any]:
    sc = scenario_mod.load(file)
    return sc, formulations.build(sc, source=str(file))


def run(model: Any, spec: str) -> tuple[str, Result]:
    """Solve ``model`` with a ``--solver`` spec; (label, finalized result)."""
    backend, settings, label = profiles.resolve(spec, model.family)
    return label, backends.solve(model, backend, settings)


def _fmt(v: Any) -> str:
    if v is None:
        return "-"
    if isinstance(v, float):
        return f"{v:.6g}"
    return str(v)


def solve_one(file: str | Path, solver: str | None = None, json_out: bool = False) -> int:
    """``uamopt solve FILE [--solver NAME|PROFILE.toml] [--json]``; returns the exit code."""
    with stdout_to_stderr():  # solver logs (IPOPT print_level, ...) never mix with ours
        sc, model = _load(file)
        label, res = run(model, solver or formulations.default_backend(sc.family))
    row = _row(sc.name, sc.family, label, res, model)
    if json_out:
        print(json.dumps(row, indent=2))
    else:
        print(f"problem        {row['problem']} ({row['family']}, {file})")
        print(f"solver         {label} (backend {row['backend']})")
        print(f"status         {row['status']}: {row['message']}")
        for k in ("fun", "max_violation", "solve_time_s", "nit", "capacity_mbps"):
            print(f"{k:<14} {_fmt(row[k])}")
        x = np.asarray(res.x, dtype=float)
        shown = np.array2string(x[:8], precision=6, separator=", ")
        print(f"x              {shown}{' ...' if x.size > 8 else ''} ({x.size} values)")
    return EXIT_OK if res.success else EXIT_FAILED


def compare_many(file: str | Path, solvers: list[str], repeat: int = 1,
                 json_out: bool = False, progress: bool = False) -> int:
    """``uamopt compare FILE --solvers a,b [--repeat K] [--json]``; returns the exit code.

    One row per solver on the same model: status, fun, max_violation (the model's own
    evaluate), capacity_mbps where it applies, median solve time over ``repeat`` runs,
    and ``gap_to_best = fun - min fun`` over rows feasible within 1e-6 (None otherwise).
    """
    if repeat < 1:
        raise InputError(f"must be >= 1, got {repeat}", field="--repeat")
    specs = [s.strip() for s in solvers if s.strip()]
    if not specs:
        raise InputError("no solver given", field="--solvers")
    sc, model = _load(file)
    resolved = [profiles.resolve(s, model.family) for s in specs]  # all errors first
    rows = []
    with progress_bar(f"compare on {sc.name}", len(resolved) * repeat,
                      enabled=progress) as bar:
        for backend, settings, label in resolved:
            times, res = [], None
            for _ in range(repeat):
                bar.update(description=f"compare on {sc.name}: {label}")
                with stdout_to_stderr():  # solver logs never mix with the table / JSON
                    res = backends.solve(model, backend, settings)
                times.append(res.solve_time_s)
                bar.advance()
            assert res is not None
            row = _row(sc.name, sc.family, label, res, model)
            row["solve_time_s"] = statistics.median(times)
            row["repeat"] = repeat
            rows.append(row)
    feasible = [r["max_violation"] <= FEAS_TOL and np.isfinite(r["fun"]) for r in rows]
    best = min((r["fun"] for r, ok in zip(rows, feasible, strict=True) if ok), default=None)
    for r, ok in zip(rows, feasible, strict=True):
        r["gap_to_best"] = r["fun"] - best if ok else None
    if json_out:
        print(json.dumps(rows, indent=2))
    else:
        from rich.console import Console
        from rich.table import Table

        t = Table(title=f"{sc.name} ({sc.family}): median of {repeat} run(s)")
        for col in ("solver", "status", "fun", "max_violation", "gap_to_best",
                    "capacity_mbps", "solve_time_s", "nit"):
            t.add_column(col, justify="left" if col in ("solver", "status") else "right")
        for r in rows:
            t.add_row(r["solver"], r["status"], *(_fmt(r[k]) for k in (
                "fun", "max_violation", "gap_to_best", "capacity_mbps", "solve_time_s", "nit")))
        Console(width=140).print(t)
    return EXIT_OK if all(r["success"] for r in rows) else EXIT_FAILED
