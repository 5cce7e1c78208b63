"""PSO: reproducible, stays in the box without wrap-around, honest about its result."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from uamopt import backends, formulations, scenario
from uamopt.backends import pso_
from uamopt.result import Status

ROOT = Path(__file__).resolve().parents[2]


def _p4():
    path = ROOT / "problems" / "p4" / "airborne-pi3.toml"
    return formulations.build(scenario.load(path))


class Recorder:
    """Wraps a model and records every batch the swarm evaluates."""

    def __init__(self, model):
        self.m, self.batches = model, []
        self.name, self.family = model.name, model.family
        self.lower, self.upper, self.x0 = model.lower, model.upper, model.x0

    def evaluate_batch(self, X):
        self.batches.append(np.array(X))
        return self.m.evaluate_batch(X)

    def evaluate(self, x):
        return self.m.evaluate(x)


def test_same_seed_same_result_different_seed_different_history() -> None:
    m = _p4()
    a = pso_.solve(m, {"seed": 7})
    b = pso_.solve(m, {"seed": 7})
    c = pso_.solve(m, {"seed": 8})
    np.testing.assert_array_equal(a.x, b.x)
    np.testing.assert_array_equal(a.extras["history"], b.extras["history"])
    assert a.fun == b.fun
    assert not np.array_equal(a.extras["history"], c.extras["history"])


def test_clipping_stays_in_the_box_and_never_teleports() -> None:
    m = _p4()
    rec = Recorder(m)
    s = {"particles": 40, "iterations": 60, "seed": 1, "velocity_clamp": 0.5}
    pso_.solve(rec, s)
    assert len(rec.batches) == 61
    width = m.upper - m.lower
    for X in rec.batches:
        assert X.shape == (40, 2)
        assert np.all(X >= m.lower) and np.all(X <= m.upper)
    steps = np.abs(np.diff(np.stack(rec.batches), axis=0))
    assert np.all(steps <= 0.5 * width + 1e-12)  # bounded moves: no wrap to the far side


def test_returned_x_evaluates_to_returned_fun_and_history_is_monotone() -> None:
    m = _p4()
    r = backends.get("pso", "p4").solve(m, {"seed": 3})
    assert (r.fun, r.max_violation) == m.evaluate(r.x)
    h = r.extras["history"]
    assert h.shape == (51,) and np.all(np.diff(h) <= 0)
    assert r.fun == pytest.approx(h[-1], rel=1e-12, abs=1e-300)
    assert r.status is Status.FEASIBLE


class Disk:
    """min (x0 - 2)^2 + (x1 - 2)^2 s.t. x0^2 + x1^2 <= 1, box [-3, 3]^2 (Deb's rules)."""

    name, family = "disk", "test"
    lower, upper, x0 = np.full(2, -3.0), np.full(2, 3.0), np.zeros(2)

    def evaluate_batch(self, X):
        X = np.atleast_2d(X)
        return np.sum((X - 2) ** 2, axis=1), np.maximum(np.sum(X**2, axis=1) - 1, 0)

    def evaluate(self, x):
        f, v = self.evaluate_batch(x)
        return float(f[0]), float(v[0])


def test_feasibility_rules_find_the_constrained_optimum() -> None:
    r = backends.get("pso").solve(Disk(), {"particles": 40, "iterations": 200, "seed": 0})
    assert r.max_violation <= 1e-12
    np.testing.assert_allclose(r.x, [2**-0.5, 2**-0.5], atol=2e-3)


def test_deb_rules() -> None:
    f = np.array([5.0, 1.0, 0.0, 0.0])
    v = np.array([0.0, 0.0, 2.0, 1.0])
    # feasible beats infeasible; feasible by objective; infeasible by violation
    k = pso_._keys(f, v)  # the key the swarm compares with
    assert k[0] < k[2] and k[1] < k[0] and k[3] < k[2]
    assert int(k.argmin()) == 1
