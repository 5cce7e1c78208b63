"""Per-decision time of the ``assignment`` switching policy.

    python benchmarks/bench_assignment.py [--sizes 5,20,50] [--duration 10] [--seed 0]
        [--repeat 3]

Paper geometry (n aircraft per layer uniformly in [0, 2000] m, starting in conflict),
planner none. Every MILP the flight solves is recorded (its inputs) and solved again
``--repeat`` times, interleaved, two ways on the identical instance: as the policy does
(candidates linked to nobody decided alone, the rest in one HiGHS call) and as one MILP
over everything (the former way). Reported per size: MILP time (build + HiGHS) median /
95th percentile / max [ms] of each way, the ratio of the medians and of the maxima, and
the prediction time logged in the flight (sampling the 3-D rule along every option,
:func:`uamopt.control.assignment.predict`); then the same percentiles in CPU time of
this process (less sensitive to other jobs on a shared machine than wall clock). The
issue's target is the MILP solve <= 10 ms per decision at 50 per layer. Repeat and read
the ranges.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

import uamopt.control.assignment as assignment
from uamopt.scenario import Scenario
from uamopt.sim import Simulator


def record(n: int, duration_s: float, seed: int):
    """Fly the instance; returns the recorded MILP inputs and the flight's decisions."""
    sc = Scenario.model_validate({
        "time": {"duration_s": duration_s}, "airspace": {"x_max_m": 4000.0},
        "layer_switching": {"policy": "assignment"},
        "aircraft": {"allow_start_in_conflict": True,
                     "generator": {"placement": "uniform", "n_per_layer": n, "seed": seed}}})
    calls = []
    solve = assignment.solve_assignment

    def spy(**kw):
        calls.append(kw)
        return solve(**kw)

    assignment.solve_assignment = spy
    try:
        log = Simulator(sc, planner="none", policy="gradient", seed=seed).run()
    finally:
        assignment.solve_assignment = solve
    return calls, log.events_of("decision")


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--sizes", default="5,20,50")
    ap.add_argument("--duration", type=float, default=10.0)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--repeat", type=int, default=3)
    a = ap.parse_args()
    print(f"{'N/layer':>7} {'MILPs':>5} {'cand':>5} {'vars':>5} {'joint':>5} "
          f"{'policy ms med/p95/max':>22} {'one MILP ms med/p95/max':>24} "
          f"{'ratio med/max':>13} {'predict ms med/max':>19}")
    for n in map(int, a.sizes.split(",")):
        calls, dec = record(n, a.duration, a.seed)
        if not calls:
            print(f"{n:>7} no decision")
            continue
        t = {True: [], False: []}
        cpu = {True: [], False: []}
        joint = []
        for _ in range(a.repeat):
            for kw in calls:
                for way in (True, False):  # interleaved: same load for both
                    c0, t0 = time.process_time(), time.perf_counter()
                    d = assignment.solve_assignment(**kw, decompose=way)
                    t[way].append(1e3 * (time.perf_counter() - t0))
                    cpu[way].append(1e3 * (time.process_time() - c0))
                    if way:
                        joint.append(d.extras["n_joint"])
        p = {w: np.percentile(t[w], [50, 95, 100]) for w in t}
        pc = {w: np.percentile(cpu[w], [50, 95, 100]) for w in cpu}
        pred = 1e3 * np.array([e["predict_time_s"] for e in dec])
        print(f"{n:>7} {len(calls):>5} {np.mean([c['n_cand'] for c in calls]):>5.0f} "
              f"{np.mean([e['n_vars'] for e in dec]):>5.0f} {np.mean(joint):>5.0f} "
              f"{p[True][0]:>8.2f} /{p[True][1]:>5.2f} /{p[True][2]:>6.2f} "
              f"{p[False][0]:>9.2f} /{p[False][1]:>5.2f} /{p[False][2]:>6.2f} "
              f"{p[False][0] / p[True][0]:>6.1f} /{p[False][2] / p[True][2]:>5.1f} "
              f"{np.median(pred):>9.1f} /{pred.max():>7.1f}")
        print(f"{'':>7} CPU time [ms]: policy {pc[True][0]:.2f} / {pc[True][1]:.2f} / "
              f"{pc[True][2]:.2f}, one MILP {pc[False][0]:.2f} / {pc[False][1]:.2f} / "
              f"{pc[False][2]:.2f}")


if __name__ == "__main__":
    main()
