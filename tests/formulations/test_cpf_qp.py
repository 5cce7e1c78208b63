"""CPF-QP: OSQP (matrix model) against CVXPY/Clarabel (separately written model).

Agreement is checked on the objective (the model's own ``evaluate``), the predicted
states and the acceleration applied now. Late-horizon accelerations are only weakly
determined (cost curvature ~ w dt^2), so an interior-point solution may differ there by
~1e-3 m/s^2; see docs/cpf-qp.md. With the default (weak) attractive weight the QP is
also flat along the speed profile: at the `paper` instance both solvers agree on the
objective to 2e-11 relative while v_x differs by 3.5e-4 m/s (a cost difference of
~1e-7, inside Clarabel's gap). So the objective is checked to 1e-4 relative and the
states to STATE_TOL, the accuracy at which the optimum's states are determined.
"""

from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np
import pytest
import scipy.sparse as sp
from conftest import random_traffic

from uamopt import scenario
from uamopt.backends import get
from uamopt.errors import InputError
from uamopt.formulations import build, cpf_qp
from uamopt.physics.safety import horizontal_safe_distance
from uamopt.result import Status

ROOT = Path(__file__).resolve().parents[2]
FILES = sorted((ROOT / "problems" / "cpf_qp").glob("*.toml"))
OSQP_HIGH = {"eps_abs": 1e-9, "eps_rel": 1e-9, "max_iter": 200000}
CLARABEL = {"solver": "CLARABEL", "tol_gap_abs": 1e-9, "tol_gap_rel": 1e-9, "tol_feas": 1e-9}
STATES = ("x", "h", "vx", "vy")
STATE_TOL = 1e-3  # [m, m/s]


def _solve_both(model):
    r1 = get("osqp").solve(model, OSQP_HIGH)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        r2 = get("cvxpy").solve(model, CLARABEL)
    return r1, r2


def _agree(model, r1, r2, tol=1e-4):
    assert r1.status is Status.OPTIMAL, r1.message
    assert r2.success, r2.message
    assert r1.max_violation <= 1e-6 and r2.max_violation <= 1e-6
    assert abs(r1.fun - r2.fun) <= tol * max(1.0, abs(r1.fun))
    u1, u2 = model.unpack(r1.x), model.unpack(r2.x)
    for k in STATES:
        np.testing.assert_allclose(u1[k], u2[k], atol=STATE_TOL, rtol=0, err_msg=k)
    # applied acceleration: relative to a_max (it is the weakly determined part)
    np.testing.assert_allclose(model.first_accelerations(r1.x),
                               model.first_accelerations(r2.x),
                               atol=STATE_TOL * model.par.a_max, rtol=0)
    # the QP's own objective equals the field-by-field evaluation at the solution
    assert model.qp_objective(r1.x) == pytest.approx(r1.fun, rel=1e-9, abs=1e-7)


@pytest.mark.parametrize("path", FILES, ids=[p.stem for p in FILES])
def test_instances_osqp_equals_clarabel(path):
    model = build(scenario.load(path))
    r1, r2 = _solve_both(model)
    _agree(model, r1, r2)


def _random_batch(rng, scn, m, gap=(120.0, 250.0)):
    """Random traffic in layers 1, 2; same-layer gaps drawn from ``gap`` [m]."""
    return random_traffic(rng, scn, m, gap_m=gap)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_random_batches_agree(seed):
    rng = np.random.default_rng(seed)
    scn = scenario.default()
    m = 12
    model = cpf_qp.CpfQp(scn, m)
    model.update(_random_batch(rng, scn, m))
    r1, r2 = _solve_both(model)
    _agree(model, r1, r2)


@pytest.mark.parametrize("seed", [0, 1])
def test_random_conflict_batches_agree(seed):
    """Crowded traffic (gaps 20-100 m, below d_safe): the exact-penalty objective is
    ~1e5-1e6, so an interior-point solver's relative gap leaves ~1e-3 m in the states;
    compare the objective relatively (1e-6) and OSQP's polished point is not worse."""
    rng = np.random.default_rng(100 + seed)
    scn = scenario.default()
    model = cpf_qp.CpfQp(scn, 12)
    model.update(_random_batch(rng, scn, 12, gap=(20.0, 100.0)))
    r1, r2 = _solve_both(model)
    assert r1.status is Status.OPTIMAL and r2.success
    assert model.slacks(r1.x).max() > 1.0
    assert r1.fun <= r2.fun + 1e-6 * abs(r2.fun)  # OSQP (polished) is not worse
    assert r2.fun == pytest.approx(r1.fun, rel=1e-6)
    assert r1.max_violation <= 1e-6 and r2.max_violation <= 1e-6


def test_slack_zero_when_separated_positive_in_conflict():
    sep = build(scenario.load(ROOT / "problems/cpf_qp/paper.toml"))
    r = get("osqp").solve(sep, OSQP_HIGH)
    assert r.success and sep.slacks(r.x).max() < 1e-6
    con = build(scenario.load(ROOT / "problems/cpf_qp/conflict.toml"))
    r1, r2 = _solve_both(con)
    assert r1.success and r2.success
    assert con.slacks(r1.x).max() > 1.0  # 40 m gaps against d_safe = 72 m
    assert con.slacks(r2.x).max() == pytest.approx(con.slacks(r1.x).max(), abs=1e-4)


