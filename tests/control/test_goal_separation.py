"""P4's goals respect separation (uamopt/control/goal_separation.py, docs/planning.md
"Goals respect separation"), each against a check written here: the acceleration bound
against bisection on the condition itself, the box cut against its cases by hand, a
planned goal against a brute-force search of the admissible goals, and a flight whose
trajectories.csv is read back."""

from __future__ import annotations

import csv
import math

import numpy as np
import pytest

from uamopt import scenario
from uamopt.control.goal_separation import accel_bound_behind
from uamopt.control.planner import Planner
from uamopt.fleet import initial_state
from uamopt.formulations.p4 import separated_box
from uamopt.params import d_safe_coefficients_of, d_safe_of
from uamopt.study.reproduce.fig13 import fig13_aircraft
from uamopt.study.spec import instance_mapping


def _ds(sc, v: float) -> float:
    return float(d_safe_of(np.array([v]), sc)[0])


def test_accel_bound_behind_is_the_largest_safe_acceleration() -> None:
    """At each time the bound keeps x + d_safe(v) <= x_lead with equality, and a little
    more acceleration breaks it (bisection on the condition with d_safe_of)."""
    sc = scenario.default()
    q, lin = d_safe_coefficients_of(sc)
    rng = np.random.default_rng(1)
    for _ in range(200):
        x0, v0 = rng.uniform(0, 1000), rng.uniform(40, 65)
        tau = rng.uniform(0.1, 3.0)
        x_lead = x0 + _ds(sc, v0) + rng.uniform(-20, 40) + rng.uniform(40, 65) * tau
        a = float(accel_bound_behind(np.array([x_lead]), x0, v0, np.array([tau]), q, lin)[0])

        def excess(acc: float, x_lead=x_lead, x0=x0, v0=v0, tau=tau) -> float:
            # x_lead - x(tau) - d_safe(v(tau)), v >= 0
            return x_lead - (x0 + v0 * tau + 0.5 * acc * tau * tau) - _ds(sc, v0 + acc * tau)
        lo, hi = -v0 / tau, 1e4  # speed 0 at tau ... far too fast
        if excess(lo) < 0:  # even stopping by tau is not enough: the formula's own regime
            continue
        for _ in range(200):
            mid = 0.5 * (lo + hi)
            lo, hi = (mid, hi) if excess(mid) >= 0 else (lo, mid)
        assert a == pytest.approx(lo, abs=1e-9)


def test_accel_bound_behind_none_exists() -> None:
    q, lin = 0.02, 0.8
    # the discriminant is negative: every acceleration ends too close
    a = accel_bound_behind(np.array([-1e6]), 0.0, 50.0, np.array([1.0]), q, lin)
    assert a[0] == -math.inf


def test_separated_box_cases() -> None:
    lower, upper, flo, fhi = np.array([10.0]), np.array([12.0]), np.array([0.0]), np.array([20.0])

    def cut(lo, hi):
        a, b = separated_box(lower, upper, flo, fhi, np.array([lo]), np.array([hi]))
        return float(a[0]), float(b[0])
    assert cut(-np.inf, np.inf) == (10.0, 12.0)  # unbounded: the box
    assert cut(-np.inf, 11.0) == (10.0, 11.0)  # meets the box: the intersection
    assert cut(10.5, 13.0) == (10.5, 12.0)
    assert cut(-np.inf, 7.0) == (7.0, 7.0)  # below the box, reachable: its nearest point
    assert cut(14.0, np.inf) == (14.0, 14.0)  # above
    assert cut(3.0, 5.0) == (5.0, 5.0)
    # not reachable: the box's end towards the interval (not the whole set's)
    assert cut(-np.inf, -4.0) == (10.0, 10.0)
    assert cut(25.0, np.inf) == (12.0, 12.0)
    assert cut(11.7, 10.9) == (11.3, 11.3)  # crossed (sandwiched): the midpoint ...
    assert cut(9.0, 5.0) == (10.0, 10.0)  # ... clipped to the box
    assert cut(30.0, 24.0) == (12.0, 12.0)


def _two_in_the_high_layer(gap_excess: float, v_f: float, v_l: float, **planning):
    """A stationary RIS (every high-layer aircraft served, only it moves in P4), a
    follower (0) and its leader (1) in the high layer, the follower ``gap_excess`` m
    outside its d_safe and flying ``v_f`` against the leader's ``v_l`` (no references:
    constant-velocity predictions)."""
    sc = scenario.from_mapping({
        "schema": "uamopt.problem/1",
        "ris": {"mounting": "stationary", "stationary_position_m": [500.0, 20.0]},
        "planning": planning,
        "aircraft": {"list": [{"x_m": 300.0, "layer": 2},
                              {"x_m": 300.0 + 112.0 + gap_excess, "layer": 2}]}})
    st = initial_state(sc)
    st.vel[0, 0], st.vel[1, 0] = v_f, v_l
    st.pos[1, 0] = 300.0 + _ds(sc, v_f) + gap_excess
    return sc, st


