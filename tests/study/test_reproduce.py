"""`uamopt.reproduce`: every file is written, and every claim is computed.

"Computed" is checked by perturbation: each claim group is re-evaluated with one input
changed (chosen per claim, see ``PERTURB_*``) and every entry's ``measured`` must
change. All runs use the ``TINY`` profile (short flights, one seed), which exists for
these tests only.
"""

from __future__ import annotations

import json
import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from uamopt.report import reproduce as RR
from uamopt.scenario import SCHEMA, Scenario, from_mapping
from uamopt.scenario import default as default_scenario
from uamopt.study import reproduce as R
from uamopt.study.policy_table import STUDY_TIME_LIMIT_S
from uamopt.study.spec import apply_overrides, instance_mapping


def _sc(**over) -> Scenario:
    base = instance_mapping(from_mapping({"schema": SCHEMA}))
    return from_mapping(apply_overrides(base, over.items()), source="test")


# Dense traffic and certain switching: conflicts (and so switches) occur even in 6 s.
DENSE = {"aircraft.generator.spacing_m": 118.0, "aircraft.generator.jitter_m": 2.0,
         "layer_switching.p_ls": 1.0}
# Dense and packed fleets conflict (and switch) in these short flights only with P4's
# goals free to close the gaps: with the separation bounds (docs/planning.md, "Goals
# respect separation") the planner keeps them apart and every such claim measures 0.
FREE_GOALS = {"planning.goal_separation": False}


def _by_claim(claims: list[dict]) -> dict[str, object]:
    return {c["claim"]: c["measured"] for c in claims}


def _changed(a: object, b: object) -> bool:
    if isinstance(a, float) and isinstance(b, float):
        return not math.isclose(a, b, rel_tol=1e-9, abs_tol=1e-12)
    return a != b


def _assert_all_change(base: list[dict], pert: dict[str, list[dict]], plan: dict[str, str]) -> None:
    """``plan`` maps a substring of each claim to the perturbation that must move it."""
    b = _by_claim(base)
    for claim in b:
        keys = [k for k in plan if k in claim]
        assert keys, f"no perturbation planned for claim {claim!r}"
        p = _by_claim(pert[plan[keys[0]]])
        assert _changed(b[claim], p[claim]), (claim, plan[keys[0]], b[claim], p[claim])


# ------------------------------------------------------------------------ files
@pytest.fixture(scope="module")
def tiny(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, dict]:
    """One TINY reproduce run (folder, result), shared by the tests that read it."""
    out = tmp_path_factory.mktemp("reproduce")
    return out, RR.reproduce(out, quick=True, profile=R.TINY, workers=1, progress=False)


