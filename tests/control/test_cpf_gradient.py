"""Independent checks of the paper's CPF gradient policy (uamopt.control.cpf_gradient)."""

from __future__ import annotations

import numpy as np

from uamopt.control.cpf_gradient import (
    consensus_acceleration,
    evaluate_fields,
    limit_acceleration,
    repulsion_magnitude,
    total_potential,
)
from uamopt.scenario import Scenario

SC = Scenario()


def _traffic(rng: np.random.Generator, n: int = 12):
    layer = rng.integers(1, 3, n)
    x = np.sort(rng.uniform(0, 800, n))
    h = np.asarray(SC.layers.heights_m)[layer] + rng.normal(0, 3, n)
    vx = np.asarray(SC.layers.speeds_mps)[layer] + rng.normal(0, 2, n)
    vy = rng.normal(0, 0.5, n)
    goal = np.column_stack([x + rng.uniform(-20, 40, n), np.asarray(SC.layers.heights_m)[layer]])
    goal[rng.random(n) < 0.4] = np.nan
    return np.column_stack([x, h]), np.column_stack([vx, vy]), layer, goal


def test_gradient_matches_finite_differences() -> None:
    """-grad F_total (position fields wrt s_i, stable field wrt v_i) vs central differences
    of the aircraft's own F_total, its neighbours and d_safe held fixed."""
    rng = np.random.default_rng(3)
    pos, vel, layer, goal = _traffic(rng)
    inl = np.ones(layer.size, bool)
    ev = evaluate_fields(pos, vel, layer, inl, goal, SC)
    ds = ev.d_safe
    w = ev.weights
    g_pos = np.einsum("k,nkd->nd", w[[0, 2, 3, 4]], ev.grad[:, [0, 2, 3, 4], :])
    g_vel = w[1] * ev.grad[:, 1, :]
    h = 1e-4
    for i in range(layer.size):
        for d in range(2):
            for arr, ref in ((pos, g_pos), (vel, g_vel)):
                p, m = arr.copy(), arr.copy()
                p[i, d] += h
                m[i, d] -= h
                args_p = (p, vel) if arr is pos else (pos, p)
                args_m = (m, vel) if arr is pos else (pos, m)
                fp = total_potential(*args_p, layer, inl, goal, SC, ds)[i]
                fm = total_potential(*args_m, layer, inl, goal, SC, ds)[i]
                fd = (fp - fm) / (2 * h)
                np.testing.assert_allclose(ref[i, d], fd, rtol=1e-5, atol=1e-6 * max(1, abs(fd)))


def test_repulsive_field_pushes_apart_and_has_gradient() -> None:
    # two aircraft in one layer, 40 m apart < d_safe(45 m/s) = 72 m
    pos = np.array([[100.0, 100.0], [140.0, 100.0]])
    vel = np.array([[45.0, 0.0], [45.0, 0.0]])
    ev = evaluate_fields(pos, vel, np.array([1, 1]), np.ones(2, bool), np.full((2, 2), np.nan), SC)
    assert ev.values[0, 2] > 0 and ev.values[1, 2] > 0
    assert ev.accel[0, 0] < 0 < ev.accel[1, 0]  # follower brakes, leader is pushed ahead


def test_consensus_equals_bruteforce() -> None:
    rng = np.random.default_rng(5)
    n = 40
    x = rng.uniform(0, 2000, n)
    v = rng.normal(45, 3, (n, 2))
    key = rng.integers(0, 3, n)
    got = consensus_acceleration(x, v, key, 300.0, 0.1)
    want = np.zeros((n, 2))
    for i in range(n):
        for j in range(n):
            if j != i and key[j] == key[i] and abs(x[j] - x[i]) <= 300.0:
                want[i] -= 0.1 * (v[i] - v[j])
    np.testing.assert_allclose(got, want, atol=1e-10)


def test_limits() -> None:
    rng = np.random.default_rng(0)
    ang = rng.uniform(-np.pi / 2, np.pi / 2, 200)  # admissible start: ||v|| <= v_max, v_x >= 0
    v = rng.uniform(0, 69.9, 200)[:, None] * np.column_stack([np.cos(ang), np.sin(ang)])
    a = rng.normal(0, 50, (200, 2))
    out = limit_acceleration(a, v, 0.1, 5.0, 70.0)
    assert np.all(np.linalg.norm(out, axis=1) <= 5.0 + 1e-9)
    vn = v + 0.1 * out
    assert np.all(np.linalg.norm(vn, axis=1) <= 70.0 + 1e-9)
    assert np.all(vn[:, 0] >= -1e-12)


def test_repulsion_magnitude_is_the_fields_own() -> None:
    """repulsion_magnitude against central differences of w_repu (1/d - 1/d_safe)^2 in the
    gap, and against the repulsive acceleration evaluate_fields gives an isolated pair
    (the follower braked, the leader pushed by the same amount); 0 at and beyond d_safe."""
    rng = np.random.default_rng(5)
    w = SC.cpf.w_repu
    ds = rng.uniform(60.0, 130.0, 200)
    d = 1.0 + (ds - 2.0) * rng.uniform(0.01, 0.999, 200)  # inside d_safe, beyond the clamp
    h = 1e-4 * d
    pot = lambda g: w * (1.0 / g - 1.0 / ds) ** 2  # noqa: E731
    fd = -(pot(d + h) - pot(d - h)) / (2 * h)  # the field falls as the gap opens
    np.testing.assert_allclose(repulsion_magnitude(d, ds, w), fd, rtol=1e-6)
    assert np.all(repulsion_magnitude(ds, ds, w) == 0) and np.all(
        repulsion_magnitude(ds + 1.0, ds, w) == 0)
    for gap in (0.3, 17.0, 50.0, 71.0):
        x = np.array([1000.0, 1000.0 + gap])
        pos = np.column_stack([x, np.full(2, SC.layers.heights_m[1])])
        vel = np.column_stack([np.full(2, SC.layers.speeds_mps[1]), np.zeros(2)])
        f = evaluate_fields(pos, vel, np.array([1, 1]), np.array([True, True]),
                            np.full((2, 2), np.nan), SC)
        a_rep = -w * f.grad[:, 2, 0]
        want = repulsion_magnitude(np.array([gap]), f.d_safe[:1], w)[0]
        np.testing.assert_allclose(a_rep, [-want, want], rtol=1e-12)
