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


def test_ipr_by_hand() -> None:
    x, layer, inl, ds = _trace()
    codes, _ = metrics._trace_codes(x, np.zeros_like(x), layer, inl, ds)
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


def test_switching_aircraft_is_not_adjacent() -> None:
    x, layer, inl, ds = _trace()
    inl[:, 1] = False  # aircraft 1 is on a switch profile throughout
    codes, _ = metrics._trace_codes(x, np.zeros_like(x), layer, inl, ds)
    assert all(c.size == 0 for c in codes)  # 0 -> 2 gap >= 200 m


def test_sunil_ipr_by_hand() -> None:
    # follower at 0 m/s behind a leader 100 m ahead closing at 10 m/s relative; d_safe 50.
    t = 12
    x = np.zeros((t, 2))
    vx = np.zeros((t, 2))
    x[:, 1] = 100.0 - 10.0 * np.arange(t) * 0.1 * 0  # static gap first
    vx[:, 1] = -10.0
    # predicted gap at look-ahead 6 s: 100 - 60 = 40 < 50 -> predicted conflict at all samples
    layer = np.ones((t, 2), dtype=np.int64)
    inl = np.ones((t, 2), bool)
    ds = np.full((t, 2), 50.0)
    s = metrics.sunil_ipr(x, vx, layer, inl, ds, 0.1, 6.0)
    assert s["n_conflicts"] == 1 and s["n_intrusions"] == 0 and s["ipr"] == 1.0
    x[7, 1] = 45.0  # actual loss of separation during the episode
    s = metrics.sunil_ipr(x, vx, layer, inl, ds, 0.1, 6.0)
    assert s["n_intrusions"] == 1 and s["ipr"] == 0.0
    s = metrics.sunil_ipr(x, vx, layer, inl, ds, 0.1, 4.0)  # 100 - 40 = 60: only the loss
    assert s["n_conflicts"] == 1 and s["n_intrusions"] == 1
