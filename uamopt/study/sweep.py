"""Sweeps: run a study's cases (local processes or Dask), persist them, tabulate.

Layout of a results folder ``DIR``::

    DIR/study.json          the study's identity (hash of spec + instance contents)
    DIR/cases/<id>.json     one record per finished case, written atomically
    DIR/results.csv         the tidy table, one row per case (rebuilt from cases/)

Only the coordinating process writes, each case as soon as its result arrives, so a
killed study loses at most the cases in flight; running it again skips every case
with a record and recomputes none of them. Cases whose run raised (status
``crashed``) are recorded too, and retried on the next run.

Cases come from :mod:`uamopt.study.cases`, what each computes from
:mod:`uamopt.study.kinds`.
"""

from __future__ import annotations

import json
import math
import multiprocessing
import os
import threading
import time
from collections.abc import Callable, Iterable, Iterator
from concurrent.futures import ProcessPoolExecutor, as_completed
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from uamopt.errors import InputError
from uamopt.io import atomic_write_csv, atomic_write_json, folder_lock, is_temp
from uamopt.io import check_out_dir as io_check_out_dir
from uamopt.progress import progress_bar
from uamopt.study.cases import Case, expand
from uamopt.study.kinds import CRASHED, RESULT_COLUMNS, record, run_case
from uamopt.study.spec import Study, canonical_json

RESULTS_SCHEMA = "uamopt.study-results/1"


@dataclass(frozen=True)
class Outcome:
    """What :func:`run` did. Counts are cases; paths are in the results folder."""

    n_cases: int
    n_skipped: int  # already finished before this run
    n_run: int  # computed by this run
    n_crashed: int  # in the final table
    results_csv: Path
    out: Path


# ------------------------------------------------------------------- results folder
def check_out_dir(out: Path, study: Study) -> bool:
    """Refuse a folder that is not this study's; True if it already holds this study.

    Writes nothing."""
    io_check_out_dir(out)  # a path under a file, unwritable, a dangling symlink, ...
    marker = out / "study.json"
    # a temp file of an atomic write interrupted by a kill is not content
    if not out.exists() or all(_is_temp(p) for p in out.iterdir()):
        return False
    if not marker.is_file():
        raise InputError("is not empty and holds no study.json: not a study results folder; "
                         "refusing to write into it (choose another --out)",
                         file=str(out), field="--out")
    try:
        ident = json.loads(marker.read_text(encoding="utf-8"))
        theirs, their_name = str(ident["study_id"]), str(ident.get("name", "?"))
    except (OSError, ValueError, KeyError, TypeError):
        raise InputError("study.json is unreadable; refusing to write into this folder",
                         file=str(out), field="--out") from None
    if theirs != study.study_id:
        raise InputError(
            f"holds the results of a different study ({their_name!r}, id {theirs[:12]}); this "
            f"study is {study.spec.name!r}, id {study.study_id[:12]}; refusing to overwrite "
            "(choose another --out, or delete the folder to start over)",
            file=str(out), field="--out")
    return True


def _is_temp(p: Path) -> bool:
    return p.is_file() and is_temp(p)


def _identity(study: Study, cases: list[Case]) -> dict[str, Any]:
    from uamopt._version import __version__

    return {
        "schema": RESULTS_SCHEMA, "study_id": study.study_id, "name": study.spec.name,
        "study_file": str(study.file), "spec": study.spec.model_dump(mode="json", by_alias=True),
        "instances": [{"label": i.label, "path": str(i.path), "sha256": i.sha256}
                      for i in study.instances],
        "n_cases": len(cases), "uamopt_version": __version__,
    }


def load_done(out: Path, cases: list[Case]) -> dict[str, dict[str, Any]]:
    """Records of this study's finished cases (crashed ones do not count as finished)."""
    done: dict[str, dict[str, Any]] = {}
    folder = out / "cases"
    for c in cases:
        f = folder / f"{c.case_id}.json"
        if not f.is_file():
            continue
        try:
            rec = json.loads(f.read_text(encoding="utf-8"))
        except (OSError, ValueError):
            continue  # atomic writes make this unlikely; recompute rather than trust it
        # a record that is not an object (edited, or another tool's file) is recomputed
        if isinstance(rec, dict) and rec.get("case_id") == c.case_id and \
                rec.get("status") != CRASHED:
            done[c.case_id] = rec
    return done


