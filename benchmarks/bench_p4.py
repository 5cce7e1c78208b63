"""P4 per slot along a flight: PSO (paper budget) vs lattice (exact) vs IPOPT.

The RIS carrier (low layer, 45 m/s) and the served aircraft (high layer, 60 m/s) fly
at their layer speeds; at every large-time-scale slot (chi * dt = 0.5 s) a P4 is built
from their current positions and solved by each backend with its default profile.
Every backend solves each slot ``--repeat`` times in a row and the fastest solve is
its time for the slot (on a shared machine a sub-millisecond call is often preempted;
the minimum filters that out; in a row, so that no backend runs on the caches another
one, e.g. IPOPT's 30 ms, has just evicted; slot by slot, so that a change of the
machine's load hits every backend alike). Reports the median slot time and objective per backend, the
ratio of median times to lattice, and the per-slot ratio (median and range over the
slots). Usage::

    python benchmarks/bench_p4.py [--slots 60] [--xi 0.3333333333333333] [--seed 0]
                                  [--repeat 5]
"""

from __future__ import annotations

import argparse
import math
import statistics
import time

import numpy as np

from uamopt import backends, scenario
from uamopt.formulations.p4 import P4Model


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--slots", type=int, default=60)
    ap.add_argument("--xi", type=float, default=1 / 3)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--repeat", type=int, default=5, help="solves per slot and backend (min)")
    a = ap.parse_args()
    sc = scenario.from_mapping({"schema": "uamopt.problem/1", "ris": {"resolution_xi": a.xi}})
    slot = sc.time.chi * sc.time.dt_s
    hz = sc.planning.horizon_s or slot  # P4 on the reachable set over its horizon
    names = ("lattice", "pso", "ipopt")
    solvers = {n: backends.get(n, "p4") for n in names}
    settings = {n: dict(solvers[n].defaults) for n in names}
    settings["pso"]["seed"] = a.seed
    x_r, x_a = 200.0, 150.0
    rows: dict[str, list[tuple[float, float]]] = {n: [] for n in names}
    zero = {n: 0 for n in names}
    below = 0
    for _ in range(a.slots):
        m = P4Model.from_positions(sc, (x_r, 100.0), (x_a, 200.0), hz, ris_vel=45.0,
                                   ac_vel=60.0)
        res, best = {}, dict.fromkeys(names, math.inf)
        for n in names:
            for _ in range(max(1, a.repeat)):
                t0 = time.perf_counter()
                res[n] = solvers[n].solve(m, settings[n])
                best[n] = min(best[n], time.perf_counter() - t0)
        for n in names:
            rows[n].append((best[n], res[n].fun))
            zero[n] += res[n].fun <= 1e-12
        below += any(res[n].fun < res["lattice"].fun - 1e-15 for n in ("pso", "ipopt"))
        x_r, x_a = x_r + 45.0 * slot, x_a + 60.0 * slot  # nominal flight to the next slot
    t_med = {n: statistics.median(t for t, _ in rows[n]) for n in names}
    f_med = {n: statistics.median(f for _, f in rows[n]) for n in names}
    print(f"P4 per slot, {a.slots} slots, xi = {a.xi:.6g} (resolution {a.xi:.4g} pi), "
          f"horizon {hz:g} s; PSO {settings['pso']['particles']} x "
          f"{settings['pso']['iterations']}, seed {a.seed}")
    print(f"{'backend':<8} {'median time [ms]':>17} {'time / lattice':>15} "
          f"{'per slot: median (range)':>26} {'median objective':>17} "
          f"{'slots at 0 (<=1e-12)':>21}")
    t_lat = np.array([t for t, _ in rows["lattice"]])
    for n in names:
        per = np.array([t for t, _ in rows[n]]) / t_lat
        print(f"{n:<8} {1e3 * t_med[n]:>17.3f} {t_med[n] / t_med['lattice']:>15.2f} "
              f"{np.median(per):>12.2f} ({per.min():.2f}-{per.max():.2f}) "
              f"{f_med[n]:>17.3e} {zero[n]:>14d}/{a.slots}")
    print(f"slots where PSO or IPOPT beat lattice: {below}")


if __name__ == "__main__":
    np.seterr(all="ignore")
    main()
