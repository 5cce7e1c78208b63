"""The five-policy table of ``uamopt reproduce`` (report.md, "Fig. 13 geometry: the five
switching policies") for chosen fleet sizes only, with the per-seed t_dur(IPR=1).

    python benchmarks/fig13_policy_table.py [--sizes 5] [--seeds 10] [--duration 30]
        [--planner pso] [--workers 1] [--out out/fig13-policies]

The instances and studies are reproduce's own (``uamopt.study.reproduce.run_fig13`` on
the paper geometry: the default scenario, N per layer uniformly in [0, 2000] m, airspace
3350 m, placement seeds 0..seeds-1, simulator seed 0, the full profile's 30 s and planner
pso by default), so the rows are those of a full ``uamopt reproduce`` at the same sizes;
only the sizes (and optionally seeds, flight time, planner) differ. The study is resumable:
``--out`` keeps its results, so a second run with the same arguments only reads them.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from uamopt.scenario import default
from uamopt.study.policy_table import POLICIES, policy_table
from uamopt.study.reproduce import run_fig13
from uamopt.study.reproduce.config import FULL, Profile


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--sizes", default="5", help="N per layer, comma-separated")
    ap.add_argument("--seeds", type=int, default=FULL.fig13_seeds)
    ap.add_argument("--duration", type=float, default=FULL.fig13_flight_s)
    ap.add_argument("--planner", default=FULL.planner)
    ap.add_argument("--workers", type=int, default=1)
    ap.add_argument("--out", default="out/fig13-policies")
    a = ap.parse_args()
    prof = Profile("full", flight_s=FULL.flight_s, n_seeds_flights=FULL.n_seeds_flights,
                   fig13_flight_s=a.duration, fig13_seeds=a.seeds, delay_quick=False,
                   fig13_sizes=tuple(int(s) for s in a.sizes.split(",")), planner=a.planner)
    pooled = run_fig13(default(), Path(a.out), prof, 0, workers=a.workers, progress=False,
                       geometry="paper")
    print("\n".join(policy_table(pooled)))
    print("\nt_dur(IPR=1) per placement seed [s]:")
    for key in sorted(pooled, key=lambda k: (k[0], POLICIES.index(k[1]))):
        per = pooled[key]["t_dur_ipr1_per_seed_s"]
        print(f"  N={key[0]} {key[1]:>13}: " + " ".join(f"{v:.1f}" for v in per))


if __name__ == "__main__":
    main()
