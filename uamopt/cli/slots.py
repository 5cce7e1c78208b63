"""``uamopt slots [FILE] --out DIR --backends a,b,c [--policy P] [--planner B] [--seed N]
[--quick]``: the per-slot comparison (:mod:`uamopt.study.per_slot`) written to a folder.

Writes, each atomically (temporary file + ``os.replace``):

* ``DIR/slots.csv``: one row per slot x backend (:data:`uamopt.study.per_slot.COLUMNS`);
* ``DIR/summary.csv`` and ``DIR/summary.json``: one row per kind x backend
  (:data:`uamopt.study.per_slot.SUMMARY_COLUMNS`; the JSON also records the command's
  inputs);
* ``DIR/performance_profile.png``: Dolan-More profiles of solve time, one panel per kind.

Exit status: 0 written. Bad input (unknown backend, policy or planner, bad file, an
``--out`` that is a file) raises :class:`~uamopt.errors.InputError` before anything is
written; the app reports it as one line, exit 2.
"""

from __future__ import annotations

import time
from pathlib import Path

from uamopt.cli.common import EXIT_OK, load_scenario, out_dir
from uamopt.progress import progress_bar

QUICK_DURATION_S = 5.0  # --quick: the first 5 s of the flight (10 large slots at chi dt = 0.5 s)


def run_per_slot(file: Path | None, out: Path, backends: list[str], policy: str = "gradient",
                 planner: str = "lattice", seed: int = 0, quick: bool = False,
                 progress: bool = False) -> int:
    """Fly the scenario in ``file`` (default: the paper's) with the driver ``policy`` /
    ``planner``, compare ``backends`` on every P4 slot and the gradient against the QP
    action on every small slot, and write the results folder ``out``. Returns the exit
    code; bad input raises :class:`~uamopt.errors.InputError` and writes nothing."""
    from uamopt.report.per_slot import write_per_slot
    from uamopt.study import per_slot as ps

    out = out_dir(Path(out))
    sc = load_scenario(file)
    ps.resolve_backends(backends, "p4")  # every name checked before anything runs
    t0 = time.perf_counter()
    with progress_bar("slots: every backend on every slot", enabled=progress) as bar:
        rows, instances = ps.run_per_slot_study(
            sc, backends, policy=policy, planner=planner, seed=seed,
            duration_s=QUICK_DURATION_S if quick else None, progress=bar.step)
    wall = time.perf_counter() - t0
    inputs = {"scenario": sc.name, "file": None if file is None else str(file),
              "backends": list(backends), "policy": policy, "planner": planner, "seed": seed,
              "quick": quick, "duration_s": QUICK_DURATION_S if quick else sc.time.duration_s,
              "n_p4_instances": len(instances), "wall_time_s": wall}
    for p in write_per_slot(out, rows, ps.summarize(rows), inputs):
        print(p)
    return EXIT_OK
