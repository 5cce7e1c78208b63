"""The lattice backend's fast paths against references (docs/planning.md, "The exact P4"):
the period table's minimisers against the full enumeration and a dense grid, the
few-target projection against the vectorised one and brute force along the level, the
capacity screen against ``capacity_batch``, and the rule between targets against the
rule on exact capacities."""

from __future__ import annotations

import math

import numpy as np
import pytest

from uamopt import backends, scenario
from uamopt.backends import continuity, lattice_
from uamopt.formulations.p4 import P4Model

XIS = (1 / 3, 1 / 12, 0.5, 1 / 4, 1.0, 0.3)  # 0.3: weights u / xi not integers


def _model(xi: float, **planning) -> P4Model:
    sc = scenario.from_mapping({"schema": "uamopt.problem/1", "ris": {"resolution_xi": xi},
                                "planning": planning})
    return P4Model(sc, (400.0, 100.0), (450.0, 200.0))


def _reference_minimisers(model: P4Model, a: float, b: float) -> np.ndarray:
    """Every piece of [a, b] enumerated, f evaluated on every candidate (the algorithm
    before the period table; its candidates are what the fast paths must reproduce)."""
    w = model._w_col[:, 0]
    inner = sorted(min(max((m + 0.5) / wu, a), b) for wu in w.tolist()
                   for m in range(math.ceil(wu * a - 0.5), math.floor(wu * b - 0.5) + 1))
    pts = np.array([a, *inner, b])
    lo_p, hi_p = pts[:-1], pts[1:]
    nn = np.floor(np.multiply.outer(0.5 * (lo_p + hi_p), w) + 0.5)
    jstar = np.minimum(np.maximum(nn @ w * (1.0 / model._w2), lo_p), hi_p)
    c = np.concatenate([pts, jstar])
    f = model.objective_of_j(c)
    sel = c[f <= f.min() * (1 + 1e-12) + 1e-300]
    return np.unique(sel)


def _intervals(model: P4Model, rng: np.random.Generator, n: int):
    """Random J ranges: anywhere, symmetric about a half-lattice point (two exact
    minimisers), and starting on a breakpoint."""
    w = model._w_col[:, 0]
    for i in range(n):
        width = 10 ** rng.uniform(-6, -0.5)
        if i % 5 == 0:  # mirror ties: f is even about every (k + 1/2) xi
            mid = (rng.integers(-5, 6) + 0.5) * model.xi
            yield mid - width / 2, mid + width / 2 * rng.choice([1.0, 1.3])
        elif i % 5 == 1:  # a range end on a breakpoint (m + 1/2) / w_u
            u = int(rng.integers(0, w.size))
            a = (int(rng.integers(-40, 40)) + 0.5) / w[u]
            yield a, a + width
        else:
            a = rng.uniform(-1.9, 1.9)
            yield a, a + width


@pytest.mark.parametrize("xi", XIS)
def test_minimisers_equal_the_full_enumeration_bit_for_bit(xi) -> None:
    m = _model(xi)
    rng = np.random.default_rng(int(xi * 1000))
    fast = 0
    for a, b in _intervals(m, rng, 400):
        ref = _reference_minimisers(m, a, b)
        got, fmin = lattice_.exact_minimisers(m, a, b)
        assert np.array_equal(np.unique(got), ref), (a, b, got, ref)
        assert fmin == pytest.approx(float(m.objective_of_j(ref).min()), rel=1e-12, abs=1e-300)
        fast += lattice_._table_minimisers(m, a, b) is not None
    if m._w_step is None:
        assert fast == 0  # weights not integer multiples: always the enumeration
    else:
        assert 300 <= fast < 400  # the table path, except at ends on a breakpoint


def test_minimisers_beat_a_dense_grid() -> None:
    """Independent of the enumeration: no grid point of the range is below the
    minimum (up to round-off), and every minimiser is in the range."""
    rng = np.random.default_rng(7)
    for xi in (1 / 3, 1 / 12):
        m = _model(xi)
        for _ in range(40):
            a = rng.uniform(-1.5, 1.5)
            b = a + 10 ** rng.uniform(-3, -0.5)
            got, fmin = lattice_.exact_minimisers(m, a, b)
            grid = m.objective_of_j(np.linspace(a, b, 200_001))
            assert fmin <= float(grid.min()) + 1e-15
            assert np.all((got >= a) & (got <= b))
            np.testing.assert_allclose(m.objective_of_j(got), fmin, rtol=1e-9, atol=1e-18)


