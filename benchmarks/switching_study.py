"""Layer-switching policies on the paper's Fig. 13 geometry: the table of docs/simulator.md.

    python benchmarks/switching_study.py [--sizes 5,20,30,50] [--seeds 10] [--duration 30]
        [--planner none] [--workers 2] [--policies none,...] [--defer-s 1.0]
        [--out out/switching-study]

Instances: ``n`` aircraft per layer (low and high) placed uniformly in [0, 2000] m
(``aircraft.generator.placement = "uniform"``, generator seed = run seed), starting in
conflict where they must (``allow_start_in_conflict``), airspace 4000 m long so nobody
leaves within 30 s; gradient policy; simulator seed = run seed. Policies: no switching,
``paper-text``, ``paper-listing``, ``gap-checked``, ``assignment``.

The assignment MILP gets ``uamopt.study.policy_table.STUDY_TIME_LIMIT_S`` (the schema's
largest) instead of the interactive default (50 ms): a decision that times out falls
back to Alg. 3, and on a loaded machine the 50 ms bind, so the table would measure the
load, not the model. The fallbacks that remain are counted in the table (``fallbacks``). ``--defer-s`` sets the
assignment's ``assignment_defer_s`` (comma-separated delays [s], ``""`` for none: decide
about now only; default the schema's), to see what the deferred options change.

Per (n, policy) over the seeds: t_dur(IPR=1) (max and median over seeds), total conflict
time (mean), the smallest 3-D separation (min over seeds; overall and during manoeuvres),
switches, assignment fallbacks and solve times, and the number of runs whose
``events.jsonl``-style conflict episodes differ from the metrics' recomputation (must be
0); the measures and the table are ``uamopt.study.policy_table``'s, as in ``report.md`` of
``uamopt reproduce``. Writes ``runs.json`` and ``table.md`` into ``--out`` and prints the table.
"""

from __future__ import annotations

import argparse
import json
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

from uamopt.study.policy_table import (  # the table's one home (report.md uses it too)
    POLICIES,
    STUDY_TIME_LIMIT_S,
    policy_fields,
    policy_table,
    pool_runs,
    run_measures,
)


def scenario(n: int, seed: int, policy: str, duration_s: float,
             defer_s: tuple[float, ...] | None = None):
    from uamopt.scenario import Scenario

    defer = {} if defer_s is None else {"assignment_defer_s": defer_s}
    return Scenario.model_validate({
        "time": {"duration_s": duration_s},
        "airspace": {"x_max_m": 4000.0},
        "layer_switching": {**policy_fields(policy, STUDY_TIME_LIMIT_S), **defer},
        "aircraft": {"allow_start_in_conflict": True,
                     "generator": {"placement": "uniform", "range_m": [0.0, 2000.0],
                                   "n_per_layer": n, "seed": seed}}})


def run_scenario(sc, planner: str, seed: int) -> dict:
    """One run's measures (:func:`uamopt.study.policy_table.run_measures`) and its
    decisions' solve times and candidates."""
    from uamopt.sim import Simulator, metrics

    log = Simulator(sc, planner=planner, seed=seed).run()
    dec = [e for e in log.events if e["type"] == "decision"]
    return dict(**run_measures(metrics.summary(log)),
                solve_ms=[1e3 * e["solve_time_s"] for e in dec],
                n_candidates=[e["n_candidates"] for e in dec])


def run_one(args) -> dict:
    n, seed, policy, duration_s, planner, defer_s = args
    return dict(n=n, seed=seed, policy=policy,
                **run_scenario(scenario(n, seed, policy, duration_s, defer_s), planner, seed))


def table(runs: list[dict]) -> str:
    keys = sorted({(r["n"], r["policy"]) for r in runs})
    groups = {k: [r for r in runs if (r["n"], r["policy"]) == k] for k in keys}

    def solve(k) -> str:
        ms = [t for r in groups[k] for t in r["solve_ms"]]
        return f"{np.median(ms):.1f} / {max(ms):.1f}" if ms else "–"

    pooled = {k: pool_runs(rs) for k, rs in groups.items()}
    return "\n".join(policy_table(pooled, [("solve ms (median / max)", solve)])) + "\n"


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--sizes", default="5,20,30,50")
    ap.add_argument("--seeds", type=int, default=10)
    ap.add_argument("--duration", type=float, default=30.0)
    ap.add_argument("--planner", default="none")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--policies", default=",".join(POLICIES),
                    help="comma-separated subset of " + ", ".join(POLICIES))
    ap.add_argument("--defer-s", default=None,
                    help="assignment_defer_s, comma-separated [s]; '' for none (default: schema's)")
    ap.add_argument("--out", default="out/switching-study")
    a = ap.parse_args()
    try:
        defer_s = None if a.defer_s is None else tuple(
            float(x) for x in a.defer_s.split(",") if x.strip())
        scenario(5, 0, "assignment", a.duration, defer_s)  # checks the delays
    except ValueError as e:  # pydantic's ValidationError is one
        errs = getattr(e, "errors", None)
        ap.error(f"--defer-s: {a.defer_s!r}: {errs()[0]['msg'] if errs else e}")
    policies = a.policies.split(",")
    unknown = sorted(set(policies) - set(POLICIES))
    if unknown:
        ap.error(f"--policies: unknown {', '.join(unknown)} (choose from {', '.join(POLICIES)})")
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    jobs = [(n, s, p, a.duration, a.planner, defer_s) for n in map(int, a.sizes.split(","))
            for s in range(a.seeds) for p in POLICIES if p in policies]
    with ProcessPoolExecutor(a.workers) as ex:
        runs = list(ex.map(run_one, jobs))
    (out / "runs.json").write_text(json.dumps(runs, indent=1) + "\n")
    t = table(runs)
    (out / "table.md").write_text(t)
    print(t)


if __name__ == "__main__":
    main()
