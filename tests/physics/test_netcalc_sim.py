"""Every delay bound is at or above the simulated violation probability."""

from __future__ import annotations

import json

import numpy as np
import pytest

from uamopt.physics.netcalc import METHODS, SCHEMES, scheme_bounds
from uamopt.physics.netcalc_mc import clopper_pearson, simulate, wilson_interval
from uamopt.scenario import default

LOADS = np.array([5.0, 15.0, 18.0, 19.0, 30.0, 38.0, 39.5, 60.0, 76.0])
DELAYS = np.round(np.arange(0.0, 3.01, 0.1), 10)


@pytest.fixture(scope="module", params=["corrected", "paper"])
def case(request: pytest.FixtureRequest) -> tuple:
    nc = default().netcalc.model_copy(update={"service_model": request.param})
    # Bonferroni: ~3 x 9 x 31 points per model checked at once, family-wise 5 %. The
    # martingale bound is nearly exact for the control plane, so a per-point 95 %
    # interval would be expected to miss it somewhere.
    level = 1 - 0.05 / (len(SCHEMES) * LOADS.size * DELAYS.size)
    sim = simulate(nc, LOADS, DELAYS, n_packets=8_000, n_reps=12, seed=11, level=level)
    return nc, sim


@pytest.mark.parametrize("method", METHODS)
def test_bounds_not_below_simulation(case: tuple, method: str) -> None:
    nc, sim = case
    b = scheme_bounds(nc, LOADS, method=method).at(DELAYS)  # type: ignore[arg-type]
    for name in SCHEMES:
        low = b[name] < sim[name].lo
        assert not low.any(), (name, LOADS[np.nonzero(low)[0]], DELAYS[np.nonzero(low)[1]])


def test_simulation_monotone_and_informative(case: tuple) -> None:
    nc, sim = case
    for name in SCHEMES:
        s = sim[name]
        assert np.all(np.diff(s.p, axis=1) <= 1e-12)  # falls with delay (same samples)
        assert np.all((s.lo <= s.p) & (s.p <= s.hi))
    # The data path is not free: at light load nothing is late at 3 s, overload is.
    assert sim["control"].p[0, -1] == 0.0 and sim["control"].p[-1, -1] == 1.0


def test_seeded_simulation_is_reproducible() -> None:
    nc = default().netcalc
    a = simulate(nc, LOADS[:3], DELAYS, n_packets=2_000, n_reps=2, seed=5)
    b = simulate(nc, LOADS[:3], DELAYS, n_packets=2_000, n_reps=2, seed=5)
    for n in SCHEMES:
        np.testing.assert_array_equal(a[n].p, b[n].p)


def test_wilson_interval() -> None:
    lo, hi = wilson_interval(np.array([0.0, 50.0, 100.0]), np.array([100.0, 100.0, 100.0]))
    assert lo[0] == 0.0 and hi[2] == 1.0
    assert lo[1] == pytest.approx(0.4038, abs=1e-3) and hi[1] == pytest.approx(0.5962, abs=1e-3)


def test_write_delay_bounds_quick(tmp_path) -> None:
    from uamopt.report.delay import write_delay_bounds

    out = write_delay_bounds(default(), tmp_path / "out", quick=True, seed=1)
    names = {p.name for p in (tmp_path / "out").iterdir()}
    assert names == {"fig8_abc.csv", "fig8_d.csv", "bound_vs_sim.csv", "fig8.png", "claims.json"}
    claims = json.loads((tmp_path / "out" / "claims.json").read_text())
    assert len(claims) >= 7
    assert all(set(c) == {"claim", "paper", "measured", "holds", "why"} for c in claims)
    assert out["violations_below_ci"] == {m: 0 for m in METHODS}


def test_clopper_pearson() -> None:
    lo, hi = clopper_pearson(np.array([0.0, 5.0, 20.0]), np.array([20.0, 20.0, 20.0]))
    assert lo[0] == 0.0 and hi[2] == 1.0
    assert hi[0] == pytest.approx(1 - 0.025 ** (1 / 20), rel=1e-9)
    assert lo[1] == pytest.approx(0.0866, abs=1e-3) and hi[1] == pytest.approx(0.4910, abs=1e-3)
