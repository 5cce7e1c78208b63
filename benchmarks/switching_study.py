"""Layer-switching policies on the paper's Fig. 13 geometry: the table of docs/simulator.md.

    python benchmarks/switching_study.py [--sizes 5,20,30,50] [--seeds 10] [--duration 30]
        [--planner none] [--workers 2] [--policies none,...] [--defer-s 1.0]
        [--out out/switching-study]

Instances: ``n`` aircraft per layer (low and high) placed uniformly in [0, 2000] m
(``aircraft.generator.placement = "uniform"``, generator seed = run seed), starting in
conflict where they must (``allow_start_in_conflict``), airspace 4000 m long so nobody
leaves within 30 s; gradient policy; simulator seed = run seed. Policies: no switching,
``paper-text``, ``paper-listing``, ``gap-checked``, ``assignment``.

The assignment MILP gets :data:`STUDY_TIME_LIMIT_S` (the schema's largest) instead of the
interactive default (50 ms): a decision that times out falls back to Alg. 3, and on a
loaded machine the 50 ms bind, so the table would measure the load, not the model. The
fallbacks that remain are counted in the table (``fallbacks``). ``--defer-s`` sets the
assignment's ``assignment_defer_s`` (comma-separated delays [s], ``""`` for none: decide
about now only; default the schema's), to see what the deferred options change.

Per (n, policy) over the seeds: t_dur(IPR=1) (max and median over seeds), total conflict
time (mean), the smallest 3-D separation (min over seeds; overall and during manoeuvres),
switches, assignment fallbacks and solve times, and the number of runs whose
``events.jsonl``-style conflict episodes differ from the metrics' recomputation (must be
0). Writes ``runs.json`` and ``table.md`` into ``--out`` and prints the table.
"""

from __future__ import annotations

import argparse
import json
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

POLICIES = ("none", "paper-text", "paper-listing", "gap-checked", "assignment")
#: HiGHS time limit per assignment decision in the study [s] (does not bind: see above).
STUDY_TIME_LIMIT_S = 10.0


def scenario(n: int, seed: int, policy: str, duration_s: float,
             defer_s: tuple[float, ...] | None = None):
    from uamopt.scenario import Scenario

    defer = {} if defer_s is None else {"assignment_defer_s": defer_s}
    return Scenario.model_validate({
        "time": {"duration_s": duration_s},
        "airspace": {"x_max_m": 4000.0},
        "layer_switching": {"enabled": policy != "none",
                            "policy": "paper-text" if policy == "none" else policy,
                            "assignment_time_limit_s": STUDY_TIME_LIMIT_S, **defer},
        "aircraft": {"allow_start_in_conflict": True,
                     "generator": {"placement": "uniform", "range_m": [0.0, 2000.0],
                                   "n_per_layer": n, "seed": seed}}})


def event_episodes(log) -> list[tuple[int, int, int]]:
    """(pair code, start step, samples) of every episode, from the events alone."""
    n, dt = log.n_aircraft, log.dt_s
    start, out = {}, []
    for e in log.events:
        if "leader" not in e:
            continue
        a, b = sorted((e["aircraft"], e["leader"]))
        c = a * n + b
        if e["type"] == "conflict_start":
            start[c] = e["step"]
        elif e["type"] in ("conflict_end", "conflict_open_at_end"):
            out.append((c, start.pop(c), round(e["duration_s"] / dt)))
    return sorted(out)


def run_one(args) -> dict:
    n, seed, policy, duration_s, planner, defer_s = args
    from uamopt.sim import Simulator, metrics

    sc = scenario(n, seed, policy, duration_s, defer_s)
    log = Simulator(sc, planner=planner, seed=seed).run()
    m = metrics.summary(log)
    codes = metrics.trace_conflicts(log.pos, log.vel, log.active, log.d_safe,
                                    c_vert_s=log.c_vert_s, vertical_min_m=log.vertical_min_m)
    mine = sorted((e["code"], e["start"], e["n_samples"]) for e in metrics.episodes(codes, log.dt_s))
    dec = [e for e in log.events if e["type"] == "decision"]
    return dict(n=n, seed=seed, policy=policy, t_dur_ipr1_s=m["t_dur_ipr1_s"],
                total_conflict_s=m["total_conflict_s"], n_conflicts=m["n_conflicts"],
                min_sep_3d_m=m["min_separation_3d_m"],
                min_sep_3d_switching_m=m["min_separation_3d_switching_m"],
                n_switches=m["n_layer_switches_started"],
                n_fallbacks=m["n_assignment_fallbacks"],
                solve_ms=[1e3 * e["solve_time_s"] for e in dec],
                n_candidates=[e["n_candidates"] for e in dec],
                episode_differences=int(mine != event_episodes(log)))


def _min(vals):
    v = [x for x in vals if x is not None]
    return min(v) if v else None


def table(runs: list[dict]) -> str:
    sizes = sorted({r["n"] for r in runs})
    lines = ["| N/layer | policy | t_dur(IPR=1) max [s] | median [s] | total conflict time, "
             "mean [pair-s] | min 3-D sep. [m] | min 3-D sep. in manoeuvres [m] | switches "
             "(mean) | fallbacks | solve ms (median / max) | event≠metric runs |",
             "|---|---|---|---|---|---|---|---|---|---|---|"]
    for n in sizes:
        for p in POLICIES:
            rs = [r for r in runs if r["n"] == n and r["policy"] == p]
            if not rs:
                continue
            td = [r["t_dur_ipr1_s"] for r in rs]
            ms = [t for r in rs for t in r["solve_ms"]]
            sw = _min([r["min_sep_3d_switching_m"] for r in rs])
            solve = f"{np.median(ms):.1f} / {max(ms):.1f}" if ms else "–"
            lines.append(
                f"| {n} | {p} | {max(td):.1f} | {np.median(td):.1f} | "
                f"{np.mean([r['total_conflict_s'] for r in rs]):.1f} | "
                f"{_min([r['min_sep_3d_m'] for r in rs]):.1f} | "
                f"{'–' if sw is None else f'{sw:.1f}'} | "
                f"{np.mean([r['n_switches'] for r in rs]):.1f} | "
                f"{sum(r['n_fallbacks'] for r in rs)} | {solve} | "
                f"{sum(r['episode_differences'] for r in rs)} |")
    return "\n".join(lines) + "\n"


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