def test_reproduce_writes_every_file(tiny: tuple[Path, dict]) -> None:
    tmp_path, res = tiny
    for f in R.FIGURES:
        assert (tmp_path / f).is_file() and (tmp_path / f).stat().st_size > 1000, f
    report = (tmp_path / "report.md").read_text()
    for f in R.FIGURES:
        assert f"]({f})" in report  # embedded
    claims = json.loads((tmp_path / "claims.json").read_text())
    assert claims == json.loads(json.dumps(res["claims"]))
    assert len(claims) >= 30
    for c in claims:
        assert set(c) == {"claim", "paper", "measured", "holds", "why", "loop"}, c
        assert isinstance(c["holds"], bool)
        # a number, or null when undefined (the "why" then says why)
        assert c["measured"] is None or (isinstance(c["measured"], (int, float))
                                         and not isinstance(c["measured"], bool)), c
        assert c["why"]
    texts = [(c["claim"], c["loop"]) for c in claims]
    assert len(set(texts)) == len(texts)
    # both loops by default: every Fig. 9-12 claim once per loop, side by side in report.md
    assert res["loops"] == ["consistent", "paper"]
    flight = [c for c in claims if c["claim"].startswith(("Fig. 9", "Fig. 10", "Fig. 11",
                                                          "Fig. 12"))]
    by = {lp: {c["claim"]: c["measured"] for c in flight if c["loop"] == lp}
          for lp in ("consistent", "paper")}
    assert set(by["consistent"]) == set(by["paper"]) and len(flight) == 2 * len(by["paper"])
    assert by["consistent"] != by["paper"]  # different loops, different flights
    assert {c["loop"] for c in claims if c["claim"].startswith("Fig. 8")} == {None}
    assert "| paper-literal loop: measured |" in report
    for f in ("fig9.png", "fig10.png", "fig11.png", "fig12.png"):
        assert f"](paper-loop/{f})" in report and (tmp_path / "paper-loop" / f).is_file()
    assert (tmp_path / "paper-loop" / "fig9_rates.csv").is_file()
    for part in ("Fig. 8", "Fig. 9(a)", "Fig. 9(b)", "Fig. 9(c)", "Fig. 10", "Fig. 11",
                 "Fig. 12", "Fig. 13", "Abstract: the communication load",
                 "Abstract: the time of safe separation"):
        assert any(part in t for t, _ in texts), part
    # the Fig. 13 sweep is a study folder, resumable: a second run recomputes no case
    from uamopt.study import load_study, run

    study = load_study(tmp_path / "fig13" / "study.toml")

    again = run(study, tmp_path / "fig13" / "results", workers=1, progress=False)
    assert again.n_run == 0 and again.n_skipped == again.n_cases == 8
    policies = load_study(tmp_path / "fig13" / "study-policies.toml")  # 3 policies x 4 sizes
    again = run(policies, tmp_path / "fig13" / "results-policies", workers=1, progress=False)
    assert again.n_run == 0 and again.n_skipped == again.n_cases == 12
    before = {f: (tmp_path / "fig13" / f).read_bytes() for f in ("study.toml",
                                                                 "study-policies.toml")}
    R.write_fig13_study(default_scenario(), tmp_path / "fig13", R.TINY, 0, "paper")
    assert {f: (tmp_path / "fig13" / f).read_bytes() for f in before} == before  # same identity
    # every column and key it wrote is in the data dictionary (docs/outputs.md)
    from outputs_dictionary import undocumented

    assert undocumented(tmp_path) == [], "document these in docs/outputs.md"


# ------------------------------------------------- Fig. 13 geometry: five policies
POLICY_COLS = ("N/layer", "policy", "t_dur(IPR=1) max [s]", "median [s]",
               "total conflict time, mean [pair-s]", "min 3-D sep. [m]",
               "min 3-D sep. in manoeuvres [m]", "switches (mean)", "fallbacks",
               "event≠metric runs")


def _policy_rows(report: str) -> dict[tuple[int, str], dict[str, str]]:
    """The policy table of report.md, by (N, policy), cells by header."""
    part = report.split("## Fig. 13 geometry: the five switching policies", 1)[1]
    lines = [ln for ln in part.split("\n## ", 1)[0].splitlines() if ln.startswith("|")]
    head = [c.strip() for c in lines[0].strip("|").split("|")]
    assert tuple(head) == POLICY_COLS
    rows = [dict(zip(head, (c.strip() for c in ln.strip("|").split("|")), strict=True))
            for ln in lines[2:]]
    return {(int(r["N/layer"]), r["policy"]): r for r in rows}


def _case_records(out: Path) -> dict[tuple[int, str], tuple[object, dict]]:
    """(case, record) of every paper-geometry Fig. 13 run, by (N, policy)."""
    from uamopt.study import expand, load_study
    from uamopt.study.sweep import load_done

    got = {}
    for study, res in (("study.toml", "results"), ("study-policies.toml", "results-policies")):
        st = load_study(out / "fig13" / study)
        recs = load_done(out / "fig13" / res, expand(st))
        for case in expand(st):
            ls = case.scenario["layer_switching"]
            policy = ls["policy"] if ls["enabled"] else "none"
            n = case.scenario["aircraft"]["generator"]["n_per_layer"]
            assert (n, policy) not in got, "one run per (N, policy) and seed in TINY"
            got[(n, policy)] = (case, recs[case.case_id])
    return got


