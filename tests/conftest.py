"""Fixtures shared by the test modules."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def run_uamopt(*args: object) -> int:
    """Run ``uamopt ARGS...`` in this process (output to the real, captured streams) and
    return its exit status, exactly as the entry point would exit."""
    import sys

    from uamopt.cli import main

    argv = sys.argv
    sys.argv = ["uamopt", *map(str, args)]
    try:
        main()
    except SystemExit as exc:
        return 0 if exc.code is None else int(exc.code)
    finally:
        sys.argv = argv
    return 0


@pytest.fixture
def uamopt() -> Callable[..., int]:
    """``uamopt("solve", FILE, "--json") -> exit status``; output goes to capsys."""
    return run_uamopt
