"""IPR and friends on synthetic traces computed by hand (uamopt.sim.metrics)."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import ROOT

from uamopt.sim import metrics


def _trace():
    """Three aircraft in layer 1, dt = 0.1 s, d_safe = 50 m for all.

    Pair (0 -> 1): gap 40 m at samples 2, 3, 4 (0.3 s), again at 8 (0.1 s).
    Pair (1 -> 2): gap 45 m at samples 5..10 (0.6 s, still open at the end).
    """
    t, n = 11, 3
    x = np.zeros((t, n))
    x[:, 0] = 0.0
    x[:, 1] = 100.0
    x[:, 2] = 200.0
    x[[2, 3, 4, 8], 1] = 40.0
    x[5:, 2] = x[5:, 1] + 45.0
    layer = np.ones((t, n), dtype=np.int64)
    inl = np.ones((t, n), dtype=bool)
    ds = np.full((t, n), 50.0)
    return x, layer, inl, ds


def _codes(x, ds, h=None, vx=None, look_ahead_s=0.0):
    """3-D conflict codes of a level trace at height 100 m (or ``h``)."""
    h = np.full_like(x, 100.0) if h is None else h
    pos = np.stack([x, h], -1)
    vel = np.stack([np.zeros_like(x) if vx is None else vx, np.zeros_like(x)], -1)
    return metrics.trace_conflicts(pos, vel, np.ones(x.shape, bool), ds, c_vert_s=1.0,
                                   vertical_min_m=30.0, look_ahead_s=look_ahead_s)


def test_ipr_by_hand() -> None:
    x, layer, inl, ds = _trace()
    codes = _codes(x, ds)
    eps = metrics.episodes(codes, 0.1)
    dur = sorted(e["duration_s"] for e in eps)
    np.testing.assert_allclose(dur, [0.1, 0.3, 0.6])
    assert sum(e["open"] for e in eps) == 1
    # hand: n_cfl = 3; t_dur = 0.0 -> 3 intrusions; 0.1 -> 2; 0.2 -> 2; 0.3 -> 1; 0.6 -> 0
    assert metrics.ipr(dur, 0.0) == 0.0
    assert metrics.ipr(dur, 0.1) == pytest.approx(1 / 3)
    assert metrics.ipr(dur, 0.25) == pytest.approx(1 / 3)
    assert metrics.ipr(dur, 0.3) == pytest.approx(2 / 3)
    assert metrics.ipr(dur, 0.5) == pytest.approx(2 / 3)
    assert metrics.ipr(dur, 0.6) == 1.0
    assert metrics.ipr([], 0.0) == 1.0
    g, r = metrics.min_separation(x, layer, inl, ds)
    assert g == 40.0 and r == pytest.approx(0.8)


def test_switching_aircraft_judged_in_3d() -> None:
    x, layer, inl, ds = _trace()
    h = np.full_like(x, 100.0)
    h[:, 1] = 140.0  # aircraft 1 on its way up, 40 m above: vertically separated (>= 30 m)
    assert all(c.size == 0 for c in _codes(x, ds, h))
    h[:, 1] = 120.0  # 20 m above: inside the vertical requirement, same pairs as level flight
    assert [c.tolist() for c in _codes(x, ds, h)] == [c.tolist() for c in _codes(x, ds)]


def test_sunil_ipr_by_hand() -> None:
    # follower at 0 m/s behind a leader 100 m ahead closing at 10 m/s relative; d_safe 50.
    t = 12
    x = np.zeros((t, 2))
    vx = np.zeros((t, 2))
    x[:, 1] = 100.0  # static gap in the trace, the velocity closes it in the prediction
    vx[:, 1] = -10.0
    # predicted gap at look-ahead 6 s: 100 - 60 = 40 < 50 -> predicted conflict at all samples
    ds = np.full((t, 2), 50.0)

    def s_ipr(x, la):
        return metrics.sunil_ipr(_codes(x, ds), _codes(x, ds, vx=vx, look_ahead_s=la), 0.1, la)

    s = s_ipr(x, 6.0)
    assert s["n_conflicts"] == 1 and s["n_intrusions"] == 0 and s["ipr"] == 1.0
    x[7, 1] = 45.0  # actual loss of separation during the episode
    s = s_ipr(x, 6.0)
    assert s["n_intrusions"] == 1 and s["ipr"] == 0.0
    s = s_ipr(x, 4.0)  # 100 - 40 = 60: only the loss
    assert s["n_conflicts"] == 1 and s["n_intrusions"] == 1


def test_min_separation_3d_by_hand() -> None:
    pos = np.zeros((2, 3, 2))
    pos[:, :, 1] = 100.0
    pos[:, 1, 0] = [80.0, 70.0]
    pos[:, 2, 0] = 300.0
    pos[1, 2] = [90.0, 150.0]  # switching aircraft 2 at (90, 150): 53.85 m from aircraft 1
    act = np.ones((2, 3), bool)
    sw = np.zeros((2, 3), bool)
    sw[1, 2] = True
    d, d_sw = metrics.min_separation_3d(pos, act, sw)
    assert d == pytest.approx(np.hypot(20.0, 50.0))  # below the level pair's 70 m
    assert d_sw == pytest.approx(np.hypot(20.0, 50.0))


def _random_trace(rng, n_t, n):
    """Positions on a coarse grid (ties in x and h), random velocities, some aircraft
    inactive (NaN state, as after leaving the airspace), some with d_safe = 0."""
    pos = np.round(rng.uniform(0.0, 300.0, (n_t, n, 2)) / 10.0) * 10.0
    vel = np.round(rng.uniform(-20.0, 60.0, (n_t, n, 2)))
    act = rng.random((n_t, n)) < 0.8
    pos[~act] = np.nan
    vel[~act] = np.nan
    ds = rng.choice([0.0, 40.0, 80.0, 150.0], size=(n_t, n))
    return pos, vel, act, ds


@pytest.mark.parametrize("look_ahead_s", [0.0, 2.0])
def test_trace_conflicts_equal_the_detector_sample_by_sample(look_ahead_s) -> None:
    """The trace-wide search of the metrics finds, at every sample and look-ahead, the
    pairs of the simulator's detector (physics.safety.conflict_pairs, another search)."""
    from uamopt.physics.safety import conflict_pairs, pair_codes

    rng = np.random.default_rng(3)
    for _ in range(30):
        n = int(rng.integers(0, 12))
        pos, vel, act, ds = _random_trace(rng, 6, n)
        got = metrics.trace_conflicts(pos, vel, act, ds, c_vert_s=1.0, vertical_min_m=30.0,
                                      look_ahead_s=look_ahead_s)
        assert len(got) == 6
        for k in range(6):
            p, v = np.nan_to_num(pos[k]), np.nan_to_num(vel[k])
            want = [pair_codes(*conflict_pairs(p + v * tau, v, ds[k], c_vert=1.0,
                                               vertical_min_m=30.0, active=act[k]), n)
                    for tau in np.arange(0.0, look_ahead_s + 1e-9, 0.5)]
            assert got[k].tolist() == np.unique(np.concatenate(want)).tolist()


