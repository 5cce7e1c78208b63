"""Independent checks of uamopt.physics.safety."""

from __future__ import annotations

import numpy as np
import pytest

from uamopt.physics.safety import (
    DEFAULT_HORIZONTAL,
    DEFAULT_SAFETY,
    conflicts,
    gaps,
    horizontal_safe_distance,
    layer_neighbours,
    layer_of_height,
    vertical_safe_distance,
)


# ---------------------------------------------------------------- horizontal d_safe
def test_dsafe_hand_values() -> None:
    # B=5, b=3, t1=t2=0.5: (B-b)/(2Bb) = 2/30 = 1/15, tau = 1
    #   v=30: 900/15 + 30 = 60 + 30 = 90;  v=60: 3600/15 + 60 = 240 + 60 = 300
    d = horizontal_safe_distance([30.0, 60.0], B=5.0, b=3.0, t1=0.5, t2=0.5)
    np.testing.assert_allclose(d, [90.0, 300.0], rtol=1e-14)
    # B=b=4: quadratic term vanishes, d = v (t1+t2) = 20 * 1.5 = 30
    assert horizontal_safe_distance(20.0, 4.0, 4.0, 1.0, 0.5) == pytest.approx(30.0, rel=1e-15)
    # defaults B=4, b=3.5, t1=0.3, t2=0.5: coef = 0.5/28 = 1/56, tau = 0.8
    #   v=45: 2025/56 + 36 = 36.160714... + 36 = 72.160714...
    #   v=60: 3600/56 + 48 = 64.285714... + 48 = 112.285714...
    #   v=30: 900/56 + 24 = 16.071428... + 24 = 40.071428...
    d = horizontal_safe_distance([30.0, 45.0, 60.0], **DEFAULT_HORIZONTAL)
    np.testing.assert_allclose(d, [900 / 56 + 24, 2025 / 56 + 36, 3600 / 56 + 48], rtol=1e-14)
    assert set(DEFAULT_SAFETY) == {"B", "b", "t1", "t2", "c_vert"}


def test_dsafe_monotone_and_zero() -> None:
    v = np.linspace(0.0, 80.0, 801)
    d = horizontal_safe_distance(v, **DEFAULT_HORIZONTAL)
    assert d[0] == 0.0
    assert np.all(np.diff(d) > 0.0)


@pytest.mark.parametrize(
    "kw",
    [
        dict(B=3.0, b=4.0, t1=0.5, t2=0.5),  # B < b
        dict(B=3.0, b=0.0, t1=0.5, t2=0.5),
        dict(B=3.0, b=-1.0, t1=0.5, t2=0.5),
        dict(B=5.0, b=3.0, t1=-0.1, t2=0.5),
        dict(B=5.0, b=3.0, t1=0.1, t2=float("nan")),
    ],
)
def test_dsafe_bad_params(kw: dict) -> None:
    with pytest.raises(ValueError):
        horizontal_safe_distance(40.0, **kw)


def test_dsafe_negative_speed_rejected() -> None:
    with pytest.raises(ValueError):
        horizontal_safe_distance([-1.0, 3.0], **DEFAULT_HORIZONTAL)


def test_dsafe_of_a_scenario_is_the_formula_bit_for_bit() -> None:
    """:func:`uamopt.params.d_safe_of` (constants checked once, then cached) gives the
    formula's own numbers, ``(B - b) / (2 B b) v^2 + v (t1 + t2)`` in that order, and
    still refuses non-finite speeds."""
    from uamopt.params import d_safe_of
    from uamopt.scenario import Scenario

    sc = Scenario.model_validate({})
    s = sc.safety
    B, b, t1, t2 = s.leader_decel_mps2, s.follower_decel_mps2, s.detect_delay_s, s.react_delay_s
    v = np.random.default_rng(0).uniform(-70.0, 70.0, 500)
    a = np.abs(v)
    want = (B - b) / (2.0 * B * b) * a * a + a * (t1 + t2)
    for _ in range(2):  # the second call uses the cached constants
        assert d_safe_of(v, sc).tobytes() == want.tobytes()
    assert d_safe_of(np.array([-0.0]), sc)[0] == 0.0
    with pytest.raises(ValueError, match="finite"):
        d_safe_of(np.array([40.0, np.nan]), sc)


# ---------------------------------------------------------------- vertical
def test_vertical_hand_cases() -> None:
    c = 2.0
    # head-on: i at (0,0) moving +x at 10, j at (100,0) at rest: s_ij = (-100,0),
    # v_ij = (10,0), cos = -(-1000)/(100*10) = 1 -> d = 2 * 10 * 1 = 20
    assert vertical_safe_distance([10, 0], [0, 0], [100, 0], [0, 0], c) == pytest.approx(20.0)
    # parallel equal velocities: v_ij = 0 -> cos := 0 -> 0
    assert vertical_safe_distance([10, 0], [0, 0], [0, 100], [10, 0], c) == 0.0
    # perpendicular: s_ij = (0,-100), v_ij = (10,0): dot 0 -> 0
    assert vertical_safe_distance([10, 0], [0, 0], [0, 100], [0, 0], c) == pytest.approx(0.0)
    # opening: i behind j moving away: s_ij = (100,0), v_ij = (10,0): cos = -1 -> -20
    assert vertical_safe_distance([10, 0], [100, 0], [0, 0], [0, 0], c) == pytest.approx(-20.0)
    # 45 deg climb towards j above: i at (0,0), v_i=(3,4) (|v|=5), j at (0,100) static
    # s_ij = (0,-100), v_ij = (3,4): cos = -(-400)/(100*5) = 0.8 -> d = 2*5*0.8 = 8
    assert vertical_safe_distance([3, 4], [0, 0], [0, 100], [0, 0], c) == pytest.approx(8.0)


