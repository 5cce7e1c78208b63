"""``mypy uamopt`` is clean (configured in pyproject.toml ``[tool.mypy]``); the package ships
``py.typed``, so its annotations are a promise to users."""

from pathlib import Path

import pytest

api = pytest.importorskip("mypy.api", reason="mypy is in the dev extra")

ROOT = Path(__file__).resolve().parents[1]


def test_mypy_clean(monkeypatch):
    monkeypatch.chdir(ROOT)  # pyproject.toml's [tool.mypy] and the package path are relative
    stdout, stderr, status = api.run(["uamopt"])
    assert status == 0, f"mypy uamopt failed (exit {status}):\n{stdout}{stderr}"
