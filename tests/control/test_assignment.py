"""The assignment MILP against exhaustive enumeration, its prediction against hand
stepping, and the policy in the loop."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest

from uamopt.control.assignment import predict, solve_assignment
from uamopt.scenario import Scenario
from uamopt.sim import Simulator, metrics


def _instance(rng, C=5, link=1.0):
    options = [(c, L) for c in range(C) for L in (1, 2) if rng.random() < 0.6]
    n_opt = len(options)
    opt_c = np.array([c for c, _ in options])
    pairs_cc = [(i, j, float(rng.uniform(0, 10))) for i, j in itertools.combinations(range(C), 2)
                if rng.random() < 0.4 * link]
    exclusive = [(a, b) for a, b in itertools.combinations(range(n_opt), 2)
                 if rng.random() < 0.2 * link]
    requires = [(o, c) for o in range(n_opt) for c in range(C)
                if c != opt_c[o] and rng.random() < 0.1 * link]
    stay_if = [(o, c, int(rng.choice([-1, j]))) for o in range(n_opt) for c in range(C)
               for j in [int(rng.integers(C))] if c != opt_c[o] and rng.random() < 0.08 * link]
    return dict(n_cand=C, cand=np.arange(C) + 10, opt_c=opt_c,
                opt_l=np.array([L for _, L in options]),
                opt_land=rng.uniform(0, 1000, n_opt), opt_cost=rng.uniform(0, 8, n_opt),
                stay_cost=rng.uniform(0, 8, C), pairs_cc=pairs_cc,
                exclusive=np.array(exclusive, dtype=np.int64).reshape(-1, 2),
                requires=np.array(requires, dtype=np.int64).reshape(-1, 2),
                stay_if=np.array(stay_if, dtype=np.int64).reshape(-1, 3),
                land_sep_m=rng.uniform(50, 150, n_opt),
                switch_cost_s=float(rng.uniform(0, 2)), time_limit_s=5.0)


def _enumerate(kw):
    """Every choice (stay or one option per candidate), checked against the constraints
    written out separately; the cost of the module docstring."""
    C = kw["n_cand"]
    oc, ol = kw["opt_c"], kw["opt_l"]
    per = [[None] + [o for o in range(oc.size) if oc[o] == k] for k in range(C)]
    best = np.inf
    for choice in itertools.product(*per):
        on = [o for o in choice if o is not None]
        ok = True
        for a, b in itertools.combinations(on, 2):
            if (a, b) in map(tuple, kw["exclusive"]) or (b, a) in map(tuple, kw["exclusive"]):
                ok = False
            if ol[a] == ol[b] and abs(kw["opt_land"][a] - kw["opt_land"][b]) < max(
                    kw["land_sep_m"][a], kw["land_sep_m"][b]):
                ok = False
        for o, c in kw["requires"]:
            if o in on and choice[c] is None:
                ok = False
        for o, c, j in kw["stay_if"]:  # c must stay, unless member j (if given) leaves
            if o in on and choice[c] is not None and (j < 0 or choice[j] is None):
                ok = False
        if not ok:
            continue
        cost = sum(kw["opt_cost"][o] + kw["switch_cost_s"] for o in on)
        cost += sum(kw["stay_cost"][c] for c in range(C) if choice[c] is None)
        cost += sum(tau for i, j, tau in kw["pairs_cc"] if choice[i] is None and choice[j] is None)
        best = min(best, cost)
    return best


@pytest.mark.parametrize("seed", range(16))
def test_milp_matches_enumeration(seed):
    kw = _instance(np.random.default_rng(seed))
    d = solve_assignment(**kw)
    assert d.ok
    n_sw = int(np.count_nonzero(d.target >= 0))
    assert d.predicted_conflict_s + kw["switch_cost_s"] * n_sw == pytest.approx(_enumerate(kw))


def test_milp_by_parts_matches_enumeration():
    """Candidates in separate components are solved apart: same optimum."""
    split = 0
    for seed in range(16):
        kw = _instance(np.random.default_rng(100 + seed), C=6, link=0.25)
        kw["opt_land"] = kw["opt_land"] + 2000.0 * kw["opt_c"]  # landings far apart
        d = solve_assignment(**kw)
        assert d.ok
        n_sw = int(np.count_nonzero(d.target >= 0))
        assert d.predicted_conflict_s + kw["switch_cost_s"] * n_sw == pytest.approx(_enumerate(kw))
        split += d.extras["n_components"] >= 2
    assert split >= 8  # the decomposition was exercised


def _line_instance(rng, C=40):
    """A layer line: candidates sorted along x in two layers, pair terms between
    neighbours, options to the other layer that need the candidates near the landing
    point to leave, or a little farther to stay (leader departure), some candidates
    without an option (their stays are forced)."""
    layer = rng.integers(1, 3, C)
    x = np.sort(rng.uniform(0, 2000, C))
    options = [(c, 3 - layer[c]) for c in range(C) if rng.random() < 0.6]
    opt_c = np.array([c for c, _ in options], dtype=np.int64)
    n_opt = opt_c.size
    land = x[opt_c] + rng.uniform(300, 500, n_opt)
    pairs_cc = [(i, j, 0.5 * int(rng.integers(1, 21))) for i in range(C) for j in range(i + 1, C)
                if layer[i] == layer[j] and x[j] - x[i] < 120 and rng.random() < 0.8]
    requires = [(o, c) for o in range(n_opt) for c in range(C)
                if layer[c] == 3 - layer[opt_c[o]] and abs(x[c] - land[o]) < 60 and rng.random() < 0.5]
    exclusive = [(a, b) for a in range(n_opt) for b in range(a + 1, n_opt)
                 if abs(x[opt_c[a]] - x[opt_c[b]]) < 150 and rng.random() < 0.3]
    stay_if = [(o, c, int(rng.choice([-1, min(c + 1, C - 1)]))) for o in range(n_opt)
               for c in range(C) if layer[c] == 3 - layer[opt_c[o]]
               and 60 <= abs(x[c] - land[o]) < 150 and rng.random() < 0.3]
    return dict(n_cand=C, opt_c=opt_c, opt_l=np.array([L for _, L in options], dtype=np.int64),
                opt_land=land, opt_cost=0.5 * rng.integers(0, 16, n_opt),
                stay_cost=0.5 * rng.integers(0, 16, C), pairs_cc=pairs_cc,
                exclusive=np.array(exclusive, dtype=np.int64).reshape(-1, 2),
                requires=np.array(requires, dtype=np.int64).reshape(-1, 2),
                stay_if=np.array(stay_if, dtype=np.int64).reshape(-1, 3),
                land_sep_m=np.full(n_opt, 112.0), switch_cost_s=0.5, time_limit_s=10.0)


@pytest.mark.parametrize("enumerate_max", [1, 4096])
@pytest.mark.parametrize("seed", range(8))
def test_milp_by_parts_matches_one_highs_call(seed, enumerate_max, monkeypatch):
    """Forced stays, components and enumeration (or HiGHS per component, with
    ENUMERATE_MAX = 1) give the optimum of one HiGHS call over everything."""
    import uamopt.control.assignment as assignment

    monkeypatch.setattr(assignment, "ENUMERATE_MAX", enumerate_max)
    kw = _line_instance(np.random.default_rng(seed))
    parts, one = solve_assignment(**kw), solve_assignment(**kw, decompose=False)
    assert parts.ok and one.ok
    obj = [d.predicted_conflict_s + 0.5 * np.count_nonzero(d.target >= 0) for d in (parts, one)]
    assert obj[0] == pytest.approx(obj[1], rel=1e-9, abs=1e-9)
    assert parts.extras["n_components"] >= 2
    if enumerate_max == 1:  # every component went to HiGHS
        assert parts.extras["n_highs"] == parts.extras["n_free"] > 0


def test_forced_stays_propagate_along_requirements():
    """0 may land only if 1 leaves, 1 only if 2 leaves, 2 cannot leave: nobody goes,
    however cheap the manoeuvres, and no solver is needed."""
    d = solve_assignment(n_cand=3, opt_c=np.array([0, 1]), opt_l=np.array([2, 2]),
                         opt_land=np.array([0.0, 1000.0]), opt_cost=np.zeros(2),
                         stay_cost=np.array([9.0, 9.0, 0.0]), pairs_cc=[(0, 1, 5.0)],
                         exclusive=np.zeros((0, 2), dtype=np.int64),
                         requires=np.array([[0, 1], [1, 2]]), land_sep_m=np.full(2, 100.0),
                         switch_cost_s=0.5, time_limit_s=1.0)
    assert d.ok and d.extras["n_free"] == 0
    assert np.all(d.target == -1) and d.predicted_conflict_s == 23.0


def test_milp_ties_go_to_fewest_manoeuvres_then_enumeration_order():
    base = dict(opt_l=np.array([2, 2]), opt_land=np.array([0.0, 1000.0]),
                exclusive=np.zeros((0, 2), dtype=np.int64), land_sep_m=np.full(2, 100.0),
                switch_cost_s=0.5, time_limit_s=1.0)
    # a lone candidate: staying (1.0) ties with switching (0.5 + 0.5): it stays
    d = solve_assignment(n_cand=1, opt_c=np.array([0]), opt_cost=np.array([0.5]),
                         stay_cost=np.array([1.0]), pairs_cc=[], **{**base, "opt_l": np.array([2]),
                                                                   "opt_land": np.zeros(1),
                                                                   "land_sep_m": np.ones(1)})
    assert d.ok and d.target.tolist() == [-1]
    # two in conflict (2 pair-s): either one switching costs 0.5, both 1.0: one goes, the
    # later in the enumeration (candidate 0 stays first)
    d = solve_assignment(n_cand=2, opt_c=np.array([0, 1]), opt_cost=np.zeros(2),
                         stay_cost=np.zeros(2), pairs_cc=[(0, 1, 2.0)], **base)
    assert d.ok and d.target.tolist() == [-1, 2]


def test_milp_time_limit_applies_to_highs_not_to_enumeration():
    kw = {**_line_instance(np.random.default_rng(0)), "time_limit_s": 1e-9}
    d = solve_assignment(**kw)  # small components, enumerated: bounded, not timed
    assert d.ok and d.extras["n_highs"] == 0
    kw = {**_line_instance(np.random.default_rng(2)), "time_limit_s": 1e-9}
    d = solve_assignment(**kw)  # a component of 18 candidates goes to HiGHS
    assert d.extras["n_highs"] > 0
    assert d.status == 1 and not d.ok and np.all(d.target == -1)


def _brute_predict(pos, vel, plan_k, plan_n, ax, ay, d_h, dt, horizon, every, sub=10):
    """Step every point by hand (ZOH, bang-bang plan), test every pair at every sample.

    Returns ``{pair: (samples in conflict, distance at those samples, true closest
    approach within half a sample of them)}``; the truth from the exact ZOH positions at
    ``sub`` points per step."""
    m = len(pos)
    p = [list(map(float, q)) for q in pos]
    v = [list(map(float, q)) for q in vel]
    out = {}
    fine = [[q[:] for q in p]]  # positions at t = j dt / sub
    hits = []  # (pair, sample index)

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
                    hits.append((key, n_checked[0]))
        n_checked[0] += 1

    n_checked = [0]
    check()
    n_steps = int(math.ceil(horizon / dt))
    for k in range(n_steps):
        acc = []
        for i in range(m):
            kk, n = plan_k[i] + k, plan_n[i]  # kk < 0: a plan that starts later
            a_x = ax[i] if 0 <= kk < n else 0.0
            a_y = 0.0 if not 0 <= kk < n else ay[i] if kk < n // 2 else -ay[i] if kk >= n - n // 2 else 0.0
            acc.append((a_x, a_y))
        for q in range(1, sub + 1):
            h = dt * q / sub
            fine.append([[p[i][c] + v[i][c] * h + 0.5 * acc[i][c] * h * h for c in (0, 1)]
                         for i in range(m)])
        for i in range(m):
            p[i] = fine[-1][i][:]
            v[i][0] += acc[i][0] * dt
            v[i][1] += acc[i][1] * dt
        if (k + 1) % every == 0:
            check()
    true = {}
    w = every * sub // 2  # half a sample in fine points
    for key, s_idx in hits:
        c0 = s_idx * every * sub
        i, j = key
        d = min(math.hypot(fine[t][i][0] - fine[t][j][0], fine[t][i][1] - fine[t][j][1])
                for t in range(max(0, c0 - w), min(len(fine) - 1, c0 + w) + 1))
        true[key] = min(true.get(key, math.inf), d)
    return {key: (c, d, true[key]) for key, (c, d) in out.items()}


@pytest.mark.parametrize("delayed", [False, True])
def test_predict_matches_hand_stepping(delayed):
    """``delayed``: some plans start later (negative elapsed steps: the deferred options'
    ghosts, which fly level until their delay is over)."""
    rng = np.random.default_rng(5)
    m = 14
    pos = np.stack([rng.uniform(0, 600, m), rng.choice([100.0, 200.0], m)], 1)
    vel = np.stack([np.where(pos[:, 1] > 150, 60.0, 45.0) + rng.uniform(-3, 3, m), np.zeros(m)], 1)
    plan_n = np.where(rng.random(m) < 0.4, 92, 0)
    plan_k = np.where(plan_n > 0, rng.integers(-20 if delayed else 0, 40, m), 0)
    if delayed:
        assert np.any(plan_k < 0)
    ax = np.where(plan_n > 0, 1.6, 0.0)
    ay = np.where(pos[:, 1] > 150, -4.7, 4.7) * (plan_n > 0)
    d_h = rng.uniform(60, 115, m)
    a, b, count, dmin = predict(pos, vel, np.ones(m, bool), plan_k, plan_n, ax, ay, d_h, dt=0.1,
                                horizon_s=6.0, sample_s=0.5, c_vert=1.0, vertical_min_m=30.0)
    want = _brute_predict(pos, vel, plan_k, plan_n, ax, ay, d_h, 0.1, 6.0, 5)
    assert want
    got = {(int(i), int(j)): (int(c), float(d)) for i, j, c, d in zip(a, b, count, dmin)}
    assert set(got) == set(want)
    between = 0
    for k in want:
        n_s, d_samples, d_true = want[k]
        assert got[k][0] == n_s
        # the closest approach between samples: never above the sampled distance, and
        # within the neglected accelerations' a_max (sample / 2)^2 of the truth
        assert got[k][1] <= d_samples + 1e-9
        assert abs(got[k][1] - d_true) <= 4.7 * 0.25 ** 2 + 0.05
        between += d_true < d_samples - 1.0
    assert between or delayed  # the first case has passes the samples alone would miss


def _predict_reference(pos, vel, active, plan_k, plan_n, plan_ax, plan_ay, d_h, *, dt,
                       horizon_s, sample_s, c_vert, vertical_min_m):
    """The former :func:`predict`, kept as the reference: a Python loop over the steps, all
    samples side by side in one :func:`conflict_pairs` call, pairs by ``np.unique``."""
    from uamopt.physics.kinematics import SwitchPlan, schedule_accel
    from uamopt.physics.safety import conflict_pairs

    m = pos.shape[0]
    every = max(1, int(round(sample_s / dt)))
    n_steps = int(np.ceil(horizon_s / dt))
    plan = SwitchPlan(n_steps=plan_n, a_x=plan_ax, a_y=plan_ay, dt=dt)
    p, v = pos.astype(float).copy(), vel.astype(float).copy()
    snaps_p, snaps_v = [p.copy()], [v.copy()]
    for k in range(n_steps):
        ax, ay, _ = schedule_accel(plan, plan_k + k)
        a = np.stack([ax, ay], axis=1)
        p += v * dt + 0.5 * a * dt * dt
        v += a * dt
        if (k + 1) % every == 0:
            snaps_p.append(p.copy())
            snaps_v.append(v.copy())
    S = len(snaps_p)
    P = np.concatenate(snaps_p)
    V = np.concatenate(snaps_v)
    span = float(np.ptp(P[:, 0])) + 4.0 * float(np.max(d_h)) + 1.0
    P[:, 0] += np.repeat(np.arange(S) * span, m)
    f, lead = conflict_pairs(P, V, np.tile(d_h, S), c_vert=c_vert,
                             vertical_min_m=vertical_min_m, active=np.tile(active, S))
    if f.size == 0:
        e = np.zeros(0, dtype=np.int64)
        return e, e.copy(), e.copy(), np.zeros(0)
    dp, dv = P[lead] - P[f], V[lead] - V[f]
    k = f // m  # sample of the pair
    half = 0.5 * every * dt
    vv = np.einsum("ij,ij->i", dv, dv)
    tau = np.where(vv > 0.0, -np.einsum("ij,ij->i", dp, dv) / np.where(vv > 0.0, vv, 1.0), 0.0)
    tau = np.clip(tau, np.where(k == 0, 0.0, -half), np.where(k == S - 1, 0.0, half))
    dist = np.hypot(dp[:, 0] + dv[:, 0] * tau, dp[:, 1] + dv[:, 1] * tau)
    a, b = f % m, lead % m
    lo, hi = np.minimum(a, b), np.maximum(a, b)
    code = lo * m + hi
    uniq, inv, count = np.unique(code, return_inverse=True, return_counts=True)
    dmin = np.full(uniq.size, np.inf)
    np.minimum.at(dmin, inv, dist)
    return uniq // m, uniq % m, count, dmin


def _random_points(rng, n):
    """A decision's points: aircraft in layers 1 and 2 (some switching, some gone), then
    one ghost per candidate option starting where its aircraft is, switching now."""
    layer = rng.integers(1, 3, n)
    pos = np.stack([rng.uniform(0, 1500, n), 100.0 * layer], 1)
    vel = np.stack([np.where(layer == 2, 60.0, 45.0) + rng.uniform(-8, 8, n), np.zeros(n)], 1)
    sw = rng.random(n) < 0.2
    plan_n = np.where(sw, rng.integers(80, 100, n), 0)
    plan_k = np.where(sw, rng.integers(0, 80, n), 0)
    up = np.where(layer == 1, 1.0, -1.0)
    ay = np.where(sw, 4.7 * up, 0.0)
    vel[sw, 1] = rng.uniform(0, 20, int(sw.sum())) * up[sw]
    pos[sw, 1] += rng.uniform(0, 60, int(sw.sum())) * up[sw]
    ax = np.where(sw, rng.uniform(-1.6, 1.6, n), 0.0)
    active = rng.random(n) > 0.05
    g = np.flatnonzero(~sw & (rng.random(n) < 0.5))  # ghosts of options
    pos = np.concatenate([pos, pos[g]])
    vel = np.concatenate([vel, vel[g]])
    if g.size > 2:  # ties: two points at one x (and one height)
        pos[-1] = pos[-2]
    plan_n = np.concatenate([plan_n, rng.integers(85, 95, g.size)])
    plan_k = np.concatenate([plan_k, np.zeros(g.size, np.int64)])
    ax = np.concatenate([ax, rng.uniform(-1.6, 1.6, g.size)])
    ay = np.concatenate([ay, 4.7 * up[g]])
    active = np.concatenate([active, np.ones(g.size, bool)])
    d_h = np.where(vel[:, 0] > 52, 112.0, 72.0) + rng.uniform(-5, 5, pos.shape[0])
    return pos, vel, active, plan_k, plan_n, ax, ay, d_h


@pytest.mark.parametrize("seed", range(12))
def test_predict_equals_the_former_implementation_bit_for_bit(seed):
    """Samples by cumulative sums and the pair search by swept intervals give exactly
    (every bit) the former step loop and one-call detector's pairs, counts and closest
    approaches: the decisions built on them cannot change."""
    rng = np.random.default_rng(seed)
    args = _random_points(rng, int(rng.integers(2, 120)))
    kw = dict(dt=0.1, horizon_s=float(rng.choice([3.0, 10.0])), sample_s=0.5, c_vert=1.0,
              vertical_min_m=30.0)
    got, want = predict(*args, **kw), _predict_reference(*args, **kw)
    assert want[0].size or seed < 2  # most cases have conflicts
    for g, w in zip(got, want):
        assert g.dtype == w.dtype and g.shape == w.shape
        assert np.array_equal(g, w)


def test_predict_without_conflicts_or_with_one_point():
    pos = np.array([[0.0, 100.0], [1000.0, 100.0], [0.0, 200.0]])
    vel = np.array([[45.0, 0.0], [45.0, 0.0], [60.0, 0.0]])
    z = np.zeros(3, np.int64)
    kw = dict(dt=0.1, horizon_s=5.0, sample_s=0.5, c_vert=1.0, vertical_min_m=30.0)
    for act in (np.ones(3, bool), np.array([True, False, False])):
        got = predict(pos, vel, act, z, z, np.zeros(3), np.zeros(3), np.full(3, 72.0), **kw)
        want = _predict_reference(pos, vel, act, z, z, np.zeros(3), np.zeros(3),
                                  np.full(3, 72.0), **kw)
        assert all(g.size == 0 and np.array_equal(g, w) for g, w in zip(got, want))


def _crowded(policy, n=8, duration_s=6.0, **ls):
    return Scenario.model_validate({
        "time": {"duration_s": duration_s}, "airspace": {"x_max_m": 4000.0},
        "layer_switching": {"policy": policy, **ls},
        "aircraft": {"allow_start_in_conflict": True,
                     "generator": {"placement": "uniform", "n_per_layer": n, "seed": 1}}})


def test_assignment_policy_switches_and_logs_decisions():
    log = Simulator(_crowded("assignment"), planner="none", seed=1).run()
    dec = log.events_of("decision")
    assert dec and all(e["status"] == 0 for e in dec)
    assert sum(e["n_switch"] for e in dec) == len(log.events_of("start")) > 0
    assert not log.events_of("request")  # no Alg. 3 state machine


def test_decide_skips_impossible_options_without_changing_the_decision(monkeypatch):
    """Options whose blocker cannot leave are not predicted (their ghosts take no part):
    every decision of a dense flight equals the one predicting every option."""
    import uamopt.control.assignment as assignment
    import uamopt.control.layer_switch as layer_switch

    decide = layer_switch.LayerSwitcher.decide
    seen = []

    def both(self, st, pairs, d_safe):
        pruned = decide(self, st, pairs, d_safe)
        with monkeypatch.context() as m:
            m.setattr(assignment, "possible_options", lambda n, oc, rq: np.ones(np.size(oc), bool))
            full = decide(self, st, pairs, d_safe)
        seen.append((pruned, full))
        return pruned

    monkeypatch.setattr(layer_switch.LayerSwitcher, "decide", both)
    Simulator(_crowded("assignment", n=30, duration_s=2.0, assignment_time_limit_s=10.0),
              planner="none", seed=0).run()
    assert seen
    for pruned, full in seen:
        assert pruned.ok and full.ok
        assert np.array_equal(pruned.target, full.target)
        assert pruned.predicted_conflict_s == full.predicted_conflict_s
        assert pruned.predicted_stay_s == full.predicted_stay_s
    assert sum(p.n_vars < f.n_vars for p, f in seen) > len(seen) // 2  # options were skipped


def test_assignment_time_limit_falls_back_to_alg3(monkeypatch):
    import uamopt.control.assignment as assignment

    # every component to HiGHS, big enough that its presolve does not finish within the limit
    monkeypatch.setattr(assignment, "ENUMERATE_MAX", 1)
    log = Simulator(_crowded("assignment", n=30, duration_s=3.0, assignment_time_limit_s=1e-9),
                    planner="none", seed=0).run()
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
    assert rows and all(r["milp_status"] == "optimal" for r in rows)
    s = json.loads((out / "summary.json").read_text())["summary"]
    assert s["n_states"] == len(rows)
    # realised conflict time of the candidates' pairs is observed for every policy
    assert all(float(r["none_candidate_conflict_s"]) > 0 for r in rows)
    bad = tmp_path / "bad"
    with pytest.raises(InputError, match="--policy"):
        run_switching(None, bad, policy="nope")
    assert not bad.exists()


def _seed8(duration_s: float, **ls):
    """Paper geometry, 5 per layer, seed 8 (docs/simulator.md "Switching policies")."""
    return Scenario.model_validate({
        "time": {"duration_s": duration_s}, "airspace": {"x_max_m": 4000.0},
        "layer_switching": {"policy": "assignment", "assignment_time_limit_s": 10.0, **ls},
        "aircraft": {"allow_start_in_conflict": True,
                     "generator": {"placement": "uniform", "range_m": [0.0, 2000.0],
                                   "n_per_layer": 5, "seed": 8}}})


def _assert_landings_clear(log) -> None:
    """Every hand-back lands clear of its new neighbours: the one ahead at least the
    lander's d_safe ahead, the one behind at least its own d_safe behind."""
    from uamopt.fleet import SWITCHING
    from uamopt.physics.safety import effective_layers, layer_neighbours

    landed = log.events_of("complete")
    assert landed
    for e in landed:
        k = e["step"]  # the sample logged at the hand-back
        key = effective_layers(log.layer[k], log.active[k] & (log.sw_state[k] != SWITCHING))
        front, rear = layer_neighbours(log.pos[k, :, 0], key)
        i = e["aircraft"]
        x = log.pos[k, :, 0]
        if front[i] >= 0:
            assert x[front[i]] - x[i] >= log.d_safe[k, i], e
        if rear[i] >= 0:
            assert x[i] - x[rear[i]] >= log.d_safe[k, rear[i]], e


