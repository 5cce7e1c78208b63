"""Tests for uamopt.physics.channel (independent checks: each one can fail on its own)."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
from scipy.optimize import minimize

from uamopt.physics import channel as ch
from uamopt.physics.channel import ChannelParams, Interferer

RESOLUTIONS = [np.pi, np.pi / 2, np.pi / 3, np.pi / 4, np.pi / 6, np.pi / 12]


def _random_geometries(rng, n, far=True):
    """RIS far from the BS (cos phi_BS,i ~ 1) and k above it in a direction whose cosine is
    uniform on (-1, 1): the progression phase psi = pi (cos_BS - cos_ik) is ~U(0, 2 pi)."""
    xi = rng.uniform(1000.0, 2000.0, n) if far else rng.uniform(-500.0, 2000.0, n)
    ris = np.stack([xi, rng.uniform(80.0, 120.0, n)], axis=-1)
    c = rng.uniform(-1.0, 1.0, n)
    r = rng.uniform(50.0, 300.0, n)
    ac = ris + np.stack([r * c, r * np.sqrt(1.0 - c**2)], axis=-1)
    return ris, ac


# ------------------------------------------------------------------ continuous optimum
def _neg_abs2_and_grad(theta, c, a):
    s = c + np.sum(a * np.exp(1j * theta))
    # d|s|^2/dtheta_l = 2 Re(conj(s) * j a_l e^{j theta_l})
    g = 2.0 * np.real(np.conj(s) * 1j * a * np.exp(1j * theta))
    return -(abs(s) ** 2), -g


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_closed_form_phases_reach_numeric_maximum(seed):
    rng = np.random.default_rng(seed)
    p = ChannelParams(n_elements=16)
    bs = (0.0, 0.0)
    ris = np.array([rng.uniform(0, 2000), 100.0])
    ac = ris + np.array([rng.uniform(-300, 300), 100.0])
    a = ch.expand_to_elements(ch.cascaded_terms(bs, ris, ac, p), 16)  # per-element [16]
    c = complex(ch.direct_channel(bs, ac, p))
    scale = abs(c) + np.sum(np.abs(a))  # triangle bound, used only to normalise
    c_n, a_n = c / scale, a / scale
    best = 0.0
    for _ in range(30):
        res = minimize(
            _neg_abs2_and_grad,
            rng.uniform(0, 2 * np.pi, 16),
            args=(c_n, a_n),
            jac=True,
            method="L-BFGS-B",
            options={"ftol": 1e-15, "gtol": 1e-12},
        )
        best = max(best, math.sqrt(-res.fun))
    h_star = abs(ch.received_amplitude(bs, ris, ac, p, ch.optimal_phases(bs, ris, ac, p)))
    assert h_star / scale == pytest.approx(best, rel=1e-6)
    rand = rng.uniform(0, 2 * np.pi, (5000, 16))
    h_rand = np.abs(ch.received_amplitude(bs, ris, ac, p, rand))
    assert np.all(h_rand <= h_star * (1 + 1e-12))


@pytest.mark.parametrize("spacing_over_lambda", [0.5, 0.3, 0.7, 1.3])
def test_theta_star_aligns_with_direct_term_for_any_spacing(spacing_over_lambda):
    lam = ChannelParams().wavelength_m
    p = ChannelParams(n_elements=64, spacing_m=spacing_over_lambda * lam)
    rng = np.random.default_rng(3)
    ris, ac = _random_geometries(rng, 50, far=False)
    a = ch.cascaded_terms(None, ris, ac, p)
    th = ch.optimal_phases(None, ris, ac, p)
    assert np.all((th >= 0) & (th < 2 * np.pi))
    z = a * np.exp(1j * th)
    assert np.allclose(z.imag, 0.0, atol=1e-12 * np.abs(a).max())
    assert np.all(z.real > 0)
    assert np.all(ch.direct_channel(None, ac, p) > 0)
    # the paper's formula with d_s = lambda/2: theta* = -pi U (cos_BS - cos_ik)
    if spacing_over_lambda == 0.5:
        cbs = ch.direction_cosine(p.bs_position, ris)
        cik = ch.direction_cosine(ris, ac)
        paper = np.mod(-np.pi * np.arange(8) * (cbs - cik)[:, None], 2 * np.pi)
        diff = np.angle(np.exp(1j * (paper - th)))
        assert np.allclose(diff, 0.0, atol=1e-9)


def test_ris_power_scales_as_L_squared():
    ris, ac = np.array([700.0, 100.0]), np.array([800.0, 200.0])
    powers = []
    for L in (16, 64, 256, 1024):
        p = ChannelParams(n_elements=L)
        a = ch.cascaded_terms(None, ris, ac, p)
        powers.append(abs(ch.ris_sum(a, ch.optimal_phases(None, ris, ac, p), L)) ** 2 / L**2)
    assert np.allclose(powers, powers[0], rtol=1e-10)
    # and the fixed (Theta = 0) scheme does not scale like that for this geometry
    p = ChannelParams(n_elements=1024)
    a = ch.cascaded_terms(None, ris, ac, p)
    assert abs(ch.ris_sum(a, np.zeros(32), 1024)) ** 2 / 1024**2 < 0.1 * powers[0]


# ------------------------------------------------------------------ rounding loss
def test_rounding_loss_matches_sinc_law():
    """Power kept by rounding = eta + (1 - eta)/sqrt(L) (sqrt(L) independent column errors).

    The geometries spread psi uniformly over (0, 2 pi) so each column's rounding error is
    uniform on [-Delta/2, Delta/2]. Column u = 0 always sits on a level (theta*_0 = 0),
    which biases the kept power up by ~2 (sqrt(eta) - eta)/sqrt(L): 1.4 % at Delta = pi.
    """
    p = ChannelParams()  # L = 4096
    L, n = p.n_elements, p.n_columns
    ris, ac = _random_geometries(np.random.default_rng(7), 5000)
    a = ch.cascaded_terms(None, ris, ac, p)
    th = ch.optimal_phases(None, ris, ac, p)
    cont = np.abs(ch.ris_sum(a, th, L)) ** 2
    expected_eta = [0.405, 0.811, 0.912, 0.950, 0.977, 0.994]
    for delta, eta_tab in zip(RESOLUTIONS, expected_eta, strict=True):
        eta = (np.sin(delta / 2) / (delta / 2)) ** 2
        assert eta == pytest.approx(eta_tab, abs=6e-4)
        kept = np.mean(np.abs(ch.ris_sum(a, ch.quantize_phases(th, delta), L)) ** 2 / cont)
        assert kept == pytest.approx(eta + (1 - eta) / np.sqrt(L), rel=0.02)
        # refined law with the exact u = 0 column
        refined = (n + (n - 1) * (n - 2) * eta + 2 * (n - 1) * np.sqrt(eta)) / n**2
        assert kept == pytest.approx(refined, rel=0.006)


# ------------------------------------------------------------------ quantiser
@pytest.mark.parametrize("delta", RESOLUTIONS + [2.5, 1.0, 0.7, 7.0])
def test_quantize_is_circular_nearest_level(delta):
    levels = ch.phase_levels(delta)
    assert levels.size == (
        round(2 * np.pi / delta) if delta in RESOLUTIONS else math.ceil(2 * np.pi / delta)
    )
    x = np.random.default_rng(0).uniform(-20, 20, 4000)
    q = ch.quantize_phases(x, delta)
    assert np.all((q >= 0) & (q < 2 * np.pi))
    circ = lambda u, v: np.abs(np.angle(np.exp(1j * (u - v))))  # noqa: E731
    dist_all = circ(x[:, None], levels[None, :]).min(axis=1)
    assert np.allclose(circ(x, q), dist_all, atol=1e-12)
    assert np.all(np.min(np.abs(q[:, None] - levels[None, :]), axis=1) < 1e-12)


# ------------------------------------------------------------------ optimal discrete
@pytest.mark.parametrize("K", [2, 3, 4])
@pytest.mark.parametrize("with_direct", [False, True])
def test_optimal_discrete_equals_brute_force(K, with_direct):
    rng = np.random.default_rng(10 * K + with_direct)
    levels = ch.phase_levels(2 * np.pi / K)
    for n in range(1, 7):
        for _ in range(6):
            a = rng.normal(size=n) + 1j * rng.normal(size=n)
            w = rng.integers(1, 4, size=n).astype(float)
            c = (rng.normal() + 1j * rng.normal()) * 2.0 if with_direct else 0.0
            th, val = ch.max_abs_discrete_sum(c, a, levels, weights=w)
            configs = np.array(list(itertools.product(levels, repeat=n)))
            brute = np.abs(c + np.exp(1j * configs) @ (w * a)).max()
            assert val == pytest.approx(brute, rel=1e-12)
            assert abs(c + np.sum(w * a * np.exp(1j * th))) == pytest.approx(brute, rel=1e-12)
            assert np.all(np.min(np.abs(th[:, None] - levels[None, :]), axis=1) < 1e-12)


def test_optimal_discrete_non_integer_levels_and_batched():
    rng = np.random.default_rng(5)
    levels = ch.phase_levels(2.5)  # 0, 2.5, 5.0
    a = rng.normal(size=(40, 4)) + 1j * rng.normal(size=(40, 4))
    c = rng.normal(size=40) + 1j * rng.normal(size=40)
    _, val = ch.max_abs_discrete_sum(c, a, levels, chunk_elements=50)  # forces several blocks
    configs = np.exp(1j * np.array(list(itertools.product(levels, repeat=4))))
    brute = np.abs(c[:, None] + a @ configs.T).max(axis=1)
    assert np.allclose(val, brute, rtol=1e-12)


def test_column_reduction_is_exact_per_element():
    """Brute force over all L = 9 elements individually: column form loses nothing."""
    p = ChannelParams(n_elements=9)
    rng = np.random.default_rng(4)
    levels = ch.phase_levels(np.pi)
    configs = np.array(list(itertools.product(levels, repeat=9)))
    for _ in range(5):
        ris = np.array([rng.uniform(0, 2000), 100.0])
        ac = ris + np.array([rng.uniform(-300, 300), 100.0])
        for extra in (0.0, 20.0):
            q = ChannelParams(n_elements=9, direct_link_extra_loss_db=extra)
            a = ch.expand_to_elements(ch.cascaded_terms(None, ris, ac, q), 9)
            c = ch.direct_channel(None, ac, q)
            brute = np.abs(c + np.exp(1j * configs) @ a).max()
            th = ch.optimal_discrete_phases(None, ris, ac, q, np.pi)
            got = abs(ch.received_amplitude(None, ris, ac, q, th))
            assert got == pytest.approx(brute, rel=1e-12)
    assert p.n_columns == 3


def test_optimal_discrete_never_below_rounding():
    p = ChannelParams(n_elements=1024)
    rng = np.random.default_rng(11)
    ris, ac = _random_geometries(rng, 300, far=False)
    for extra in (0.0, 20.0):
        q = ChannelParams(n_elements=1024, direct_link_extra_loss_db=extra)
        for delta in RESOLUTIONS:
            r_round = ch.data_rate(None, ris, ac, q, "discrete", delta)
            r_opt = ch.data_rate(None, ris, ac, q, "optimal-discrete", delta)
            r_cont = ch.data_rate(None, ris, ac, q, "continuous")
            assert np.all(r_opt >= r_round * (1 - 1e-12))
            assert np.all(r_opt <= r_cont * (1 + 1e-12))
    assert p.n_columns == 32


# ------------------------------------------------------------------ link budget
def test_capacity_hand_computed():
    # BS (0,0), RIS (0,100), k (0,200): both cosines are 0, so psi = 0 and fixed = optimal.
    p = ChannelParams()
    bs, ris, ac = (0.0, 0.0), (0.0, 100.0), (0.0, 200.0)
    h_direct = math.sqrt(1e-3 / 200**2.5)  # 4.2045e-5
    h_ris = 4096 * 1e-3 / math.sqrt(100**2.0 * 100**2.2)  # 2.5844e-4
    noise_w = 10 ** ((-169 + 10 * math.log10(5e6)) / 10) * 1e-3  # 6.2946e-14 W
    snr = (h_direct + h_ris) ** 2 * 1.0 / noise_w
    rate = 5e6 * math.log2(1 + snr)
    assert rate == pytest.approx(1.0226e8, rel=1e-3)
    assert p.noise_power_w == pytest.approx(noise_w, rel=1e-12)
    assert p.tx_power_w == pytest.approx(1.0)
    for scheme, res in [("continuous", None), ("fixed", None), ("discrete", np.pi / 4)]:
        assert float(ch.data_rate(bs, ris, ac, p, scheme, res)) == pytest.approx(rate, rel=1e-10)
    assert float(ch.evaluate_link(bs, ris, ac, p).sinr) == pytest.approx(snr, rel=1e-10)
    # extra loss on the direct link: only the direct amplitude shrinks (by 10^(-1))
    q = ChannelParams(direct_link_extra_loss_db=20.0)
    snr_q = (0.1 * h_direct + h_ris) ** 2 / noise_w
    assert float(ch.evaluate_link(bs, ris, ac, q).sinr) == pytest.approx(snr_q, rel=1e-10)


def _flight(x0=0.0, speed=45.0, dt=0.1, t_end=44.4):
    t = np.arange(0.0, t_end + 1e-9, dt)
    x = x0 + speed * t
    ris = np.stack([x, np.full_like(x, 100.0)], axis=-1)
    ac = np.stack([x + 100.0, np.full_like(x, 200.0)], axis=-1)
    return t, ris, ac


def test_interference_lowers_rate_and_dips_nearest_source():
    p = ChannelParams()
    intf = Interferer(position=(800.0, 100.0), power_dbm=1.0)
    _, ris, ac = _flight()
    for scheme, res in [("continuous", None), ("discrete", np.pi / 3), ("fixed", None)]:
        clean = ch.data_rate(None, ris, ac, p, scheme, res)
        dirty = ch.data_rate(None, ris, ac, p, scheme, res, interference=intf)
        assert np.all(dirty < clean)
        nearest = np.argmin(np.hypot(ris[:, 0] - 800.0, ris[:, 1] - 100.0))
        assert abs(int(np.argmin(dirty)) - int(nearest)) <= 1
        assert abs(int(np.argmin(dirty / clean)) - int(nearest)) <= 1
    lb = ch.evaluate_link(None, ris, ac, p, interference=intf)
    assert np.all(lb.sinr < lb.snr)


def test_stationary_ris_and_vectorisation_match_loop():
    p = ChannelParams(n_elements=256)
    intf = Interferer()
    _, _, ac = _flight(t_end=20.0)
    ris_fixed = np.array([400.0, 100.0])
    schemes = {
        "continuous": ("continuous", None),
        "pi/3": ("discrete", np.pi / 3),
        "fixed": ("fixed", None),
        "opt pi/2": ("optimal-discrete", np.pi / 2),
    }
    series = ch.rate_timeseries(ris_fixed, ac, p, schemes, interference=intf)
    for name, (scheme, res) in schemes.items():
        assert series[name].shape == (ac.shape[0],)
        loop = np.array(
            [float(ch.data_rate(None, ris_fixed, a_t, p, scheme, res, intf)) for a_t in ac]
        )
        assert np.allclose(series[name], loop, rtol=1e-12)
    # arbitrary leading batch dims (aircraft x time)
    rng = np.random.default_rng(9)
    ris_b = rng.uniform([0, 90], [2000, 110], (3, 5, 2))
    ac_b = ris_b + rng.uniform([-200, 80], [200, 120], (3, 5, 2))
    for scheme, res in schemes.values():
        batch = ch.data_rate(None, ris_b, ac_b, p, scheme, res)
        assert batch.shape == (3, 5)
        loop = np.array(
            [
                [
                    float(ch.data_rate(None, ris_b[i, j], ac_b[i, j], p, scheme, res))
                    for j in range(5)
                ]
                for i in range(3)
            ]
        )
        assert np.allclose(batch, loop, rtol=1e-12)


def test_min_distance_clamp_is_finite():
    p = ChannelParams()
    r = ch.data_rate(None, (800.0, 100.0), (800.0, 100.0), p, interference=Interferer())
    assert np.isfinite(r)
    assert np.isfinite(ch.data_rate((0.0, 0.0), (0.0, 0.0), (0.0, 0.0), p))


# ------------------------------------------------------------------ validation
@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"n_elements": 4095}, "perfect square"),
        ({"n_elements": 0}, "positive integer"),
        ({"wavelength_m": 0.0}, "wavelength_m"),
        ({"wavelength_m": -1e-3}, "wavelength_m"),
        ({"bandwidth_hz": 0.0}, "bandwidth_hz"),
        ({"bandwidth_hz": -5e6}, "bandwidth_hz"),
        ({"spacing_m": 0.0}, "spacing_m"),
        ({"min_distance_m": 0.0}, "min_distance_m"),
    ],
)
def test_bad_params_raise(kwargs, match):
    with pytest.raises(ValueError, match=match):
        ChannelParams(**kwargs)


@pytest.mark.parametrize("res", [0.0, -np.pi / 4, float("nan"), float("inf")])
def test_bad_resolution_raises(res):
    with pytest.raises(ValueError, match="resolution"):
        ch.quantize_phases(np.zeros(3), res)
    with pytest.raises(ValueError, match="resolution"):
        ch.data_rate(
            None, (100.0, 100.0), (200.0, 200.0), ChannelParams(n_elements=16), "discrete", res
        )


def test_bad_scheme_and_missing_resolution_raise():
    p = ChannelParams(n_elements=16)
    with pytest.raises(ValueError, match="unknown scheme"):
        ch.data_rate(None, (100.0, 100.0), (200.0, 200.0), p, "random")
    with pytest.raises(ValueError, match="needs resolution"):
        ch.data_rate(None, (100.0, 100.0), (200.0, 200.0), p, "optimal-discrete")
    with pytest.raises(ValueError, match="shape"):
        ch.data_rate(None, (100.0, 100.0, 1.0), (200.0, 200.0), p)


# ------------------------------------------------------------------ the rounded scheme's fast path
def _ties(n, delta):
    """Phase steps with some column exactly at, or one ulp off, a quantiser tie: psi u =
    (m + 1/2) delta for a column u (the half-way point between two levels)."""
    out = []
    for u in (1, 2, 3, 7, n - 1):
        for m in (-5, -1, 0, 2, 11):
            p = -(m + 0.5) * delta / max(u, 1)
            out += [p, np.nextafter(p, np.inf), np.nextafter(p, -np.inf)]
    return np.array(out + [0.0, -0.0, delta, -delta, 2 * np.pi, -2 * np.pi])


@pytest.mark.parametrize("delta", RESOLUTIONS + [2.5, 1.0, 0.7])
@pytest.mark.parametrize("n", [1, 3, 8, 64])
def test_rounded_phases_are_the_quantisers_bit_for_bit(delta, n):
    psi = np.concatenate([np.random.default_rng(n).uniform(-2.6 * np.pi, 2.6 * np.pi, 3000),
                          _ties(n, delta)])
    ref = ch.quantize_phases(ch._optimal(psi, n), delta)  # the quantiser itself
    got = ch._rounded_phases(psi, n, delta)
    assert got.shape == ref.shape
    assert np.array_equal(got, ref)
    assert np.array_equal(ch._rounded_phases(psi.reshape(-1, 3), n, delta),
                          ref.reshape(-1, 3, n))


@pytest.mark.parametrize("delta", [np.pi, np.pi / 3, np.pi / 12, 2.5])
@pytest.mark.parametrize("n", [1, 5, 32, 64])
def test_rounded_progression_sum_equals_the_column_sum(delta, n):
    psi = np.concatenate([np.random.default_rng(7).uniform(-2 * np.pi, 2 * np.pi, 2000),
                          _ties(n, delta)])
    q = ch.quantize_phases(ch._optimal(psi, n), delta)
    cols = np.exp(1j * psi[:, None] * np.arange(n)) * np.exp(1j * q)  # one exp per column
    ref = cols.sum(axis=-1)
    got = ch._rounded_progression_sum(psi, n, delta)
    # relative to the sum of magnitudes (= n): the round-off scale of both sums
    assert np.max(np.abs(got - ref)) <= 1e-13 * n


@pytest.mark.parametrize("delta", RESOLUTIONS + [2 * np.pi / 125, 2.5])
@pytest.mark.parametrize("n", [1, 2, 5, 32, 64, 100])
def test_rounded_sum_series_equals_the_column_sum(delta, n):
    """The series of the rounded sum (data_rate's ``series_sum``) against the column sum
    written out (one exp per column) and against _rounded_progression_sum, the value it
    replaces: within 5e-14 n (measured: below 1e-14 n at n = 64). Rows at or one ulp
    from a quantiser tie, and every row of non-uniform levels (2.5), are the column
    sum's own values."""
    rng = np.random.default_rng(n)
    psi = np.concatenate([rng.uniform(-2.6 * np.pi, 2.6 * np.pi, 3000),
                          rng.normal(0.0, 1e-3, 300), _ties(n, delta)])
    q = ch.quantize_phases(ch._optimal(psi, n), delta)
    written = (np.exp(1j * psi[:, None] * np.arange(n)) * np.exp(1j * q)).sum(axis=-1)
    fast = ch._rounded_progression_sum(psi, n, delta)
    got = ch._rounded_sum_series(psi, n, delta)
    assert got.shape == psi.shape
    # the tie rows (psi up to 12 pi: the column sums' own round-off grows with it) below
    assert np.max(np.abs(got - written)[:3300]) <= 5e-14 * n
    assert np.max(np.abs(got - fast)[:3300]) <= 5e-14 * n
    if n > 1:  # the tie rows are the column sum's, bit for bit
        y = -_ties(n, delta) / delta
        at_tie = np.abs((y[:, None] * np.arange(1, n)) % 1.0 - 0.5).min(axis=1) < 1e-12
        tie = np.flatnonzero(at_tie) + 3300
        assert tie.size > 10 and np.array_equal(got[tie], fast[tie])
    if delta == 2.5:
        assert np.array_equal(got, fast)
    assert ch._rounded_sum_series(psi.reshape(-1, 3), n, delta).shape == (psi.size // 3, 3)


@pytest.mark.parametrize("res", [np.pi, np.pi / 3, np.pi / 12])
@pytest.mark.parametrize("L", [16, 1024, 4096])
def test_data_rate_series_sum_is_the_column_rate(res, L):
    """The rates the simulator logs (``series_sum=True``) against data_rate's column sum:
    within 1e-12 relative (measured about 1e-14 at L = 4096), with and without the
    interferer; other schemes are unchanged."""
    p = ChannelParams(n_elements=L)
    ris, ac = _random_geometries(np.random.default_rng(L + 1), 4000, far=False)
    for intf in (None, Interferer()):
        col = ch.data_rate(None, ris, ac, p, "discrete", res, intf)
        ser = ch.data_rate(None, ris, ac, p, "discrete", res, intf, series_sum=True)
        assert np.max(np.abs(ser - col) / col) < 1e-12
    for scheme, r in (("continuous", None), ("fixed", None), ("discrete", 2.5)):
        assert np.array_equal(ch.data_rate(None, ris, ac, p, scheme, r, series_sum=True),
                              ch.data_rate(None, ris, ac, p, scheme, r))


@pytest.mark.parametrize("spacing_over_lambda", [None, 0.3, 1.3])
@pytest.mark.parametrize("L", [16, 1024, 4096])
def test_link_budget_equals_the_column_form(spacing_over_lambda, L):
    """data_rate's closed forms (continuous: L |a|; discrete: the progression sum) against
    the column-form definition h = c + sqrt(L) sum_u a_u exp(j theta_u) (ris_sum)."""
    lam = ChannelParams().wavelength_m
    p = ChannelParams(n_elements=L, spacing_m=None if spacing_over_lambda is None
                      else spacing_over_lambda * lam)
    ris, ac = _random_geometries(np.random.default_rng(L), 400, far=False)
    intf = Interferer()
    a = ch.cascaded_terms(None, ris, ac, p)
    c = ch.direct_channel(None, ac, p)
    noise = p.noise_power_w + ch.interference_power(ris, ac, p, intf)
    for scheme, res in [("continuous", None), ("discrete", np.pi), ("discrete", np.pi / 3),
                        ("discrete", np.pi / 12), ("discrete", 2.5)]:
        th = (ch.optimal_phases(None, ris, ac, p) if scheme == "continuous"
              else ch.quantize_phases(ch.optimal_phases(None, ris, ac, p), res))
        h = c + ch.ris_sum(a, th, L)
        ref = p.bandwidth_hz * np.log2(1 + np.abs(h) ** 2 * p.tx_power_w / noise)
        got = ch.data_rate(None, ris, ac, p, scheme, res, intf)
        assert np.allclose(got, ref, rtol=1e-13, atol=0)
        lb = ch.evaluate_link(None, ris, ac, p, scheme, res, intf)
        assert np.allclose(np.abs(lb.amplitude), np.abs(h), rtol=1e-13, atol=0)


def test_data_rate_of_a_subset_is_the_batchs_bit_for_bit():
    """The assignment evaluates only some candidates and reuses their rates as the step's
    rates: every sample's rate must not depend on the rest of the batch."""
    p = ChannelParams()
    ris, ac = _random_geometries(np.random.default_rng(3), 5000, far=False)
    sub = np.random.default_rng(4).choice(5000, 700, replace=False)
    for series in (False, True):
        full = ch.data_rate(None, ris, ac, p, "discrete", np.pi / 3, Interferer(),
                            series_sum=series)
        part = ch.data_rate(None, ris[sub], ac[sub], p, "discrete", np.pi / 3, Interferer(),
                            series_sum=series)
        assert np.array_equal(part, full[sub])