def table(study: Study, cases: list[Case], records: dict[str, dict[str, Any]]
          ) -> tuple[list[str], list[list[Any]]]:
    """The tidy table: header and one row per case with a record, in expansion order."""
    metric_names = sorted({m for r in records.values() for m in r.get("metrics", {})})
    header = ["case_id", "kind", "instance", *study.grid_fields, "seed", "repeat", "backend",
              *RESULT_COLUMNS, *(f"metric.{m}" for m in metric_names)]
    rows: list[list[Any]] = []
    for c in cases:
        r = records.get(c.case_id)
        if r is None:
            continue
        grid = r.get("grid", {})
        row = [c.case_id, c.kind, c.instance, *(_cell(grid.get(k)) for k in study.grid_fields),
               c.seed, c.repeat, c.backend, *(_cell(r.get(col)) for col in RESULT_COLUMNS),
               *(_cell(r.get("metrics", {}).get(m)) for m in metric_names)]
        rows.append(row)
    return header, rows


def _cell(v: Any) -> Any:
    if v is None:
        return ""
    if isinstance(v, float) and not math.isfinite(v):
        return repr(v)
    if isinstance(v, (list, tuple, dict)):
        return canonical_json(v)
    return v


# ---------------------------------------------------------------------- executors
def pool_map(fn: Callable[[Any], Any], items: list[Any], workers: int,
             done: Callable[[], None] | None = None) -> list[Any]:
    """``[fn(x) for x in items]`` in up to ``workers`` spawned processes, in order;
    ``done()`` after each result (a progress bar)."""
    def each(results: Iterable[Any]) -> list[Any]:
        out = []
        for r in results:
            out.append(r)
            if done is not None:
                done()
        return out

    if workers <= 1 or len(items) <= 1:
        return each(fn(x) for x in items)
    ctx = multiprocessing.get_context("spawn")  # no fork of a process holding threads
    with ProcessPoolExecutor(max_workers=min(workers, len(items)), mp_context=ctx,
                             initializer=exit_with_parent, initargs=(os.getpid(),)) as ex:
        return each(ex.map(fn, items))


@contextmanager
def _local(n_workers: int) -> Iterator[Callable[[list[Case]], Iterator[dict[str, Any]]]]:
    if n_workers <= 1:
        yield lambda cases: (run_case(c) for c in cases)
        return
    # spawn, not fork: the coordinator may hold threads (progress bar, Dask) at this point
    ctx = multiprocessing.get_context("spawn")
    with ProcessPoolExecutor(max_workers=n_workers, mp_context=ctx,
                             initializer=exit_with_parent, initargs=(os.getpid(),)) as pool:
        def submit(cases: list[Case]) -> Iterator[dict[str, Any]]:
            futures = {pool.submit(run_case, c): c for c in cases}
            for fut in as_completed(futures):
                yield _future_record(futures[fut], fut.result)
        yield submit


@contextmanager
def _dask(scheduler: str | None, n_workers: int | None, connect_timeout_s: float
          ) -> Iterator[Callable[[list[Case]], Iterator[dict[str, Any]]]]:
    try:
        import logging

        from distributed import Client, LocalCluster
        from distributed import as_completed as dask_as_completed
        from distributed.comm import resolve_address
    except ImportError:
        raise InputError("Dask is not installed: pip install 'uamopt[dask]'",
                         field="--scheduler" if scheduler else "--dask") from None
    cluster = None
    try:
        if scheduler is not None:
            try:  # a malformed address fails here, before a Client half-exists
                resolve_address(scheduler)
            except (ValueError, TypeError, OSError) as exc:
                raise InputError(f"bad or unresolvable scheduler address {scheduler!r} ({exc}); expected "
                                 "e.g. tcp://HOST:8786", field="--scheduler") from None
            try:
                client = Client(scheduler, timeout=connect_timeout_s, set_as_default=False)
            except Exception as exc:  # OSError / TimeoutError: nobody answers there
                raise InputError(f"cannot reach the Dask scheduler at {scheduler!r} within "
                                 f"{connect_timeout_s:g} s ({type(exc).__name__}: {exc})",
                                 field="--scheduler") from None
        else:
            cluster = LocalCluster(n_workers=n_workers or os.cpu_count() or 1,
                                   threads_per_worker=1, processes=True,
                                   dashboard_address=None, silence_logs=logging.ERROR)
            client = Client(cluster, set_as_default=False)
        with client:
            def submit(cases: list[Case]) -> Iterator[dict[str, Any]]:
                futures = {client.submit(run_case, c, pure=False): c for c in cases}
                for fut in dask_as_completed(list(futures), loop=client.loop):
                    yield _future_record(futures[fut], fut.result)
                    fut.release()
            yield submit
    finally:
        if cluster is not None:
            cluster.close()


