"""One call per job: ``uamopt.solve`` and ``uamopt.simulate``, and what they return."""

from __future__ import annotations

import importlib.util

import numpy as np
import pytest

import uamopt
from uamopt import backends, formulations, scenario
from uamopt.errors import InputError
from uamopt.result import Status


def test_solve_by_name_path_or_scenario_is_the_long_way_round() -> None:
    sc = scenario.load("p4/airborne-pi3")
    model = formulations.build(sc)
    long_way = backends.solve(model, "lattice")
    for instance in ("p4/airborne-pi3", scenario.SHIPPED_PROBLEMS / "p4/airborne-pi3.toml", sc):
        res = uamopt.solve(instance, solver="lattice")
        assert res.status is Status.OPTIMAL
        np.testing.assert_array_equal(res.x, long_way.x)
        assert res.fun == long_way.fun


def test_solve_takes_settings_and_profiles() -> None:
    a = uamopt.solve("p4/airborne-pi3", solver="pso", seed=1)
    b = uamopt.solve("p4/airborne-pi3", solver="pso", seed=1)
    np.testing.assert_array_equal(a.x, b.x)  # the setting reached the backend: same seed
    assert uamopt.solve("p4/airborne-pi3", solver="pso-high").success
    assert uamopt.solve("cpf_qp/single-offset").status is Status.OPTIMAL  # family default
    with pytest.raises(InputError, match="settings.bogus"):
        uamopt.solve("p4/airborne-pi3", solver="pso", bogus=1)


def test_simulate_progress_flag_repr_and_columns() -> None:
    sc = scenario.from_mapping({"schema": scenario.SCHEMA, "time": {"duration_s": 1.0}})
    calls: list[tuple[int, int]] = []
    log = uamopt.simulate(sc, progress=lambda k, n: calls.append((k, n)))
    assert calls[-1] == (log.n_samples - 1, log.n_samples - 1)
    for flag in (False, True, None):
        again = uamopt.simulate(sc, progress=flag)
        np.testing.assert_array_equal(again.pos, log.pos)
    text = repr(log)
    assert text.startswith("SimLog(n_samples=11, n_aircraft=10") and len(text) < 200
    cols = log.columns()
    n = int(log.active.sum())
    assert all(len(v) == n for v in cols.values())
    assert "rate_mbps" in cols and "sw_state" in cols


def test_ipr_keys_are_numbers() -> None:
    from uamopt.sim import metrics

    curve = metrics.ipr_curve([0.25], (0.0, 0.1, 0.3))
    assert curve == {0.0: 0.0, 0.1: 0.0, 0.3: 1.0}


@pytest.mark.skipif(importlib.util.find_spec("pandas") is None, reason="pandas not installed")
def test_to_pandas() -> None:
    sc = scenario.from_mapping({"schema": scenario.SCHEMA, "time": {"duration_s": 1.0}})
    log = uamopt.simulate(sc)
    df = log.to_pandas()
    assert len(df) == int(log.active.sum()) and list(df.columns) == list(log.columns())
    assert df["t_s"].max() == pytest.approx(1.0)


def test_run_seed_drives_the_placement_unless_the_file_pins_it() -> None:
    free = scenario.from_mapping({"schema": scenario.SCHEMA, "time": {"duration_s": 0.2}})
    pinned = scenario.from_mapping({"schema": scenario.SCHEMA, "time": {"duration_s": 0.2},
                                    "aircraft": {"generator": {"seed": 3}}})
    a, b = (uamopt.simulate(free, seed=s).pos[0] for s in (0, 7))
    assert not np.array_equal(a, b)
    np.testing.assert_array_equal(uamopt.simulate(free).pos[0], a)  # default seed 0
    c, d = (uamopt.simulate(pinned, seed=s).pos[0] for s in (0, 7))
    np.testing.assert_array_equal(c, d)
    x3, _, _ = pinned.initial_aircraft()
    np.testing.assert_array_equal(c[:, 0], x3)
