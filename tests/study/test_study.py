"""Sweeps (`uamopt study`): resume after SIGKILL, Dask equals local, bad input refused.

Cases use the built-in ``channel`` kind on a small instance (64 RIS elements, 5 s) so
the file runs in well under a minute and depends on no solver backend; a solve-kind
test runs on whatever P4 instance and backends exist, and skips otherwise.
"""

from __future__ import annotations

import csv
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

from uamopt.cli.study import run_study
from uamopt.errors import InputError
from uamopt.study import TIMING_COLUMNS, expand, load_study, run

ROOT = Path(__file__).resolve().parents[2]

INSTANCE = """\
schema = "uamopt.problem/1"
name = "tiny"
[ris]
n_elements = 64
[time]
duration_s = 5.0
"""

STUDY = """\
schema = "uamopt.study/1"
name = "{name}"
kind = "channel"
instances = ["tiny.toml"]
seeds = {seeds}

[grid]
"ris.resolution_xi" = {xi}
"ris.phase_scheme" = ["discrete", "optimal-discrete"]
"""


def write_study(folder: Path, name: str = "tiny-sweep", seeds: str = "[0, 1]",
                xi: str = "[1.0, 0.5, 0.25]", extra: str = "") -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "tiny.toml").write_text(INSTANCE)
    f = folder / f"{name}.toml"
    f.write_text(STUDY.format(name=name, seeds=seeds, xi=xi) + extra)
    return f


def table(path: Path) -> list[dict[str, str]]:
    """The deterministic part of a results table (timings dropped), in row order."""
    with open(path, newline="") as fh:
        return [{k: v for k, v in row.items() if k not in TIMING_COLUMNS}
                for row in csv.DictReader(fh)]


def snapshot(folder: Path) -> dict[str, tuple[int, bytes]]:
    return {str(p.relative_to(folder)): (p.stat().st_mtime_ns, p.read_bytes())
            for p in sorted(folder.rglob("*")) if p.is_file()}


@pytest.fixture(scope="module")
def reference(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    """The study run uninterrupted, in this process: (study file, results.csv)."""
    d = tmp_path_factory.mktemp("ref")
    f = write_study(d / "spec")
    res = run(load_study(f), d / "out", workers=1, progress=False)
    assert res.n_cases == 12 and res.n_run == 12 and res.n_crashed == 0
    return f, res.results_csv


# ------------------------------------------------------------------------ basics
def test_cases_and_ids_are_stable_and_distinct(reference: tuple[Path, Path]) -> None:
    f, _ = reference
    a, b = expand(load_study(f)), expand(load_study(f))
    assert [c.case_id for c in a] == [c.case_id for c in b]
    assert len({c.case_id for c in a}) == len(a) == 3 * 2 * 2  # xi x scheme x seeds
    rows = table(reference[1])
    assert {r["ris.resolution_xi"] for r in rows} == {"1.0", "0.5", "0.25"}
    assert all(r["status"] == "ok" and r["metric.mean_rate_mbps"] for r in rows)
    # the seed moves the aircraft (generator jitter), so it changes the result
    by_seed = {r["seed"]: r["metric.mean_rate_mbps"] for r in rows
               if r["ris.resolution_xi"] == "1.0" and r["ris.phase_scheme"] == "discrete"}
    assert by_seed["0"] != by_seed["1"]


def test_every_study_file_loads() -> None:
    files = sorted((ROOT / "problems" / "studies").glob("*.toml"))
    assert files
    for f in files:
        try:
            load_study(f)
        except InputError as exc:
            # p4-resolutions needs the P4 instances and backends being written in parallel
            if "no such instance file" in str(exc) or "unknown backend" in str(exc):
                pytest.skip(f"{f.name}: waits for other parts of the tree: {exc}")
            raise


# ---------------------------------------------------------------- kill and resume
SLOW_CASES = """
import functools, time
import uamopt.study.kinds as kinds
import uamopt.study.sweep as sweep
_run = kinds.run_case
@functools.wraps(_run)  # same name: pickled by reference, found again in the workers
def run_case(case):
    time.sleep(0.8)
    return _run(case)
kinds.run_case = sweep.run_case = run_case
"""


def test_killed_study_resumes_without_recomputing(tmp_path: Path,
                                                  reference: tuple[Path, Path]) -> None:
    f = write_study(tmp_path / "spec")
    out = tmp_path / "out"
    cmd = [sys.executable, "-m", "uamopt.cli", "study", str(f), "--out", str(out),
           "--workers", "2", "--no-progress"]
    # Slow cases so that the kill lands mid-run: a sitecustomize (run by the command and by
    # every spawned worker) wraps the case runner with a sleep; the library has no hook.
    hook = tmp_path / "hook"
    hook.mkdir()
    (hook / "sitecustomize.py").write_text(SLOW_CASES)
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(
        [str(hook), *filter(None, [os.environ.get("PYTHONPATH")])])}
    proc = subprocess.Popen(cmd, env=env, start_new_session=True,
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    cases = out / "cases"
    deadline = time.monotonic() + 60
    try:
        while len(list(cases.glob("*.json"))) < 3:
            assert proc.poll() is None, proc.stderr.read().decode() if proc.stderr else ""
            assert time.monotonic() < deadline, "no case finished within 60 s"
            time.sleep(0.05)
        proc.send_signal(signal.SIGKILL)
        proc.wait(10)
    finally:
        try:  # the pool's workers too: same session
            os.killpg(proc.pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
    assert proc.returncode == -signal.SIGKILL
    before = {p.name: (p.stat().st_mtime_ns, p.read_bytes()) for p in cases.glob("*.json")}
    assert 3 <= len(before) < 12, "the kill did not land mid-run"
    assert not (out / "results.csv").exists()

    res = run(load_study(f), out, workers=2, progress=False)
    assert (res.n_skipped, res.n_run, res.n_cases) == (len(before), 12 - len(before), 12)
    after = {p.name: (p.stat().st_mtime_ns, p.read_bytes()) for p in cases.glob("*.json")}
    assert {k: after[k] for k in before} == before  # finished cases untouched: none recomputed
    assert len(after) == 12  # and none lost
    assert table(res.results_csv) == table(reference[1])

    again = run(load_study(f), out, workers=2, progress=False)
    assert (again.n_skipped, again.n_run) == (12, 0)
    assert table(again.results_csv) == table(reference[1])


# ------------------------------------------------------------------------- Dask
def test_local_cluster_equals_local(tmp_path: Path, reference: tuple[Path, Path]) -> None:
    f = write_study(tmp_path / "spec")
    res = run(load_study(f), tmp_path / "out", workers=2, dask_local=True, progress=False)
    assert res.n_run == 12 and res.n_crashed == 0
    assert table(res.results_csv) == table(reference[1])


def test_scheduler_address_equals_local(tmp_path: Path, reference: tuple[Path, Path]) -> None:
    distributed = pytest.importorskip("distributed")
    f = write_study(tmp_path / "spec")
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=None) as cluster:
        code = run_study(f, tmp_path / "out", scheduler=cluster.scheduler_address,
                         progress=False)
    assert code == 0
    assert table(tmp_path / "out" / "results.csv") == table(reference[1])


# -------------------------------------------------------------------- bad input
def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]  # closed on exit: nobody listens there


