"""Project hygiene: one version, ``python -m uamopt``, ``--version``, shipped instances by name."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import pytest

import uamopt
from uamopt import scenario
from uamopt.errors import InputError

ROOT = Path(__file__).resolve().parents[1]


def test_version_stated_once() -> None:
    assert re.fullmatch(r"\d+\.\d+\.\d+", uamopt.__version__)
    pyproject = (ROOT / "pyproject.toml").read_text()
    assert 'dynamic = ["version"]' in pyproject and uamopt.__version__ not in pyproject
    assert uamopt.__version__ not in (ROOT / "CITATION.cff").read_text()
    assert "MIT License" in (ROOT / "LICENSE").read_text()


def test_python_m_and_version(tmp_path: Path) -> None:
    run = [sys.executable, "-m", "uamopt"]
    out = subprocess.run([*run, "--version"], capture_output=True, text=True, cwd=tmp_path)
    assert out.returncode == 0 and out.stdout.strip() == f"uamopt {uamopt.__version__}"
    out = subprocess.run([*run, "--help"], capture_output=True, text=True, cwd=tmp_path)
    assert out.returncode == 0 and "simulate" in out.stdout and "solve" in out.stdout


def test_every_shipped_instance_loads_by_name() -> None:
    names = scenario.shipped()
    assert "p4/airborne-pi3" in names and "scenario/paper" in names
    assert not any(n.startswith(("studies/", "suites/")) for n in names)
    for name in names:
        sc = scenario.load(name)
        assert sc == scenario.load(name + ".toml") == scenario.load("problems/" + name)


def test_unknown_name_is_one_input_error(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(tmp_path)
    with pytest.raises(InputError, match="no such file, nor a shipped instance"):
        scenario.load("p4/nope")
    with pytest.raises(InputError, match="no such file"):
        scenario.load("../p4/airborne-pi3")  # names never climb out of problems/


def test_an_existing_path_wins_over_a_name(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(tmp_path)
    (tmp_path / "p4").mkdir()
    text = (scenario.SHIPPED_PROBLEMS / "p4/airborne-pi3.toml").read_text()
    (tmp_path / "p4/airborne-pi3.toml").write_text(text.replace('name = ', 'name = "mine" #', 1))
    assert scenario.load("p4/airborne-pi3.toml").name == "mine"
    assert scenario.load("p4/airborne-pi3").name != "mine"  # no such path: the shipped one


def test_cli_solves_a_shipped_instance_by_name(tmp_path: Path) -> None:
    out = subprocess.run([sys.executable, "-m", "uamopt", "solve", "p4/airborne-pi3", "--json"],
                         capture_output=True, text=True, cwd=tmp_path)
    assert out.returncode == 0, out.stderr
    assert '"optimal"' in out.stdout


def test_project_cites_its_own_assumptions_page() -> None:
    """Docstrings and pages cite docs/assumptions.md sections (A1-A22), never the
    numbered items of a reading-notes file that does not ship with the project."""
    offenders = [str(p.relative_to(ROOT)) for d in ("uamopt", "docs", "problems", "benchmarks")
                 for p in (ROOT / d).rglob("*") if p.suffix in (".py", ".md", ".rst", ".toml")
                 and "_build" not in p.parts and "auto_examples" not in p.parts
                 and p.is_file() and re.search(r"NOTES\b", p.read_text(encoding="utf-8"))]
    assert offenders == []
    text = (ROOT / "docs" / "assumptions.md").read_text(encoding="utf-8")
    for n in range(1, 23):
        assert re.search(rf"^### A{n} ", text, re.M), f"assumptions A{n} has no section"
