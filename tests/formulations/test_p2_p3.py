"""P2 (full-horizon NLP) and P3 (per-slot NLP): IPOPT against the models' own numpy
checks, and P3 against a brute-force grid over the slot's acceleration."""

from __future__ import annotations

from pathlib import Path

import casadi as ca
import numpy as np
import pytest

from uamopt import scenario
from uamopt.backends import get
from uamopt.errors import InputError
from uamopt.formulations import build, p2, p3
from uamopt.physics import channel as chan

ROOT = Path(__file__).resolve().parents[2]
P2_FILES = sorted((ROOT / "problems" / "p2").glob("*.toml"))
P3_FILES = sorted((ROOT / "problems" / "p3").glob("*.toml"))
IPOPT_OPTS = {"print_time": False, "ipopt.print_level": 0, "ipopt.sb": "yes",
              "ipopt.tol": 1e-10}


def _nlpsol(model, parametric=False):
    d = model.casadi_nlp(parametric=parametric)
    prob = {k: d[k] for k in ("x", "f", "g")}
    if parametric:
        prob["p"] = d["p"]
    return ca.nlpsol("s", "ipopt", prob, IPOPT_OPTS), d


def _run(solver, d, p=None, x0=None):
    args = dict(x0=d["x0"] if x0 is None else x0, lbx=d["lbx"], ubx=d["ubx"],
                lbg=d["lbg"], ubg=d["ubg"])
    if p is not None:
        args["p"] = p
    sol = solver(**args)
    return solver.stats()["return_status"], np.asarray(sol["x"]).ravel(), float(sol["f"])


# ------------------------------------------------------------------------------- P2
@pytest.mark.parametrize("path", P2_FILES, ids=[p.stem for p in P2_FILES])
def test_p2_ipopt_converges_and_is_feasible(path):
    model = build(scenario.load(path))
    solver, d = _nlpsol(model)
    status, w, f = _run(solver, d)
    assert status == "Solve_Succeeded"
    fun, viol = model.evaluate(w)
    assert viol <= 1e-6
    assert fun == pytest.approx(f, rel=1e-9, abs=1e-9)
    # the same through the registry's ipopt backend
    r = get("ipopt").solve(model, {})
    assert r.success and r.max_violation <= 1e-6
    assert r.fun == pytest.approx(fun, rel=1e-6)


def test_p2_casadi_graph_equals_numpy_evaluate():
    """f from the CasADi graph equals the numpy evaluation at random points."""
    model = build(scenario.load(P2_FILES[0]))
    rng = np.random.default_rng(0)
    for _ in range(3):
        w = model.x0 + rng.normal(0, 1.0, model.x0.size)
        f_ca, _ = model.casadi_fg(w)
        assert f_ca == pytest.approx(model.evaluate(w)[0], rel=1e-10)


def test_p2_capacity_equals_channel_module():
    cp = p2.channel_params(scenario.default())
    ris = np.array([[480.0, 100.0], [900.0, 101.0]])
    ac = np.array([[500.0, 200.0], [850.0, 199.0]])
    ref = chan.data_rate(None, ris, ac, cp, scheme="continuous") / 1e6
    f = ca.Function("c", [], [p2.capacity_mbps_casadi(ris[:, 0], ris[:, 1], ac[:, 0],
                                                      ac[:, 1], cp)])
    np.testing.assert_allclose(np.asarray(f()["o0"]).ravel(), ref, rtol=1e-10)


def test_p2_separation_binds_and_is_kept():
    model = build(scenario.load(ROOT / "problems/p2/tight-follow-3ac.toml"))
    r = get("ipopt").solve(model, {})
    v = model.split(r.x)
    gap = v["x"][model.lead] - v["x"][model.follow]
    from uamopt.physics.safety import horizontal_safe_distance
    margin = gap - horizontal_safe_distance(v["vx"][model.follow], **model.safety)
    assert margin.min() >= -1e-6 and margin.min() < 1e-3  # C2 active somewhere
    assert v["ax"][model.follow, 0].item() < 0  # the follower brakes


