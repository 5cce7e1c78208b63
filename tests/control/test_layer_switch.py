"""Alg. 3 checks (uamopt.control.layer_switch) on small hand-made states."""

from __future__ import annotations

import numpy as np
import pytest

from uamopt.control.layer_switch import LayerSwitcher, count_within, trigger_probability
from uamopt.fleet import IDLE, PENDING, SWITCHING, initial_state
from uamopt.params import d_safe_of
from uamopt.scenario import Scenario

SC = Scenario()


def test_trigger_probabilities_text_and_listing() -> None:
    f = np.array([True, False, True, False])
    r = np.array([False, True, True, False])
    np.testing.assert_allclose(trigger_probability(f, r, 0.4, "text"), [0.4, 0.4, 0.8, 0.0])
    np.testing.assert_allclose(trigger_probability(f, r, 0.4, "listing"), [0.8, 0.8, 0.4, 0.0])
    np.testing.assert_allclose(trigger_probability(f, r, 0.7, "text"), [0.7, 0.7, 1.0, 0.0])


def test_count_within_bruteforce() -> None:
    rng = np.random.default_rng(1)
    kq, xq = rng.integers(0, 3, 30), rng.uniform(0, 1000, 30)
    kc, xc = rng.integers(0, 3, 50), rng.uniform(0, 1000, 50)
    got = count_within(kq, xq, kc, xc, 120.0)
    want = [(np.abs(xc - x) <= 120.0)[kc == k].sum() for k, x in zip(kq, xq, strict=False)]
    np.testing.assert_array_equal(got, want)


def _state_two_in_conflict():
    sc = Scenario.model_validate({"layer_switching": {"p_ls": 1.0}})
    st = initial_state(sc)
    # aircraft 1 (low layer) creeps up to 40 m behind aircraft 2 (d_safe 72 m): conflict
    st.pos[1, 0] = st.pos[2, 0] - 40.0
    return sc, st


def _conf(st, sc):
    from uamopt.physics.safety import conflicts, effective_layers

    return conflicts(st.pos[:, 0], effective_layers(st.layer, st.in_layer),
                     d_safe_of(st.vel[:, 0], sc))


def test_request_backoff_cancel_and_start() -> None:
    sc, st = _state_two_in_conflict()
    sw = LayerSwitcher(sc)
    rng = np.random.default_rng(0)
    fc, rc = _conf(st, sc)
    ev = sw.update(st, fc, rc, rng, 0.0)
    kinds = [e["type"] for e in ev]
    # both members of the pair request (p = 1); each hears the other's new request: back-off
    assert kinds.count("request") == 2 and kinds.count("backoff") == 2
    assert set(np.flatnonzero(st.sw_state == PENDING)) == {1, 2}
    assert np.all(st.window[[1, 2]] == 2 * sc.layer_switching.backoff_window_initial)
    assert np.all(st.target[[1, 2]] == 2)  # up: the ground is not a cruise layer
    # separation restored -> both cancel and the window resets
    st.pos[1, 0] = st.pos[2, 0] - 100.0
    fc, rc = _conf(st, sc)
    st.step = 1
    ev = sw.update(st, fc, rc, rng, 0.1)
    assert [e["type"] for e in ev].count("cancel") == 2
    assert np.all(st.sw_state == IDLE) and np.all(st.window == sc.layer_switching.backoff_window_initial)


def test_switch_reaches_target_layer_at_target_speed() -> None:
    from uamopt.physics.kinematics import double_integrator_step

    sc, st = _state_two_in_conflict()
    sw = LayerSwitcher(sc)
    st.sw_state[1], st.target[1] = PENDING, 2
    st.backoff[1] = 1
    st.req_step[1] = -1
    # keep aircraft 2 from requesting: lift the conflict for it only by marking it gone
    st.active[2] = False
    fc = np.zeros(st.n, bool)
    fc[1] = True
    ev = sw.update(st, fc, np.zeros(st.n, bool), np.random.default_rng(0), 0.0)
    assert [e["type"] for e in ev] == ["start"]
    assert st.sw_state[1] == SWITCHING
    n_steps = int(st.sw_n[1])
    t_ls = next(e["t_ls_s"] for e in ev)
    assert t_ls <= n_steps * sc.time.dt_s < t_ls + 2 * sc.time.dt_s
    done = []
    for _k in range(n_steps):
        a = sw.accelerations(st)
        assert np.linalg.norm(a[1]) <= sc.dynamics.a_max_mps2 + 1e-9
        st.pos, st.vel = double_integrator_step(st.pos, st.vel, a, sc.time.dt_s)
        done += sw.advance(st, 0.0)
    assert [e["type"] for e in done] == ["complete"]
    assert st.layer[1] == 2 and st.sw_state[1] == IDLE
    np.testing.assert_allclose(st.pos[1, 1], sc.layers.heights_m[2], atol=1e-6)
    np.testing.assert_allclose(st.vel[1], [sc.layers.speeds_mps[2], 0.0], atol=1e-9)