def test_first_aircraft_brakes_when_too_close():
    """Independent sense check: a follower 60 m behind (d_safe = 72 m) must brake."""
    scn = scenario.default()
    model = cpf_qp.CpfQp(scn, 2)
    model.update(cpf_qp.make_batch([[0.0, 100.0], [60.0, 100.0]],
                                   [[45.0, 0.0], [45.0, 0.0]], [1, 1]))
    r = get("osqp").solve(model, OSQP_HIGH)
    a = model.first_accelerations(r.x)
    assert a[0, 0] < -1.0 and a[1, 0] > 0.0  # follower brakes, leader speeds up
    assert horizontal_safe_distance(45.0, 4.0, 3.5, 0.3, 0.5) == pytest.approx(72.2, abs=0.1)


def test_update_changes_only_vectors_and_warm_starts():
    rng = np.random.default_rng(7)
    scn = scenario.default()
    model = cpf_qp.CpfQp(scn, 8)
    model.update(_random_batch(rng, scn, 8))
    P0, q0, A0, l0, u0 = (a.copy() for a in model.qp())
    r0 = get("osqp").solve(model, OSQP_HIGH)
    solver = next(iter(model.solver_cache.values()))
    model.update(_random_batch(rng, scn, 8))
    P1, q1, A1, l1, u1 = model.qp()
    for a, b in ((P0, P1), (A0, A1)):
        assert (a.indptr == b.indptr).all() and (a.indices == b.indices).all()
        assert (a.data == b.data).all()
    assert not np.array_equal(l0, l1)
    r1 = get("osqp").solve(model, OSQP_HIGH)
    assert next(iter(model.solver_cache.values())) is solver  # setup once
    assert r1.extras["setup_time_s"] == 0.0 and r0.success and r1.success


def test_block_diagonal_and_batch_equals_single():
    """A batch of M solves exactly like M one-aircraft problems (no coupling)."""
    rng = np.random.default_rng(3)
    scn = scenario.default()
    batch = _random_batch(rng, scn, 5)
    model = cpf_qp.CpfQp(scn, 5)
    model.update(batch)
    assert sp.isspmatrix_csc(model.qp()[0]) and sp.isspmatrix_csc(model.qp()[2])
    ra = get("osqp").solve(model, OSQP_HIGH)
    acc = model.first_accelerations(ra.x)
    for i in range(5):
        one = cpf_qp.CpfQp(scn, 1)
        one.update(cpf_qp.CpfBatch(*(None if getattr(batch, f) is None else
                                     getattr(batch, f)[i:i + 1] for f in
                                     batch.__dataclass_fields__)))
        r = get("osqp").solve(one, OSQP_HIGH)
        np.testing.assert_allclose(one.first_accelerations(r.x)[0], acc[i], atol=1e-5)


def test_make_batch_neighbours_and_consensus():
    pos = np.array([[0.0, 100.0], [100.0, 100.0], [250.0, 100.0], [50.0, 200.0],
                    [900.0, 100.0]])
    vel = np.array([[40.0, 0.0], [44.0, 0.0], [48.0, 1.0], [60.0, 0.0], [45.0, 0.0]])
    b = cpf_qp.make_batch(pos, vel, [1, 1, 1, 2, 1], consensus_range_m=200.0)
    np.testing.assert_array_equal(b.front_x, [100.0, 250.0, 900.0, np.nan, np.nan])
    np.testing.assert_array_equal(b.rear_x, [np.nan, 0.0, 100.0, np.nan, 250.0])
    # aircraft 1 sees 0 and 2 (within 200 m), aircraft 0 sees 1 only, 3 and 4 nobody
    np.testing.assert_allclose(b.consensus_v[1], [44.0, 0.5])
    np.testing.assert_allclose(b.consensus_v[0], [44.0, 0.0])
    assert np.isnan(b.consensus_v[3]).all() and np.isnan(b.consensus_v[4]).all()


def test_models_from_problem_files_load():
    for path in FILES:
        model = build(scenario.load(path))
        assert model.family == "cpf_qp" and model.nx == model.m * model.n * len(cpf_qp.VARS)


def _scn(problem):
    return scenario.from_mapping({"schema": "uamopt.problem/1", "family": "cpf_qp",
                                  "problem": problem})


@pytest.mark.parametrize("problem, field", [
    ({"colour": 1}, "problem.colour"),
    ({"horizon_steps": 0}, "problem.horizon_steps"),
    ({"horizon_steps": 2.5}, "problem.horizon_steps"),
    ({"horizon_steps": "ten"}, "problem.horizon_steps"),
    ({"goal_offset_m": [1.0, 2.0]}, "problem.goal_offset_m"),
])
def test_bad_problem_table(problem, field):
    with pytest.raises(InputError) as exc:
        build(_scn(problem))
    assert exc.value.field == field


def test_unknown_cvxpy_solver_is_input_error():
    model = build(_scn({}))
    with pytest.raises(InputError):
        get("cvxpy").solve(model, {"solver": "NOPE"})


def test_osqp_status_map():
    from uamopt.backends.osqp_ import map_status

    assert map_status(1) is Status.OPTIMAL
    assert map_status(2) is Status.FEASIBLE
    assert map_status(3) is Status.INFEASIBLE
    assert map_status(5) is Status.UNBOUNDED
    assert map_status(7) is Status.ITERATION_LIMIT
    assert map_status(8) is Status.TIME_LIMIT
    assert map_status(11) is Status.ERROR


def test_iteration_limit_is_reported():
    model = build(scenario.load(ROOT / "problems/cpf_qp/conflict.toml"))
    r = get("osqp").solve(model, {"max_iter": 3, "polishing": False, "eps_abs": 1e-12,
                                  "eps_rel": 1e-12})
    assert r.status in (Status.ITERATION_LIMIT, Status.ERROR, Status.INFEASIBLE)
    assert r.extras["osqp_status"]
