"""Network-calculus curves and the three schemes' delay bounds (paper Sec. III-B)."""

from __future__ import annotations

import numpy as np
import pytest

from uamopt.physics import netcalc as nc_mod
from uamopt.physics.netcalc import (
    LatencyRate,
    TokenBucket,
    concatenate,
    horizontal_deviation,
    minplus_conv,
    retry_ccdf,
    scheme_bounds,
    sojourn_ccdf_mgf,
    sojourn_ccdf_union,
    token_bucket_delay,
)
from uamopt.scenario import default

STEP = 0.01
T_GRID = STEP * np.arange(801)  # 0 .. 8 s


def _brute_minplus(f: np.ndarray, g: np.ndarray) -> np.ndarray:
    n = f.size
    out = np.empty(n)
    for k in range(n):
        out[k] = min(f[j] + g[k - j] for j in range(k + 1))
    return out


def _random_pwl(rng: np.random.Generator, n: int) -> np.ndarray:
    """A random non-decreasing piecewise-linear curve sampled on n grid points."""
    knots = np.sort(rng.choice(np.arange(1, n - 1), size=5, replace=False))
    xs = np.concatenate([[0], knots, [n - 1]])
    ys = np.concatenate([[rng.uniform(0, 2)], np.cumsum(rng.uniform(0, 3, xs.size - 1))])
    return np.interp(np.arange(n), xs, ys)


@pytest.mark.parametrize("b,rho,r,T", [(5.0, 10.0, 20.0, 0.3), (2.0, 1.0, 40.0, 0.0),
                                       (12.0, 79.0, 80.0, 0.45)])
def test_token_bucket_through_latency_rate(b: float, rho: float, r: float, T: float) -> None:
    tb, lr = TokenBucket(b, rho), LatencyRate(r, T)
    assert token_bucket_delay(tb, lr) == pytest.approx(T + b / r)
    # Numeric horizontal deviation on a grid fine enough to hold T and b/r.
    step = 1e-3
    t = step * np.arange(20_001)
    half = t[: t.size // 2]  # beta needs room beyond alpha's horizon to catch up
    assert horizontal_deviation(tb(half), lr(t), step) == pytest.approx(T + b / r, abs=1.01 * step)
    assert token_bucket_delay(TokenBucket(b, r + 1), lr) == np.inf


def test_concatenation_closed_form_and_numeric() -> None:
    servers = [LatencyRate(20.0, 0.15), LatencyRate(100.0, 0.01), LatencyRate(80.0, 0.2)]
    c = concatenate(*servers)
    assert (c.rate, c.latency) == pytest.approx((20.0, 0.36))
    assert servers[0].convolve(servers[1]).convolve(servers[2]) == c
    num = minplus_conv(minplus_conv(servers[0](T_GRID), servers[1](T_GRID)), servers[2](T_GRID))
    np.testing.assert_allclose(num, c(T_GRID), atol=1e-9)


def test_numeric_minplus_matches_brute_force() -> None:
    rng = np.random.default_rng(3)
    for n in (1, 2, 17, 60):
        f, g = (_random_pwl(rng, max(n, 8))[:n] for _ in range(2))
        np.testing.assert_allclose(minplus_conv(f, g), _brute_minplus(f, g), atol=1e-12)
    # Broadcasting over leading axes equals row by row.
    F = np.stack([_random_pwl(rng, 40) for _ in range(3)])
    g = _random_pwl(rng, 40)
    np.testing.assert_allclose(minplus_conv(F, g[None]),
                               np.stack([_brute_minplus(f, g) for f in F]), atol=1e-12)


def test_retry_ccdf_is_the_geometric_tail() -> None:
    p, ttl = 0.9, 0.05
    t = np.array([-0.01, 0.0, 0.049, 0.05, 0.1, 0.149])
    np.testing.assert_allclose(retry_ccdf(t, p, ttl), [1, 0.1, 0.1, 0.01, 1e-3, 1e-3])
    assert np.all(retry_ccdf(t[1:], 1.0, ttl) == 0.0)


def test_mgf_is_never_below_union_and_both_bound_one() -> None:
    x = np.linspace(0, 3, 61)
    loads = np.array([2.0, 10.0, 16.0, 19.0])
    u = sojourn_ccdf_union(x, loads, 1.0, 20.0, horizon_s=30.0, step_s=0.05)
    m = sojourn_ccdf_mgf(x, loads, 1.0, 20.0, step_s=0.05)
    assert np.all(m >= u - 1e-15)
    assert np.all((0 <= u) & (u <= 1))
    # Overloaded: no stationary delay, the bound is 1.
    assert np.all(sojourn_ccdf_union(x, np.array([20.0, 25.0]), 1.0, 20.0, horizon_s=5.0) == 1.0)


@pytest.mark.parametrize("model", ["corrected", "paper"])
@pytest.mark.parametrize("method", nc_mod.METHODS)
def test_monotone_in_load_and_delay(model: str, method: str) -> None:
    sc = default()
    nc = sc.netcalc.model_copy(update={"service_model": model})
    loads = np.linspace(1, 90, 37)
    b = scheme_bounds(nc, loads, method=method)  # type: ignore[arg-type]
    for name, c in b.ccdf.items():
        assert c.shape == (loads.size, b.t.size)
        assert np.all(np.diff(c, axis=0) >= -1e-12), name  # grows with load
        assert np.all(np.diff(c, axis=1) <= 1e-12), name  # falls with delay
        assert np.all((c >= 0) & (c <= 1))


def test_split_infimum_is_exact_against_a_finer_lattice() -> None:
    """With TTLs on the lattice, a 5x finer split lattice cannot do better."""
    nc = default().netcalc
    coarse = scheme_bounds(nc, np.array([10.0, 30.0]), method="martingale")
    fine = scheme_bounds(nc.model_copy(update={"split_step_s": 0.01}), np.array([10.0, 30.0]),
                         method="martingale")
    for name in coarse.ccdf:
        np.testing.assert_allclose(fine.ccdf[name][:, ::5], coarse.ccdf[name], rtol=1e-9, atol=1e-15)


def test_paper_model_cannot_rank_ris_first() -> None:
    """Paper's min{} gives every scheme the omni rate: RIS is never below control."""
    nc = default().netcalc.model_copy(update={"service_model": "paper"})
    b = scheme_bounds(nc, np.linspace(1, 60, 60))
    assert np.all(b.ccdf["ris"] >= b.ccdf["control"] - 1e-15)
    assert {s.server.rate for s in nc_mod.schemes(nc).values()} == {20.0}


def test_delay_for_probability() -> None:
    t = np.array([0.0, 1.0, 2.0])
    c = np.array([[1.0, 0.3, 0.01]])
    np.testing.assert_allclose(nc_mod.delay_for_probability(c, t, np.array([0.5, 0.01, 1e-3])),
                               [[1.0, 2.0, np.inf]])
