"""P1: the numeric optimum equals the closed form theta* of the channel module."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from uamopt import backends, formulations, scenario
from uamopt.errors import InputError
from uamopt.physics import channel as ch
from uamopt.result import Status

ROOT = Path(__file__).resolve().parents[2]
P1_FILES = sorted((ROOT / "problems" / "p1").glob("*.toml"))


def _model(path: Path):
    return formulations.build(scenario.load(path), source=str(path))


@pytest.mark.parametrize("path", P1_FILES, ids=lambda p: p.stem)
def test_ipopt_equals_closed_form(path: Path) -> None:
    m = _model(path)
    r = backends.get("ipopt", "p1").solve(m, {})
    # IPOPT cannot certify a global optimum; the closed form below does
    assert r.status is Status.LOCALLY_OPTIMAL and r.max_violation == 0.0
    star = m.closed_form()
    cap_star = ch.data_rate(m.bs, m.ris, m.ac, m.params, "continuous", None, m.interferer)
    assert m.capacity_bps(star) == pytest.approx(float(cap_star), rel=1e-12)
    assert m.capacity_bps(r.x) == pytest.approx(float(cap_star), rel=1e-6)
    # same phases up to 2 pi (the direct term is real, so no common rotation is free)
    d = np.angle(np.exp(1j * (r.x - star)))
    assert np.max(np.abs(d)) < 1e-3
    rep = m.report(r.x)
    assert rep["capacity_mbps"] <= rep["capacity_optimal_discrete_mbps"] * (1 + 1e-12)
    assert rep["capacity_optimal_discrete_mbps"] <= rep["capacity_continuous_mbps"] * (1 + 1e-9)


@pytest.mark.parametrize("start", ["zeros", "random"])
def test_ipopt_from_other_starts(start: str) -> None:
    m = _model(ROOT / "problems" / "p1" / "airborne-pi3.toml")
    x0 = m.x0 if start == "zeros" else np.random.default_rng(3).uniform(0, 2 * np.pi, m.n_columns)
    r = backends.get("ipopt", "p1").solve(m, {"x0": x0})
    assert m.capacity_bps(r.x) == pytest.approx(m.capacity_bps(m.closed_form()), rel=1e-6)
    assert np.all((r.x >= 0) & (r.x <= 2 * np.pi))


def test_pso_on_p1_is_feasible_and_below_the_optimum() -> None:
    m = _model(ROOT / "problems" / "p1" / "airborne-pi3.toml")
    r = backends.get("pso", "p1").solve(m, {})
    assert r.status is Status.FEASIBLE and r.max_violation == 0.0
    assert r.fun >= m.evaluate(m.closed_form())[0] - 1e-12


def test_iteration_limit_on_p1() -> None:
    m = _model(ROOT / "problems" / "p1" / "airborne-pi3.toml")
    r = backends.get("ipopt", "p1").solve(m, {"max_iter": 1})
    assert r.status is Status.ITERATION_LIMIT and not r.success and r.nit == 1


@pytest.mark.parametrize("problem,field", [
    ({"ris_position": [1, 2]}, "problem.ris_position"),
    ({"ac_position_m": [1, 2, 3]}, "problem.ac_position_m"),
    ({"ac_position_m": [400.0, 100.0]}, "problem.ac_position_m"),  # on the RIS
])
def test_bad_problem_table(problem, field) -> None:
    sc = scenario.from_mapping({"schema": "uamopt.problem/1", "family": "p1",
                                "problem": problem})
    with pytest.raises(InputError) as exc:
        formulations.build(sc)
    assert exc.value.field == field
