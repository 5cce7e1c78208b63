"""The dual-time-scale loop made kinematically consistent (docs/planning.md): reachable
set, exact P4 on it, goals as references in time, comfort and rate-gain metrics."""

from __future__ import annotations

import csv
import json
from itertools import product

import numpy as np
import pytest

from uamopt import backends, scenario
from uamopt.formulations.p4 import P4Model
from uamopt.physics.kinematics import (
    Reference,
    double_integrator_step,
    horizontal_accel_bound,
    reachable_interval,
)
from uamopt.sim import Simulator, metrics


# ------------------------------------------------------------------ reachable set
def _simulate_speed_capped(v0: float, accels: np.ndarray, dt: float, v_max: float) -> float:
    """Fly a sequence with the policies' speed rule (next speed clipped into [0, v_max],
    i.e. the acceleration shortened) and return the displacement."""
    p, v = np.zeros(1), np.array([v0])
    for a in accels:
        a_ok = (np.clip(v + a * dt, 0.0, v_max) - v) / dt
        p, v = double_integrator_step(p, v, a_ok, dt)
    return float(p[0])


@pytest.mark.parametrize("v0, a_h, T", [(45.0, 4.6, 0.5), (60.0, 4.6, 2.0), (68.0, 4.6, 2.0),
                                        (1.0, 3.0, 1.3), (45.0, 0.5, 5.0), (0.0, 5.0, 3.0),
                                        (70.0, 2.0, 1.0)])
def test_reachable_interval_matches_extreme_sequences(v0, a_h, T) -> None:
    dt, v_max = 0.1, 70.0
    lo, hi = reachable_interval(0.0, v0, T, dt, a_h, v_max)
    n = int(round(T / dt))
    # the extreme sequences: full acceleration / full braking every step (the speed
    # rule turns them into the greedy bang-bang sequences)
    assert _simulate_speed_capped(v0, np.full(n, a_h), dt, v_max) == pytest.approx(hi, abs=1e-9)
    assert _simulate_speed_capped(v0, np.full(n, -a_h), dt, v_max) == pytest.approx(lo, abs=1e-9)
    # no admissible sequence leaves the interval (random and switching bang-bang ones)
    rng = np.random.default_rng(0)
    seqs = [rng.uniform(-a_h, a_h, n) for _ in range(200)]
    seqs += [a_h * np.sign(rng.standard_normal(n)) for _ in range(200)]
    for k in range(n + 1):  # switch from braking to full acceleration at step k
        seqs.append(np.r_[np.full(k, -a_h), np.full(n - k, a_h)])
    d = np.array([_simulate_speed_capped(v0, s, dt, v_max) for s in seqs])
    assert d.min() >= lo - 1e-9 and d.max() <= hi + 1e-9
    if 0 < v0 < v_max and v0 + a_h * T <= v_max and v0 - a_h * T >= 0:
        assert hi - (v0 * T) == pytest.approx(0.5 * a_h * T * T, rel=1e-12)


def test_accel_bound_is_inside_the_qp_octagon() -> None:
    a_max = 5.0
    c8 = a_max * np.cos(np.pi / 8)
    for av in np.linspace(0, c8, 7):
        ah = float(horizontal_accel_bound(a_max, "octagon", av))
        # the corner (ah, av) satisfies every octagon row, and it is tight on one
        assert ah <= c8 + 1e-12 and ah + av <= np.sqrt(2) * c8 + 1e-12
        assert min(c8 - ah, np.sqrt(2) * c8 - ah - av) == pytest.approx(0.0, abs=1e-12)
    assert float(horizontal_accel_bound(a_max, "disc", 3.0)) == pytest.approx(4.0)
    assert float(horizontal_accel_bound(a_max, "octagon", c8 + 0.1)) == 0.0


def test_p4_box_is_the_reachable_set() -> None:
    sc = scenario.default()
    m = P4Model(sc, (200.0, 100.0), (330.0, 200.0), 2.0, ris_vel=(44.0, 0.0), ac_vel=61.0)
    lo, hi = reachable_interval(np.array([200.0, 330.0]), np.array([44.0, 61.0]), 2.0,
                                sc.time.dt_s, sc.planning.accel_mps2, sc.dynamics.v_max_mps)
    np.testing.assert_allclose(m.lower, lo)
    np.testing.assert_allclose(m.upper, hi)
    assert np.all(m.full_lower <= m.lower) and np.all(m.full_upper >= m.upper)
    paper = scenario.paper_literal_loop(sc)
    mp = P4Model(paper, (200.0, 100.0), (330.0, 200.0))
    assert mp.horizon_s == pytest.approx(0.5)
    np.testing.assert_allclose(mp.upper - mp.lower, 35.0)  # v_max T: the paper's C1


