"""The consistent loop's targets (issue 10), measured on the paper scenario.

For every policy x planner x seed (the run's seed and the traffic generator's): goals outside the reachable set, position error at
the due time (p95), in-layer comfort after t = 2 s (p95 |a|, RMS jerk, share of time at
>= 0.9 a_max), the mean rate with the planner and over the same flight with
``--planner none``, the planner's share of the wall time, and the followers' excess gap
(gap - d_safe) at the last full-fleet sample over its start value with the planner and
without (``gap``, ``gap0``: how much the attractive field still closes the gaps,
docs/planning.md). Usage::

    python benchmarks/loop_targets.py [--policies gradient,qp] [--planners lattice,pso]
        [--seeds 0,1,2,3,4] [--paper-loop]
"""

from __future__ import annotations

import argparse
import time

import numpy as np
from cpf_defaults_sweep import excess_gap  # benchmarks/ is the script's directory

from uamopt import scenario
from uamopt.sim import Simulator, metrics


def fly(sc, policy: str, planner: str, seed: int) -> tuple[object, float, float]:
    sim = Simulator(sc, policy=policy, planner=planner, seed=seed)
    t0 = time.perf_counter()
    log = sim.run()
    wall = time.perf_counter() - t0
    return log, wall, float(sum(s["solve_time_s"] for s in log.slots))


def gap_ratio(log) -> float:
    """Followers' mean excess gap at the last full-fleet sample over its start value."""
    last = int(np.max(np.flatnonzero(log.active.sum(axis=1) == log.n_aircraft)))
    return excess_gap(log, last) / excess_gap(log, 0)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--policies", default="gradient,qp")
    ap.add_argument("--planners", default="lattice,pso")
    ap.add_argument("--seeds", default="0,1,2,3,4")
    ap.add_argument("--paper-loop", action="store_true", help="the paper-literal loop")
    a = ap.parse_args()
    sc0 = scenario.default()
    a_max = sc0.dynamics.a_max_mps2
    print(f"{'policy':<9}{'planner':<9}{'seed':>4}{'reach':>6}{'due p95':>9}{'p95|a|':>8}"
          f"{'jerk':>7}{'>=.9':>7}{'rate':>8}{'none':>8}{'gain %':>8}{'plan %':>7}"
          f"{'gap':>6}{'gap0':>6}")
    for policy in a.policies.split(","):
        for seed in (int(s) for s in a.seeds.split(",")):
            # seed s: the run's seed and the traffic generator's (initial jitter)
            sc = scenario.from_mapping({"schema": "uamopt.problem/1",
                                        "aircraft": {"generator": {"seed": seed}}})
            if a.paper_loop:
                sc = scenario.paper_literal_loop(sc)
            base, _, _ = fly(sc, policy, "none", seed)
            r0 = metrics.mean_rate(base)
            g0 = gap_ratio(base)
            for planner in a.planners.split(","):
                log, wall, t_plan = fly(sc, policy, planner, seed)
                gt = metrics.goal_tracking(log)
                c = metrics.comfort(log, a_max)["in_layer"]
                r1 = metrics.mean_rate(log)
                g = metrics.rate_gain(r1, r0)
                p95 = gt["p95_error_m"]
                print(f"{policy:<9}{planner:<9}{seed:>4}{gt['out_of_reach']:>6}"
                      f"{(p95 if p95 is not None else float('nan')):>9.3f}"
                      f"{c['p95_accel_mps2']:>8.3f}{c['rms_jerk_mps3']:>7.3f}"
                      f"{100 * c['share_near_max']:>6.2f}%{r1 / 1e6:>8.3f}{r0 / 1e6:>8.3f}"
                      f"{100 * g:>8.3f}{100 * t_plan / wall:>7.1f}{gap_ratio(log):>6.2f}{g0:>6.2f}",
                      flush=True)


if __name__ == "__main__":
    main()