# ------------------------------------------------------- arrival-gap check (gap-checked)
def _landing_setup(check: bool, slot_offset_m: float):
    """Aircraft 1 (low layer) in conflict with 2 ahead of it; layer 2 holds one aircraft
    (5) placed ``slot_offset_m`` ahead of 1's predicted landing point at landing time; the
    other aircraft are moved far away (inactive)."""
    sc = Scenario.model_validate({"layer_switching": {"p_ls": 1.0,
                                                       "policy": "gap-checked" if check else "paper-text"}})
    st = initial_state(sc)
    st.pos[1, 0] = st.pos[2, 0] - 40.0  # conflict (d_safe 72 m)
    keep = [1, 2, 5]
    st.active[:] = False
    st.active[keep] = True
    sw = LayerSwitcher(sc)
    T, x_arr = sw.landing(st, np.array([1]), np.array([2]))
    v5 = sc.layers.speeds_mps[2]
    st.vel[5, 0] = v5
    st.pos[5, 0] = x_arr[0] + slot_offset_m - v5 * T[0]
    return sc, st, sw


def _fly_until_landed(sc, st, sw, i: int, max_steps: int = 400):
    """Run Alg. 3 with constant-speed CPF-free layer flight; returns the events and the
    first conflicts after ``i`` lands (front, rear masks)."""
    from uamopt.physics.kinematics import double_integrator_step

    rng = np.random.default_rng(0)
    events = []
    for k in range(max_steps):
        st.step = k
        fc, rc = _conf(st, sc)
        # aircraft 2 never switches: only 1 requests (keeps the case one-sided)
        fc[2] = rc[2] = False
        events += sw.update(st, fc, rc, rng, k * sc.time.dt_s)
        a = np.where((st.sw_state == SWITCHING)[:, None], sw.accelerations(st), 0.0)
        st.pos, st.vel = double_integrator_step(st.pos, st.vel, a, sc.time.dt_s)
        done = sw.advance(st, (k + 1) * sc.time.dt_s)
        events += done
        if any(e["type"] == "complete" and e["aircraft"] == i for e in done):
            return events, _conf(st, sc)
        if k > 60 and not np.any(st.sw_state == SWITCHING):
            return events, None
    return events, None


def test_landing_prediction_is_exact() -> None:
    sc, st, sw = _landing_setup(False, 500.0)
    T, x_arr = sw.landing(st, np.array([1]), np.array([2]))
    st.sw_state[1], st.target[1], st.backoff[1] = PENDING, 2, 1
    ev, conf = _fly_until_landed(sc, st, sw, 1)
    start = next(e for e in ev if e["type"] == "start")
    done = next(e for e in ev if e["type"] == "complete")
    np.testing.assert_allclose(done["t_s"] - start["t_s"], T[0], atol=1e-9)
    np.testing.assert_allclose(st.pos[1, 0], x_arr[0], atol=1e-6)


def test_arrival_gap_check_prevents_landing_conflict() -> None:
    # the predicted landing slot is 30 m behind aircraft 5 (d_safe(60 m/s) = 112 m)
    sc, st, sw = _landing_setup(False, 30.0)
    ev, conf = _fly_until_landed(sc, st, sw, 1)
    assert conf is not None, "paper rule: the switch must happen"
    fc, _ = conf
    assert fc[1], "paper rule (no gap check): aircraft 1 lands in conflict behind 5"
    # with the check: no request while the slot is taken; 1 (45 m/s) drifts back relative
    # to 5 (60 m/s), so the slot behind 5 frees up later and 1 then lands clear of it
    sc, st, sw = _landing_setup(True, 30.0)
    ev, conf = _fly_until_landed(sc, st, sw, 1)
    kinds = [e["type"] for e in ev]
    n_blocked = kinds.index("request")
    assert n_blocked > 10 and set(kinds[:n_blocked]) == {"request_blocked"}
    assert conf is not None, "the switch happens once the slot is free"
    fc, rc = conf
    assert not fc[1] and not rc[1] and st.layer[1] == 2
    assert st.pos[5, 0] - st.pos[1, 0] >= d_safe_of(st.vel[1:2, 0], sc)[0]


