"""osqp-blocks (one OSQP per aircraft block) equals OSQP on the whole batch."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from conftest import random_traffic

from uamopt import scenario
from uamopt.backends import get
from uamopt.formulations import build, cpf_qp
from uamopt.result import Status

ROOT = Path(__file__).resolve().parents[2]
FILES = sorted((ROOT / "problems" / "cpf_qp").glob("*.toml"))
HIGH = {"eps_abs": 1e-9, "eps_rel": 1e-9, "max_iter": 200000}


def _random_batch(rng, scn, m):
    return random_traffic(rng, scn, m, gap_m=(60.0, 250.0), v_max_mps=65.0,
                                 goal_missing=0.0)  # some pairs in conflict


def _agree(model, a, b):
    assert a.status is Status.OPTIMAL and b.status is Status.OPTIMAL
    assert abs(a.fun - b.fun) <= 1e-6 * max(1.0, abs(b.fun))
    np.testing.assert_allclose(model.first_accelerations(a.x), model.first_accelerations(b.x),
                               atol=1e-4 * model.par.a_max, rtol=0)


@pytest.mark.parametrize("path", FILES, ids=[p.stem for p in FILES])
def test_instances_equal_whole_batch(path):
    m1, m2 = build(scenario.load(path)), build(scenario.load(path))
    _agree(m1, get("osqp-blocks").solve(m1, HIGH), get("osqp").solve(m2, HIGH))


@pytest.mark.parametrize("m", [1, 6, 40])
def test_random_batches_and_receding_updates(m):
    scn = scenario.default()
    rng = np.random.default_rng(m)
    blocks, whole = cpf_qp.CpfQp(scn, m), cpf_qp.CpfQp(scn, m)
    for _ in range(3):  # setup on the first step, update + warm start after
        batch = _random_batch(rng, scn, m)
        blocks.update(batch)
        whole.update(batch)
        _agree(blocks, get("osqp-blocks").solve(blocks, HIGH), get("osqp").solve(whole, HIGH))
    assert len(next(iter(blocks.solver_cache.values()))) == m  # one solver per block, kept