def _slot_models(rng: np.random.Generator, n: int, interference: bool = False):
    for _ in range(n):
        xi = float(rng.choice([1 / 3, 1 / 12, 1.0, 0.3]))
        mount = "stationary" if rng.random() < 0.15 else "airborne"
        ris = {"resolution_xi": xi, "mounting": mount}
        if mount == "stationary":
            ris["stationary_position_m"] = [400.0, 100.0]
        mapping = {"schema": "uamopt.problem/1", "ris": ris,
                   "planning": {"accel_mps2": float(rng.choice([0.5, 5.0]))}}
        if interference:
            mapping["interference"] = {"position_m": [float(rng.uniform(0, 2000)), 100.0],
                                       "power_dbm": float(rng.uniform(-10, 20))}
        sc = scenario.from_mapping(mapping)
        T = float(rng.choice([0.5, 2.0, 5.0]))
        xr = rng.uniform(100, 1800)
        xa = xr + rng.uniform(-300, 300)
        cont = (xr + 45 * T + rng.normal(0, 2), xa + 60 * T + rng.normal(0, 2))
        m = P4Model(sc, (xr, 100.0), (xa, 200.0), T, ris_vel=rng.uniform(40, 50),
                    ac_vel=rng.uniform(55, 65), continuation=cont)
        lo, hi = m.feasible_box()
        if np.all(lo <= hi):
            yield m, lo, hi


def test_few_target_projection_equals_the_vectorised_one_bit_for_bit() -> None:
    rng = np.random.default_rng(11)
    for m, lo, hi in _slot_models(rng, 300):
        j0, j1 = m.j_point(lo[0], hi[1]), m.j_point(hi[0], lo[1])
        t = np.sort(rng.uniform(j0, j1, int(rng.integers(1, 6))))
        point = m.nominal + (rng.normal(0, 3, 2) if rng.random() < 0.5 else 0.0)
        ref = continuity.closest_on_levels(m, t, lo, hi, point)
        got = continuity.closest_few(m, t, lo, hi, point)
        assert np.array_equal(got, ref), (got - ref)


def test_few_target_projection_is_the_closest_point_of_each_level() -> None:
    """Brute force: dense samples of each level (closed form x_a(x_r)) in the box."""
    rng = np.random.default_rng(12)
    for m, lo, hi in list(_slot_models(rng, 60)):
        if hi[0] <= lo[0]:
            continue
        j0, j1 = m.j_point(lo[0], hi[1]), m.j_point(hi[0], lo[1])
        t = np.sort(rng.uniform(j0, j1, 3))
        got = continuity.closest_few(m, t, lo, hi, m.nominal)
        xr = np.linspace(lo[0], hi[0], 20001)
        for k, tk in enumerate(t):
            xa = m.xa_on_level(xr, tk)
            ok = np.isfinite(xa) & (xa >= lo[1] - 1e-9) & (xa <= hi[1] + 1e-9)
            d_best = np.min(np.hypot(xr[ok] - m.nominal[0], xa[ok] - m.nominal[1]))
            assert np.hypot(*(got[k] - m.nominal)) <= d_best + 1e-6 + 2 * (hi[0] - lo[0]) / 20000
            assert abs(float(m.j_of(*got[k])) - tk) < 1e-9


@pytest.mark.parametrize("interference", [False, True])
def test_capacity_screen_is_within_its_bound_of_capacity_batch(interference) -> None:
    rng = np.random.default_rng(13)
    screened = 0
    for m, lo, hi in _slot_models(rng, 200, interference):
        X = rng.uniform(lo - 5.0, hi + 5.0, (int(rng.integers(1, 6)), 2))
        exact = m.capacity_batch(X)
        scr = continuity.screen_capacities(m, X)
        if m._w_step is None:  # 0.3 pi: the levels do not tile the circle
            assert scr is None
            continue
        assert scr is not None
        cap, err = scr
        screened += 1
        assert np.all(np.abs(cap - exact) <= err)
        assert np.all(err <= 1e-10 * exact)  # the bound is tight enough to decide ties
    assert screened > 100


def test_capacity_screen_defers_at_a_rounding_tie() -> None:
    """At J = xi / 2 column 1's phase is half-way between two levels: the quantiser's
    round-off picks the level, so the screen must not."""
    m = _model(1 / 3)
    lo, hi = m.feasible_box()
    x = continuity.closest_on_levels(m, np.array([m.xi / 2]), lo - 50.0, hi + 50.0, m.nominal)
    assert abs(float(m.j_of(*x[0])) - m.xi / 2) < 1e-12
    assert continuity.screen_capacities(m, x) is None


