"""The members' reach in closed form (:mod:`uamopt.control.reach`) against its step tables
and a plain loop. The arrival check's pairs whichever of the two decides:
tests/control/test_switch_reference.py (``band``)."""

from __future__ import annotations

import numpy as np
import pytest

from uamopt.control.reach import EXACT_BAND_M, MemberReach, ramp_displacement

DT, A_MAX, V_MAX = 0.1, 5.0, 70.0


def _loop_displacement(k: int, v: float, a0: float, r: float, vb: float) -> float:
    """The definition, one step at a time in Python: a_i = min(a0 + (i + 1) r, a_max),
    V = min(v + dt sum a, vb), displacement by the mean of a step's end speeds."""
    V_prev, S, D = min(v, vb), 0.0, 0.0
    for i in range(k):
        S += min(a0 + (i + 1) * r, A_MAX)
        V = min(v + DT * S, vb)
        D += 0.5 * (V + V_prev) * DT
        V_prev = V
    return D


def _random_model(rng, n: int, gradient: bool = True) -> MemberReach:
    """Parameters over the whole range the model allows, ties with the envelope included."""
    v = rng.uniform(0.0, V_MAX, n)
    v[rng.random(n) < 0.1] = 0.0
    v_hi = np.where(rng.random(n) < 0.3, v, np.minimum(v + rng.uniform(0, 25, n), V_MAX + 5))
    v_lo = np.where(rng.random(n) < 0.3, v, np.maximum(v - rng.uniform(0, 25, n), 0.0))
    a0 = np.clip(rng.uniform(-1.3, 1.3, n) * A_MAX, -A_MAX, A_MAX)
    ramp = rng.choice([0.2, 0.05, 1.3, np.inf], n)
    c_f = np.where(rng.random(n) < 0.3, rng.uniform(0, 80, n), 0.0)
    c_r = np.where(rng.random(n) < 0.3, rng.uniform(0, 80, n), 0.0)
    return MemberReach(dt=DT, a_max=A_MAX, v_max=V_MAX, gradient=gradient,
                       tau=None if rng.random() < 0.3 else 0.5, v=v, a0=a0, ramp=ramp,
                       v_lo=v_lo, v_hi=v_hi, c_f=c_f, c_r=c_r,
                       A_f=rng.uniform(0, 20, n), A_r=rng.uniform(0, 20, n))


def test_ramp_displacement_is_the_loop():
    rng = np.random.default_rng(0)
    n = 400
    v = rng.uniform(0.0, 70.0, n)
    vb = np.where(rng.random(n) < 0.2, v, v + rng.uniform(-10, 20, n))
    a0 = rng.uniform(-A_MAX, A_MAX, n)
    r = rng.choice([0.2, 0.01, 2.0, np.inf, 0.0], n)
    k = np.array([0, 1, 2, 7, 30, 95, 130])
    D, valid = ramp_displacement(k[:, None], v, a0, r, A_MAX, vb, DT)
    assert np.count_nonzero(valid) > 0.8 * n
    for c in np.flatnonzero(valid):
        for row, kk in enumerate(k):
            want = _loop_displacement(int(kk), v[c], a0[c], r[c], vb[c])
            assert abs(D[row, c] - want) <= 1e-9, (c, kk, D[row, c], want)
    # what is not valid: a speed above its cap that falls (it leaves and re-enters it)
    assert np.all(~valid == ((v > vb) & (np.minimum(a0 + r, A_MAX) < 0)))


@pytest.mark.parametrize("seed", range(8))
def test_grid_equals_the_step_tables(seed):
    rng = np.random.default_rng(seed)
    model = _random_model(rng, 300, gradient=seed % 4 != 3)
    K = int(rng.integers(5, 130))
    lo, hi = model.tables(K)
    steps = np.unique(rng.integers(0, K + 1, 12))
    g_lo, g_hi = model.grid(steps)
    ok = ~np.isnan(g_lo[0])
    assert np.count_nonzero(ok) > 0.9 * model.v.size
    assert np.all(np.isnan(g_lo[:, ~ok])) and np.all(np.isnan(g_hi[:, ~ok]))
    # 1000 times below the band the arrival check leaves to the tables
    assert np.max(np.abs(g_lo[:, ok] - lo[steps][:, ok])) <= 1e-3 * EXACT_BAND_M
    assert np.max(np.abs(g_hi[:, ok] - hi[steps][:, ok])) <= 1e-3 * EXACT_BAND_M


def test_exact_at_stack_and_take_are_the_tables_bit_for_bit():
    rng = np.random.default_rng(5)
    a, b = _random_model(rng, 40), _random_model(rng, 40)
    both = MemberReach.stack([a, b])
    lo_a, hi_a = a.tables(90)
    lo_b, hi_b = b.tables(90)
    lo, hi = both.tables(90)
    np.testing.assert_array_equal(lo, np.hstack([lo_a, lo_b]))
    np.testing.assert_array_equal(hi, np.hstack([hi_a, hi_b]))
    steps, cols = rng.integers(0, 91, 50), rng.integers(0, 80, 50)
    e_lo, e_hi = both.exact_at(steps, cols)
    np.testing.assert_array_equal(e_lo, lo[steps, cols])
    np.testing.assert_array_equal(e_hi, hi[steps, cols])


@pytest.mark.parametrize("seed", range(4))
def test_reach_models_are_the_separate_models_bit_for_bit(seed):
    """One pass over the fleet repeated per ``gone`` gives each ``gone``'s model."""
    from dataclasses import fields

    from test_switch_reference import _random_state

    from uamopt.control.layer_switch import LayerSwitcher

    rng = np.random.default_rng(40 + seed)
    sc, st = _random_state(rng, int(rng.integers(2, 50)), {"w_stab": 0.0} if seed == 3 else None)
    gones = (None, rng.random(st.n) < 0.3, rng.random(st.n) < 0.9)
    for policy in ("gradient", "qp"):
        sw = LayerSwitcher(sc, cpf_policy=policy)
        got = sw.reach_models(st, gones)
        want = MemberReach.stack([sw.reach_model(st, g) for g in gones])
        for f in fields(MemberReach):
            np.testing.assert_array_equal(getattr(got, f.name), getattr(want, f.name))
