"""Per-decision time of the ``assignment`` switching policy, one run.

    python benchmarks/bench_assignment.py [--sizes 5,20,50] [--duration 10] [--seed 0]

Paper geometry (n aircraft per layer uniformly in [0, 2000] m, starting in conflict),
planner none. For every decision step the simulator logs the prediction time (sampling
the 3-D rule along every option, :func:`uamopt.control.assignment.predict`), and the
MILP's time (building it + HiGHS through ``scipy.optimize.milp``); reported as median /
90th percentile / max [ms] with the problem size. The issue's target is the MILP solve
(build + HiGHS) <= 10 ms per decision at 50 per layer.
"""

from __future__ import annotations

import argparse

import numpy as np

from uamopt.scenario import Scenario
from uamopt.sim import Simulator


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--sizes", default="5,20,50")
    ap.add_argument("--duration", type=float, default=10.0)
    ap.add_argument("--seed", type=int, default=0)
    a = ap.parse_args()
    print(f"{'N/layer':>7} {'decisions':>9} {'cand':>5} {'vars':>5} "
          f"{'MILP ms med/p90/max':>22} {'HiGHS ms med':>12} {'predict ms med/max':>19}")
    for n in map(int, a.sizes.split(",")):
        sc = Scenario.model_validate({
            "time": {"duration_s": a.duration}, "airspace": {"x_max_m": 4000.0},
            "layer_switching": {"policy": "assignment"},
            "aircraft": {"allow_start_in_conflict": True,
                         "generator": {"placement": "uniform", "n_per_layer": n,
                                       "seed": a.seed}}})
        log = Simulator(sc, planner="none", policy="gradient", seed=a.seed).run()
        d = log.events_of("decision")
        if not d:
            print(f"{n:>7} no decision")
            continue
        solve = 1e3 * np.array([e["solve_time_s"] for e in d])
        milp = 1e3 * np.array([e["milp_time_s"] for e in d])
        pred = 1e3 * np.array([e["predict_time_s"] for e in d])
        p = np.percentile(solve, [50, 90, 100])
        print(f"{n:>7} {len(d):>9} {np.mean([e['n_candidates'] for e in d]):>5.0f} "
              f"{np.mean([e['n_vars'] for e in d]):>5.0f} "
              f"{p[0]:>8.1f} /{p[1]:>5.1f} /{p[2]:>6.1f} {np.median(milp):>12.1f} "
              f"{np.median(pred):>9.1f} /{pred.max():>7.1f}")


if __name__ == "__main__":
    main()
