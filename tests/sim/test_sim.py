"""End-to-end checks of the simulator (uamopt.sim) and the report writer."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest

from uamopt.errors import InputError
from uamopt.scenario import Scenario
from uamopt.sim import SimulationError, Simulator

H_TOL_M = 1.0  # height tolerance around the layer when not switching [m]


def _sc(**sections) -> Scenario:
    base = {"time": {"duration_s": 8.0}}
    base.update(sections)
    return Scenario.model_validate(base)


def _busy() -> Scenario:
    """Dense paper-like traffic that produces conflicts and switches quickly."""
    return _sc(time={"duration_s": 20.0},
               layer_switching={"p_ls": 0.8, "backoff_window_initial": 1},
               aircraft={"generator": {"n_per_layer": 8, "spacing_m": 120.0, "jitter_m": 3.0,
                                       "seed": 0}},  # placement pinned; seed= drives the rest
               cpf={"w_attr": 1.0, "w_goal": 0.3})


@pytest.fixture(scope="module")
def busy_log():
    return Simulator(_busy(), planner="lattice", seed=1).run()


def test_invariants(busy_log) -> None:
    sc = _busy()
    log = busy_log
    heights = np.asarray(sc.layers.heights_m)
    flying = log.active & (log.sw_state != 2)
    dh = np.abs(log.pos[..., 1] - heights[log.layer])
    assert np.all(dh[flying] <= H_TOL_M)
    sp = np.linalg.norm(log.vel, axis=-1)[log.active]
    assert np.all(sp <= sc.dynamics.v_max_mps + 1e-9)
    acc = np.linalg.norm(log.accel, axis=-1)[log.active]
    assert np.all(acc <= sc.dynamics.a_max_mps2 + 1e-9)
    assert np.all(log.vel[..., 0][log.active] >= -1e-12)  # flies ahead


def test_switches_happen_and_land(busy_log) -> None:
    sc = _busy()
    log = busy_log
    done = log.events_of("complete")
    assert len(done) >= 1, "the busy scenario should complete at least one switch"
    for e in done:
        assert abs(e["h_m"] - sc.layers.heights_m[e["target"]]) < 1e-3
        assert abs(e["vx_mps"] - sc.layers.speeds_mps[e["target"]]) < 1e-6
        assert abs(e["vy_mps"]) < 1e-3
    starts = log.events_of("start")
    for e in done:  # the switch lasted its plan, between t_ls and t_ls + 2 dt
        s = [a for a in starts if a["aircraft"] == e["aircraft"] and a["t_s"] < e["t_s"]][-1]
        dur = e["t_s"] - s["t_s"]
        assert s["t_ls_s"] - 1e-9 <= dur < s["t_ls_s"] + 2 * sc.time.dt_s + 1e-9


def test_same_seed_same_trajectories_different_seed_different_backoffs() -> None:
    sc = _busy()
    a = Simulator(sc, planner="none", seed=7).run()
    b = Simulator(sc, planner="none", seed=7).run()
    np.testing.assert_array_equal(a.pos, b.pos)
    assert a.events == b.events
    c = Simulator(sc, planner="none", seed=8).run()
    ba = [(e["step"], e["aircraft"], e["backoff_steps"]) for e in a.events_of("backoff")]
    bc = [(e["step"], e["aircraft"], e["backoff_steps"]) for e in c.events_of("backoff")]
    assert ba and bc and ba != bc


def test_two_simulations_interleaved_are_independent() -> None:
    sc = _busy()
    s1, s2 = Simulator(sc, planner="none", seed=3), Simulator(sc, planner="none", seed=3)
    l1 = s1.run()
    l2 = s2.run()
    np.testing.assert_array_equal(l1.pos, l2.pos)


def test_start_in_conflict_is_input_error() -> None:
    sc = _sc(aircraft={"list": [{"x_m": 100.0, "layer": 1}, {"x_m": 130.0, "layer": 1},
                                {"x_m": 500.0, "layer": 2}]})
    with pytest.raises(InputError, match="aircraft") as exc:
        Simulator(sc, planner="none")
    assert exc.value.field == "aircraft"


def test_missing_ris_carrier_is_input_error() -> None:
    sc = _sc(aircraft={"list": [{"x_m": 100.0, "layer": 2}, {"x_m": 400.0, "layer": 2}]})
    with pytest.raises(InputError, match="low layer"):
        Simulator(sc, planner="none")
    # with a stationary RIS no carrier is needed
    sc2 = _sc(aircraft={"list": [{"x_m": 100.0, "layer": 2}, {"x_m": 400.0, "layer": 2}]},
              ris={"mounting": "stationary", "stationary_position_m": [400.0, 100.0]})
    log = Simulator(sc2, planner="none").run()
    assert np.all(np.isfinite(log.rate_bps[:, :2][log.active[:, :2]]))


def test_nan_in_state_names_step_and_aircraft() -> None:
    sc = _sc()

    def bad_policy(st, fields):
        a = fields.accel.copy()
        if st.step == 5:
            a[3] = np.nan
        return a

    with pytest.raises(SimulationError, match=r"step 5 .*aircraft \[3\]"):
        Simulator(sc, policy=bad_policy, planner="none").run()


def test_planner_failure_keeps_last_goal(monkeypatch) -> None:
    # P4 over one slot: every slot re-plans, so the second slot's solves fail
    sc = _sc(time={"duration_s": 2.0}, planning={"horizon_s": 0.5})
    sim = Simulator(sc, planner="lattice")
    real = sim.planner.backend
    calls = {"n": 0}

    def flaky(model, settings):
        calls["n"] += 1
        if calls["n"] > 5:  # the first slot succeeds, then everything fails
            raise RuntimeError("solver crashed")
        return real.run(model, settings)

    sim.planner.backend = dataclasses.replace(real, run=flaky)
    log = sim.run()
    fails = log.events_of("planner_failure")
    assert fails and "solver crashed" in fails[0]["message"]
    assert log.slots[1]["failures"] == log.slots[1]["n_pairs"]
    k1 = log.slots[1]["step"]
    served = np.isfinite(log.goal[0, :, 0])
    np.testing.assert_array_equal(log.goal[k1, served], log.goal[0, served])


@pytest.mark.parametrize("policy", ["gradient", "qp"])
def test_fifty_per_layer_runs_to_the_end(policy) -> None:
    sc = _sc(time={"duration_s": 3.0},
             aircraft={"generator": {"n_per_layer": 50, "spacing_m": 36.0, "jitter_m": 1.0,
                                     "x0_m": 10.0}},
             airspace={"x_max_m": 4000.0},
             safety={"leader_decel_mps2": 4.0, "follower_decel_mps2": 3.9,
                     "detect_delay_s": 0.1, "react_delay_s": 0.2})
    log = Simulator(sc, policy=policy, planner="lattice", seed=0).run()
    assert log.n_written == sc.time.n_steps + 1
    assert np.all(np.isfinite(log.pos)) and np.all(np.isfinite(log.vel))


def test_write_simulation_files(tmp_path) -> None:
    from uamopt.report.simulate import write_simulation

    m = write_simulation(_sc(time={"duration_s": 3.0}), tmp_path, planner="lattice",
                         progress=False)
    assert (tmp_path / "events.jsonl").exists()
    for name in ("trajectories.csv", "metrics.json", "trajectories.png",
                 "velocity.png", "fields.png", "data_rate.png"):
        assert (tmp_path / name).stat().st_size > 0, name
    mj = json.loads((tmp_path / "metrics.json").read_text())
    assert set(mj) >= {"ipr", "min_separation_m", "n_layer_switches"}
    assert {float(k): v for k, v in mj["ipr"].items()} == m["ipr"]
    assert all(0.0 <= v <= 1.0 for v in mj["ipr"].values())
    assert not list(tmp_path.glob(".*"))  # no temporary files left behind
    # time stamps are step * dt rounded to 1 ns, without binary noise; docs/outputs.md
    dt = mj["run"]["dt_s"]
    records = [json.loads(line) for name in ("events.jsonl", "slots.jsonl")
               for line in (tmp_path / name).read_text().splitlines()]
    assert len(records) >= 6
    for r in records:
        assert r["t_s"] == float(f"{r['step'] * dt:.9f}"), r


def test_time_stamp_removes_binary_noise() -> None:
    from uamopt.io import time_stamp, time_stamped

    # an exit time of the default flight as the simulator accumulates it (k * dt + dt)
    assert time_stamp(22.300000000000004) == 22.3
    assert json.dumps(time_stamped({"t_s": 0.1 + 0.2, "step": 3})) == '{"t_s": 0.3, "step": 3}'
    assert time_stamp(1234.5678901234) == 1234.567890123  # 1 ns resolution kept
    assert time_stamped({"step": 3}) == {"step": 3}


def test_landed_aircraft_stays_in_its_layer() -> None:
    """After a switch the CPF takes over from level flight: the comfort filter must not
    carry the plan's last (vertical braking) acceleration on, which flew landed aircraft
    20-70 m back out of their layer (paper geometry, 5 per layer, gradient policy)."""
    sc = _sc(time={"duration_s": 20.0}, airspace={"x_max_m": 4000.0},
             aircraft={"allow_start_in_conflict": True,
                       "generator": {"placement": "uniform", "n_per_layer": 5, "seed": 5}})
    log = Simulator(sc, planner="none", seed=5).run()
    assert log.events_of("complete"), "the case should complete a switch"
    heights = np.asarray(sc.layers.heights_m)
    flying = log.active & (log.sw_state != 2)
    dh = np.abs(log.pos[..., 1] - heights[log.layer])
    assert np.all(dh[flying] <= H_TOL_M)
class _Watcher:
    """Records what each observer hook sees (and only reads the state)."""

    def __init__(self) -> None:
        self.slots: list[tuple[dict, list]] = []
        self.conflicts: list[tuple[int, int]] = []
        self.steps: list[tuple[int, np.ndarray]] = []

    def on_slot(self, sim, record, solved) -> None:
        self.slots.append((record, list(solved)))

    def on_conflicts(self, sim, pairs, d_safe) -> None:
        assert d_safe.shape == (sim.state.n,)
        self.conflicts.append((sim.state.step, len(pairs[0])))

    def on_step(self, sim, fields, accel) -> None:
        self.steps.append((sim.state.step, accel.copy()))


def test_observers_see_the_loop_and_change_nothing() -> None:
    sc = _busy()
    plain = Simulator(sc, planner="lattice", seed=1).run()
    w = _Watcher()
    sim = Simulator(sc, planner="lattice", seed=1, observers=[w])
    log = sim.run()
    np.testing.assert_array_equal(log.pos, plain.pos)  # observing is not flying
    assert log.events == plain.events
    n, chi = sc.time.n_steps, sc.time.chi
    assert [s for s, _ in w.steps] == list(range(n + 1))
    assert [s for s, _ in w.conflicts] == list(range(n))
    # every 3-D conflict sample the events report is seen before Alg. 3 decides
    assert any(c for _, c in w.conflicts) and log.events_of("conflict_start")
    assert [r for r, _ in w.slots] == log.slots and len(w.slots) == n // chi
    for rec, solved in w.slots:
        # pairs kept (goals not due) or leaving the airspace are not solved (docs/planning.md)
        kept = rec["status"].get("kept", 0) + rec["status"].get("exiting", 0)
        assert len(solved) == rec["n_pairs"] - kept
        for i, k, model in solved:  # the planner's own pairs and models
            assert model.x_now[1] == pytest.approx(log.pos[rec["step"], k, 0])
            if i >= 0:
                assert model.x_now[0] == pytest.approx(log.pos[rec["step"], i, 0])
    # the accelerations handed to on_step are the policy's, before the limits
    k0, a0 = w.steps[0]
    applied = log.accel[k0]
    assert a0.shape == applied.shape and np.all(np.isfinite(a0[log.active[k0]]))


def test_start_flies_a_fork_from_another_state() -> None:
    sc = _busy()
    kept = {}

    class At:
        @staticmethod
        def on_conflicts(sim, pairs, d_safe) -> None:
            if sim.state.step == 30:
                kept["state"] = sim.state.copy()

    whole = Simulator(sc, planner="none", seed=1, observers=[At()])
    log = whole.run()
    fork = Simulator(sc, planner="none", seed=1, start=kept["state"])
    assert fork.state.step == 0 and fork.state is not kept["state"]
    np.testing.assert_array_equal(fork.state.pos, log.pos[30])
    flog = fork.run()
    np.testing.assert_array_equal(flog.pos[0], log.pos[30])