@pytest.mark.parametrize("existing", [False, True], ids=["no-dir", "empty-dir"])
def test_unreachable_scheduler_is_one_line_and_writes_nothing(tmp_path: Path, existing: bool) -> None:
    f = write_study(tmp_path / "spec")
    out = tmp_path / "out"
    if existing:
        out.mkdir()
    t0 = time.monotonic()
    with pytest.raises(InputError) as info:
        run_study(f, out, scheduler=f"tcp://127.0.0.1:{_free_port()}", progress=False,
                  connect_timeout_s=1.0)
    assert time.monotonic() - t0 < 20
    msg = str(info.value)
    assert "\n" not in msg and msg.startswith("--scheduler: cannot reach the Dask scheduler")
    assert (out.exists() and not any(out.iterdir())) if existing else not out.exists()


def test_malformed_scheduler_address(tmp_path: Path) -> None:
    f = write_study(tmp_path / "spec")
    with pytest.raises(InputError, match="scheduler address"):
        run_study(f, tmp_path / "out", scheduler="no port here", progress=False)
    assert not (tmp_path / "out").exists()


def test_results_folder_of_a_different_study_is_refused(tmp_path: Path) -> None:
    a = write_study(tmp_path / "a", name="a")
    out = tmp_path / "out"
    run(load_study(a), out, workers=1, progress=False)
    before = snapshot(out)
    b = write_study(tmp_path / "b", name="b", xi="[1.0, 0.5]")
    with pytest.raises(InputError) as info:
        run(load_study(b), out, workers=1, progress=False)
    msg = str(info.value)
    assert msg.startswith(f"{out}: --out: holds the results of a different study ('a'")
    assert "refusing to overwrite" in msg and "\n" not in msg
    # an edited instance file is a different study too
    (tmp_path / "a" / "tiny.toml").write_text(INSTANCE.replace("5.0", "4.0"))
    with pytest.raises(InputError, match="different study"):
        run(load_study(a), out, workers=1, progress=False)
    assert snapshot(out) == before


def test_foreign_non_empty_folder_is_refused(tmp_path: Path) -> None:
    f = write_study(tmp_path / "spec")
    out = tmp_path / "out"
    out.mkdir()
    (out / "thesis.tex").write_text("precious")
    with pytest.raises(InputError, match="not a study results folder"):
        run(load_study(f), out, workers=1, progress=False)
    assert [p.name for p in out.iterdir()] == ["thesis.tex"]


