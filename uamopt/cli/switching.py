"""``uamopt switching [FILE] --out DIR [--every S] [--seed N] [--policy P] [--quick]``:
Alg. 3 and the ``assignment`` MILP on identical states (:mod:`uamopt.study.switching`),
written by :func:`uamopt.report.switching.write_switching` (``decisions.csv``,
``summary.json``).

Exit status: 0 written. Bad input (bad file, unknown policy, ``--every`` not > 0, an
``--out`` that is a file) raises :class:`~uamopt.errors.InputError` before anything is
written; the app reports it as one line, exit 2.
"""

from __future__ import annotations

import time
from pathlib import Path

from uamopt.cli.common import EXIT_OK, out_dir
from uamopt.errors import InputError

QUICK_DURATION_S = 4.0  # --quick: the first 4 s of the flight
#: with no FILE: the overcrowded scenario (the paper's never conflicts with our defaults)
DEFAULT_FILE = Path(__file__).resolve().parents[1] / "data" / "problems" / "scenario" / "overcrowded.toml"


def run_switching(file: Path | None, out: Path, every_s: float = 2.0, seed: int = 0,
                  policy: str = "gradient", quick: bool = False, progress: bool = False) -> int:
    from uamopt import scenario as scenario_mod
    from uamopt.report.switching import write_switching
    from uamopt.study import switching as sw

    out = out_dir(Path(out))
    if policy not in ("gradient", "qp"):
        raise InputError(f"unknown policy {policy!r}; known: gradient, qp", field="--policy")
    if not every_s > 0:
        raise InputError(f"must be > 0 s, got {every_s}", field="--every")
    path = Path(file) if file is not None else DEFAULT_FILE
    sc = scenario_mod.load(path)
    t0 = time.perf_counter()
    rows = sw.compare_switching(sc, seed=seed, every_s=every_s, sim_policy=policy,
                                duration_s=QUICK_DURATION_S if quick else None,
                                progress=progress)
    inputs = dict(scenario=sc.name, file=str(path), every_s=every_s, seed=seed, policy=policy,
                  quick=quick, wall_time_s=time.perf_counter() - t0)
    for p in write_switching(out, rows, inputs):
        print(p)
    return EXIT_OK