def _cell(v: float | None) -> str:
    return "–" if v is None or math.isnan(v) else f"{v:.1f}"


def test_report_has_the_five_policy_table_of_the_runs(tiny: tuple[Path, dict]) -> None:
    out, _ = tiny
    rows = _policy_rows((out / "report.md").read_text())
    runs = _case_records(out)
    policies = ("none", "paper-text", "paper-listing", "gap-checked", "assignment")
    assert set(rows) == set(runs) == {(n, p) for n in R.TINY.fig13_sizes for p in policies}
    assert [k[1] for k in rows][:5] == list(policies)  # table order
    for key, (case, rec) in runs.items():  # TINY: one seed, so max = median = mean = the run
        m, r = rec["metrics"], rows[key]
        assert case.backend == R.TINY.planner
        assert r["t_dur(IPR=1) max [s]"] == r["median [s]"] == _cell(m["t_dur_ipr1_s"]), key
        assert r["total conflict time, mean [pair-s]"] == _cell(m["total_conflict_s"]), key
        assert r["min 3-D sep. [m]"] == _cell(m["min_separation_3d_m"]), key
        assert r["min 3-D sep. in manoeuvres [m]"] == _cell(m["min_separation_3d_switching_m"])
        assert r["switches (mean)"] == f"{m['n_layer_switches_started']:.1f}", key
        assert r["fallbacks"] == str(int(m["n_assignment_fallbacks"])), key
        assert r["event≠metric runs"] == "0", key  # events = the metrics' recomputation
        assert m["n_episode_mismatches"] == 0
        limit = case.scenario["layer_switching"]["assignment_time_limit_s"]
        assert key[1] != "assignment" or limit == STUDY_TIME_LIMIT_S
    assert any(runs[(n, "none")][1]["metrics"]["n_conflicts"] > 0 for n in R.TINY.fig13_sizes)
    pooled = json.loads((out / "fig13" / "pooled.json").read_text())
    assert [(p["n_per_layer"], p["policy"]) for p in pooled] == list(rows)


def test_policy_row_recomputed_from_trajectories(tiny: tuple[Path, dict], tmp_path: Path) -> None:
    """A row of report.md's policy table from the run's trajectories.csv, by brute force
    (tests/trajectory_check.py), and the benchmark's row of the same scenario."""
    import importlib.util

    from trajectory_check import conflict_episodes, min_separations

    from uamopt.report.simulate import write_simulation
    from uamopt.study.policy_table import pool_runs

    out, _ = tiny
    key = (20, "assignment")
    case, rec = _case_records(out)[key]
    sc = from_mapping(case.scenario, source="test")
    m = write_simulation(sc, tmp_path, planner=case.backend, seed=case.seed, progress=False)
    dt = sc.time.dt_s
    eps, _ = conflict_episodes(tmp_path / "trajectories.csv", m["conflict_rule"]["c_vert_s"],
                               m["conflict_rule"]["vertical_min_m"], dt)
    d3, d3_sw = min_separations(tmp_path / "trajectories.csv", dt)
    ev = [json.loads(line) for line in open(tmp_path / "events.jsonl")]
    assert eps and d3_sw is not None, "the case must have conflicts and switches"
    row = _policy_rows((out / "report.md").read_text())[key]
    dur = [(k1 - k0) * dt for _, k0, k1, _ in eps]
    assert row["t_dur(IPR=1) max [s]"] == _cell(max(dur))
    assert row["total conflict time, mean [pair-s]"] == _cell(sum(dur))
    assert row["min 3-D sep. [m]"] == _cell(d3)
    assert row["min 3-D sep. in manoeuvres [m]"] == _cell(d3_sw)
    assert row["switches (mean)"] == f"{sum(e['type'] == 'start' for e in ev):.1f}"
    assert row["fallbacks"] == str(sum(e["type"] == "assignment_fallback" for e in ev))
    # the benchmark flies the same scenario to the same row
    spec = importlib.util.spec_from_file_location(
        "switching_study", Path(__file__).resolve().parents[2] / "benchmarks" / "switching_study.py")
    assert spec is not None and spec.loader is not None
    bench = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(bench)
    got = bench.run_scenario(sc, case.backend, case.seed)
    pooled = {(p["n_per_layer"], p["policy"]): p
              for p in json.loads((out / "fig13" / "pooled.json").read_text())}
    want = pool_runs([got])
    assert {k: pooled[key][k] for k in want} == want