@pytest.mark.parametrize("defer_s", [(), (1.0,)])
def test_assignment_lands_clear_of_a_follower_whose_leader_leaves(defer_s):
    """Paper geometry, 5 per layer, seed 8 (docs/simulator.md): at t = 0 the MILP could
    send leader 1 up and aircraft 7 down into 1's layer. Follower 0 (16.5 m behind 1) is
    then pulled up from 45 to ~65 m/s towards the next aircraft ahead, so 7's landing
    slot, free with 0 behind its current leader, closes (without the leader-departure
    rule: 7 landed 100.2 m in front of 0, inside its d_safe of 109.3 m; before the MILP
    by parts, with another tie, 6 landed 64 m in front of it: a 12.9 s conflict). With
    and without deferred options, every landing the policy makes must be clear of its
    new neighbours, and the follower's flown displacement must be inside the reach the
    rule predicted for it."""
    from uamopt.control.layer_switch import LayerSwitcher
    from uamopt.fleet import initial_state

    sc = _seed8(12.0, assignment_defer_s=defer_s)
    log = Simulator(sc, planner="none", seed=8).run()
    assert not log.events_of("assignment_fallback")
    _assert_landings_clear(log)
    # the reach the rule used for follower 0 if leader 1 leaves covers what 0 flew
    # once 1 had left (the run's own flight from the same state, 9.2 s: a switch)
    st = initial_state(sc, 8)
    st.pos, st.vel = log.pos[0].copy(), log.vel[0].copy()
    sw = LayerSwitcher(sc)
    K = 92
    gone = np.zeros(st.n, dtype=bool)
    gone[1] = True
    lo0, hi0, _ = sw.member_reach(st, K)
    lo, hi, _ = sw.member_reach(st, K, gone)
    starts = {e["aircraft"] for e in log.events_of("start") if e["step"] == 0}
    if 1 in starts:
        moved = log.pos[K, 0, 0] - log.pos[0, 0, 0]
        assert lo[K, 0] - 1.0 <= moved <= hi[K, 0] + 1.0
        assert moved > hi0[K, 0] + 50.0  # beyond the reach behind its current leader


