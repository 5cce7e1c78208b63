"""Independent checks of uamopt.physics.kinematics."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.optimize import brentq

from uamopt.physics.kinematics import (
    clip_norm,
    double_integrator_step,
    layer_switch_plan,
    layer_switch_profile,
    layer_switch_schedule,
    paper_layer_switch_accelerations,
    paper_vertical_acceleration,
    schedule_accel,
)

CASES = [  # (v_from, v_to, H signed, a_max)
    (30.0, 45.0, 100.0, 3.0),  # low -> high, faster
    (60.0, 30.0, -100.0, 3.0),  # switching down to a slower layer
    (45.0, 45.0, 100.0, 2.0),  # no speed change
    (30.0, 60.0, 100.0, 1.5),
    (45.0, 30.0, 50.0, 5.0),  # up but slower
    (0.0, 40.0, -200.0, 9.81),
]


# ---------------------------------------------------------------- double integrator
def test_double_integrator_vs_analytic() -> None:
    rng = np.random.default_rng(0)
    p0, v0, a = rng.normal(size=(3, 7, 2))
    dt, n = 0.1, 37
    p, v = p0, v0
    for _ in range(n):
        p, v = double_integrator_step(p, v, a, dt)
    t = n * dt
    np.testing.assert_allclose(p, p0 + v0 * t + 0.5 * a * t * t, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(v, v0 + a * t, rtol=1e-12, atol=1e-12)
    with pytest.raises(ValueError):
        double_integrator_step(p0, v0, a, 0.0)


def test_clip_norm() -> None:
    v = np.array([[3.0, 4.0], [0.3, 0.4], [0.0, 0.0]])
    out = clip_norm(v, 1.0)
    np.testing.assert_allclose(out, [[0.6, 0.8], [0.3, 0.4], [0.0, 0.0]])
    out = clip_norm(v, np.array([10.0, 0.25, 1.0]))
    np.testing.assert_allclose(out, [[3.0, 4.0], [0.15, 0.2], [0.0, 0.0]])
    with pytest.raises(ValueError):
        clip_norm(v, -1.0)


# ---------------------------------------------------------------- closed form vs numeric
def _ipopt_min_time(dv: float, H: float, a_max: float) -> float:
    import casadi as ca

    opti = ca.Opti()
    ax, ay, t = opti.variable(), opti.variable(), opti.variable()
    opti.minimize(t)
    opti.subject_to(ax * t == dv)
    opti.subject_to(0.25 * ay * t**2 == H)
    opti.subject_to(ax**2 + ay**2 <= a_max**2)
    opti.subject_to(t >= 1e-3)
    t0 = 4.0 * np.sqrt(H / a_max) + abs(dv) / a_max  # feasible-ish, not the optimum
    opti.set_initial(t, t0)
    opti.set_initial(ax, dv / t0)
    opti.set_initial(ay, 4 * H / t0**2)
    opti.solver("ipopt", {"print_time": False}, {"print_level": 0, "tol": 1e-12, "sb": "yes"})
    sol = opti.solve()
    return float(sol.value(t))


@pytest.mark.parametrize("v1,v2,H,amax", CASES)
def test_closed_form_equals_numeric_min_time(v1: float, v2: float, H: float, amax: float) -> None:
    prof = layer_switch_profile(v1, v2, H, amax)
    dv, habs = v2 - v1, abs(H)
    # (a) IPOPT on the full NLP
    t_num = _ipopt_min_time(dv, habs, amax)
    assert float(prof.t_ls) == pytest.approx(t_num, rel=1e-6)
    # (b) 1-D root: feasibility (dv/t)^2 + (4H/t^2)^2 <= a_max^2, decreasing in t
    t_root = brentq(lambda t: (dv / t) ** 2 + (4 * habs / t**2) ** 2 - amax**2, 1e-6, 1e6, xtol=1e-14)
    assert float(prof.t_ls) == pytest.approx(t_root, rel=1e-10)
    # constraints of the kinetic system hold at the closed form
    assert float(prof.a_x * prof.t_ls) == pytest.approx(dv, abs=1e-12)
    assert float(0.25 * abs(prof.a_y) * prof.t_ls**2) == pytest.approx(habs, rel=1e-12)
    assert float(np.hypot(prof.a_x, prof.a_y)) == pytest.approx(amax, rel=1e-12)
    # signs
    assert np.sign(prof.a_x) == np.sign(dv)
    assert np.sign(prof.a_y) == np.sign(H)
    # paper's printed formula (H > 0) gives the same magnitudes
    pax, pay = paper_layer_switch_accelerations(v1, v2, habs, amax)
    assert float(pay) == pytest.approx(abs(float(prof.a_y)), rel=1e-9)
    assert float(pax) == pytest.approx(float(prof.a_x), rel=1e-9, abs=1e-15)


def test_profile_vectorised_and_validation() -> None:
    v1, v2, H, _ = (np.array(c) for c in zip(*CASES[:2], strict=True))
    prof = layer_switch_profile(v1, v2, H, 3.0)
    assert prof.t_ls.shape == (2,)
    for k in range(2):
        single = layer_switch_profile(v1[k], v2[k], H[k], 3.0)
        assert float(single.t_ls) == pytest.approx(prof.t_ls[k], rel=1e-15)
    with pytest.raises(ValueError):
        layer_switch_profile(30.0, 45.0, 0.0, 3.0)
    with pytest.raises(ValueError):
        layer_switch_profile(30.0, 45.0, 100.0, 0.0)
    with pytest.raises(ValueError):
        layer_switch_profile(30.0, np.nan, 100.0, 3.0)


def test_paper_vertical_rule() -> None:
    # paper: low layer H=100, high 2H=200; +a below 3/2 H = 150, -a from 150 on
    a = paper_vertical_acceleration([120.0, 150.0, 180.0], 100.0, 200.0, 2.0)
    np.testing.assert_array_equal(a, [2.0, -2.0, -2.0])
    a = paper_vertical_acceleration([180.0, 120.0], 200.0, 100.0, 2.0)  # going down
    np.testing.assert_array_equal(a, [-2.0, 2.0])


# ---------------------------------------------------------------- schedule
def _integrate(ax: np.ndarray, ay: np.ndarray, h0: float, v0: float, dt: float):
    pos = np.array([0.0, h0])
    vel = np.array([v0, 0.0])
    for k in range(len(ax)):
        pos, vel = double_integrator_step(pos, vel, np.array([ax[k], ay[k]]), dt)
    return pos, vel


SCHED_CASES = CASES + [
    # a_max chosen so that t_ls/dt = 20.99 (n0 = 21 odd and infeasible -> 22 steps)
    (45.0, 45.0, 100.0, 4 * 100.0 / (2.099**2)),
    # t_ls/dt = 20.5 (n0 = 21 odd, feasible)
    (45.0, 45.0, 100.0, 4 * 100.0 / (2.05**2)),
    # t_ls < dt
    (45.0, 45.0, 0.001, 3.0),
]


@pytest.mark.parametrize("v1,v2,H,amax", SCHED_CASES)
def test_schedule_reaches_target_exactly(v1: float, v2: float, H: float, amax: float) -> None:
    dt = 0.1
    prof = layer_switch_profile(v1, v2, H, amax)
    ax, ay = layer_switch_schedule(prof, dt)
    n = len(ax)
    ratio = float(prof.t_ls) / dt
    assert n >= ratio - 1e-12  # never faster than the continuous minimum time
    assert n <= np.ceil(ratio) + 1
    h0 = 100.0 if H > 0 else 200.0
    pos, vel = _integrate(ax, ay, h0, v1, dt)
    assert pos[1] - h0 == pytest.approx(H, abs=1e-9)
    assert vel[0] == pytest.approx(v2, abs=1e-9)
    assert abs(vel[1]) <= 1e-9
    assert np.all(np.hypot(ax, ay) <= amax + 1e-12)
    # accelerate then decelerate in the direction of H
    assert np.all(np.sign(ay[: n // 2]) == np.sign(H))
    assert np.all(np.sign(ay[n - n // 2 :]) == -np.sign(H))


def test_schedule_step_counts() -> None:
    dt = 0.1
    # t_ls = 2.0 exactly-ish (multiple of dt): 20 or 21 steps (rounding), never more
    n = len(layer_switch_schedule(layer_switch_profile(45, 45, 100.0, 100.0), dt)[0])
    assert n in (20, 21)
    # t_ls/dt = 20.99: odd 21 would need floor(441/4)=110 >= 20.99^2/4 = 110.145: no -> 22
    n = len(layer_switch_schedule(layer_switch_profile(45, 45, 100.0, 400 / 2.099**2), dt)[0])
    assert n == 22
    # t_ls/dt = 20.5: 110 >= 20.5^2/4 = 105.06 -> 21
    n = len(layer_switch_schedule(layer_switch_profile(45, 45, 100.0, 400 / 2.05**2), dt)[0])
    assert n == 21


def test_schedule_accel_vectorised_matches_scalar() -> None:
    dt = 0.1
    v1 = np.array([c[0] for c in SCHED_CASES])
    v2 = np.array([c[1] for c in SCHED_CASES])
    H = np.array([c[2] for c in SCHED_CASES])
    amax = 3.0
    prof = layer_switch_profile(v1, v2, H, amax)
    plan = layer_switch_plan(prof, dt)
    # simulate all aircraft together, each starting its switch at a different step
    m = len(v1)
    start = np.arange(m) % 4
    pos = np.column_stack([np.zeros(m), np.where(H > 0, 100.0, 200.0)])
    h0 = pos[:, 1].copy()
    vel = np.column_stack([v1, np.zeros(m)])
    for step in range(int(plan.n_steps.max()) + 6):
        ax, ay, active = schedule_accel(plan, step - start)
        assert np.all(np.hypot(ax, ay) <= amax + 1e-12)
        pos, vel = double_integrator_step(pos, vel, np.column_stack([ax, ay]), dt)
    np.testing.assert_allclose(pos[:, 1] - h0, H, atol=1e-9)
    np.testing.assert_allclose(vel[:, 0], v2, atol=1e-9)
    np.testing.assert_allclose(vel[:, 1], 0.0, atol=1e-9)
    assert not np.any(active)
    for k in range(m):
        single = layer_switch_profile(v1[k], v2[k], H[k], amax)
        sx, sy = layer_switch_schedule(single, dt)
        ks = np.arange(len(sx))
        bx, by, act = schedule_accel(
            type(plan)(plan.n_steps[k], plan.a_x[k], plan.a_y[k], dt), ks
        )
        assert np.all(act)
        np.testing.assert_array_equal(bx, sx)
        np.testing.assert_array_equal(by, sy)