def exit_with_parent(parent: int, poll_s: float = 1.0) -> None:
    """Pool initializer: end this worker when the coordinator (pid ``parent``, passed
    in: a worker that starts after the coordinator died must not take its new parent
    for it) is gone. After a ``kill -9`` of the coordinator nobody tells the workers;
    they would wait on the task queue for ever (a Linux-only ``PR_SET_PDEATHSIG``
    would not cover macOS)."""

    def watch() -> None:
        while os.getppid() == parent:
            time.sleep(poll_s)
        os._exit(1)

    threading.Thread(target=watch, name="uamopt-exit-with-parent", daemon=True).start()


def _future_record(case: Case, result: Callable[[], dict[str, Any]]) -> dict[str, Any]:
    """A finished future's record; an infrastructure failure (dead worker) is a crash.

    The case is the one submitted, known here: a record that names another case (or
    is not a record) is a crash too, never a file name chosen by the worker."""
    try:
        rec = result()
    except Exception as exc:
        return record(case, {"status": CRASHED, "success": False,
                              "message": f"{type(exc).__name__}: {exc}"})
    if not isinstance(rec, dict) or rec.get("case_id") != case.case_id:
        return record(case, {"status": CRASHED, "success": False,
                              "message": "the worker returned a record of another case"})
    return rec


# ---------------------------------------------------------------------------- run
def run(study: Study, out: Path, *, workers: int | None = None, scheduler: str | None = None,
        dask_local: bool = False, progress: bool = True, connect_timeout_s: float = 10.0,
        ) -> Outcome:
    """Run (or resume) ``study`` into the results folder ``out``.

    ``workers``: local processes (default: the CPU count; 1 runs in this process), or
    with ``dask_local`` the workers of a Dask ``LocalCluster`` (one thread each).
    ``scheduler``: address of a running Dask scheduler (e.g. ``tcp://host:8786``);
    excludes ``workers`` and ``dask_local``. ``connect_timeout_s``: seconds to wait for it.

    Bad input (a folder of a different study, an unreachable scheduler, ...) raises
    :class:`InputError` before anything is written.
    """
    if workers is not None and workers < 1:
        raise InputError(f"must be at least 1, got {workers}", field="--workers")
    if scheduler is not None and (workers is not None or dask_local):
        raise InputError("--scheduler uses the cluster's workers; drop --workers/--dask",
                         field="--scheduler")
    out = Path(out)
    cases = expand(study)
    existed = check_out_dir(out, study)
    done = load_done(out, cases) if existed else {}
    pending = [c for c in cases if c.case_id not in done]

    if scheduler is not None or dask_local:
        executor = _dask(scheduler, workers, connect_timeout_s)
    else:
        executor = _local(min(workers or os.cpu_count() or 1, max(len(pending), 1)))

    records = dict(done)
    n_run = 0
    with executor as submit, folder_lock(out):  # a scheduler is reached before the first write
        if not existed:  # first, so a folder with anything of ours in it is identified
            atomic_write_json(out / "study.json", _identity(study, cases))
        cases_dir = out / "cases"
        cases_dir.mkdir(parents=True, exist_ok=True)
        with progress_bar(f"study {study.spec.name}", len(cases), enabled=progress,
                          completed=len(done), transient=False) as bar:
            for rec in submit(pending) if pending else iter(()):
                # the name is the case id of this process's case list (_future_record)
                atomic_write_json(cases_dir / f"{rec['case_id']}.json", rec)
                records[rec["case_id"]] = rec
                n_run += 1
                bar.advance()
    header, rows = table(study, cases, records)
    csv_path = atomic_write_csv(out / "results.csv", header, rows)
    n_crashed = sum(1 for r in records.values() if r.get("status") == CRASHED)
    return Outcome(n_cases=len(cases), n_skipped=len(done), n_run=n_run, n_crashed=n_crashed,
                   results_csv=csv_path, out=out)