def test_p2_parametric_solver_reused_for_a_new_start():
    model = build(scenario.load(P2_FILES[0]))
    solver, d = _nlpsol(model, parametric=True)
    _, w1, _ = _run(solver, d, p=model.p0)
    m = model.m
    p_new = model.p0.copy()
    p_new[2 * m:3 * model.m] -= 1.0  # every aircraft 1 m/s slower
    _, w2, f2 = _run(solver, d, p=p_new, x0=model.coast(p_new))
    model.set_initial_state(*(p_new[j * m:(j + 1) * m] for j in range(4)))
    fresh, dd = _nlpsol(model)
    _, w3, f3 = _run(fresh, dd)
    assert f2 == pytest.approx(f3, rel=1e-8)
    assert not np.allclose(w1, w2)


def test_p2_rank_pairing_default():
    model = build(scenario.load(ROOT / "problems/p2/two-layers-4ac.toml"))
    assert model.pairs == [(0, 2), (1, 3)]


# ------------------------------------------------------------------------------- P3
def brute_force(model, n0=201, n=41, rounds=9):
    """Feasible minimum of P3 over a grid on [-a_max, a_max]^2, then zoomed grids."""
    a = model.a_max
    cx, cy, half = 0.0, 0.0, a
    best = (np.inf, None)
    for r in range(rounds + 1):
        k = n0 if r == 0 else n
        gx = np.linspace(cx - half, cx + half, k)
        gy = np.linspace(cy - half, cy + half, k)
        AX, AY = np.meshgrid(gx, gy, indexing="ij")
        f, v = model.evaluate_grid(AX, AY)
        f = np.where(v <= 1e-12, f, np.inf)
        i = np.unravel_index(np.argmin(f), f.shape)
        if f[i] < best[0]:
            best = (float(f[i]), (AX[i], AY[i]))
        cx, cy = best[1]
        half = 2.0 * (gx[1] - gx[0])
    return best


@pytest.mark.parametrize("path", P3_FILES, ids=[p.stem for p in P3_FILES])
def test_p3_ipopt_equals_brute_force(path):
    model = build(scenario.load(path))
    r = get("ipopt").solve(model, {"tol": 1e-12})
    assert r.success and r.max_violation <= 1e-6
    f_bf, a_bf = brute_force(model)
    assert np.isfinite(f_bf)
    assert abs(r.fun - f_bf) <= 1e-6 * max(1.0, abs(f_bf)), (r.fun, f_bf, r.x, a_bf)


def test_p3_parametric_reuse_and_flags():
    model = build(scenario.load(ROOT / "problems/p3/ris-carrier.toml"))
    solver, d = _nlpsol(model, parametric=True)
    _, a1, f1 = _run(solver, d, p=model.p0)
    assert f1 == pytest.approx(model.evaluate(a1)[0], rel=1e-9)
    p = model.p0.copy()
    p[p3.P_NAMES.index("has_partner")] = 0.0  # drop the capacity term
    _, a2, f2 = _run(solver, d, p=p)
    model.set_parameters(p)
    assert f2 == pytest.approx(model.evaluate(a2)[0], rel=1e-9)
    assert f2 > f1  # without the (negative) capacity term the objective is larger


# ------------------------------------------------------------------------- bad input
def _scn(family, problem, aircraft=None):
    data = {"schema": "uamopt.problem/1", "family": family, "problem": problem}
    if aircraft is not None:
        data["aircraft"] = {"list": aircraft}
    return scenario.from_mapping(data)


TWO = [{"x_m": 100.0, "layer": 1}, {"x_m": 120.0, "layer": 2}]


@pytest.mark.parametrize("family, problem, field", [
    ("p2", {"colour": 1}, "problem.colour"),
    ("p2", {"horizon_steps": 0}, "problem.horizon_steps"),
    ("p2", {"horizon_steps": 3.5}, "problem.horizon_steps"),
    ("p2", {"w1": -1.0}, "problem.w1"),
    ("p2", {"ris_pairs": [[1, 0]]}, "problem.ris_pairs"),
    ("p2", {"ris_pairs": "all"}, "problem.ris_pairs"),
    ("p3", {}, "problem.ego"),
    ("p3", {"ego": 5}, "problem.ego"),
    ("p3", {"ego": 0, "horizon_steps": 3}, "problem.horizon_steps"),
    ("p3", {"ego": 0, "partner": 0}, "problem.partner"),
])
def test_bad_problem_tables(family, problem, field):
    with pytest.raises(InputError) as exc:
        build(_scn(family, problem, TWO))
    assert exc.value.field == field