def test_min_separation_3d_equals_all_pairs() -> None:
    rng = np.random.default_rng(4)
    for _ in range(50):
        n_t, n = int(rng.integers(1, 5)), int(rng.integers(0, 9))
        pos, _, act, _ = _random_trace(rng, n_t, n)
        sw = act & (rng.random((n_t, n)) < 0.3)
        d_all, d_sw = np.inf, np.inf
        for k in range(n_t):
            for i in range(n):
                for j in range(i + 1, n):
                    if act[k, i] and act[k, j]:
                        d = float(np.hypot(*(pos[k, i] - pos[k, j])))
                        d_all = min(d_all, d)
                        if sw[k, i] or sw[k, j]:
                            d_sw = min(d_sw, d)
        got = metrics.min_separation_3d(pos, act, sw)
        assert got == pytest.approx((d_all, d_sw), rel=1e-12)


def test_metrics_recompute_the_events_of_an_overcrowded_flight() -> None:
    """problems/scenario/overcrowded.toml (shortened): the episodes the metrics recompute
    from the trajectories are the conflict episodes the simulator logged."""
    from uamopt import scenario
    from uamopt._toml import read_toml
    from uamopt.sim import Simulator

    data = read_toml(ROOT / "problems" / "scenario" / "overcrowded.toml")
    data["time"] = {"duration_s": 6.0}
    sc = scenario.from_mapping(data)
    log = Simulator(sc, planner="none").run()
    codes = metrics.trace_conflicts(log.pos, log.vel, log.active, log.d_safe,
                                    c_vert_s=log.c_vert_s, vertical_min_m=log.vertical_min_m)
    got = sorted((e["code"], e["start"], e["n_samples"]) for e in metrics.episodes(codes, log.dt_s))
    n = log.n_aircraft
    starts, want = {}, []
    for e in log.events:
        if "leader" not in e:
            continue
        code = min(e["aircraft"], e["leader"]) * n + max(e["aircraft"], e["leader"])
        if e["type"] == "conflict_start":
            starts[code] = e["step"]
        elif e["type"] in ("conflict_end", "conflict_open_at_end"):
            want.append((code, starts.pop(code), round(e["duration_s"] / log.dt_s)))
    assert len(want) >= 10, "the overcrowded start must give conflicts"
    assert got == sorted(want)
    assert metrics.summary(log)["n_conflicts"] == len(want)
    # the package's reading of the events is the one above; the check counts differences
    assert metrics.event_episodes(log.events, n, log.dt_s) == sorted(want)
    assert metrics.summary(log)["n_episode_mismatches"] == 0
    eps = metrics.episodes(codes, log.dt_s)
    ends = [i for i, e in enumerate(log.events) if e["type"] == "conflict_end"]
    longer = [dict(e) for e in log.events]
    longer[ends[0]]["duration_s"] += log.dt_s  # one episode a step longer: 2 differ
    assert metrics.episode_mismatches(eps, metrics.event_episodes(longer, n, log.dt_s)) == 2
    lost = [e for i, e in enumerate(log.events) if i != ends[0]]  # an end never logged
    assert metrics.episode_mismatches(eps, metrics.event_episodes(lost, n, log.dt_s)) == 1
    end = log.events[ends[0]]
    first = next(i for i, e in enumerate(log.events) if e["type"] == "conflict_start"
                 and {e["aircraft"], e["leader"]} == {end["aircraft"], end["leader"]})
    orphan = [e for i, e in enumerate(log.events) if i != first]  # its start never logged
    assert metrics.episode_mismatches(eps, metrics.event_episodes(orphan, n, log.dt_s)) == 2