# ------------------------------------------------------------- Fig. 8 + abstract
def test_fig8_claims_are_computed(tmp_path: Path) -> None:
    base = RR.fig8(_sc(), tmp_path / "a", quick=True, seed=0)
    pert = {"packet": RR.fig8(_sc(**{"netcalc.packet_size_mb": 1.25}), tmp_path / "b",
                                    quick=True, seed=0)}
    _assert_all_change(base, pert, {"": "packet"})


def test_fig8_abstract_claim_follows_fig8(tmp_path: Path) -> None:
    """Cheap default-run check: the abstract's 40 % is the Fig. 8 measurement."""
    claims = RR.fig8(_sc(), tmp_path, quick=True, seed=0)
    m = _by_claim(claims)
    forty = next(k for k in m if "40 % above" in k)
    assert m["Abstract: the communication load of the proposed scheme is 40 % higher"] == m[forty]
    assert isinstance(m[next(k for k in m if "grow with load" in k)], float)


# ------------------------------------------------------------------------ Fig. 9
def _fig9(sc: Scenario, jammer=(800.0, 100.0)) -> list[dict]:
    jobs = [(c, s, 0) for c in R.CONFIGS for s in R.SCHEMES]
    fl = R.fly(sc, jobs, duration_s=4.0, workers=2)
    return R.fig9_claims(fl, 0, jammer)


def test_fig9_claims_are_computed() -> None:
    base = _fig9(_sc())
    pert = {"L": _fig9(_sc(**{"ris.n_elements": 1024})),
            "jam": _fig9(_sc(**{"interference.position_m": [700.0, 100.0],
                                "interference.power_dbm": 1.0}), jammer=(700.0, 100.0))}
    _assert_all_change(base, pert, {"dips": "jam", "": "L"})


# --------------------------------------------------------------- Fig. 10, 11, 12
def _flights(sc: Scenario, seeds=(0, 1), duration=8.0):
    jobs = [(c, R.DEFAULT_SCHEME, s) for c in R.CONFIGS for s in seeds]
    return R.fly(sc, jobs, duration_s=duration, workers=2)


def _fig10_12(sc: Scenario) -> list[dict]:
    fl = _flights(sc)
    main = fl[("airborne", R.DEFAULT_SCHEME, 0)]
    return (R.fig10_claims(fl, [0, 1])
            + R.fig11_claims(main, [fl[("airborne", R.DEFAULT_SCHEME, s)] for s in (0, 1)],
                             tuple(sc.layers.speeds_mps))
            + R.fig12_claims(main))


def test_fig10_11_12_claims_are_computed() -> None:
    base = _fig10_12(_sc())
    free = FREE_GOALS
    pert = {
        "dense": _fig10_12(_sc(**DENSE, **free)),
        # a little less dense: the first switch starts later (inside [3, 7] s)
        "late": _fig10_12(_sc(**{**DENSE, "aircraft.generator.spacing_m": 121.0, **free})),
        "speeds": _fig10_12(_sc(**{"layers.speeds_mps": [30.0, 40.0, 55.0]})),
        # the goal force: the reference-tracking gain (cpf.w_goal is the paper's
        # fixed-point field, used by the paper-literal loop)
        "goal": _fig10_12(_sc(**{"planning.track_time_s": 1.5, "planning.accel_mps2": 1.5})),
    }
    _assert_all_change(base, pert, {"Fig. 10": "dense", "vertical": "dense", "3 s and 7 s": "late",
                                    "Fig. 11(a)": "speeds", "Fig. 12": "goal"})


