"""From a wheel, outside any clone: the commands and every gallery example work.

Builds the wheel, installs it (``--no-deps``) into a fresh virtual environment that
sees the base interpreter's packages, and runs, from an empty folder that is no clone:
``uamopt --version``, ``python -m uamopt --help``, ``uamopt solve p4/airborne-pi3`` and
each script of ``docs/examples`` (each must draw a figure). Slow (about two minutes):
``python -m pytest -m slow tests/test_wheel_install.py``.
"""

from __future__ import annotations

import os
import subprocess
import sys
import venv
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = sorted((ROOT / "docs" / "examples").glob("*.py"))

# run an example as a user would, then count the figures it left open
_RUN = """
import runpy, sys
import matplotlib
matplotlib.use("Agg")
import matplotlib.pyplot as plt
runpy.run_path(sys.argv[1], run_name="__main__")
n = len(plt.get_fignums())
print("figures:", n)
sys.exit(0 if n else 3)
"""


@pytest.fixture(scope="module")
def installed(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    d = tmp_path_factory.mktemp("wheel")
    subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps",
                    "-q", "-w", str(d / "dist"), str(ROOT)], check=True, timeout=600)
    wheel = next((d / "dist").glob("uamopt-*.whl"))
    venv.create(d / "venv", system_site_packages=True, with_pip=True)
    py = d / "venv" / ("Scripts" if os.name == "nt" else "bin") / "python"
    subprocess.run([str(py), "-m", "pip", "install", "-q", "--no-deps", "--force-reinstall",
                    str(wheel)], check=True, timeout=600)
    work = d / "elsewhere"
    work.mkdir()
    return py, work


def _env(py: Path) -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "UAMOPT_EXAMPLE_OUT")}
    env["PATH"] = f"{py.parent}{os.pathsep}{env.get('PATH', '')}"
    env["MPLBACKEND"] = "Agg"
    return env


@pytest.mark.slow
def test_the_wheel_is_what_runs(installed: tuple[Path, Path]) -> None:
    py, work = installed
    out = subprocess.run([str(py), "-c", "import uamopt; print(uamopt.__file__)"], cwd=work,
                         env=_env(py), capture_output=True, text=True, check=True)
    assert str(ROOT) not in out.stdout and "site-packages" in out.stdout


@pytest.mark.slow
def test_commands_from_the_wheel(installed: tuple[Path, Path]) -> None:
    py, work = installed
    env = _env(py)
    for args in (["uamopt", "--version"], [str(py), "-m", "uamopt", "--help"],
                 ["uamopt", "solve", "p4/airborne-pi3"]):
        proc = subprocess.run(args, cwd=work, env=env, capture_output=True, text=True, timeout=300)
        assert proc.returncode == 0, (args, proc.stderr[-2000:])


@pytest.mark.slow
@pytest.mark.parametrize("example", EXAMPLES, ids=[p.stem for p in EXAMPLES])
def test_gallery_example_from_the_wheel(installed: tuple[Path, Path], example: Path) -> None:
    py, work = installed
    script = work / example.name  # a downloaded copy, away from the repository
    script.write_text(example.read_text(encoding="utf-8"), encoding="utf-8")
    proc = subprocess.run([str(py), "-c", _RUN, str(script)], cwd=work, env=_env(py),
                          capture_output=True, text=True, timeout=900)
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-3000:]
