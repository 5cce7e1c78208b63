"""The command line: help, and bad input on every command that writes files."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

HEAD = 'schema = "uamopt.problem/1"\n'


def _run(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "uamopt.cli", *args], capture_output=True,
                          text=True, timeout=300)


def test_help_lists_every_command() -> None:
    res = _run("--help")
    assert res.returncode == 0
    for cmd in ("validate", "schema", "channel", "delay-bounds", "simulate", "solve",
                "compare", "slots", "study", "reproduce"):
        assert cmd in res.stdout


@pytest.mark.parametrize("command", ["simulate", "channel", "delay-bounds", "slots"])
def test_bad_scenario_writes_nothing(tmp_path: Path, command: str) -> None:
    bad = tmp_path / "bad.toml"
    bad.write_text(HEAD + "[aircraft]\nlist = [{x_m = 100.0, layer = 1}, {x_m = 130.0, layer = 1},"
                   " {x_m = 500.0, layer = 2}]\n" if command in ("simulate", "slots")
                   else HEAD + "[netcalc]\nttl_rts_s = 0.0\n")
    out = tmp_path / "out"
    res = _run(command, str(bad), "--out", str(out))
    assert res.returncode == 2, res.stderr
    assert res.stderr.count("\n") == 1 and "Traceback" not in res.stderr
    assert str(bad) in res.stderr or "aircraft" in res.stderr
    assert not out.exists()


def test_out_is_a_file(tmp_path: Path) -> None:
    f = tmp_path / "file"
    f.write_text("keep me")
    res = _run("channel", "--out", str(f))
    assert res.returncode == 2 and "--out" in res.stderr
    assert f.read_text() == "keep me"


def test_unknown_policy(tmp_path: Path) -> None:
    res = _run("simulate", "--policy", "magic", "--out", str(tmp_path / "o"))
    assert res.returncode == 2 and "--policy" in res.stderr
    assert not (tmp_path / "o").exists()


@pytest.mark.parametrize(("flags", "steps_shown"), [(["-v"], True), (["-q"], False), ([], False)])
def test_verbosity_after_the_command_and_no_bar_off_a_terminal(
        tmp_path: Path, flags: list[str], steps_shown: bool) -> None:
    """``-v`` / ``-q`` work after the command too; off a terminal (here: a pipe) no
    progress bar is drawn and, without ``-v``, no step is logged."""
    f = tmp_path / "nc.toml"
    f.write_text(HEAD + "[netcalc]\nloads_mb = [5.0, 10.0, 15.0]\n")
    res = _run("delay-bounds", str(f), "--quick", "--out", str(tmp_path / "out"), *flags)
    assert res.returncode == 0, res.stderr
    assert ("uamopt: delay bounds:" in res.stderr) is steps_shown, res.stderr
    assert "━" not in res.stderr  # rich's bar
    assert res.stdout.lstrip().startswith("{")  # stdout: the results only


def test_simulate_path_imports_no_other_solver() -> None:
    """What ``uamopt simulate`` runs before the flight (the command built without help,
    the planner checked, the scenario read, the simulator set up) imports no solver it
    does not use (CasADi, CVXPY, OSQP's SciPy), nor SciPy at all, nor the studies."""
    code = ("import sys\n"
            "from uamopt.cli.app import command\n"
            "from uamopt.control.planner import check_planner\n"
            "from uamopt import scenario\n"
            "from uamopt.sim import Simulator\n"
            "command(False); check_planner('lattice')\n"
            "Simulator(scenario.default()).planner.plan\n"
            "print(sorted(m for m in sys.modules if m.split('.')[0] in "
            "('casadi', 'cvxpy', 'osqp', 'scipy', 'matplotlib') or m.startswith('uamopt.study')))\n")
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=300)
    assert res.returncode == 0, res.stderr
    assert res.stdout.strip() == "[]"


def test_help_names_the_planners_and_a_wrong_one_is_listed() -> None:
    res = _run("simulate", "--help")
    assert res.returncode == 0 and "[ipopt|lattice|pso|none]" in res.stdout
    res = _run("simulate", "--planner", "osqp", "--out", "/nonexistent/x")
    assert res.returncode == 2
    assert "unknown planner 'osqp'; known: ipopt, lattice, pso, none" in res.stderr