BAD = [
    # (id, study-file edit: (old, new) or appended text, expected field, expected words)
    ("unknown-backend", ('kind = "channel"', 'kind = "solve"\nbackends = ["nope"]'),
     "backends.0", "unknown backend 'nope'; known:"),
    ("empty-grid", ('"ris.resolution_xi" = [1.0, 0.5, 0.25]', '"ris.resolution_xi" = []'),
     "grid.ris.resolution_xi", "empty list"),
    ("unknown-field", ('"ris.phase_scheme"', '"ris.colour"'),
     "grid.ris.colour", "not a scenario field"),
    ("unknown-section", ('"ris.phase_scheme"', '"radar.range_m"'),
     "grid.radar.range_m", "not a scenario field"),
    ("section-not-field", ('"ris.phase_scheme" = ["discrete", "optimal-discrete"]', '"ris" = [1]'),
     "grid.ris", "is a section"),
    ("invalid-value", ('[1.0, 0.5, 0.25]', '[1.0, 5.0]'),
     "grid.ris.resolution_xi", "invalid instance"),
    ("not-a-list", ('[1.0, 0.5, 0.25]', '1.0'), "grid.ris.resolution_xi", "expected a list"),
    ("unknown-key", "colour = ['red']\n", "grid.colour", "not a scenario field"),
    ("unknown-top-key", ('kind = "channel"', 'kind = "channel"\ncolour = "red"'),
     "colour", "unknown key"),
    ("unknown-kind", ('kind = "channel"', 'kind = "dance"'), "kind", "solve"),
    ("backends-for-channel", ('kind = "channel"', 'kind = "channel"\nbackends = ["pso"]'),
     "backends", "only for kind = 'solve'"),
    ("duplicate-seed", ("seeds = [0, 1]", "seeds = [1, 1]"), "seeds", "listed twice"),
    ("missing-instance", ('["tiny.toml"]', '["nope.toml"]'), "instances.0", "no such instance"),
    ("no-instances", ('["tiny.toml"]', '[]'), "instances", "at least 1"),
    ("wrong-schema", ('uamopt.study/1', 'uamopt.study/9'), "schema", "expected schema"),
]


@pytest.mark.parametrize("name,edit,field,words", BAD, ids=[b[0] for b in BAD])
def test_bad_study_file_is_one_clear_line(tmp_path: Path, name: str, edit: tuple[str, str] | str,
                                          field: str, words: str) -> None:
    f = write_study(tmp_path)
    text = f.read_text()
    if isinstance(edit, tuple):
        assert edit[0] in text
        text = text.replace(edit[0], edit[1], 1)
    else:
        text += edit
    f.write_text(text)
    out = tmp_path / "out"
    with pytest.raises(InputError) as info:
        run_study(f, out, workers=1, progress=False)
    msg = str(info.value)
    assert "\n" not in msg
    assert msg.startswith(f"{f}: {field}: "), msg
    assert words in msg, msg
    assert not out.exists()


def test_command_prints_one_line_and_exits_2(tmp_path: Path) -> None:
    f = write_study(tmp_path, xi="[]")
    proc = subprocess.run([sys.executable, "-m", "uamopt.cli", "study", str(f), "--out",
                           str(tmp_path / "out")], capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2
    assert proc.stderr.strip() == f"uamopt: error: {f}: grid.ris.resolution_xi: " \
                                  "empty list of values (a grid axis needs at least one)"
    assert not (tmp_path / "out").exists()


# ------------------------------------------------------------- solve, simulate
def test_solve_kind_on_p4_local_equals_local_cluster(tmp_path: Path) -> None:
    """Real solves on the tree's P4 instances (PSO is seeded: equal tables too); skips
    until a P4 instance and P4 backends exist."""
    from uamopt import backends

    instance = ROOT / "problems" / "p4" / "airborne-pi3.toml"
    usable = [b for b in ("lattice", "pso") if b in backends.names()]
    if not instance.is_file() or not usable:
        pytest.skip("no P4 instance or P4 backend in the tree yet")
    spec = tmp_path / "s.toml"
    spec.write_text('schema = "uamopt.study/1"\nname = "p4"\nkind = "solve"\n'
                    f'instances = ["{instance}"]\nseeds = [0, 1]\n'
                    f'backends = [{", ".join(repr(b) for b in usable)}]\n'
                    '[grid]\n"ris.resolution_xi" = [1.0, 0.5]\n')
    study = load_study(spec)
    local = run(study, tmp_path / "local", workers=2, progress=False)
    rows = table(local.results_csv)
    assert len(rows) == 2 * 2 * len(usable) and local.n_crashed == 0, rows
    assert all(r["success"] == "True" and float(r["max_violation"]) <= 1e-6 for r in rows)
    dask = run(study, tmp_path / "dask", workers=2, dask_local=True, progress=False)
    assert table(dask.results_csv) == rows


def test_simulate_kind_gives_metrics(tmp_path: Path) -> None:
    (tmp_path / "sim.toml").write_text(INSTANCE.replace("5.0", "2.0")
                                       + "[aircraft.generator]\nn_per_layer = 2\n")
    spec = tmp_path / "s.toml"
    spec.write_text('schema = "uamopt.study/1"\nname = "sim"\nkind = "simulate"\n'
                    'instances = ["sim.toml"]\nseeds = [0]\n')
    res = run(load_study(spec), tmp_path / "out", workers=1, progress=False)
    (row,) = table(res.results_csv)
    assert row["status"] == "ok", row
    assert float(row["metric.mean_rate_mbps"]) > 0 and row["metric.n_conflicts"] != ""