def _strict_bound_brute(sc, st, T: float) -> float:
    """The largest goal of aircraft 0 whose constant-acceleration reference keeps
    d_safe behind aircraft 1 (at constant velocity) at every step of the horizon."""
    x0, v0, xl, vl = st.pos[0, 0], st.vel[0, 0], st.pos[1, 0], st.vel[1, 0]
    taus = np.arange(1, round(T / sc.time.dt_s) + 1) * sc.time.dt_s

    def ok(goal: float) -> bool:
        a = 2 * (goal - x0 - v0 * T) / T ** 2
        x, v = x0 + v0 * taus + 0.5 * a * taus ** 2, v0 + a * taus
        return bool(np.all(x + d_safe_of(v, sc) <= xl + vl * taus + 1e-12))
    lo, hi = x0, x0 + 70.0 * T
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if ok(mid) else (lo, mid)
    return lo


@pytest.mark.parametrize("backend", ["pso", "lattice"])
def test_the_follower_goal_is_the_bound_when_the_budget_cannot_keep_separation(backend) -> None:
    """Closing at 4 m/s from 3 m outside d_safe: the 0.5 m/s^2 budget cannot keep the
    gap, the whole acceleration set can. The goal is then exactly the largest admissible
    one (brute force), whatever P4's objective; with the constraint off it is not."""
    sc, st = _two_in_the_high_layer(3.0, 61.0, 57.0)
    pl = Planner(sc, backend=backend)
    rec, _ = pl.plan(st, 0.0)
    goal = {a: x for a, x, _ in rec["goals"]}
    bound = _strict_bound_brute(sc, st, pl.horizon_s)
    (m_f, m_l) = (m for _, k, m in pl.solved if k in (0, 1))
    assert bound < m_f.reach_lower[1]  # outside the budget's box ...
    assert bound > m_f.full_lower[1]  # ... inside the whole set's reach
    assert goal[0] == pytest.approx(bound, abs=1e-6)
    assert rec["out_of_reach"] == 0
    sc_off, st_off = _two_in_the_high_layer(3.0, 61.0, 57.0, goal_separation=False)
    rec_off, _ = Planner(sc_off, backend=backend).plan(st_off, 0.0)
    off = {a: x for a, x, _ in rec_off["goals"]}[0]
    assert off >= m_f.reach_lower[1] - 1e-9 > bound  # in the budget's box: the test can fail


@pytest.mark.parametrize("backend", ["pso", "lattice"])
def test_a_binding_bound_inside_the_box_cuts_it(backend) -> None:
    """Closing slowly: the admissible goals end inside the budget's box. The goal is
    admissible and the best of P4 over the cut box (its objective at the goal equals the
    minimum over a dense grid of the admissible part of the box)."""
    sc, st = _two_in_the_high_layer(1.0, 60.6, 60.0)
    pl = Planner(sc, backend=backend)
    rec, _ = pl.plan(st, 0.0)
    goal = {a: x for a, x, _ in rec["goals"]}[0]
    bound = _strict_bound_brute(sc, st, pl.horizon_s)
    m = next(m for _, k, m in pl.solved if k == 0)
    assert m.reach_lower[1] < bound < m.reach_upper[1]
    assert goal <= bound + 1e-6
    grid = np.linspace(m.reach_lower[1], bound, 20001)
    f = m.objective_batch(np.column_stack([np.full_like(grid, m.x_now[0]), grid]))
    assert m.evaluate([m.x_now[0], goal])[0] <= f.min() + 1e-9


def test_the_paper_loop_has_no_separation_bounds() -> None:
    assert scenario.paper_literal_loop(scenario.default()).planning.goal_separation is False
    assert scenario.default().planning.goal_separation is True


def _fig13_seed3(goal_separation: bool, duration_s: float):
    """reproduce's Fig. 13 instance N = 5, placement seed 3 (paper geometry), assignment."""
    sc = scenario.default()
    data = instance_mapping(sc)
    data["aircraft"], x_max = fig13_aircraft(sc, 5, 3, "paper")
    data["airspace"] = {**data["airspace"], "x_max_m": float(x_max)}
    data["time"] = {**data["time"], "duration_s": duration_s}
    data["layer_switching"] = {**data["layer_switching"], "policy": "assignment",
                               "assignment_time_limit_s": 10.0}
    data["planning"] = {**data.get("planning", {}), "goal_separation": goal_separation}
    return scenario.from_mapping(data)


def _rows(path):
    with open(path) as fh:
        return list(csv.DictReader(fh))


@pytest.mark.parametrize("on", [True, False])
def test_a_lander_is_not_planned_into_its_leaders_d_safe(tmp_path, on) -> None:
    """docs/simulator.md, seed 3 with the pso planner: aircraft 0 lands in the high layer
    behind 5 (9.4 s). Without the bounds its goals close the gap below its d_safe from
    12.4 s; with them the gap never does, from the landing to the end, read back from
    trajectories.csv."""
    from uamopt.report.simulate import write_simulation

    write_simulation(_fig13_seed3(on, 16.0), tmp_path, planner="pso", progress=False)
    rows = _rows(tmp_path / "trajectories.csv")
    by_t: dict[str, dict[int, dict[str, str]]] = {}
    for r in rows:
        by_t.setdefault(r["t_s"], {})[int(r["aircraft"])] = r
    excess = []
    for t, rs in by_t.items():
        a, b = rs[0], rs[5]
        if float(t) >= 9.4 and int(a["sw_state"]) != 2 and a["layer"] == b["layer"] == "2":
            excess.append(float(b["x_m"]) - float(a["x_m"]) - float(a["d_safe_m"]))
    assert len(excess) > 50
    if on:
        assert min(excess) >= 0.0
    else:
        assert min(excess) < -3.0
