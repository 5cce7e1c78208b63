"""The assignment MILP against exhaustive enumeration, and the policy in the loop."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from uamopt.control.assignment import remaining_conflict_time, solve_assignment
from uamopt.scenario import Scenario
from uamopt.sim import Simulator


def _instance(rng, C=5):
    options = [(c, L) for c in range(C) for L in (1, 2) if rng.random() < 0.6]
    n_opt = len(options)
    opt_x = rng.uniform(0, 600, n_opt)
    opt_land = opt_x + rng.uniform(200, 500, n_opt)
    corridor = rng.integers(0, 2, n_opt)
    pairs_cc = [(i, j, float(rng.uniform(0, 10))) for i, j in itertools.combinations(range(C), 2)
                if rng.random() < 0.4]
    pairs_cn = [(int(rng.integers(C)), float(rng.uniform(0, 10))) for _ in range(2)]
    running = [(0, 2000.0, 2300.0)] if rng.random() < 0.5 else []
    return dict(cand=np.arange(C) + 10, options=options, opt_x=opt_x, opt_land=opt_land,
                opt_tsep=rng.uniform(1, 5, n_opt), opt_corridor=corridor, pairs_cc=pairs_cc,
                pairs_cn=pairs_cn, running=running, pad_m=float(rng.uniform(0, 300)),
                land_sep_m=rng.uniform(50, 150, n_opt), switch_cost_s=float(rng.uniform(0, 2)),
                time_limit_s=5.0)


def _enumerate(kw):
    """Every choice (stay or one option per candidate), checked against the constraints
    written out separately; the cost of the module docstring."""
    C = kw["cand"].size
    opts = kw["options"]
    per = [[None] + [o for o, (c, _) in enumerate(opts) if c == k] for k in range(C)]
    lo = np.minimum(kw["opt_x"], kw["opt_land"]) - kw["pad_m"]
    hi = np.maximum(kw["opt_x"], kw["opt_land"]) + kw["pad_m"]
    best = np.inf
    for choice in itertools.product(*per):
        on = [o for o in choice if o is not None]
        ok = True
        for a, b in itertools.combinations(on, 2):
            if kw["opt_corridor"][a] == kw["opt_corridor"][b] and lo[a] < hi[b] and lo[b] < hi[a]:
                ok = False
            if opts[a][1] == opts[b][1] and abs(kw["opt_land"][a] - kw["opt_land"][b]) < max(
                    kw["land_sep_m"][a], kw["land_sep_m"][b]):
                ok = False
        for o in on:
            for corr, xl, xh in kw["running"]:
                if kw["opt_corridor"][o] == corr and lo[o] < xh and xl < hi[o]:
                    ok = False
        if not ok:
            continue
        cost = kw["switch_cost_s"] * len(on)
        for i, j, tau in kw["pairs_cc"]:
            oi, oj = choice[i], choice[j]
            if oi is None and oj is None:
                cost += tau
            elif oi is not None and oj is not None:
                cost += min(tau, kw["opt_tsep"][oi]) + min(tau, kw["opt_tsep"][oj])
            else:
                o = oi if oi is not None else oj
                cost += min(tau, kw["opt_tsep"][o])
        for i, tau in kw["pairs_cn"]:
            cost += tau if choice[i] is None else min(tau, kw["opt_tsep"][choice[i]])
        best = min(best, cost)
    return best


@pytest.mark.parametrize("seed", range(12))
def test_milp_matches_enumeration(seed):
    kw = _instance(np.random.default_rng(seed))
    d = solve_assignment(**kw)
    assert d.ok
    n_sw = int(np.count_nonzero(d.target >= 0))
    assert d.predicted_conflict_s + kw["switch_cost_s"] * n_sw == pytest.approx(_enumerate(kw))


def test_remaining_conflict_time_closed_form():
    pos = np.array([[0.0, 100.0], [40.0, 100.0], [500.0, 100.0], [510.0, 110.0]])
    vel = np.array([[45.0, 0.0], [50.0, 0.0], [45.0, 0.0], [45.0, 4.0]])
    t = remaining_conflict_time(pos, vel, np.array([0, 2]), np.array([1, 3]),
                                np.full(4, 72.0), 30.0, 10.0)
    # pair 0-1 opens at 5 m/s: (72 - 40) / 5 = 6.4 s; pair 2-3: 10 m up at 4 m/s -> 5 s
    np.testing.assert_allclose(t, [6.4, 5.0])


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
