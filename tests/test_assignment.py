"""The assignment MILP against exhaustive enumeration, its prediction against hand
stepping, and the policy in the loop."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest

from uamopt.control.assignment import predict, solve_assignment
from uamopt.scenario import Scenario
from uamopt.sim import Simulator


def _instance(rng, C=5):
    options = [(c, L) for c in range(C) for L in (1, 2) if rng.random() < 0.6]
    n_opt = len(options)
    opt_x = rng.uniform(0, 600, n_opt)
    pairs_cc = [(i, j, float(rng.uniform(0, 10))) for i, j in itertools.combinations(range(C), 2)
                if rng.random() < 0.4]
    return dict(n_cand=C, cand=np.arange(C) + 10, opt_c=np.array([c for c, _ in options]),
                opt_l=np.array([L for _, L in options]), opt_x=opt_x,
                opt_land=opt_x + rng.uniform(200, 500, n_opt),
                opt_corridor=rng.integers(0, 2, n_opt), opt_cost=rng.uniform(0, 8, n_opt),
                stay_cost=rng.uniform(0, 8, C), pairs_cc=pairs_cc,
                running=[(0, 2000.0, 2300.0)] if rng.random() < 0.5 else [],
                pad_m=float(rng.uniform(0, 300)), land_sep_m=rng.uniform(50, 150, n_opt),
                switch_cost_s=float(rng.uniform(0, 2)), time_limit_s=5.0)


def _enumerate(kw):
    """Every choice (stay or one option per candidate), checked against the constraints
    written out separately; the cost of the module docstring."""
    C = kw["n_cand"]
    oc, ol = kw["opt_c"], kw["opt_l"]
    per = [[None] + [o for o in range(oc.size) if oc[o] == k] for k in range(C)]
    lo = np.minimum(kw["opt_x"], kw["opt_land"]) - kw["pad_m"]
    hi = np.maximum(kw["opt_x"], kw["opt_land"]) + kw["pad_m"]
    best = np.inf
    for choice in itertools.product(*per):
        on = [o for o in choice if o is not None]
        ok = True
        for a, b in itertools.combinations(on, 2):
            if kw["opt_corridor"][a] == kw["opt_corridor"][b] and lo[a] < hi[b] and lo[b] < hi[a]:
                ok = False
            if ol[a] == ol[b] and abs(kw["opt_land"][a] - kw["opt_land"][b]) < max(
                    kw["land_sep_m"][a], kw["land_sep_m"][b]):
                ok = False
        for o in on:
            for corr, xl, xh in kw["running"]:
                if kw["opt_corridor"][o] == corr and lo[o] < xh and xl < hi[o]:
                    ok = False
        if not ok:
            continue
        cost = sum(kw["opt_cost"][o] + kw["switch_cost_s"] for o in on)
        cost += sum(kw["stay_cost"][c] for c in range(C) if choice[c] is None)
        cost += sum(tau for i, j, tau in kw["pairs_cc"] if choice[i] is None and choice[j] is None)
        best = min(best, cost)
    return best


@pytest.mark.parametrize("seed", range(12))
def test_milp_matches_enumeration(seed):
    kw = _instance(np.random.default_rng(seed))
    d = solve_assignment(**kw)
    assert d.ok
    n_sw = int(np.count_nonzero(d.target >= 0))
    assert d.predicted_conflict_s + kw["switch_cost_s"] * n_sw == pytest.approx(_enumerate(kw))


def _brute_predict(pos, vel, plan_k, plan_n, ax, ay, d_h, dt, horizon, every):
    """Step every point by hand (ZOH, bang-bang plan), test every pair at every sample."""
    m = len(pos)
    p = [list(map(float, q)) for q in pos]
    v = [list(map(float, q)) for q in vel]
    out = {}

    def check():
        for i in range(m):
            for j in range(m):
                dx = p[j][0] - p[i][0]
                if i == j or not (dx > 0 or (dx == 0 and j > i)) or not dx < d_h[i]:
                    continue
                s = (p[i][0] - p[j][0], p[i][1] - p[j][1])
                w = (v[i][0] - v[j][0], v[i][1] - v[j][1])
                ns, nw = math.hypot(*s), math.hypot(*w)
                cos = 0.0 if nw == 0 else 1.0 if ns == 0 else -(s[0] * w[0] + s[1] * w[1]) / (ns * nw)
                if abs(p[j][1] - p[i][1]) < max(30.0, math.hypot(*v[i]) * cos):
                    key = (min(i, j), max(i, j))
                    c, d = out.get(key, (0, math.inf))
                    out[key] = (c + 1, min(d, ns))

    check()
    for k in range(int(math.ceil(horizon / dt))):
        for i in range(m):
            kk, n = plan_k[i] + k, plan_n[i]
            a_x = ax[i] if kk < n else 0.0
            a_y = 0.0 if kk >= n else ay[i] if kk < n // 2 else -ay[i] if kk >= n - n // 2 else 0.0
            p[i][0] += v[i][0] * dt + 0.5 * a_x * dt * dt
            p[i][1] += v[i][1] * dt + 0.5 * a_y * dt * dt
            v[i][0] += a_x * dt
            v[i][1] += a_y * dt
        if (k + 1) % every == 0:
            check()
    return out


def test_predict_matches_hand_stepping():
    rng = np.random.default_rng(5)
    m = 14
    pos = np.stack([rng.uniform(0, 600, m), rng.choice([100.0, 200.0], m)], 1)
    vel = np.stack([np.where(pos[:, 1] > 150, 60.0, 45.0) + rng.uniform(-3, 3, m), np.zeros(m)], 1)
    plan_n = np.where(rng.random(m) < 0.4, 92, 0)
    plan_k = np.where(plan_n > 0, rng.integers(0, 40, m), 0)
    ax = np.where(plan_n > 0, 1.6, 0.0)
    ay = np.where(pos[:, 1] > 150, -4.7, 4.7) * (plan_n > 0)
    d_h = rng.uniform(60, 115, m)
    a, b, count, dmin = predict(pos, vel, np.ones(m, bool), plan_k, plan_n, ax, ay, d_h, dt=0.1,
                                horizon_s=6.0, sample_s=0.5, c_vert=1.0, vertical_min_m=30.0)
    want = _brute_predict(pos, vel, plan_k, plan_n, ax, ay, d_h, 0.1, 6.0, 5)
    assert want
    got = {(int(i), int(j)): (int(c), float(d)) for i, j, c, d in zip(a, b, count, dmin)}
    assert set(got) == set(want)
    for k in want:
        assert got[k][0] == want[k][0]
        assert got[k][1] == pytest.approx(want[k][1], rel=1e-9, abs=1e-6)


def _crowded(policy, **ls):
    return Scenario.model_validate({
        "time": {"duration_s": 6.0}, "airspace": {"x_max_m": 4000.0},
        "layer_switching": {"policy": policy, **ls},
        "aircraft": {"allow_start_in_conflict": True,
                     "generator": {"placement": "uniform", "n_per_layer": 8, "seed": 1}}})


def test_assignment_policy_switches_and_logs_decisions():
    log = Simulator(_crowded("assignment"), planner="none", seed=1).run()
    dec = log.events_of("decision")
    assert dec and all(e["status"] == 0 for e in dec)
    assert sum(e["n_switch"] for e in dec) == len(log.events_of("start")) > 0
    assert not log.events_of("request")  # no Alg. 3 state machine


def test_assignment_time_limit_falls_back_to_alg3():
    log = Simulator(_crowded("assignment", assignment_time_limit_s=1e-9), planner="none",
                    seed=0).run()
    fb = log.events_of("assignment_fallback")
    assert fb and all(e["status"] != 0 for e in fb)
    failed = [e for e in log.events_of("decision") if e["status"] != 0]
    assert len(failed) == len(fb)
    assert log.events_of("request")  # Alg. 3 decided instead


def test_gap_checked_never_lands_into_a_predicted_conflict():
    log = Simulator(_crowded("gap-checked", p_ls=1.0), planner="none", seed=1).run()
    assert log.events_of("start")
    for e in log.events_of("request"):
        assert e["target"] >= 1


def test_switching_command_writes_and_rejects(tmp_path):
    import csv
    import json

    from uamopt.cli.switching import run_switching
    from uamopt.errors import InputError

    src = tmp_path / "small.toml"  # the overcrowded geometry, fewer aircraft, short horizon
    src.write_text('schema = "uamopt.problem/1"\nname = "small"\n[airspace]\nx_max_m = 4000.0\n'
                   '[layer_switching]\npolicy = "assignment"\nassignment_horizon_s = 3.0\n'
                   '[aircraft]\nallow_start_in_conflict = true\n[aircraft.generator]\n'
                   'placement = "uniform"\nn_per_layer = 8\nseed = 1\n')
    out = tmp_path / "sw"
    assert run_switching(src, out, every_s=2.0, quick=True) == 0
    rows = list(csv.DictReader(open(out / "decisions.csv")))
    assert rows and all(r["milp_status"] == "0" for r in rows)
    s = json.loads((out / "summary.json").read_text())["summary"]
    assert s["n_states"] == len(rows)
    # realised conflict time of the candidates' pairs is observed for every policy
    assert all(float(r["none_candidate_conflict_s"]) > 0 for r in rows)
    bad = tmp_path / "bad"
    with pytest.raises(InputError, match="--policy"):
        run_switching(None, bad, policy="nope")
    assert not bad.exists()