def test_assignment_defers_to_keep_a_landing_slot_open():
    """Seed 8 again, 30 s (docs/simulator.md "Switching policies"). Deciding about now
    only, the MILP sends 1 up and 8 down at t = 0 (8 ends two conflicts, 9 one); 8's
    landing then takes the slot 7 needs and 1's follower 0 speeds up behind the others,
    so the pair 6-7 finds no free slot until 24.6 s (t_dur 28.3 s). With the deferred
    options, 7 switching 1 s later is admissible if 9 goes down instead of 8 but not if
    8 does, so the MILP sends 1 and 9 and 7 goes at 0.8 s: every conflict ends by 4.5 s,
    at least 66 % below no switching. Deferred options are never started themselves."""
    t_none = metrics.summary(Simulator(_seed8(30.0), planner="none", seed=8,
                                       switching=False).run())["t_dur_ipr1_s"]
    out = {}
    for defer_s in ((), (1.0,)):
        log = Simulator(_seed8(30.0, assignment_defer_s=defer_s), planner="none", seed=8).run()
        assert not log.events_of("assignment_fallback")
        _assert_landings_clear(log)
        starts = log.events_of("start")
        for e in log.events_of("decision"):  # only the switches of now start
            assert e["n_switch"] == sum(s["step"] == e["step"] for s in starts)
        first = log.events_of("decision")[0]
        out[defer_s] = (metrics.summary(log)["t_dur_ipr1_s"], first["n_deferred"],
                        sorted(s["aircraft"] for s in starts if s["step"] == 0))
    assert out[(1.0,)][0] <= (1 - 0.66) * t_none < out[()][0]
    assert out[(1.0,)][1] >= 1 and out[()][1] == 0
    assert out[(1.0,)][2] != out[()][2]