def test_rule_between_targets_is_the_rule_on_exact_capacities(monkeypatch) -> None:
    """The same row as highest capacity (within tie_rtol) then closest, computed from
    capacity_batch, for tie_rtol anywhere and at a row's exact relative gap (where
    the screen cannot decide and capacity_batch must run)."""
    rng = np.random.default_rng(14)
    calls = []
    batch = P4Model.capacity_batch

    def counted(self, X, scheme="discrete"):
        calls.append(len(X))
        return batch(self, X, scheme)

    for m, lo, hi in _slot_models(rng, 150):
        X = rng.uniform(lo, hi, (int(rng.integers(2, 6)), 2))
        exact = batch(m, X)
        point = m.nominal
        best = exact.max()
        gaps = (best - exact) / best
        for rtol in (1e-3, 0.0, 1e-2, float(gaps[np.argsort(gaps)[1]])):
            tie = np.flatnonzero(exact >= best - abs(best) * rtol)
            ref = int(tie[np.argmin(np.hypot(X[tie, 0] - point[0], X[tie, 1] - point[1]))])
            monkeypatch.setattr(P4Model, "capacity_batch", counted)
            pick, cap = continuity.pick_between(m, X, point, rtol)
            monkeypatch.setattr(P4Model, "capacity_batch", batch)
            assert pick == ref
            assert cap == pytest.approx(float(exact[ref]), rel=1e-10)
    assert calls  # the exact capacities were needed somewhere (a row on the threshold)


def test_lattice_solve_with_two_targets_takes_the_rule() -> None:
    """A slot of benchmarks/bench_p4.py with two optimal targets (mirror images about
    1.5 xi): the solution is one of the two level points, chosen by the rule."""
    sc = scenario.from_mapping({"schema": "uamopt.problem/1", "ris": {"resolution_xi": 1 / 3}})
    m = P4Model.from_positions(sc, (425.0, 100.0), (450.0, 200.0), 2.0, ris_vel=45.0,
                               ac_vel=60.0)
    r = backends.get("lattice", "p4").solve(m, {})
    t = np.array(r.extras["targets_J"])
    assert t.size == 2 and t.sum() == pytest.approx(3 * m.xi, abs=1e-12)
    lo, hi = m.feasible_box()
    X = continuity.closest_on_levels(m, t, lo, hi, m.nominal)
    cap = m.capacity_batch(X)
    tie = np.flatnonzero(cap >= cap.max() * (1 - 1e-3))
    ref = tie[np.argmin(np.hypot(*(X[tie] - m.nominal).T))]
    assert np.array_equal(r.x, X[ref])
    assert r.extras["J_target"] == t[ref]


def _solve_by_parts(m: P4Model, tie_rtol: float = 1e-3) -> tuple[np.ndarray, list[float]]:
    """The lattice solve's definition from the public pieces: the lattice values in the
    range or exact_minimisers; the corners at the range ends; one level by
    closest_on_one_level, several by closest_few; between targets pick_between."""
    lo, hi = m.feasible_box()
    j0, j1 = m.j_point(lo[0], hi[1]), m.j_point(hi[0], lo[1])
    k = range(math.ceil(j0 / m.xi - 1e-12), math.floor(j1 / m.xi + 1e-12) + 1)
    t = ([min(max(float(i) * m.xi, j0), j1) for i in k] if len(k)
         else lattice_.exact_minimisers(m, j0, j1)[0].tolist())
    X = np.empty((len(t), 2))
    inner = []
    for i, ti in enumerate(t):
        if ti >= j1:
            X[i] = hi[0], lo[1]
        elif ti <= j0:
            X[i] = lo[0], hi[1]
        else:
            inner.append(i)
    if len(inner) == 1:
        X[inner[0]] = continuity.closest_on_one_level(m, t[inner[0]], lo, hi, m.nominal, 50,
                                                      1e-7)
    elif inner:
        X[inner] = continuity.closest_few(m, np.array(t)[inner], lo, hi, m.nominal)
    pick = continuity.pick_between(m, X, m.nominal, tie_rtol)[0] if len(t) > 1 else 0
    return X[pick], t


def test_lattice_solve_equals_its_definition_from_the_parts() -> None:
    """Random slots (one target, several, corners, a fixed RIS, an interferer): the
    solve's float-list path returns the point of the rule built from the public pieces,
    bit for bit, and the targets it reports."""
    rng = np.random.default_rng(15)
    lat = backends.get("lattice", "p4")
    several = 0
    for interference in (False, True):
        for m, _lo, _hi in _slot_models(rng, 250, interference):
            r = lat.solve(m, {})
            x, t = _solve_by_parts(m)
            assert np.array_equal(r.x, x), (r.x, x)
            assert r.extras["targets_J"] == t
            several += len(t) > 1
    assert several >= 20
