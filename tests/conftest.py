"""Fixtures and helpers shared by the test modules (and the benchmarks, which import
:func:`random_traffic` from here)."""

from __future__ import annotations

import contextlib
import subprocess
import sys
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from uamopt.formulations.cpf_qp import make_batch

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


@contextlib.contextmanager
def folder_lock_held(folder: Path) -> Iterator[subprocess.Popen[str]]:
    """Another process holds ``uamopt.io.folder_lock`` on ``folder`` while the block runs."""
    code = ("import sys, time\nfrom pathlib import Path\nfrom uamopt.io import folder_lock\n"
            "with folder_lock(Path(sys.argv[1])):\n    print('held', flush=True)\n"
            "    time.sleep(60)\n")
    proc = subprocess.Popen([sys.executable, "-c", code, str(folder)], stdout=subprocess.PIPE,
                            text=True)
    try:
        assert proc.stdout is not None and proc.stdout.readline().strip() == "held"
        yield proc
    finally:
        proc.kill()
        proc.wait()


@pytest.fixture
def uamopt() -> Callable[..., int]:
    """``uamopt("solve", FILE, "--json") -> exit status``; output goes to capsys."""
    return run_uamopt


def random_traffic(
    rng: np.random.Generator,
    scenario: Any,
    m: int,
    *,
    gap_m: tuple[float, float] = (120.0, 250.0),
    v_max_mps: float = 70.0,
    height_sd_m: float = 2.0,
    speed_sd_mps: float = 5.0,
    vy_sd_mps: float = 0.5,
    goal_ahead_m: tuple[float, float] = (10.0, 80.0),
    goal_missing: float = 0.3,
) -> Any:
    """Random traffic for tests and benchmarks: ``m`` aircraft in layers 1 and 2 (a
    :class:`~uamopt.formulations.cpf_qp.CpfBatch`).

    Same-layer gaps are drawn from ``gap_m`` [m] (below d_safe: conflicts), heights and
    speeds scatter around the layer's, goals lie ``goal_ahead_m`` ahead and a share
    ``goal_missing`` of the aircraft has none.
    """
    heights = np.asarray(scenario.layers.heights_m)
    speeds = np.asarray(scenario.layers.speeds_mps)
    layer = rng.integers(1, 3, m)
    x = np.zeros(m)
    for n in (1, 2):
        idx = np.flatnonzero(layer == n)
        x[idx] = np.cumsum(rng.uniform(*gap_m, idx.size))
    pos = np.column_stack([x, heights[layer] + rng.normal(0, height_sd_m, m)])
    vel = np.column_stack([np.clip(speeds[layer] + rng.normal(0, speed_sd_mps, m), 0, v_max_mps),
                           rng.normal(0, vy_sd_mps, m)])
    goal = np.column_stack([x + rng.uniform(*goal_ahead_m, m), heights[layer]])
    if goal_missing > 0:
        goal[rng.random(m) < goal_missing] = np.nan
    return make_batch(pos, vel, layer, goal=goal,
                      consensus_range_m=scenario.cpf.consensus_range_m)
