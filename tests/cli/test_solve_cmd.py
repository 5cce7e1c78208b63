"""`uamopt solve` / `uamopt compare` on every instance, through the entry point."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
FILES = sorted((ROOT / "problems" / "p1").glob("*.toml")) + sorted(
    (ROOT / "problems" / "p4").glob("*.toml"))
APPLICABLE = {"p1": ["ipopt", "pso"], "p4": ["lattice", "pso", "ipopt"]}
KEYS = {"problem", "backend", "status", "success", "fun", "max_violation", "solve_time_s",
        "nit", "x"}


def _family(path: Path) -> str:
    return path.parent.name


@pytest.mark.parametrize("path", FILES, ids=lambda p: f"{p.parent.name}/{p.stem}")
def test_solve_and_compare_every_instance(path: Path, capsys, uamopt) -> None:
    fam = _family(path)
    for solver in APPLICABLE[fam]:
        assert uamopt("solve", path, "--solver", solver, "--json") == 0
        row = json.loads(capsys.readouterr().out)
        assert KEYS <= set(row) and row["backend"] == solver and row["success"]
    assert uamopt("compare", path, "--solvers", ",".join(APPLICABLE[fam]), "--repeat", 2, "--json") == 0
    rows = json.loads(capsys.readouterr().out)
    assert [r["solver"] for r in rows] == APPLICABLE[fam]
    for r in rows:
        assert KEYS | {"gap_to_best", "capacity_mbps"} <= set(r)
        assert r["gap_to_best"] >= 0 and r["capacity_mbps"] > 0
    if fam == "p4":
        assert rows[0]["gap_to_best"] == 0.0  # lattice is the best


def test_readable_output(capsys, uamopt) -> None:
    path = ROOT / "problems" / "p4" / "airborne-pi3.toml"
    assert uamopt("solve", path) == 0  # default solver of p4: lattice
    out = capsys.readouterr().out
    assert "lattice" in out and "optimal" in out and "capacity_mbps" in out
    assert uamopt("compare", path, "--solvers", ",".join(["pso", "lattice"]), "--repeat", 1) == 0
    assert "gap_to_best" in capsys.readouterr().out


def test_unknown_solver_is_one_line_exit_2(capsys, uamopt) -> None:
    path = ROOT / "problems" / "p4" / "airborne-pi3.toml"
    assert uamopt("solve", path, "--solver", "simplex") == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "unknown solver 'simplex'" in err
    assert "lattice" in err and "pso" in err and "ipopt" in err
    assert uamopt("compare", path, "--solvers", ",".join(["pso", "simplex"]), "--repeat", 1) == 2
    assert uamopt("solve", path, "--solver", "lattice") == 0
    capsys.readouterr()
    assert uamopt("solve", ROOT / "problems" / "p1" / "airborne-pi3.toml", "--solver", "lattice") == 2
    assert "does not solve 'p1'" in capsys.readouterr().err


def test_infeasible_instance_reports_status_exit_1(tmp_path: Path, capsys, uamopt) -> None:
    f = tmp_path / "end.toml"
    f.write_text('schema = "uamopt.problem/1"\nfamily = "p4"\n'
                 "[problem]\nac_x_m = 450.0\nx_max_m = 420.0\n")
    for solver in ("lattice", "ipopt", "pso"):
        assert uamopt("solve", f, "--solver", solver, "--json") == 1
        row = json.loads(capsys.readouterr().out)
        assert row["success"] is False and row["status"] in (
            "infeasible", "iteration_limit")
    assert uamopt("compare", f, "--solvers", ",".join(["lattice", "pso"]), "--repeat", 1, "--json") == 1
    rows = json.loads(capsys.readouterr().out)
    assert all(r["gap_to_best"] is None for r in rows)


def test_bad_file_exit_2(tmp_path: Path, capsys, uamopt) -> None:
    f = tmp_path / "bad.toml"
    f.write_text('schema = "uamopt.problem/1"\nfamily = "p4"\n[problem]\nwho = 1\n')
    assert uamopt("solve", f, "--solver", "lattice") == 2
    assert "problem.who" in capsys.readouterr().err
    assert uamopt("compare", f, "--solvers", ",".join(["lattice"]), "--repeat", 0) == 2