def test_arrival_gap_rule_both_sides() -> None:
    ds_hi = 112.28571429  # d_safe at 60 m/s
    for off, free in [(ds_hi + 1.0, True), (ds_hi - 1.0, False), (-(ds_hi + 1.0), True),
                      (-(ds_hi - 1.0), False), (2000.0, True)]:
        sc, st, sw = _landing_setup(True, off)
        got = sw.arrival_free(st, np.array([1]), np.array([2]))[0]
        assert got == free, (off, got)
    # a slower follower in the target layer is not held at its speed: the stable field
    # pulls it up to the layer's 60 m/s, so it is judged at its reach and at that speed
    sc, st, sw = _landing_setup(True, -80.0)
    T, x_arr = sw.landing(st, np.array([1]), np.array([2]))
    st.vel[5, 0] = 45.0  # d_safe 72 m < 80 m: free at constant speed
    st.pos[5, 0] = x_arr[0] - 80.0 - 45.0 * T[0]
    assert not sw.arrival_free(st, np.array([1]), np.array([2]))[0]
    k = int(round(T[0] / sc.time.dt_s))
    _, d_hi, v_top = sw.member_reach(st, k)
    assert v_top[5] == pytest.approx(60.0) and d_hi[k, 5] > 45.0 * T[0] + 50.0
    for margin, free in ((1.0, True), (-1.0, False)):
        st.pos[5, 0] = x_arr[0] - ds_hi - margin - d_hi[k, 5]
        assert sw.arrival_free(st, np.array([1]), np.array([2]))[0] == free
    assert not sw.arrival_free(st, np.array([1]), np.array([-1]))[0]


