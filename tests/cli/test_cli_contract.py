"""The error contract on the commands that write (docs/limits.md): --out checked before
any work, no empty folder after a failed run, --json that stays JSON, results that are
the same bytes run to run, studies that survive what a user does to their folder."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from conftest import folder_lock_held
from test_fuzz_inputs import assert_refused, run_cli

ROOT = Path(__file__).resolve().parents[2]
S = 'schema = "uamopt.problem/1"\n'
SHORT = S + "[time]\nduration_s = 1.0\n"


def _bad_outs(tmp_path: Path) -> dict[str, Path]:
    f = tmp_path / "file"
    f.write_text("keep")
    link = tmp_path / "dangling"
    link.symlink_to(tmp_path / "missing")
    return {"under-a-file": f / "out", "dangling-symlink": link,
            "long-name": tmp_path / ("x" * 300), "unwritable": Path("/proc/uamopt-out")}


@pytest.mark.parametrize("command", [
    ["channel"], ["simulate", "--no-progress"], ["delay-bounds", "--quick"],
    ["slots", "--quick", "--backends", "lattice"], ["reproduce", "--quick", "--no-progress"],
    ["study", str(ROOT / "problems/studies/p4-resolutions.toml"), "--no-progress"],
])
def test_out_is_checked_before_any_work(tmp_path: Path, command: list[str]) -> None:
    for case, out in _bad_outs(tmp_path).items():
        t0 = time.perf_counter()
        code, _, err = run_cli(*command, "--out", str(out))
        assert_refused(code, err, f"{command[0]} --out {case}")
        assert "--out" in err, err
        assert time.perf_counter() - t0 < 30, f"{command[0]} --out {case}: ran before refusing"
        assert (tmp_path / "file").read_text() == "keep"


def test_simulation_error_leaves_no_output(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    import uamopt.sim as sim_pkg
    from uamopt.sim import SimulationError

    def boom(self, *a, **k):  # noqa: ANN001, ANN002, ANN003
        raise SimulationError("the state became NaN at step 3", field="state")

    monkeypatch.setattr(sim_pkg.Simulator, "run", boom)
    f = tmp_path / "s.toml"
    f.write_text(SHORT)
    out = tmp_path / "out"
    code, _, err = run_cli("simulate", str(f), "--out", str(out), "--no-progress")
    assert_refused(code, err, "simulate with a SimulationError")
    assert not out.exists()


def test_json_stays_json_when_the_solver_prints(tmp_path: Path) -> None:
    prof = tmp_path / "loud.toml"
    prof.write_text('schema = "uamopt.solver/1"\nbackend = "ipopt"\n[settings]\nprint_level = 5\n')
    res = subprocess.run([sys.executable, "-m", "uamopt", "solve",
                          str(ROOT / "problems/p1/airborne-pi3.toml"), "--solver", str(prof),
                          "--json"], capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stderr[-2000:]
    row = json.loads(res.stdout)
    assert row["status"] in ("optimal", "locally_optimal", "feasible")
    assert "Ipopt" in res.stderr  # the log went to stderr, not away


def test_metrics_are_the_same_bytes_run_to_run(tmp_path: Path) -> None:
    f = tmp_path / "s.toml"
    f.write_text(SHORT)
    outs = [tmp_path / "a", tmp_path / "b"]
    for out in outs:
        code, _, err = run_cli("simulate", str(f), "--out", str(out), "--no-progress",
                               "--planner", "none")
        assert code == 0, err
    a, b = ((o / "metrics.json").read_bytes() for o in outs)
    assert a.replace(b"/a/", b"/b/") == b, "metrics.json differs between two identical runs"
    timings = json.loads((outs[0] / "timings.json").read_text())
    assert timings["run"]["wall_time_s"] > 0
    assert "wall_time_s" not in a.decode()


# ------------------------------------------------------------------------ studies
CHANNEL_STUDY = ('schema = "uamopt.study/1"\nname = "tiny"\nkind = "channel"\n'
                 f'instances = ["{ROOT / "problems/scenario/paper.toml"}"]\nseeds = [0, 1]\n'
                 '[grid]\n"ris.resolution_xi" = [1.0, 0.5]\n')


def _study(tmp_path: Path) -> Path:
    f = tmp_path / "study.toml"
    f.write_text(CHANNEL_STUDY)
    return f


def test_study_survives_a_case_record_that_is_not_an_object(tmp_path: Path) -> None:
    f, out = _study(tmp_path), tmp_path / "out"
    assert run_cli("study", str(f), "--out", str(out), "--no-progress", "--workers", "1")[0] == 0
    victim = sorted((out / "cases").glob("*.json"))[0]
    victim.write_text("[1, 2, 3]\n")
    code, stdout, err = run_cli("study", str(f), "--out", str(out), "--no-progress",
                                "--workers", "1")
    assert code == 0, err
    assert "1 run" in stdout  # the bad record is recomputed, the others kept
    assert json.loads(victim.read_text())["case_id"] == victim.stem


def test_study_ignores_a_leftover_temp_file(tmp_path: Path) -> None:
    f, out = _study(tmp_path), tmp_path / "out"
    out.mkdir()
    (out / ".study.json.k2j3h4.json").write_text("{")  # what an older kill left behind
    code, _, err = run_cli("study", str(f), "--out", str(out), "--no-progress", "--workers", "1")
    assert code == 0, err


def test_two_studies_into_one_folder(tmp_path: Path) -> None:
    f, out = _study(tmp_path), tmp_path / "out"
    with folder_lock_held(out):
        code_, _, err = run_cli("study", str(f), "--out", str(out), "--no-progress")
        assert_refused(code_, err, "a second study into a locked folder")
        assert "another uamopt run" in err


def test_workers_exit_when_the_coordinator_dies(tmp_path: Path) -> None:
    long = tmp_path / "long.toml"  # cases of many seconds each: the kill lands mid-case
    long.write_text(S + "[time]\nduration_s = 600.0\n")
    f, out = tmp_path / "sim.toml", tmp_path / "out"
    f.write_text('schema = "uamopt.study/1"\nname = "long"\nkind = "simulate"\n'
                 f'instances = ["{long}"]\nseeds = [0, 1, 2, 3]\n')
    proc = subprocess.Popen([sys.executable, "-m", "uamopt", "study", str(f), "--out", str(out),
                             "--workers", "2", "--no-progress"],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        children: list[int] = []
        for _ in range(200):  # wait for the pool
            time.sleep(0.1)
            children = _children(proc.pid)
            if len(children) >= 2:
                break
        assert children, "no worker processes started"
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait()
        deadline = time.time() + 20
        while time.time() < deadline and any(_alive(c) for c in children):
            time.sleep(0.2)
        assert not any(_alive(c) for c in children), "workers outlived the coordinator"
    finally:
        for c in _children(proc.pid):
            os.kill(c, signal.SIGKILL)


def _children(pid: int) -> list[int]:
    try:
        text = Path(f"/proc/{pid}/task/{pid}/children").read_text()
    except OSError:
        return []
    return [int(c) for c in text.split()]


def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().split()[2]
    except OSError:
        return False
    return state != "Z"
