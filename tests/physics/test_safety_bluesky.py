"""The 3-D detector against BlueSky's state-based detection (a trusted peer).

Slow and optional: needs ``bluesky-simulator`` (``pip install bluesky-simulator``), which
is not a dependency of uamopt. BlueSky judges loss of separation with one horizontal
radius ``rpz`` (the larger of the pair's) and one vertical half-height ``hpz``; our
detector reduces to exactly that with ``d_h = rpz`` for everyone, ``c_vert = 0`` and
``vertical_min_m = hpz``, so the pair sets must be identical.
"""

from __future__ import annotations

import types

import numpy as np
import pytest

from uamopt.physics.safety import conflict_pairs

pytestmark = pytest.mark.slow


def _bluesky_los(pos, vel, rpz, hpz):
    sb = pytest.importorskip("bluesky.traffic.asas.statebased")
    geo = pytest.importorskip("bluesky.tools.geo")
    aero = pytest.importorskip("bluesky.tools.aero")
    m_per_deg = geo.kwikdist(0.0, 0.0, 1.0, 0.0) * aero.nm  # along a meridian
    n = len(pos)
    ac = types.SimpleNamespace(
        ntraf=n, id=list(range(n)), lat=pos[:, 0] / m_per_deg, lon=np.zeros(n),
        trk=np.zeros(n), gs=vel[:, 0], alt=pos[:, 1], vs=vel[:, 1])
    _, los, *_ = sb.StateBased.detect(None, ac, ac, np.full(n, rpz), np.full(n, hpz), 0.0)
    return {(min(i, j), max(i, j)) for i, j in los}


@pytest.mark.parametrize("seed", range(5))
def test_loss_of_separation_matches_bluesky(seed):
    rng = np.random.default_rng(seed)
    n = 150
    layer = rng.integers(1, 3, n)
    sw = rng.random(n) < 0.3
    h = np.where(sw, rng.uniform(95, 205, n), 100.0 * layer)
    pos = np.stack([rng.uniform(0, 2000, n), h], 1)
    vel = np.stack([rng.uniform(30, 60, n), np.where(sw, rng.uniform(-12, 12, n), 0.0)], 1)
    rpz, hpz = 72.2, 30.0
    want = _bluesky_los(pos, vel, rpz, hpz)
    f, lead = conflict_pairs(pos, vel, np.full(n, rpz), c_vert=0.0, vertical_min_m=hpz)
    got = {(min(i, j), max(i, j)) for i, j in zip(f.tolist(), lead.tolist())}
    assert want, "no loss of separation: the comparison would be empty"
    assert got == want