def test_arrival_gap_counts_aircraft_switching_into_the_layer() -> None:
    sc, st, sw = _landing_setup(True, 3000.0)  # layer member far away: slot free
    assert sw.arrival_free(st, np.array([1]), np.array([2]))[0]
    # aircraft 3 (low layer, level with 1) is already on a switch into layer 2: it lands
    # at (almost) the same point as 1 would
    st.active[3] = True
    st.pos[3, 0] = st.pos[1, 0] + 20.0
    st.vel[3, 0] = st.vel[1, 0]
    st.target[3] = 2
    sw._start(st, np.array([3]), lambda *a, **k: None)
    assert st.sw_state[3] == SWITCHING
    assert not sw.arrival_free(st, np.array([1]), np.array([2]))[0]
    # after 3 has flown half its plan, the prediction is unchanged (exact plan end)
    from uamopt.physics.kinematics import double_integrator_step

    # (1 flies on at constant speed: it would now land 15 m/s x 4.6 s later relative to 3,
    # i.e. ~50 m ahead of it, still inside 3's d_safe of 112 m)
    for _ in range(int(st.sw_n[3]) // 2):
        a = sw.accelerations(st)
        st.pos[3], st.vel[3] = double_integrator_step(st.pos[3], st.vel[3], a[3], sc.time.dt_s)
        st.pos[1, 0] += st.vel[1, 0] * sc.time.dt_s
        st.sw_k[3] += 1
    assert not sw.arrival_free(st, np.array([1]), np.array([2]))[0]


def test_gap_checked_aborts_a_request_whose_gap_closed() -> None:
    sc, st, sw = _landing_setup(True, 30.0)
    st.sw_state[1], st.target[1], st.backoff[1] = PENDING, 2, 3  # pending, slot now taken
    fc = np.zeros(st.n, bool)
    fc[1] = True
    ev = sw.update(st, fc, np.zeros(st.n, bool), np.random.default_rng(0), 0.0)
    # aborted, back to IDLE; still in conflict it draws again (p_ls = 1), finds no free slot
    assert [e["type"] for e in ev] == ["abort", "request_blocked"]
    assert st.sw_state[1] == IDLE and st.target[1] == -1
    # the same request with the slot free counts down and starts when ready
    sc, st, sw = _landing_setup(True, 500.0)
    st.sw_state[1], st.target[1], st.backoff[1] = PENDING, 2, 1
    ev = sw.update(st, fc, np.zeros(st.n, bool), np.random.default_rng(0), 0.0)
    assert [e["type"] for e in ev] == ["start"] and st.sw_state[1] == SWITCHING


def _reach_by_hand(sc, st, i: int, t: float) -> tuple[float, float, float]:
    """Member i's displacement bounds after t [s] and its fastest speed, stepped by hand:
    speed band (own, neighbours', the attraction/stable balance), acceleration ramp of the
    comfort filter (lifted in conflict), a_max, zero-order hold; then the repulsive
    field's loss / gain against flying on at its speed (half the way to d_safe, or the
    field's lag), within braking to a stop / accelerating to v_max at a_max."""
    dt, a_max = sc.time.dt_s, sc.dynamics.a_max_mps2
    x, v = st.pos[:, 0], st.vel[:, 0]
    same = [j for j in range(st.n) if j != i and st.active[j] and st.sw_state[j] != SWITCHING
            and st.layer[j] == st.layer[i]]
    ahead = [j for j in same if (x[j], j) > (x[i], i)]
    behind = [j for j in same if (x[j], j) < (x[i], i)]
    f = min(ahead, key=lambda j: (x[j], j)) if ahead else None
    r = max(behind, key=lambda j: (x[j], j)) if behind else None
    band = [v[i]] + ([v[f]] if f is not None else []) + ([v[r]] if r is not None else [])
    ds_i = d_safe_of(np.array([v[i]]), sc)[0]
    e = max((x[f] - x[i]) - ds_i, 0.0) if f is not None else 0.0
    v_eq = min(sc.layers.speeds_mps[st.layer[i]] + sc.cpf.w_attr / sc.cpf.w_stab * e,
               sc.dynamics.v_max_mps)
    v_hi, v_lo = max(band + [v_eq]), max(min(band + [v_eq]), 0.0)

    def field(gap: float, ds: float) -> tuple[float, float]:  # (d_safe - gap, |a| of F_repu)
        if gap >= ds:
            return 0.0, 0.0
        d = max(gap, 1.0)
        return ds - gap, sc.cpf.w_repu * 2.0 * (1.0 / d - 1.0 / ds) / (d * d)

    c_f, a_f = field(x[f] - x[i], ds_i) if f is not None else (0.0, 0.0)
    c_r, a_r = field(x[i] - x[r], d_safe_of(np.array([v[r]]), sc)[0]) if r is not None \
        else (0.0, 0.0)
    repelled = c_f > 0 or c_r > 0
    jdt = np.inf if repelled else sc.cpf.jerk_max_mps3 * dt
    a0 = min(max(st.accel_prev[i, 0], -a_max), a_max)
    n = int(round(t / dt))
    out = []
    for sign, cap in ((1.0, v_hi), (-1.0, v_lo)):
        vv, d, d_hard, v_hard = v[i], 0.0, 0.0, v[i]
        for k in range(n):
            a = sign * min(sign * a0 + (k + 1) * jdt, a_max)
            v_next = min(vv + a * dt, cap) if sign > 0 else max(vv + a * dt, cap)
            d += 0.5 * (vv + v_next) * dt
            vv = v_next
            h_next = min(v_hard + a_max * dt, sc.dynamics.v_max_mps) if sign > 0 \
                else max(v_hard - a_max * dt, 0.0)
            d_hard += 0.5 * (v_hard + h_next) * dt
            v_hard = h_next
        tau = 1.0 / (2.0 * sc.cpf.w_stab)
        lag = tau * (t - tau * (1.0 - np.exp(-t / tau)))
        if sign > 0 and c_r > 0:
            d = min(d_hard, max(d, v[i] * t + min(c_r / 2, a_r * lag)))
        if sign < 0 and c_f > 0:
            d = max(d_hard, min(d, v[i] * t - min(c_f / 2, a_f * lag)))
        out.append(d)
    return out[1], out[0], v_hi


def _random_layers(rng, policy: str, n_per_layer: int, x_max: float, dv: float):
    """Two layers of ``n_per_layer`` at random positions in [0, x_max] and speeds within
    ``dv`` of their layer's, with random last accelerations."""
    sc = Scenario.model_validate({"layer_switching": {"policy": policy},
                                  "aircraft": {"generator": {"n_per_layer": n_per_layer}},
                                  "airspace": {"x_max_m": 20000.0}})
    st = initial_state(sc)
    n = st.n
    st.pos[:, 0] = rng.uniform(0, x_max, n)
    speeds = np.asarray(sc.layers.speeds_mps)
    st.vel[:, 0] = speeds[st.layer] + rng.uniform(-dv, dv, n)
    st.accel_prev[:, 0] = rng.uniform(-2, 2, n)
    return sc, st, LayerSwitcher(sc)


def test_arrival_free_matches_bruteforce() -> None:
    rng = np.random.default_rng(3)
    sc, st, sw = _random_layers(rng, "gap-checked", 40, 8000.0, 5.0)
    n = st.n
    speeds = np.asarray(sc.layers.speeds_mps)
    # a few aircraft already switching (into the other layer), part-way through
    for i in rng.choice(n, 6, replace=False):
        st.target[i] = 3 - st.layer[i]
        sw._start(st, np.array([i]), lambda *a, **k: None)
        st.sw_k[i] = rng.integers(0, st.sw_n[i])
    q = np.flatnonzero(st.sw_state != SWITCHING)
    tg = 3 - st.layer[q]
    got = sw.arrival_free(st, q, tg)
    T, xa = sw.landing(st, q, tg)
    reach = {}
    want = []
    for L, t, x in zip(tg, T, xa, strict=True):
        ok = True
        for j in range(n):
            if st.sw_state[j] != SWITCHING and st.layer[j] == L:
                key = (j, round(t / sc.time.dt_s))
                if key not in reach:
                    reach[key] = _reach_by_hand(sc, st, j, t)
                d_lo, d_hi, v_top = reach[key]
                lo, hi = st.pos[j, 0] + d_lo, st.pos[j, 0] + d_hi
            elif st.sw_state[j] == SWITCHING and st.target[j] == L:
                R = (st.sw_n[j] - st.sw_k[j]) * sc.time.dt_s
                e = st.pos[j, 0] + st.vel[j, 0] * R + 0.5 * st.sw_ax[j] * R * R
                lo = hi = e - speeds[L] * (R - t)
                v_top = speeds[L]
            else:
                continue
            # blocked if some point of j's interval is within d_safe(v_L) ahead of the
            # landing point or within j's own d_safe (at its fastest) behind it
            if lo - x < d_safe_of(speeds[L:L + 1], sc)[0] and hi - x > -d_safe_of(
                    np.array([v_top]), sc)[0]:
                ok = False
        want.append(ok)
    np.testing.assert_array_equal(got, want)
    assert 0 < got.sum() < got.size  # the random case exercises both outcomes


def test_member_reach_covers_the_flown_displacements() -> None:
    """The CPF's layer traffic ends up within the reach predicted from a sample far more
    often than at constant speed (paper geometry, 20 per layer, no switching, 9.3 s ahead:
    the length of a switch). Measured: 98.6 % inside within 1 m (91 % before the
    repulsive field's loss / gain was part of the reach: aircraft braked by it below every
    neighbour's speed) against 12 % within 1 m of constant speed (docs/simulator.md)."""
    from uamopt.sim import Simulator

    sc = Scenario.model_validate({
        "time": {"duration_s": 20.0}, "airspace": {"x_max_m": 4000.0},
        "layer_switching": {"enabled": False},
        "aircraft": {"allow_start_in_conflict": True,
                     "generator": {"placement": "uniform", "n_per_layer": 20, "seed": 0}}})
    log = Simulator(sc, planner="none", seed=0).run()
    sw = LayerSwitcher(sc)
    st = initial_state(sc, 0)
    K = 93
    inside = const = total = 0
    for k in range(0, log.n_samples - K, 10):
        st.pos, st.vel = log.pos[k].copy(), log.vel[k].copy()
        st.accel_prev = log.accel[k - 1].copy() if k else np.zeros_like(st.pos)
        d_lo, d_hi, _ = sw.member_reach(st, K)
        moved = log.pos[k + K, :, 0] - log.pos[k, :, 0]
        inside += int(np.sum((moved >= d_lo[K] - 1.0) & (moved <= d_hi[K] + 1.0)))
        const += int(np.sum(np.abs(moved - st.vel[:, 0] * K * sc.time.dt_s) <= 1.0))
        total += st.n
    assert inside >= 0.97 * total
    assert const <= 0.5 * total  # constant speed would not do


def _fly_alone(m: int, dv: float, n_states: int, seed: int):
    """Monte-Carlo of the repulsive field's reach: ``m`` aircraft alone in each flight
    layer, each gap uniform in [1 m, d_safe), speeds within ``dv`` of the layer's, random
    last accelerations; flown 9.3 s by the simulator's own CPF flight
    (:meth:`LayerSwitcher.flown`). Returns, per aircraft, the largest distance outside
    the reach over every step, with the repulsive field and without it (the envelope
    alone: the same scenario with ``w_repu = 0``), and whether it is repelled now."""
    def scenario(w_repu: float | None = None) -> Scenario:
        return Scenario.model_validate({
            "airspace": {"x_max_m": 1e5}, "layer_switching": {"policy": "assignment"},
            **({"cpf": {"w_repu": w_repu}} if w_repu is not None else {}),
            "aircraft": {"allow_start_in_conflict": True,
                         "list": [{"x_m": 100.0 + 10.0 * j, "layer": L}
                                  for L in (1, 2) for j in range(m)]}})
    sc = scenario()
    sw, sw_env = LayerSwitcher(sc), LayerSwitcher(scenario(0.0))
    rng = np.random.default_rng(seed)
    K = 93
    out, out_env, repelled = [], [], []
    for _ in range(n_states):
        st = initial_state(sc)
        st.vel[:, 0] = np.asarray(sc.layers.speeds_mps)[st.layer] + rng.uniform(-dv, dv, st.n)
        ds = d_safe_of(st.vel[:, 0], sc)
        for L in range(2):
            x = 100.0
            for j in range(L * m, (L + 1) * m):
                st.pos[j, 0] = x
                x += rng.uniform(1.0, ds[j])
        st.accel_prev[:, 0] = rng.uniform(-2, 2, st.n)
        reach = [sw.member_reach(st, K), sw_env.member_reach(st, K)]
        c_f, c_r, _, _ = sw._repulsion(st, sw._possible_neighbours(st, None))
        worst = np.full((2, st.n), -np.inf)
        s, x0 = st, st.pos[:, 0].copy()
        for k in range(1, K + 1):
            s = sw.flown(s, 1)
            moved = s.pos[:, 0] - x0
            for w, (lo, hi, _) in zip(worst, reach, strict=True):
                np.maximum(w, np.maximum(lo[k] - moved, moved - hi[k]), out=w)
        out.append(worst[0])
        out_env.append(worst[1])
        repelled.append((c_f > 0) | (c_r > 0))
    return np.concatenate(out), np.concatenate(out_env), np.concatenate(repelled)


def test_member_reach_covers_a_repelled_pair_flown_alone() -> None:
    """The repulsive field's loss / gain (member_reach) against the flight of a repelled
    pair: at the layer's speed every step of every pair is inside (within 1 m; the
    envelope alone holds 0-12 %); with speeds within +-3 m/s of it 75-84 % (the envelope
    alone 28-34 %: a closing pair first matches speeds); chains of three share their
    openings unevenly (70-81 %, docs/simulator.md "Decisions")."""
    out, env, rep = _fly_alone(2, 0.0, 8, 1)
    assert np.all(rep) and np.all(out <= 1.0)
    assert np.mean(env <= 1.0) < 0.2
    out, env, rep = _fly_alone(2, 3.0, 8, 2)
    assert np.all(rep) and np.mean(out <= 1.0) >= 0.7 > 0.4 >= np.mean(env <= 1.0)


def test_departure_reach_covers_every_subset_leaving() -> None:
    """The reach with ``gone`` (who may leave) contains the reach computed with any subset
    of them actually gone (marked switching), and equals today's without ``gone``."""
    rng = np.random.default_rng(4)
    sc, st, sw = _random_layers(rng, "assignment", 30, 4000.0, 8.0)
    n = st.n
    gone = rng.random(n) < 0.3
    K = 92
    lo, hi, top = sw.member_reach(st, K, gone)
    lo0, hi0, top0 = sw.member_reach(st, K)
    assert np.all(lo <= lo0 + 1e-9) and np.all(hi >= hi0 - 1e-9) and np.all(top >= top0 - 1e-9)
    assert np.any(hi[K] > hi0[K] + 1.0)  # some follower gains reach from a departure
    for _ in range(12):
        sub = gone & (rng.random(n) < 0.6)
        s2 = initial_state(sc)
        s2.pos, s2.vel, s2.accel_prev = st.pos.copy(), st.vel.copy(), st.accel_prev.copy()
        s2.sw_state[sub] = SWITCHING  # left their layer: nobody's neighbour any more
        s2.target[sub] = 3 - s2.layer[sub]
        l2, h2, t2 = sw.member_reach(s2, K)
        stay = ~sub
        assert np.all(l2[:, stay] >= lo[:, stay] - 1e-9)
        assert np.all(h2[:, stay] <= hi[:, stay] + 1e-9)
        assert np.all(t2[stay] <= top[stay] + 1e-9)
        for i in np.flatnonzero(stay)[:6]:  # and the hand-stepped reach agrees
            d_lo, d_hi, v_top = _reach_by_hand(sc, s2, int(i), K * sc.time.dt_s)
            assert d_lo >= lo[K, i] - 1e-6 and d_hi <= hi[K, i] + 1e-6 and v_top <= top[i] + 1e-9


def test_member_reach_under_the_qp_policy_is_its_hard_limits() -> None:
    """Under the QP policy the gradient model's reach does not hold (its attraction is
    two-sided, it has no comfort filter): measured, 20 per layer, 9.3 s ahead, 80 % of the
    QP's displacements inside it, worst 96 m out. The reach used for it (``|a_x| <= a_max``,
    ``0 <= v_x <= v_max``) holds for every one."""
    from uamopt.sim import Simulator

    sc = Scenario.model_validate({
        "time": {"duration_s": 16.0}, "airspace": {"x_max_m": 4000.0},
        "layer_switching": {"enabled": False},
        "aircraft": {"allow_start_in_conflict": True,
                     "generator": {"placement": "uniform", "n_per_layer": 20, "seed": 0}}})
    log = Simulator(sc, planner="none", seed=0, policy="qp").run()
    K = 93
    st = initial_state(sc, 0)
    out = {}
    for name in ("gradient", "qp"):
        sw = LayerSwitcher(sc, cpf_policy=name)
        worst = []
        for k in range(0, log.n_samples - K, 10):
            st.pos, st.vel = log.pos[k].copy(), log.vel[k].copy()
            st.accel_prev = log.accel[k - 1].copy() if k else np.zeros_like(st.pos)
            d_lo, d_hi, top = sw.member_reach(st, K)
            moved = log.pos[k + K, :, 0] - log.pos[k, :, 0]
            worst.append(np.maximum(d_lo[K] - moved, moved - d_hi[K]))
            if name == "qp":
                assert np.all(top == sc.dynamics.v_max_mps)
        out[name] = np.concatenate(worst)
    assert np.all(out["qp"] <= 1e-6)
    assert np.mean(out["gradient"] > 1.0) > 0.1  # the gradient model would not do


def test_gap_checked_sees_a_leader_starting_in_the_same_step() -> None:
    """gap-checked: a landing slot free with a member's current neighbours is not free if
    one of them starts switching away in the same step (the member then speeds up, A24):
    the start is deferred. Alone, the same request starts."""
    rng = np.random.default_rng(19)
    sc, st0, sw = _random_layers(rng, "gap-checked", 30, 4000.0, 8.0)
    q = np.arange(st0.n)
    tg = 3 - st0.layer[q]
    r, _, c = sw.departure_blockers(st0, q, tg, np.ones(st0.n, dtype=bool))
    # a request whose slot is free now, blocked only by the departure of c (another layer),
    # whose own slot is free (so that c does start)
    free_now = sw.arrival_free(st0, q, tg)
    cases = {(int(q[a]), int(b)) for a, b in zip(r, c, strict=True) if free_now[a] and free_now[b]}

    def blocked_by(i: int, c: int) -> bool:  # i's slot taken once c alone may leave too
        gone = np.zeros(st0.n, dtype=bool)
        gone[[i, c]] = True
        return not sw.arrival_free(st0, np.array([i]), np.array([3 - st0.layer[i]]), gone)[0]

    ok = sorted(ic for ic in cases if blocked_by(*ic))
    assert ok, "the random traffic must hold such a case"
    i, c0 = ok[0]
    fc = np.zeros(st0.n, bool)

    def one_step(with_c: bool):
        st = initial_state(sc)
        st.pos, st.vel, st.accel_prev = st0.pos.copy(), st0.vel.copy(), st0.accel_prev.copy()
        pend = [i, c0] if with_c else [i]
        for k in pend:
            st.sw_state[k], st.target[k], st.backoff[k] = PENDING, 3 - st.layer[k], 1
        f = fc.copy()
        f[pend] = True
        ev = sw.update(st, f, np.zeros(st.n, bool), np.random.default_rng(0), 0.0)
        return {e["aircraft"] for e in ev if e["type"] == "start"}

    assert i in one_step(with_c=False)
    started = one_step(with_c=True)
    assert c0 in started and i not in started
def test_flown_is_the_simulators_flight_without_new_switches() -> None:
    """:meth:`LayerSwitcher.flown` (the state the deferred options are judged from) equals
    the simulator's own flight with switching off, bit for bit: the CPF's fields, comfort
    filter and limits, running switches along their plans and handed back when done."""
    from uamopt.sim import Simulator

    rng = np.random.default_rng(7)
    sc, st, sw = _random_layers(rng, "assignment", 15, 3000.0, 6.0)
    for i in rng.choice(st.n, 4, replace=False):  # running switches, one ends within k
        st.target[i] = 3 - st.layer[i]
        sw._start(st, np.array([i]), lambda *a, **k: None)
        st.sw_k[i] = rng.integers(0, st.sw_n[i])
    st.sw_k[i] = st.sw_n[i] - 5
    k = 25
    sc = sc.model_copy(update={"time": sc.time.model_copy(update={"duration_s": k * sc.time.dt_s})})
    got = LayerSwitcher(sc).flown(st, k)
    log = Simulator(sc, planner="none", switching=False, start=st).run()
    np.testing.assert_array_equal(got.pos, log.pos[k])
    np.testing.assert_array_equal(got.vel, log.vel[k])
    np.testing.assert_array_equal(got.layer, log.layer[k])
    assert got.layer[i] == 3 - st.layer[i] and got.sw_state[i] == IDLE  # handed back
    assert st.sw_k[i] == st.sw_n[i] - 5  # the state itself is not changed


def test_deferred_options_only_where_switching_now_is_not_possible() -> None:
    """A deferred option (od > 0) is superseded by an option of its candidate into the same
    layer now that can be taken; one into another layer, or one that cannot, does not."""
    oc = np.array([0, 0, 1, 0, 1, 2, 0])
    ol = np.array([2, 1, 2, 2, 2, 1, 1])
    od = np.array([0, 0, 0, 10, 10, 10, 10])
    now_ok = np.array([True, False, True, True, True, True, True])
    got = LayerSwitcher._superseded(oc, ol, od, now_ok)
    # (0, 2) and (1, 2) later: superseded; (2, 1): no option now; (0, 1): now not possible
    np.testing.assert_array_equal(got, [False, False, False, True, True, False, False])


def test_a_member_braked_by_the_repulsive_field_blocks_the_slot_behind_it(monkeypatch) -> None:
    """problems/scenario/overcrowded.toml at t = 0.1 s: aircraft 12 starts 0.32 m behind
    13, and the repulsive field brakes it below every neighbour's speed (45 -> 33 m/s).
    Switching 31 down then would touch down 9.3 s later 13.8 m behind 12 (planner
    lattice; 53.6 m with planner none, d_safe 72 m). Its reach now covers that braking,
    so 12 blocks the slot; the envelope alone (w_repu = 0) does not see it."""
    import copy
    from pathlib import Path

    from uamopt.scenario import load
    from uamopt.sim import Simulator

    sc = load(Path(__file__).parents[2] / "problems/scenario/overcrowded.toml")
    sc = sc.model_copy(update={"time": sc.time.model_copy(update={"duration_s": 0.2})})
    states: list = []
    decide = LayerSwitcher.decide  # the decision states of the first two steps
    monkeypatch.setattr(LayerSwitcher, "decide", lambda self, st, *args: (
        states.append(copy.deepcopy(st)), decide(self, st, *args))[1])
    Simulator(sc, planner="none", seed=0).run()
    st = next(s for s in states if s.step == 1)
    assert st.sw_state[31] != SWITCHING and st.layer[31] == 2 and st.layer[12] == 1
    assert 0 < st.pos[13, 0] - st.pos[12, 0] < 5.0 and st.vel[12, 0] < 45.0
    sw = LayerSwitcher(sc)
    _, blockers = sw.arrival_blockers(st, np.array([31]), np.array([1]))
    assert 12 in blockers
    envelope = LayerSwitcher(sc.model_copy(update={"cpf": sc.cpf.model_copy(update={"w_repu": 0.0})}))
    _, blockers = envelope.arrival_blockers(st, np.array([31]), np.array([1]))
    assert 12 not in blockers
