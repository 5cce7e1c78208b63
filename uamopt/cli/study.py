"""`uamopt study FILE --out DIR`: run or resume a sweep; the CLI's thin layer over
:mod:`uamopt.study.sweep`.

``python -m uamopt.cli study FILE --out DIR`` runs the same command (the tests use it
to kill a study from outside).
"""

from __future__ import annotations

from pathlib import Path

from uamopt.cli.common import EXIT_FAILED, EXIT_OK


def run_study(file: Path, out: Path, workers: int | None = None, scheduler: str | None = None,
              dask_local: bool = False, progress: bool = True, *,
              connect_timeout_s: float = 10.0) -> int:
    """Run (or resume) the study in ``file`` into the folder ``out``; return the exit code.

    0: every case has a record (a solver that failed to solve is a result, not an error);
    1: some cases crashed (recorded as status 'crashed'; the next run retries them).
    Bad input raises :class:`InputError` (the CLI prints it on one line, exit 2) before
    anything is written.

    ``workers``: local processes (default: CPU count); with ``dask_local`` the workers
    of a Dask ``LocalCluster``. ``scheduler``: a Dask scheduler address, waited for at
    most ``connect_timeout_s`` seconds.
    """
    from uamopt.study.spec import load_study
    from uamopt.study.sweep import run

    study = load_study(file)
    res = run(study, Path(out), workers=workers, scheduler=scheduler, dask_local=dask_local,
              progress=progress, connect_timeout_s=connect_timeout_s)
    print(f"study {study.spec.name!r}: {res.n_cases} cases, {res.n_skipped} already done, "
          f"{res.n_run} run, {res.n_crashed} crashed -> {res.results_csv}")
    return EXIT_FAILED if res.n_crashed else EXIT_OK
