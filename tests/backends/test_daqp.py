"""The condensed CPF QP and the daqp backend against OSQP on the full-space model."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from conftest import random_traffic

from uamopt import scenario
from uamopt.backends import get
from uamopt.errors import InputError
from uamopt.formulations import build, cpf_qp
from uamopt.formulations.cpf_condensed import CondensedCpf
from uamopt.result import Status

ROOT = Path(__file__).resolve().parents[2]
FILES = sorted((ROOT / "problems" / "cpf_qp").glob("*.toml"))
HIGH = {"eps_abs": 1e-9, "eps_rel": 1e-9, "max_iter": 200000}  # OSQP polished (default)


def _agree(model, a, ref):
    """The issue's bar: objective 1e-6 relative, first-step accelerations 1e-4 m/s^2."""
    assert a.status is Status.OPTIMAL and ref.status is Status.OPTIMAL
    assert abs(a.fun - ref.fun) <= 1e-6 * max(1.0, abs(ref.fun))
    np.testing.assert_allclose(model.first_accelerations(a.x), model.first_accelerations(ref.x),
                               atol=1e-4, rtol=0)


@pytest.mark.parametrize("path", FILES, ids=[p.stem for p in FILES])
def test_instances_agree_with_osqp(path):
    m1, m2 = build(scenario.load(path)), build(scenario.load(path))
    _agree(m1, get("daqp").solve(m1, {}), get("osqp").solve(m2, HIGH))


@pytest.mark.parametrize(("m", "gap"), [(1, (120.0, 250.0)), (7, (120.0, 250.0)),
                                        (40, (150.0, 300.0)), (40, (20.0, 100.0))],
                         ids=["one", "seven", "separated", "conflict"])
def test_random_batches_and_receding_steps(m, gap):
    scn = scenario.default()
    rng = np.random.default_rng(m + int(gap[0]))
    a, b = cpf_qp.CpfQp(scn, m), cpf_qp.CpfQp(scn, m)
    batch = random_traffic(rng, scn, m, gap_m=gap)
    slack = 0.0
    for _ in range(3):
        a.update(batch)
        b.update(batch)
        ra, rb = get("daqp").solve(a, {}), get("osqp").solve(b, HIGH)
        _agree(a, ra, rb)
        slack = max(slack, float(a.slacks(ra.x).max()))
        # the next step: everyone moves by dt with the applied accelerations
        acc = a.first_accelerations(ra.x)
        dt = scn.time.dt_s
        pos = batch.pos + dt * batch.vel + 0.5 * dt * dt * acc
        vel = np.clip(batch.vel + dt * acc, [0.0, -np.inf], [scn.dynamics.v_max_mps, np.inf])
        batch = cpf_qp.make_batch(pos, vel, batch.layer, goal=batch.goal,
                                  consensus_range_m=scn.cpf.consensus_range_m)
    if gap[1] <= 100.0:
        assert slack > 1.0  # really in conflict
    else:
        assert slack < 1e-6


def test_warm_working_sets_are_reused_and_certified():
    """A repeated solve takes every aircraft from its cached working set (no DAQP call),
    and the certified point equals DAQP's."""
    scn = scenario.default()
    rng = np.random.default_rng(5)
    model = cpf_qp.CpfQp(scn, 30)
    model.update(random_traffic(rng, scn, 30, gap_m=(60.0, 250.0)))
    cold = get("daqp").solve(model, {})
    warm = get("daqp").solve(model, {})
    assert cold.extras["n_daqp"] >= 1
    assert warm.extras["n_warm"] == 30 and warm.extras["n_daqp"] == 0
    np.testing.assert_allclose(warm.x, cold.x, atol=1e-8)
    off = get("daqp").solve(model, {"warm_start": False})
    assert off.extras["n_warm"] == 0 and abs(off.fun - cold.fun) <= 1e-9 * abs(cold.fun)