# ------------------------------------------------------------- exact P4 on the set
def _level_brute(m: P4Model, target: float, n: int = 20001) -> np.ndarray:
    """Dense samples of {J = target} in the feasible box (closed form x_a(x_r))."""
    lo, hi = m.feasible_box()
    xr = np.linspace(lo[0], hi[0], n) if hi[0] > lo[0] else np.array([lo[0]])
    xa = m.xa_on_level(xr, target)
    ok = np.isfinite(xa) & (xa >= lo[1] - 1e-9) & (xa <= hi[1] + 1e-9)
    return np.column_stack([xr[ok], xa[ok]])


CASES = list(product((0.5, 2.0, 5.0), ("airborne", "stationary"), (1 / 3, 1 / 12), range(6)))


@pytest.mark.parametrize("T, mounting, xi, k", CASES)
def test_lattice_on_reachable_set_vs_brute_force(T, mounting, xi, k) -> None:
    rng = np.random.default_rng(1000 + k)
    ris = {"resolution_xi": xi, "mounting": mounting}
    if mounting == "stationary":
        ris["stationary_position_m"] = [400.0, 100.0]
    sc = scenario.from_mapping({"schema": "uamopt.problem/1", "ris": ris,
                                "planning": {"accel_mps2": float(rng.choice([0.5, 5.0]))}})
    xr = rng.uniform(100, 1800)
    xa = xr + rng.uniform(-300, 300)
    cont = (xr + 45 * T + rng.normal(0, 1), xa + 60 * T + rng.normal(0, 1))
    m = P4Model(sc, (xr, 100.0), (xa, 200.0), T, ris_vel=rng.uniform(40, 50),
                ac_vel=rng.uniform(55, 65), continuation=cont)
    r = backends.get("lattice", "p4").solve(m, {})
    assert r.status.success and r.max_violation == 0.0
    lo, hi = m.feasible_box()
    g = [np.linspace(lo[i], hi[i], 601 if hi[i] > lo[i] else 1) for i in range(2)]
    X = np.stack(np.meshgrid(*g, indexing="ij"), axis=-1).reshape(-1, 2)
    assert r.fun <= float(m.objective_batch(X).min()) + 1e-12  # nobody on the grid beats it
    # the tie-break: the closest point of the chosen level curve to the continuation
    pts = _level_brute(m, r.extras["J_target"])
    d_best = np.min(np.hypot(pts[:, 0] - m.nominal[0], pts[:, 1] - m.nominal[1]))
    d = float(np.hypot(*(r.x - m.nominal)))
    span = max(hi[0] - lo[0], 1e-9) / 20000
    assert d <= d_best + 1e-6 + 2 * span
    assert abs(float(m.j_of(*r.x)) - r.extras["J_target"]) < 1e-9


def test_pso_seed_follows_the_run_seed() -> None:
    sc = scenario.from_mapping({"schema": "uamopt.problem/1", "time": {"duration_s": 3.0}})
    goals = []
    for seed in (0, 0, 1):
        log = Simulator(sc, planner="pso", seed=seed, switching=False).run()
        goals.append([g for s in log.slots for g in s["goals"]])
    assert goals[0] == goals[1]
    assert goals[0] != goals[2]


# ------------------------------------------------------------------ the loop
def test_reference_reaches_goal_at_due_time() -> None:
    ref = Reference(t0=np.array([1.0]), x0=np.array([10.0]), v0=np.array([45.0]),
                    goal=np.array([101.3]), t_due=np.array([3.0]), v_after=np.array([45.0]))
    x, v, a = ref.at(np.array([1.0, 3.0, 4.0]))
    assert x[0] == pytest.approx(10.0) and v[0] == pytest.approx(45.0)
    assert x[1] == pytest.approx(101.3)
    assert x[2] == pytest.approx(101.3 + 45.0) and a[2] == 0.0
    # ZOH integration of the reference's acceleration lands on the goal exactly
    p, vv = np.array([10.0]), np.array([45.0])
    for _ in range(20):
        p, vv = double_integrator_step(p, vv, ref.accel, 0.1)
    assert p[0] == pytest.approx(101.3, abs=1e-9)


