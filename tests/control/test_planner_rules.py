"""The planner's rules around P4 (docs/planning.md): the continuity tie-break applied to a
backend without one (pso), and pairs about to leave the airspace."""

from __future__ import annotations

import numpy as np
import pytest
from test_loop import _level_brute  # the dense samples of a level curve

from uamopt import backends, scenario
from uamopt.control.planner import continuity_point
from uamopt.formulations.p4 import P4Model
from uamopt.sim import Simulator

# (horizon [s], resolution xi, planning budget [m/s^2], carrier x, aircraft x [m])
PAIRS = [(0.5, 1 / 3, 0.5, 200.0, 330.0), (2.0, 1 / 3, 0.5, 640.0, 610.0),
         (2.0, 1 / 12, 5.0, 1210.0, 1395.0), (5.0, 1 / 3, 0.5, 90.0, 20.0),
         (5.0, 1 / 12, 5.0, 1500.0, 1720.0), (2.0, 1.0, 0.5, 880.0, 885.0)]


@pytest.mark.parametrize("k, pair", list(enumerate(PAIRS)))
def test_continuity_point_keeps_the_value_and_is_the_closest(k, pair) -> None:
    T, xi, budget, xr, xa = pair
    sc = scenario.from_mapping({"schema": "uamopt.problem/1", "ris": {"resolution_xi": xi},
                                "planning": {"accel_mps2": budget}})
    # a continuation a little off the coasting points (where previous goals would put it)
    cont = (xr + 44.0 * T + 0.3, xa + 61.0 * T - 0.4)
    m = P4Model(sc, (xr, 100.0), (xa, 200.0), T, ris_vel=44.0, ac_vel=61.0, continuation=cont)
    r = backends.get("pso", "p4").solve(m, {"seed": k})
    x = continuity_point(m, r.x)
    f, v = m.evaluate(x)
    assert v == 0.0
    assert f == pytest.approx(r.fun, rel=1e-9, abs=1e-15)  # only which point changes
    # x lies on a level +-J(pso) + k xi ...
    j, jx, xi = float(m.j_of(*r.x)), float(m.j_of(*x)), m.xi
    off = min(abs((jx - s) / xi - round((jx - s) / xi)) for s in (j, -j))
    assert off < 1e-7
    # ... and is its point closest to the continuation (brute force along the level)
    pts = _level_brute(m, jx)
    d_best = np.min(np.hypot(pts[:, 0] - m.nominal[0], pts[:, 1] - m.nominal[1]))
    lo, hi = m.feasible_box()
    assert float(np.hypot(*(x - m.nominal))) <= d_best + 1e-6 + 2 * (hi[0] - lo[0]) / 20000
    # nearer the continuation than the swarm's own point, or as near
    assert np.hypot(*(x - m.nominal)) <= np.hypot(*(r.x - m.nominal)) + 1e-9


def test_pairs_leaving_the_airspace_are_not_planned() -> None:
    """Aircraft 6 of the paper flight is at 1927 m at t = 28 s: at 60 m/s with the 0.5
    m/s^2 budget it is past x_max = 2000 m when a 2 s goal falls due, so P4 has no
    feasible point. The pair is skipped (status ``exiting``), not a planner failure."""
    sc = scenario.default()
    log = Simulator(sc, planner="lattice", seed=0).run()
    assert not [e for e in log.events if e["type"] == "planner_failure"]
    exiting = [s for s in log.slots if s["status"].get("exiting")]
    assert exiting
    x_max = sc.airspace.x_max_m
    lattice = backends.get("lattice", "p4")
    for s in exiting:
        k = int(round(s["t_s"] / log.dt_s))
        pos, vel, srv = log.pos[k], log.vel[k], log.server[k]
        infeasible = 0
        for a in np.flatnonzero(log.active[k] & (srv >= 0)):
            c = int(srv[a])
            m = P4Model(sc, pos[c], pos[a], s["horizon_s"], x_max_m=x_max,
                        ris_vel=vel[c], ac_vel=vel[a])
            if not lattice.solve(m, {}).status.success:
                infeasible += 1
                assert m.lower[0] > x_max or m.lower[1] > x_max  # it is the airspace end
        assert infeasible == s["status"]["exiting"]