def test_condensation_reproduces_the_full_space_point():
    """Inputs of OSQP's full-space optimum, expanded by the condensed maps, give back the
    whole point; and the condensed objective of those inputs is the model's objective."""
    scn = scenario.default()
    rng = np.random.default_rng(11)
    model = cpf_qp.CpfQp(scn, 25)
    model.update(random_traffic(rng, scn, 25, gap_m=(60.0, 250.0)))
    ref = get("osqp").solve(model, HIGH)
    cond = CondensedCpf(model)
    groups = cond.refresh()
    assert 2 <= len(groups) <= 16  # leader / follower / consensus / goal patterns
    assert sum(g.members.size for g in groups) == 25
    X = ref.x.reshape(25, -1)
    inputs = {gi: X[g.members][:, g.pattern.inputs] for gi, g in enumerate(groups)}
    np.testing.assert_allclose(cond.expand(inputs), ref.x, atol=1e-7)
    for gi, g in enumerate(groups):
        u = inputs[gi]
        cu = u @ g.pattern.C.T
        assert np.all(cu <= g.up + 1e-6) and np.all(cu >= g.lo - 1e-6)
        assert g.pattern.nu == 4 * model.n  # accelerations (2) and slacks (2) per step


def test_bad_setting_and_family():
    model = build(scenario.load(FILES[0]))
    with pytest.raises(InputError, match="unknown daqp setting"):
        get("daqp").solve(model, {"eps_abs": 1e-3})
    with pytest.raises(InputError):
        get("daqp", "p4")


class _WithJerkCost(cpf_qp.CpfQp):
    """The full-space model plus a cost on the change of acceleration,
    ``w sum_k ||a_k - a_{k-1}||^2`` (k >= 1), written into ``P`` only: the condensed
    form must pick it up without being told."""

    W = 5.0

    def _build_block(self) -> None:
        super()._build_block()
        n, nv = self.n, len(cpf_qp.VARS)
        d = np.zeros((n - 1, n * nv))
        extra = np.zeros((n * nv, n * nv))
        for j in (cpf_qp.VARS.index("ax"), cpf_qp.VARS.index("ay")):
            d[:] = 0.0
            for k in range(1, n):
                d[k - 1, k * nv + j], d[k - 1, (k - 1) * nv + j] = 1.0, -1.0
            extra += 2.0 * self.W * d.T @ d
        import scipy.sparse as sp

        self._Pb = sp.csc_matrix(self._Pb + sp.csc_matrix(extra))


def test_a_cost_added_to_the_full_space_model_reaches_the_condensed_qp():
    scn = scenario.default()
    rng = np.random.default_rng(2)
    a, b = _WithJerkCost(scn, 12), _WithJerkCost(scn, 12)
    batch = random_traffic(rng, scn, 12, gap_m=(60.0, 250.0))
    a.update(batch)
    b.update(batch)
    ra = get("daqp").solve(a, {})
    _agree(a, ra, get("osqp").solve(b, HIGH))
    plain = cpf_qp.CpfQp(scn, 12)
    plain.update(batch)
    rp = get("daqp").solve(plain, {})
    # the cost changed the answer (it is not ignored)
    assert np.abs(a.first_accelerations(ra.x) - plain.first_accelerations(rp.x)).max() > 1e-3


def test_time_references_and_previous_acceleration_reach_the_condensed_qp():
    """Goal references in time, per-step speed targets and the previous acceleration
    (the comfort cost's a_{-1}) enter through q, l, u only: daqp still agrees with OSQP."""
    import dataclasses

    scn = scenario.default()
    assert scn.cpf.qp_w_daccel > 0  # the comfort cost couples consecutive steps in P
    rng = np.random.default_rng(8)
    m, n = 15, scn.cpf.horizon_steps
    batch = random_traffic(rng, scn, m, gap_m=(60.0, 250.0))
    kt = scn.time.dt_s * np.arange(1, n + 1)
    ref = batch.pos[:, :1] + (batch.vel[:, :1] + rng.uniform(-3, 3, (m, 1))) * kt
    batch = dataclasses.replace(
        batch, goal_x_ref=ref, speed_ref=np.full((m, n), 50.0),
        accel_prev=rng.uniform(-1.0, 1.0, (m, 2)))
    a, b = cpf_qp.CpfQp(scn, m), cpf_qp.CpfQp(scn, m)
    a.update(batch)
    b.update(batch)
    _agree(a, get("daqp").solve(a, {}), get("osqp").solve(b, HIGH))


