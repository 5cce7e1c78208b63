"""IPR and friends on synthetic traces computed by hand (uamopt.sim.metrics)."""

from __future__ import annotations

import numpy as np
import pytest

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
