"""P4: the lattice solver certifies the optimum; PSO and IPOPT never beat it."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from scipy.optimize import minimize

from uamopt import backends, formulations, scenario
from uamopt.errors import InputError
from uamopt.formulations.p4 import P4Model
from uamopt.physics import channel as ch
from uamopt.result import Status

ROOT = Path(__file__).resolve().parents[2]
P4_FILES = sorted((ROOT / "problems" / "p4").glob("*.toml"))
# the paper's C1 ball over one slot (35 m): a lattice point is always reachable there
PAPER_FILES = [p for p in P4_FILES if not p.stem.startswith("dynamics-")]
DYNAMICS_FILES = [p for p in P4_FILES if p.stem.startswith("dynamics-")]
PAPER = scenario.paper_literal_loop(scenario.default())


def _model(path: Path) -> P4Model:
    return formulations.build(scenario.load(path), source=str(path))


def _solve(name: str, model, **settings):
    return backends.get(name, "p4").solve(model, settings)


@pytest.mark.parametrize("path", DYNAMICS_FILES, ids=lambda p: p.stem)
def test_lattice_on_the_reachable_set_nobody_beats_it(path: Path) -> None:
    m = _model(path)
    lat = _solve("lattice", m)
    assert lat.status is Status.OPTIMAL and lat.max_violation == 0.0
    for name in ("pso", "ipopt"):
        r = _solve(name, m)
        assert r.fun >= lat.fun - 1e-15, name
    assert np.all(lat.x >= m.full_lower) and np.all(lat.x <= m.full_upper)


@pytest.mark.parametrize("path", PAPER_FILES, ids=lambda p: p.stem)
def test_lattice_reaches_zero_and_nobody_beats_it(path: Path) -> None:
    m = _model(path)
    lat = _solve("lattice", m)
    assert lat.status is Status.OPTIMAL
    assert lat.fun <= 1e-12 and lat.max_violation == 0.0
    assert m.evaluate(lat.x) == (lat.fun, lat.max_violation)
    for name in ("pso", "ipopt"):
        r = _solve(name, m)
        assert r.fun >= lat.fun - 1e-15, name
    # at a lattice point the rounded phases are the continuous optimum
    rep = m.report(lat.x)
    assert rep["capacity_mbps"] == pytest.approx(rep["capacity_continuous_mbps"], rel=1e-9)
    assert abs(rep["J_over_xi"] - round(rep["J_over_xi"])) < 1e-9


def test_j_matches_the_channel_phase_step() -> None:
    sc = scenario.default()
    m = P4Model(sc, (400.0, 100.0), (450.0, 200.0))
    X = np.column_stack([np.linspace(400, 435, 7), np.linspace(450, 485, 7)])
    ris = np.column_stack([X[:, 0], np.full(7, 100.0)])
    ac = np.column_stack([X[:, 1], np.full(7, 200.0)])
    _, psi = ch._progression(m.bs, ris, ac, m.params)
    np.testing.assert_allclose(m.j_of(X[:, 0], X[:, 1]), psi / np.pi, rtol=0, atol=1e-14)
    # the objective is the per-element mean over L elements (rows repeat)
    j = 0.37
    u = (np.arange(sc.ris.n_elements) % m.n_columns).astype(float)
    n = np.round(u * j / m.xi)
    assert m.objective_of_j(j) == pytest.approx(np.mean((n * m.xi - u * j) ** 2), rel=1e-12)


def _brute(m: P4Model, n: int = 401) -> float:
    """Fine grid over the feasible box, then Nelder-Mead from the best grid points."""
    lo, hi = m.feasible_box()
    g = [np.linspace(lo[i], hi[i], n if hi[i] > lo[i] else 1) for i in range(2)]
    X = np.stack(np.meshgrid(*g, indexing="ij"), axis=-1).reshape(-1, 2)
    f = m.objective_batch(X)
    best = float(f.min())
    free = hi > lo

    def obj(z: np.ndarray) -> float:
        x = lo.copy()
        x[free] = np.clip(z, lo[free], hi[free])
        return float(m.objective_batch(x)[0])

    for i in np.argsort(f)[:8]:
        r = minimize(obj, X[i][free], method="Nelder-Mead",
                     options={"xatol": 1e-12, "fatol": 1e-22, "maxiter": 4000})
        best = min(best, r.fun)
    return best


SMALL = [  # (mounting, xi, ris_x, ac_x, horizon_s): reach 70 m/s * horizon
    ("airborne", 1 / 3, 400.0, 480.0, 0.05),
    ("airborne", 1 / 3, 400.0, 455.0, 0.02),  # no lattice point within reach
    ("airborne", 1 / 12, 300.0, 700.0, 0.05),
    ("airborne", 0.5, 400.0, 650.0, 0.1),  # no lattice point within reach
    ("stationary", 1 / 6, None, 540.0, 0.05),
    ("stationary", 1 / 12, None, 540.0, 0.2),  # no lattice point within reach
]


@pytest.mark.parametrize("mount,xi,xr,xa,hz", SMALL)
def test_lattice_equals_brute_force_on_small_boxes(mount, xi, xr, xa, hz) -> None:
    ris = {"resolution_xi": xi}
    if mount == "stationary":
        ris.update(mounting="stationary", stationary_position_m=(400.0, 100.0))
    sc = scenario.from_mapping({"schema": "uamopt.problem/1", "ris": ris})
    m = P4Model(sc, (xr or 0.0, 100.0), (xa, 200.0), hz)
    lat = _solve("lattice", m)
    brute = _brute(m)
    assert lat.status is Status.OPTIMAL and lat.max_violation == 0.0
    assert lat.fun <= brute + 1e-12
    assert lat.fun == pytest.approx(brute, rel=1e-6, abs=1e-12)
    assert _solve("pso", m).fun >= lat.fun - 1e-15


def test_boundary_case_is_reported_as_such() -> None:
    sc = scenario.from_mapping({"schema": "uamopt.problem/1", "ris": {"resolution_xi": 0.5}})
    m = P4Model(sc, (400.0, 100.0), (650.0, 200.0), 0.1)
    lat = _solve("lattice", m)
    assert lat.fun > 1e-6
    assert "no lattice point" in lat.extras["certificate"]


def test_infeasible_forward_flight_gives_statuses_not_crashes() -> None:
    sc = PAPER
    m = P4Model(sc, (400.0, 100.0), (450.0, 200.0), x_max_m=420.0)  # aircraft past the end
    lat = _solve("lattice", m)
    assert lat.status is Status.INFEASIBLE and not lat.success
    ip = _solve("ipopt", m)
    assert not ip.success and ip.status in (Status.INFEASIBLE, Status.NUMERICAL_ERROR,
                                             Status.ERROR)
    ps = _solve("pso", m)
    assert ps.status is Status.ITERATION_LIMIT and ps.max_violation > 0
    # RIS carrier 50 m below its layer: reach 35 m cannot climb there, no forward move;
    # here IPOPT itself must detect it (the bounds are consistent)
    m2 = P4Model(sc, (400.0, 50.0), (450.0, 200.0))
    assert _solve("ipopt", m2).status is Status.INFEASIBLE
    assert _solve("lattice", m2).status is Status.INFEASIBLE


def test_ipopt_iteration_limit_is_reported() -> None:
    m = _model(ROOT / "problems" / "p4" / "airborne-pi3.toml")
    r = _solve("ipopt", m, max_iter=1, x0=np.array([401.0, 481.0]))
    assert r.status is Status.ITERATION_LIMIT and r.nit == 1


def test_stationary_ris_does_not_move_and_reach_is_exact() -> None:
    sc = scenario.load(ROOT / "problems" / "p4" / "stationary-pi3.toml")
    m = formulations.build(sc)
    assert m.lower[0] == m.upper[0] == 400.0
    assert _solve("lattice", m).x[0] == 400.0
    # C1 with a height offset: horizontal reach sqrt(R^2 - dh^2)
    m2 = P4Model(PAPER, (400.0, 90.0), (450.0, 200.0))
    r = 70.0 * 0.5
    assert m2.upper[0] - m2.x_now[0] == pytest.approx(np.sqrt(r**2 - 10.0**2))


@pytest.mark.parametrize("problem,field", [
    ({"colour": 1}, "problem.colour"),
    ({"ac_x_m": "far"}, "problem.ac_x_m"),
    ({"ac_layer": 7}, "problem.ac_layer"),
])
def test_bad_problem_table(problem, field) -> None:
    sc = scenario.from_mapping({"schema": "uamopt.problem/1", "family": "p4",
                                "problem": problem})
    with pytest.raises(InputError) as exc:
        formulations.build(sc, source="x.toml")
    assert exc.value.field == field and str(exc.value).startswith("x.toml: " + field)


def test_one_point_paths_equal_the_batch_paths_bit_for_bit() -> None:
    """evaluate, j_point and xa_on_level on one float point (the lattice's hot path) are
    the batch computations' values on that point exactly, inside and outside the box."""
    rng = np.random.default_rng(3)
    for spacing in (None, 0.7):
        ris = {} if spacing is None else {"spacing_m": spacing * 299_792_458.0 / 28e9}
        sc = scenario.from_mapping({"schema": "uamopt.problem/1", "ris": ris})
        for _ in range(40):
            xr = rng.uniform(-300, 3000)
            m = P4Model(sc, (xr, 100.0), (xr + rng.uniform(-300, 300), 200.0), 2.0,
                        x_max_m=None if rng.random() < 0.5 else xr + 400)
            lo, hi = m.feasible_box()
            X = rng.uniform(lo - 2.0, hi + 2.0, (25, 2))
            X[0] = lo
            for x in X:
                f, v = m.evaluate_batch(x[None, :])  # one row (a batch's layout differs)
                assert repr(m.evaluate(x)) == repr((float(f[0]), float(v[0])))
                assert m.j_point(float(x[0]), float(x[1])) == m.j_of(x[0], x[1])
            for t in rng.uniform(-2.5, 2.5, 10):
                arr = m.xa_on_level(X[:, 0], t)
                one = np.array([m.xa_on_level(float(r), t) for r in X[:, 0]])
                assert np.array_equal(arr, one, equal_nan=True)


def test_scalar_hypot_is_numpys_hypot_bit_for_bit() -> None:
    """The scalar hypot of the model's float paths (the C library's through ctypes,
    where it matches) returns np.hypot's values, also on pairs where CPython's own
    math.hypot differs in the last bit (which would change the lattice's points)."""
    from uamopt.libm import scalar_hypot

    rng = np.random.default_rng(5)
    x = rng.uniform(-3000.0, 3000.0, 20000) * 10.0 ** rng.uniform(-4, 0, 20000)
    y = rng.choice([100.0, -100.0, 50.0, 1.0]) * rng.uniform(0.5, 2.0, 20000)
    ref = np.hypot(x, y)
    got = np.array([scalar_hypot(a, b) for a, b in zip(x.tolist(), y.tolist())])
    assert np.array_equal(got, ref)
    assert type(scalar_hypot(3.0, 4.0)) is float and scalar_hypot(3.0, 4.0) == 5.0
    cpython = np.array([math.hypot(a, b) for a, b in zip(x.tolist(), y.tolist())])
    assert np.any(cpython != ref)  # the sample holds pairs where the choice matters