# ------------------------------------------------------------ the QP over the inputs
def _inputs_model(scn, batch, **kw):
    from uamopt.formulations.cpf_condensed import CpfInputQp

    md = CpfInputQp(scn, batch.m, **kw)
    md.update(batch)
    return md


def _models(scn, batch, md):
    """The full-space model and the inputs model (``md`` updated in place when given) of one step."""
    full = cpf_qp.CpfQp(scn, batch.m)
    full.update(batch)
    if md is None:
        md = _inputs_model(scn, batch)
    else:
        md.update(batch)
    return full, md


def _agree_inputs(md, r, full, ref):
    """As :func:`_agree`, between the inputs model's answer and OSQP's on the full space."""
    assert r.status is Status.OPTIMAL and ref.status is Status.OPTIMAL
    assert r.max_violation <= 1e-6
    assert abs(r.fun - ref.fun) <= 1e-6 * max(1.0, abs(ref.fun))
    np.testing.assert_allclose(md.first_accelerations(r.x), full.first_accelerations(ref.x),
                               atol=1e-4, rtol=0)


@pytest.mark.parametrize("path", FILES, ids=[p.stem for p in FILES])
def test_inputs_model_agrees_with_osqp_on_the_instances(path):
    full = build(scenario.load(path))
    md = _inputs_model(scenario.load(path), full.batch, horizon_steps=full.n)
    _agree_inputs(md, get("daqp").solve(md, {}), full, get("osqp").solve(full, HIGH))


@pytest.mark.parametrize(("m", "gap"), [(1, (120.0, 250.0)), (40, (150.0, 300.0)),
                                        (40, (20.0, 100.0))],
                         ids=["one", "separated", "conflict"])
def test_inputs_model_receding_steps_with_references(m, gap):
    """The policy's model (step parameters, affine maps, cached working sets) against
    OSQP polished on the full space, over receding steps, with time references, per-step
    speed targets and the previous acceleration, in and out of conflict."""
    import dataclasses

    scn = scenario.default()
    rng = np.random.default_rng(m + int(gap[0]) + 1)
    n, dt = scn.cpf.horizon_steps, scn.time.dt_s
    batch = random_traffic(rng, scn, m, gap_m=gap)
    md = None
    slack, counts = 0.0, []
    for _ in range(3):
        kt = dt * np.arange(1, n + 1)
        batch = dataclasses.replace(
            batch, goal_x_ref=batch.pos[:, :1] + (batch.vel[:, :1] + 2.0) * kt,
            speed_ref=np.where(rng.uniform(size=(m, n)) < 0.5, 50.0, np.nan),
            accel_prev=rng.uniform(-1.0, 1.0, (m, 2)))
        full, md = _models(scn, batch, md)
        r = get("daqp").solve(md, {})
        _agree_inputs(md, r, full, get("osqp").solve(full, HIGH))
        counts.append((r.extras["n_warm"], r.extras["n_daqp"]))
        slack = max(slack, float(md.slacks(r.x).max()))
        acc = md.first_accelerations(r.x)
        pos = batch.pos + dt * batch.vel + 0.5 * dt * dt * acc
        vel = np.clip(batch.vel + dt * acc, [0.0, -np.inf], [scn.dynamics.v_max_mps, np.inf])
        batch = cpf_qp.make_batch(pos, vel, batch.layer, goal=batch.goal,
                                  consensus_range_m=scn.cpf.consensus_range_m)
    assert counts[0][1] >= 1  # the first step needed DAQP (cold working sets)
    if gap[1] <= 100.0:
        assert slack > 1.0
    else:
        assert slack < 1e-6


def _with_patterns(batch, code):
    """``batch`` with presence pattern ``code[i]`` (bit 0 leader, 1 follower,
    2 consensus neighbours, 3 goal; ``cpf_qp.FLAGS``) for aircraft ``i``."""
    import dataclasses

    nan = np.nan
    return dataclasses.replace(
        batch,
        front_x=np.where(code & 1, batch.pos[:, 0] + 150.0, nan),
        front_vx=np.where(code & 1, 55.0, nan),
        rear_x=np.where(code & 2, batch.pos[:, 0] - 130.0, nan),
        rear_vx=np.where(code & 2, 60.0, nan),
        consensus_v=np.where((code & 4)[:, None] > 0, [[58.0, 0.3]], nan),
        goal=np.where((code & 8)[:, None] > 0, batch.goal, nan))