def test_vertical_vectorised() -> None:
    rng = np.random.default_rng(0)
    vi, si, sj, vj = (rng.normal(size=(50, 2)) for _ in range(4))
    d = vertical_safe_distance(vi, si, sj, vj, 1.5)
    for k in range(50):
        s = si[k] - sj[k]
        v = vi[k] - vj[k]
        ref = 1.5 * np.linalg.norm(vi[k]) * (-(s @ v) / (np.linalg.norm(s) * np.linalg.norm(v)))
        assert d[k] == pytest.approx(ref, rel=1e-12, abs=1e-14)
    with pytest.raises(ValueError):
        vertical_safe_distance(vi, si, sj, vj, -1.0)


# ---------------------------------------------------------------- neighbours
def _brute(x: np.ndarray, layer: np.ndarray):
    n = len(x)
    front = -np.ones(n, int)
    rear = -np.ones(n, int)
    for i in range(n):
        best_f = best_r = None
        for j in range(n):
            if j == i or layer[j] != layer[i]:
                continue
            if (x[j], j) > (x[i], i) and (best_f is None or (x[j], j) < (x[best_f], best_f)):
                best_f = j
            if (x[j], j) < (x[i], i) and (best_r is None or (x[j], j) > (x[best_r], best_r)):
                best_r = j
        front[i] = -1 if best_f is None else best_f
        rear[i] = -1 if best_r is None else best_r
    return front, rear


@pytest.mark.parametrize("seed", range(30))
def test_neighbours_and_conflicts_vs_brute(seed: int) -> None:
    rng = np.random.default_rng(seed)
    n = int(rng.integers(0, 40))
    n_layers = int(rng.integers(1, 4))
    # coarse grid -> many ties in x
    x = rng.integers(0, 15, size=n).astype(float) * 50.0
    if seed % 2:
        x = x + rng.uniform(0, 1, size=n)  # mix in continuous positions
    layer = rng.integers(0, n_layers, size=n)
    front, rear = layer_neighbours(x, layer)
    bf, br = _brute(x, layer)
    np.testing.assert_array_equal(front, bf)
    np.testing.assert_array_equal(rear, br)

    df, dr = gaps(x, layer)
    for i in range(n):
        assert df[i] == (np.inf if bf[i] < 0 else x[bf[i]] - x[i])
        assert dr[i] == (np.inf if br[i] < 0 else x[i] - x[br[i]])

    dsafe = rng.uniform(0.0, 120.0, size=n)
    for ds in (dsafe, 60.0):
        for inclusive in (False, True):
            fc, rc = conflicts(x, layer, ds, inclusive=inclusive)
            dsv = np.broadcast_to(ds, (n,))
            op = (lambda a, b: a <= b) if inclusive else (lambda a, b: a < b)
            for i in range(n):
                # follower's d_safe: i is follower of bf[i]; br[i] is follower of i
                assert fc[i] == (bf[i] >= 0 and op(x[bf[i]] - x[i], dsv[i]))
                assert rc[i] == (br[i] >= 0 and op(x[i] - x[br[i]], dsv[br[i]]))
            # pair symmetry
            has = front >= 0
            np.testing.assert_array_equal(fc[has], rc[front[has]])


def test_neighbours_ties_explicit() -> None:
    x = np.array([10.0, 10.0, 10.0, 5.0])
    layer = np.array([0, 0, 1, 0])
    front, rear = layer_neighbours(x, layer)
    # layer 0 order by (x, index): 3 (x=5), 0, 1 ; layer 1: 2 alone
    np.testing.assert_array_equal(front, [1, -1, -1, 0])
    np.testing.assert_array_equal(rear, [3, 0, -1, -1])
    fc, rc = conflicts(x, layer, 1.0)
    np.testing.assert_array_equal(fc, [True, False, False, False])  # 0 -> 1 gap 0
    np.testing.assert_array_equal(rc, [False, True, False, False])


def test_neighbours_bad_input() -> None:
    with pytest.raises(ValueError):
        layer_neighbours([0.0, 1.0], [0])
    with pytest.raises(ValueError):
        layer_neighbours([0.0, np.nan], [0, 0])
    with pytest.raises(ValueError):
        layer_neighbours(np.zeros((2, 2)), np.zeros((2, 2), int))


def test_neighbours_large_is_fast() -> None:
    rng = np.random.default_rng(1)
    x = rng.uniform(0, 2000, 200_000)
    layer = rng.integers(0, 2, 200_000)
    front, rear = layer_neighbours(x, layer)
    has = front >= 0
    assert np.all(x[front[has]] >= x[has])
    assert np.all(rear[front[has]] == np.nonzero(has)[0])


# ---------------------------------------------------------------- layer of height
def test_layer_of_height() -> None:
    hl = [100.0, 200.0]
    np.testing.assert_array_equal(
        layer_of_height([0.0, 100.0, 149.9, 150.0, 151.0, 500.0], hl), [0, 0, 0, 1, 1, 1]
    )
    assert layer_of_height(np.array([[120.0]]), [50.0, 100.0, 300.0]).shape == (1, 1)
    np.testing.assert_array_equal(layer_of_height([199.0, 201.0], [50.0, 100.0, 300.0]), [1, 2])
    with pytest.raises(ValueError):
        layer_of_height([1.0], [200.0, 100.0])
    with pytest.raises(ValueError):
        layer_of_height([1.0], [])