def test_chosen_deferred_options_are_reported_as_stays():
    """Three candidates, pairs 0-1 and 1-2 in conflict (10 pair-s each). Now: 1 may leave
    (12 s, ends both pairs) or 2 may (4 s, ends 1-2); later: 0 may leave (5 s), which
    excludes 1's landing. Without the deferred option 1 goes (12.5 < 4.5 + 10); with it,
    2 goes now and 0 stays now (4.5 + 5.5 = 10), reported as a stay and counted."""
    kw = dict(n_cand=3, opt_c=np.array([1, 2, 0]), opt_l=np.array([1, 1, 1]),
              opt_land=np.array([0.0, 1000.0, 2000.0]), opt_cost=np.array([12.0, 4.0, 5.0]),
              stay_cost=np.zeros(3), pairs_cc=[(0, 1, 10.0), (1, 2, 10.0)],
              exclusive=np.array([[0, 2]]), land_sep_m=np.full(3, 100.0),
              switch_cost_s=0.5, time_limit_s=5.0)
    without = {k: (v[:2] if k in ("opt_c", "opt_l", "opt_land", "opt_cost", "land_sep_m")
                   else v) for k, v in kw.items()}
    without["exclusive"] = np.zeros((0, 2), dtype=np.int64)
    d = solve_assignment(**without)
    assert d.target.tolist() == [-1, 1, -1] and d.extras["n_deferred"] == 0
    for decompose in (True, False):
        d = solve_assignment(**kw, deferred=np.array([False, False, True]), decompose=decompose)
        assert d.ok and d.target.tolist() == [-1, -1, 1] and d.extras["n_deferred"] == 1
        assert d.predicted_conflict_s == pytest.approx(9.0)