# ----------------------------------------------------------------------- Fig. 13
def _fig13(sc: Scenario, tmp: Path, seed: int = 0) -> list[dict]:
    prof = replace(R.TINY, fig13_flight_s=6.0)
    return R.fig13_claims(R.run_fig13(sc, tmp, prof, seed, workers=2, progress=False))


def test_fig13_claims_are_computed(tmp_path: Path) -> None:
    dense = {**DENSE, **FREE_GOALS}
    base = _fig13(_sc(**dense), tmp_path / "a")
    # 124 m: switching changes the 5-per-layer t_dur(IPR=1) (at 121 m it did not)
    pert = {"spacing": _fig13(_sc(**{**dense, "aircraft.generator.spacing_m": 124.0}), tmp_path / "b"),
            "seed": _fig13(_sc(**dense), tmp_path / "c", seed=1)}
    _assert_all_change(base, pert, {"with 5": "spacing", "Abstract": "spacing", "": "seed"})


def test_fig13_fleet_is_conflict_free_and_denser() -> None:
    from uamopt.fleet import initial_state

    sc = _sc()
    prev = None
    for n in (5, 20, 30, 50):
        ac, x_max = R.fig13_fleet(sc, n, seed=3)
        s = from_mapping({**instance_mapping(sc), "aircraft": {"list": ac},
                          "airspace": {"x_min_m": 0.0, "x_max_m": x_max}})
        initial_state(s)  # raises InputError if any pair starts in conflict
        low = sorted(a["x_m"] for a in ac if a["layer"] == 1)
        mean_gap = (low[-1] - low[0]) / (n - 1)
        assert prev is None or mean_gap <= prev + 1.0  # non-increasing up to jitter
        prev = mean_gap


def test_fig13_paper_geometry_starts_crowded(tmp_path: Path) -> None:
    """The paper's Fig. 13 placement: N per layer uniformly in [0, 2000] m, in conflict."""
    sc = _sc()
    ac, x_max = R.fig13_aircraft(sc, 20, 4, "paper")
    s = from_mapping({**instance_mapping(sc), "aircraft": ac,
                      "airspace": {"x_min_m": 0.0, "x_max_m": x_max}})
    x, layer, _ = s.initial_aircraft()
    assert x.min() >= 0.0 and x.max() <= 2000.0 and np.bincount(layer)[1:].tolist() == [20, 20]
    prof = replace(R.TINY, fig13_sizes=(20,))
    pooled = R.run_fig13(sc, tmp_path, prof, 0, workers=2, progress=False, geometry="paper")
    assert pooled[(20, "none")]["n_conflicts"] > 0  # 20 in 2000 m cannot start conflict-free
    assert pooled[(20, "none")]["t_dur_ipr1_s"] > 0


def test_unknown_loop_is_refused_before_any_work(tmp_path: Path) -> None:
    from test_fuzz_inputs import assert_refused, run_cli

    code, _, err = run_cli("reproduce", "--quick", "--no-progress", "--loop", "literal",
                           "--out", str(tmp_path / "out"))
    assert_refused(code, err, "reproduce --loop literal")
    assert "--loop" in err and "consistent" in err
    assert not (tmp_path / "out").exists()


def test_paper_loop_scenario_is_the_paper_literal_loop() -> None:
    from uamopt.scenario import paper_literal_loop

    sc = _sc()
    assert R.loop_scenario(sc, "consistent") is sc
    assert R.loop_scenario(sc, "paper") == paper_literal_loop(sc)
    assert RR._paper_loop_changes(sc)["planning.reach"] == ["dynamics", "paper"]