@pytest.mark.parametrize("policy", ["gradient", "qp"])
def test_goals_in_reach_and_tracked_at_due_time(policy) -> None:
    sc = scenario.from_mapping({"schema": "uamopt.problem/1", "time": {"duration_s": 12.0}})
    log = Simulator(sc, policy=policy, planner="lattice", seed=0).run()
    gt = metrics.goal_tracking(log)
    assert gt["out_of_reach"] == 0 and gt["n_due_in_flight"] >= 20
    # recompute the due-time errors from the log by hand
    err = []
    for s in log.slots:
        for a, xg, t_due in s["goals"]:
            k = int(round(t_due / log.dt_s))
            if k < log.n_samples and log.active[k, a] and log.sw_state[k, a] != 2:
                err.append(abs(log.pos[k, a, 0] - xg))
    assert gt["p95_error_m"] == pytest.approx(float(np.percentile(err, 95)))
    assert gt["p95_error_m"] <= 1.0


def _read_csv(path) -> dict[str, np.ndarray]:
    with open(path) as f:
        rows = list(csv.DictReader(f))
    return {k: np.array([float(r[k]) for r in rows]) for k in rows[0]}


def test_comfort_and_rate_gain_recomputed_from_files(tmp_path) -> None:
    from uamopt.report.simulate import write_simulation

    sc = scenario.from_mapping({"schema": "uamopt.problem/1", "time": {"duration_s": 8.0}})
    m = write_simulation(sc, tmp_path / "with", planner="lattice", progress=False)
    m0 = write_simulation(sc, tmp_path / "none", planner="none", progress=False)
    d = _read_csv(tmp_path / "with" / "trajectories.csv")
    dt, a_max = sc.time.dt_s, sc.dynamics.a_max_mps2
    t_end = d["t_s"].max()
    c = json.loads((tmp_path / "with" / "metrics.json").read_text())["comfort"]["in_layer"]
    # in-layer samples from t = 2 s, the last (never integrated) sample excluded
    sel = (d["sw_state"] != 2) & (d["t_s"] >= 2.0 - 1e-9) & (d["t_s"] < t_end - 1e-9)
    an = np.hypot(d["ax_mps2"], d["ay_mps2"])[sel]
    assert c["rms_accel_mps2"] == pytest.approx(np.sqrt(np.mean(an**2)), rel=1e-6)
    assert c["p95_accel_mps2"] == pytest.approx(np.percentile(an, 95), rel=1e-6)
    assert c["share_near_max"] == pytest.approx(np.mean(an >= 0.9 * a_max), abs=1e-12)
    assert c["accel_integral_mps"] == pytest.approx(an.sum() * dt, rel=1e-6)
    jerks = []
    for i in np.unique(d["aircraft"]):
        rows = np.flatnonzero((d["aircraft"] == i) & sel)
        t = d["t_s"][rows]
        ax, ay = d["ax_mps2"][rows], d["ay_mps2"][rows]
        nxt = np.isclose(np.diff(t), dt)
        jerks.append(np.hypot(np.diff(ax), np.diff(ay))[nxt] / dt)
    j = np.concatenate(jerks)
    assert c["rms_jerk_mps3"] == pytest.approx(np.sqrt(np.mean(j**2)), rel=1e-6)
    # the rate gain over the flight without planner, from the two trajectory files
    d0 = _read_csv(tmp_path / "none" / "trajectories.csv")
    r1 = np.nanmean(d["rate_mbps"])
    r0 = np.nanmean(d0["rate_mbps"])
    assert m["rate_gain"]["relative"] == pytest.approx(r1 / r0 - 1.0, rel=1e-6, abs=1e-9)
    assert m0["rate_gain"]["relative"] == 0.0


def test_paper_literal_loop_is_one_call_away() -> None:
    sc = scenario.paper_literal_loop(scenario.default())
    assert (sc.planning.reach, sc.planning.goal, sc.planning.horizon_s) == ("paper", "fixed", None)
    log = Simulator(sc.model_copy(update={"time": sc.time.model_copy(
        update={"duration_s": 3.0})}), planner="lattice", seed=0).run()
    # the paper's goals are far outside what the aircraft can reach in a slot
    assert metrics.goal_tracking(log)["out_of_reach"] > 0
