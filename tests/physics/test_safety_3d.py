"""3-D conflict detector (physics.safety.conflict_pairs) against an independent brute force."""

from __future__ import annotations

import math

import numpy as np
import pytest
from conftest import random_traffic
from hypothesis import given, settings
from hypothesis import strategies as hs

from uamopt import scenario
from uamopt.params import d_safe_of
from uamopt.physics.safety import conflict_pairs, pair_flags


def brute(pos, vel, dh, c_vert, vmin, active):
    """Plain double loop over every ordered pair, written from the definition."""
    out = set()
    n = len(pos)
    for i in range(n):
        for j in range(n):
            if i == j or not active[i] or not active[j]:
                continue
            xi, hi_ = pos[i]
            xj, hj = pos[j]
            if not (xj > xi or (xj == xi and j > i)):
                continue  # j must be ahead of i
            if not xj - xi < dh[i]:
                continue
            sx, sh = xi - xj, hi_ - hj
            wx, wh = vel[i][0] - vel[j][0], vel[i][1] - vel[j][1]
            ns, nw = math.hypot(sx, sh), math.hypot(wx, wh)
            if nw == 0:
                cos = 0.0
            elif ns == 0:
                cos = 1.0
            else:
                cos = max(-1.0, min(1.0, -(sx * wx + sh * wh) / (ns * nw)))
            dv = max(vmin, c_vert * math.hypot(*vel[i]) * cos)
            if abs(hj - hi_) < dv:
                out.add((i, j))
    return out


def _random_fleet(rng, n, x_span=2000.0, switch_frac=0.3):
    layer = rng.integers(1, 3, n)
    h = 100.0 * layer
    sw = rng.random(n) < switch_frac
    h = np.where(sw, rng.uniform(90, 210, n), h)
    x = rng.uniform(0, x_span, n)
    x[: n // 10] = np.round(x[: n // 10] / 50) * 50  # some ties in x
    vel = np.stack([rng.uniform(30, 65, n), np.where(sw, rng.uniform(-15, 15, n), 0.0)], 1)
    return np.stack([x, h], 1), vel


@pytest.mark.parametrize("seed", range(8))
def test_matches_brute_force(seed):
    rng = np.random.default_rng(seed)
    n = 120
    pos, vel = _random_fleet(rng, n)
    dh = rng.uniform(40, 120, n)
    active = rng.random(n) > 0.1
    f, lead = conflict_pairs(pos, vel, dh, c_vert=1.0, vertical_min_m=30.0, active=active)
    got = set(zip(f.tolist(), lead.tolist()))
    want = brute(pos.tolist(), vel.tolist(), dh.tolist(), 1.0, 30.0, active.tolist())
    assert want, "the fleet must contain conflicts for the test to mean anything"
    assert got == want
    assert len(got) == f.size  # no duplicates
    fr, re = pair_flags(n, f, lead)
    assert fr.sum() == len({a for a, _ in want}) and re.sum() == len({b for _, b in want})


@settings(max_examples=60, deadline=None)
@given(hs.integers(2, 25), hs.integers(0, 2**31), hs.floats(0.0, 3.0), hs.floats(1.0, 80.0))
def test_property_brute_force(n, seed, c_vert, vmin):
    rng = np.random.default_rng(seed)
    pos, vel = _random_fleet(rng, n, x_span=400.0, switch_frac=0.5)
    dh = rng.uniform(0.0, 150.0, n)
    f, lead = conflict_pairs(pos, vel, dh, c_vert=c_vert, vertical_min_m=vmin)
    assert set(zip(f.tolist(), lead.tolist())) == brute(
        pos.tolist(), vel.tolist(), dh.tolist(), c_vert, vmin, [True] * n)


@pytest.mark.parametrize("seed", range(4))
@pytest.mark.parametrize("between", [0, 1, 12])
def test_layer_traffic_matches_brute_force(seed, between):
    """The simulator's traffic: two layers, gaps below d_safe, the follower's d_safe from
    its speed; ``between`` aircraft moved into the gap between the layers (a lone one
    fills a band the layers' queries skip while it is empty), some inactive, and aircraft
    sharing an x (ties)."""
    rng = np.random.default_rng(seed)
    scn = scenario.default()
    t = random_traffic(rng, scn, 400, gap_m=(20.0, 140.0))
    pos, vel = t.pos.copy(), t.vel.copy()
    mid = rng.choice(pos.shape[0], between, replace=False)
    pos[mid, 1] = rng.uniform(110.0, 190.0, between)
    vel[mid, 1] = rng.uniform(-10.0, 10.0, between)
    tie = rng.choice(pos.shape[0], 20, replace=False)
    pos[tie[10:], 0] = pos[tie[:10], 0]
    active = rng.random(pos.shape[0]) > 0.05
    dh = d_safe_of(vel[:, 0], scn)
    kw = dict(c_vert=scn.safety.c_vert_s, vertical_min_m=scn.safety.vertical_min_m)
    f, lead = conflict_pairs(pos, vel, dh, active=active, **kw)
    want = brute(pos.tolist(), vel.tolist(), dh.tolist(), kw["c_vert"], kw["vertical_min_m"],
                 active.tolist())
    assert len(want) > 20, "the traffic must be in conflict for the test to mean anything"
    assert set(zip(f.tolist(), lead.tolist())) == want and f.size == len(want)
    assert np.all(np.diff(f * pos.shape[0] + lead) > 0)  # sorted by (f, l)


def test_same_layer_is_the_horizontal_rule():
    # level flight at one height: conflict iff gap < follower's d_h (vertical offset 0 < floor)
    pos = np.array([[0.0, 100.0], [50.0, 100.0], [200.0, 100.0]])
    vel = np.array([[45.0, 0.0], [40.0, 0.0], [45.0, 0.0]])  # 1 opens on 0, still a conflict
    f, lead = conflict_pairs(pos, vel, [72.0, 72.0, 72.0], c_vert=1.0, vertical_min_m=30.0)
    assert list(zip(f, lead)) == [(0, 1)]
    # adjacent layers (100 m apart) never conflict in level flight
    pos2 = np.array([[0.0, 100.0], [10.0, 200.0]])
    f, _ = conflict_pairs(pos2, vel[:2], [72.0, 72.0], c_vert=1.0, vertical_min_m=30.0)
    assert f.size == 0


def test_switching_aircraft_seen_by_both_layers():
    # a climber (index 1) between the layers: near its origin layer it conflicts with the
    # follower below, near the target layer with the aircraft above (it is in neither
    # layer's adjacency, the 3-D rule sees it anyway)
    vel = np.array([[60.0, 0.0], [45.0, 10.0], [30.0, 0.0]])
    for h1, want_pair in ((120.0, (0, 1)), (185.0, (1, 2))):
        pos = np.array([[0.0, 100.0], [20.0, h1], [40.0, 200.0]])
        f, lead = conflict_pairs(pos, vel, [112.0, 112.0, 112.0], c_vert=1.0, vertical_min_m=30.0)
        got = set(zip(f.tolist(), lead.tolist()))
        assert got == brute(pos.tolist(), vel.tolist(), [112.0] * 3, 1.0, 30.0, [True] * 3)
        assert want_pair in got
