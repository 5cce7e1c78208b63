"""Per-slot comparison (uamopt.study.per_slot, uamopt.cli.slots)."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from uamopt import scenario as scenario_mod
from uamopt.cli import app
from uamopt.cli.slots import run_per_slot
from uamopt.formulations.cpf_qp import CpfQp, make_batch
from uamopt.result import Status
from uamopt.study import per_slot as ps

P4_BACKENDS = ["pso", "lattice", "ipopt"]


@pytest.fixture(scope="module")
def flight() -> tuple[list[dict], list[ps.P4Instance], scenario_mod.Scenario]:
    # P4 over one slot, so that every slot plans (with a longer horizon a pair's goals
    # stand until due and only those slots solve P4)
    sc = scenario_mod.Scenario.model_validate({"time": {"duration_s": 2.0},
                                               "planning": {"horizon_s": 0.5}})
    rows, inst = ps.run_per_slot_study(sc, P4_BACKENDS, policy="gradient", planner="lattice",
                                       seed=0)
    return rows, inst, sc


def _p4(rows: list[dict]) -> dict[tuple, dict[str, dict]]:
    out: dict[tuple, dict[str, dict]] = {}
    for r in rows:
        if r["kind"] == "p4":
            out.setdefault((r["slot"], r["carrier"], r["aircraft"]), {})[r["backend"]] = r
    return out


def test_rows_cover_every_slot(flight) -> None:
    rows, inst, sc = flight
    p4 = _p4(rows)
    assert len(p4) == len(inst) > 0
    assert all(set(v) == set(P4_BACKENDS) for v in p4.values())
    n_large = sc.time.n_steps // sc.time.chi  # 2 s / 0.5 s
    assert {k[0] for k in p4} == set(range(n_large))
    cpf_steps = sorted({r["step"] for r in rows if r["kind"] == "cpf"})
    assert cpf_steps == list(range(sc.time.n_steps + 1))
    statuses = {s.value for s in Status}
    for r in rows:
        assert set(ps.COLUMNS) <= set(r)
        assert r["status"] in statuses, r["status"]  # studies write only Status values
        assert r["deadline_s"] == (sc.time.chi * sc.time.dt_s if r["kind"] == "p4"
                                   else sc.time.dt_s)


def test_p4_objectives_equal_uamopt_solve(flight, tmp_path: Path) -> None:
    """Write slots' instances as problem files and run `uamopt solve` on them (CLI)."""
    rows, inst, sc = flight
    p4 = _p4(rows)
    exact = [i for i in inst if i.on_layers(sc)]
    assert len(exact) == len(inst)  # gradient policy in level flight: heights exact
    picks = [exact[0], exact[len(exact) // 2], exact[-1]]
    runner = CliRunner()
    for n, i in enumerate(picks):
        f = tmp_path / f"slot{n}.toml"
        f.write_text(ps.p4_instance_toml(sc, i))
        assert scenario_mod.load(f).family == "p4"
        for b in P4_BACKENDS:
            res = runner.invoke(app, ["solve", str(f), "--solver", b, "--json"])
            assert res.exit_code == 0, res.output
            got = json.loads(res.stdout)
            row = p4[(i.slot, i.carrier, str(i.served))][b]
            assert got["fun"] == row["objective"], (b, i)
            assert got["max_violation"] == row["max_violation"]
            assert got["status"] == row["status"]
            assert got["capacity_mbps"] == pytest.approx(row["capacity_mbps"], rel=1e-12)


def test_lattice_never_worse(flight) -> None:
    rows, _, _ = flight
    for key, by in _p4(rows).items():
        lat = by["lattice"]
        assert lat["success"], key
        # on the reachable set the optimum is often a box corner with a non-zero slope
        # of f: a backend may gain up to |df/dx| (< 1 per m) times its accepted violation
        slack = 1e-12
        for b, r in by.items():
            if r["success"]:
                assert lat["objective"] <= r["objective"] + 1e-12 + r["max_violation"], (key, b)
                slack = max(slack, 1e-12 + r["max_violation"])
        assert lat["gap_abs"] <= slack


def test_qp_cost_not_above_gradient_cost(flight) -> None:
    rows, _, _ = flight
    by: dict[int, dict[str, dict]] = {}
    for r in rows:
        if r["kind"] == "cpf":
            by.setdefault(r["step"], {})[r["backend"]] = r
    for step, d in by.items():
        q, g = d["qp"], d["gradient"]
        assert q["success"] and g["success"], (step, q["status"], g["status"])
        assert q["objective"] <= g["objective"] + 1e-7 * (1 + abs(q["objective"])), step
        assert g["accel_fix_err_mps2"] <= 1e-4  # the scored point really flies a_0 = a_gradient
        assert q["aircraft"] == g["aircraft"]


def test_fixing_the_qp_first_move_reproduces_the_qp() -> None:
    """Scoring the QP's own first move gives the QP's cost; a worse move costs more."""
    from uamopt import backends

    sc = scenario_mod.default()
    pos = np.array([[0.0, 100.0], [100.0, 100.0], [250.0, 100.0]])
    vel = np.array([[40.0, 0.0], [48.0, 0.0], [45.0, 0.0]])
    batch = make_batch(pos, vel, [1, 1, 1], goal=[[np.nan, np.nan], [200.0, 100.0],
                                                  [np.nan, np.nan]])
    osqp = backends.get("osqp")
    s = {**osqp.defaults, "eps_abs": 1e-9, "eps_rel": 1e-9, "max_iter": 200000}
    free, fixed = CpfQp(sc, 3), CpfQp(sc, 3)
    free.update(batch)
    rf = osqp.solve(free, s)
    a_qp = free.first_accelerations(rf.x)
    fixed.update(batch)
    ps.fix_first_accelerations(fixed, a_qp)
    rx = osqp.solve(fixed, s)
    assert rx.success
    assert free.evaluate(rx.x)[0] == pytest.approx(free.evaluate(rf.x)[0], rel=1e-7)
    other = ps.scale_into_accel_set(fixed, a_qp + np.array([1.0, -0.5]))
    assert ps.accel_set_excess(fixed, other) == 0.0
    fixed.update(batch)
    ps.fix_first_accelerations(fixed, other)
    ro = osqp.solve(fixed, s)
    assert np.abs(fixed.first_accelerations(ro.x) - other).max() < 1e-6
    assert fixed.evaluate(ro.x)[0] > free.evaluate(rf.x)[0]


def _synthetic() -> list[dict]:
    def row(slot, b, t, obj, ok):
        return dict(kind="p4", slot=slot, step=slot * 5, carrier=0, aircraft="5", backend=b,
                    solve_time_s=t, objective=obj if ok else math.nan, success=ok,
                    deadline_s=0.5, deadline_met=ok and t <= 0.5, capacity_mbps=100.0)
    return [row(0, "A", 0.01, 0.0, True), row(0, "B", 0.04, 0.05, True),
            row(1, "A", 0.02, 0.1, True), row(1, "B", 0.30, 0.0, False)]


def test_summary_against_hand_computation() -> None:
    rows = _synthetic()
    ps.add_gaps(rows)
    s = {d["backend"]: d for d in ps.summarize(rows)}
    a, b = s["A"], s["B"]
    assert (a["success_rate"], b["success_rate"]) == (1.0, 0.5)
    assert a["shift_s"] == pytest.approx(0.005)
    assert a["sgm_time_s"] == pytest.approx(math.sqrt(0.015 * 0.025) - 0.005)
    # B's failure counts as the full deadline 0.5 s
    assert b["sgm_time_s"] == pytest.approx(math.sqrt(0.045 * 0.505) - 0.005)
    assert a["p50_time_s"] == pytest.approx(0.015)
    assert a["p95_time_s"] == pytest.approx(0.01 + 0.95 * 0.01)
    assert b["max_time_s"] == pytest.approx(0.30)
    assert (a["gap_abs_mean"], a["gap_abs_max"], a["n_best"]) == (0.0, 0.0, 2)
    assert b["gap_abs_mean"] == pytest.approx(0.05) and b["gap_rel_max"] == pytest.approx(1.0)
    assert b["n_best"] == 0 and b["deadline_rate"] == 0.5


def test_performance_profile_synthetic_and_real(flight) -> None:
    prof = ps.performance_profile(_synthetic(), "p4")
    tau, rho_a = prof["A"]
    assert tau.tolist() == pytest.approx([1.0, 4.0])
    assert rho_a.tolist() == [1.0, 1.0]
    assert prof["B"][1].tolist() == [0.0, 0.5]
    rows, _, _ = flight
    summ = {(d["kind"], d["backend"]): d for d in ps.summarize(rows)}
    for kind in ("p4", "cpf"):
        for b, (tau, rho) in ps.performance_profile(rows, kind).items():
            assert tau[0] == 1.0 and np.all(np.diff(tau) > 0)
            assert np.all(np.diff(rho) >= 0) and 0 <= rho[0] <= rho[-1] <= 1
            assert rho[-1] == pytest.approx(summ[(kind, b)]["success_rate"])


def test_toml_of_a_non_default_scenario_round_trips(tmp_path: Path) -> None:
    sc = scenario_mod.Scenario.model_validate(
        {"ris": {"resolution_xi": 0.25}, "time": {"chi": 4, "dt_s": 0.125}})
    inst = ps.P4Instance(slot=3, step=12, t_s=1.5, carrier=4, served=9,
                         ris_xy=(400.123456789, 100.0), ac_xy=(431.0000001, 200.0),
                         horizon_s=0.5, x_max_m=2000.0, ris_layer=1, ac_layer=2)
    f = tmp_path / "i.toml"
    f.write_text(ps.p4_instance_toml(sc, inst))
    from uamopt import formulations

    m = formulations.build(scenario_mod.load(f), source=str(f))
    ref = inst.model(sc)
    assert m.xi == ref.xi == 0.25
    assert np.array_equal(m.lower, ref.lower) and np.array_equal(m.upper, ref.upper)
    assert m.evaluate(ref.x0) == ref.evaluate(ref.x0)


def test_cli_function_writes_everything(tmp_path: Path, capsys) -> None:
    out = tmp_path / "slots"
    assert run_per_slot(None, out, ["lattice", "pso"], "qp", "pso", 1, True) == 0
    for name in ("slots.csv", "summary.csv", "summary.json", "performance_profile.png"):
        assert (out / name).is_file() and (out / name).stat().st_size > 0
    summary = json.loads((out / "summary.json").read_text())
    assert {(d["kind"], d["backend"]) for d in summary["summary"]} == {
        ("p4", "lattice"), ("p4", "pso"), ("cpf", "qp"), ("cpf", "gradient")}
    assert summary["policy"] == "qp" and summary["duration_s"] == 5.0
    assert not list(out.glob(".*.tmp"))


@pytest.mark.parametrize("kw", [dict(backends=["pso", "nope"]), dict(backends=["osqp"]),
                                dict(backends=[]), dict(policy="nope"),
                                dict(planner="nope")])
def test_bad_input_writes_nothing(tmp_path: Path, capsys, kw, uamopt) -> None:
    args = dict(backends=["lattice"], policy="gradient", planner="lattice")
    args.update(kw)
    out = tmp_path / "never"
    assert uamopt("slots", "--out", out, "--backends", ",".join(args["backends"]), "--policy",
                  args["policy"], "--planner", args["planner"], "--seed", 0, "--quick") == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("uamopt: error:") and "\n" not in err
    assert not out.exists()