def test_parametric_maps_equal_the_condensed_full_space_data():
    """f, lo, up from the step parameters through the per-pattern maps equal those
    condensed from the full-space q, l, u, on traffic with all 16 presence patterns; and
    the inputs model's evaluate equals the full model's on the expanded point."""
    import dataclasses

    scn = scenario.default()
    rng = np.random.default_rng(21)
    m, n = 96, scn.cpf.horizon_steps
    batch = random_traffic(rng, scn, m, gap_m=(40.0, 250.0))
    batch = dataclasses.replace(
        _with_patterns(batch, np.arange(m) % 16),
        goal_x_ref=batch.pos[:, :1] + 57.0 * scn.time.dt_s * np.arange(1, n + 1),
        accel_prev=rng.uniform(-1, 1, (m, 2)))
    full = cpf_qp.CpfQp(scn, m)
    full.update(batch)
    generic = {tuple(g.members): g for g in CondensedCpf(full).refresh()}
    md = _inputs_model(scn, batch)
    groups = md.cond.refresh_params()
    assert len(groups) == 16 and len(generic) == 16
    for g in groups:
        h = generic[tuple(g.members)]
        for k in ("f", "lo", "up"):
            a, b = getattr(g, k), getattr(h, k)
            assert np.array_equal(np.isfinite(a), np.isfinite(b))
            fin = np.isfinite(b)
            np.testing.assert_allclose(a[fin], b[fin], rtol=0, atol=1e-9 * max(1.0, np.abs(b[fin]).max()))
    r = get("daqp").solve(md, {})
    ref = get("daqp").solve(full, {})
    assert r.status is Status.OPTIMAL
    u = r.x.reshape(m, -1)
    # the full model's point with these inputs: expand through the condensed maps
    cond = CondensedCpf(full)
    gs = cond.refresh()
    x_full = cond.expand({gi: u[g.members] for gi, g in enumerate(gs)})
    fun, viol = full.evaluate(x_full)
    assert md.evaluate(r.x)[0] == pytest.approx(fun, rel=1e-12)
    assert viol <= 1e-6 and r.max_violation <= 1e-6
    assert abs(r.fun - ref.fun) <= 1e-9 * abs(ref.fun)


class _WithPositionCost(cpf_qp.CpfQp):
    """A cost on the absolute position along x: the deviation-coordinate QP then depends
    on where the aircraft is, which the relative parameters of the condensed maps cannot
    represent."""

    def _build_block(self) -> None:
        super()._build_block()
        import scipy.sparse as sp

        w = np.zeros(self.nvb)
        w[cpf_qp.VARS.index("x")::len(cpf_qp.VARS)] = 1e-3
        self._Pb = sp.csc_matrix(self._Pb + sp.diags(w))


def test_parametric_maps_refuse_a_qp_that_depends_on_absolute_positions():
    from uamopt.formulations.cpf_condensed import CondensedCpf as Cond

    scn = scenario.default()
    rng = np.random.default_rng(4)
    model = _WithPositionCost(scn, 5)
    model.set_step(random_traffic(rng, scn, 5))
    with pytest.raises(ValueError, match="absolute x positions"):
        Cond(model).refresh_params()


def test_inputs_model_follows_pattern_changes_between_steps():
    """Aircraft whose leader, follower, neighbours or goal appear or vanish between steps
    change pattern: their cached working set is looked up again for the new pattern, and
    the answer still agrees with OSQP."""

    scn = scenario.default()
    rng = np.random.default_rng(31)
    m = 48
    base = random_traffic(rng, scn, m, gap_m=(60.0, 250.0))
    md = None
    for shift in (0, 5, 11):
        batch = _with_patterns(base, (np.arange(m) + shift) % 16)
        full, md = _models(scn, batch, md)
        _agree_inputs(md, get("daqp").solve(md, {}), full, get("osqp").solve(full, HIGH))