def test_a_deferred_choice_stays_now_for_the_options_that_need_it_gone():
    """Candidate 0's switch now needs 1 to leave (requires), candidate 2's is free only
    while member 1 leaves (stay_if with j = 1, c = 3); 1 has only a deferred option. A
    deferred choice stays now, so neither may be taken with it: without the exclusion the
    cheap choice would be 0, 2 and 1's deferral (1 still in its layer)."""
    kw = dict(n_cand=4, opt_c=np.array([0, 2, 1]), opt_l=np.array([2, 2, 2]),
              opt_land=np.array([0.0, 1000.0, 2000.0]), opt_cost=np.array([0.0, 0.0, 0.0]),
              stay_cost=np.array([10.0, 0.0, 10.0, 0.0]), pairs_cc=[(0, 1, 10.0)],
              exclusive=np.zeros((0, 2), dtype=np.int64), land_sep_m=np.full(3, 100.0),
              requires=np.array([[0, 1]]), stay_if=np.array([[1, 3, 1]]),
              switch_cost_s=0.5, time_limit_s=5.0)
    for decompose in (True, False):
        d = solve_assignment(**kw, deferred=np.array([False, False, True]), decompose=decompose)
        assert d.ok
        on = d.target >= 0
        if d.extras["n_deferred"]:  # 1 stays now: nobody who needs it gone switches
            assert not on[0] and not on[2]
        assert not (on[0] and d.extras["n_deferred"])
    # the same with 1's option a switch now: 0 and 2 may go with it
    d = solve_assignment(**kw, deferred=np.array([False, False, False]))
    assert d.target.tolist() == [2, 2, 2, -1]
