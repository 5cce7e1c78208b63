"""P4 per slot along a flight: PSO (paper budget) vs lattice (exact) vs IPOPT.

The RIS carrier (low layer, 45 m/s) and the served aircraft (high layer, 60 m/s) fly
at their layer speeds; at every large-time-scale slot (chi * dt = 0.5 s) a P4 is built
from their current positions and solved by each backend with its default profile.
Every backend solves each slot ``--repeat`` times in a row, each time on a freshly built
model (built untimed: in the loop a slot's model is solved once, so nothing a model
caches may carry over), and the fastest solve is its time for the slot (CPU time, ``time.process_time``: a sub-millisecond call on a
shared machine is often preempted, and the minimum filters out the rest; in a row, so
that no backend runs on the caches another one, e.g. IPOPT's 30 ms, has just evicted;
slot by slot, so that a change of the machine's load hits every backend alike).

Reports the median slot time and objective per backend, the ratio of median times to
lattice, the per-slot ratio (median and range over the slots), and, first, the
issue's target: the *smallest* per-slot ratio PSO / lattice (>= 10x in every slot),
with the slowest slots and the lattice path each took (lattice point reachable or the
exact minimum of f; how many optimal targets, i.e. whether the capacity tie-break
ran). ``--runs N`` repeats the whole flight and gives the range over the runs.
Usage::

    python benchmarks/bench_p4.py [--slots 60] [--xi 0.3333333333333333] [--seed 0]
                                  [--repeat 5] [--runs 1] [--worst 5]
"""

from __future__ import annotations

import argparse
import math
import statistics
import time

import numpy as np

from uamopt import backends, scenario
from uamopt.formulations.p4 import P4Model

TARGET_RATIO = 10.0  # issue 12: the exact P4 at least 10x faster than PSO in every slot
NAMES = ("lattice", "pso", "ipopt")


def lattice_path(res) -> str:
    """Which way the lattice solve went (from its certificate)."""
    ex = res.extras
    kind = "lattice point" if ex["certificate"].startswith("lattice") else "min of f"
    n = len(ex.get("targets_J", ()))
    return f"{kind}, {n} target{'s' if n != 1 else ''}" + (" (capacity tie-break)" if n > 1 else "")


def fly(sc, a: argparse.Namespace) -> dict:
    """One flight: per slot and backend the fastest of ``repeat`` solves and the objective."""
    slot = sc.time.chi * sc.time.dt_s
    hz = sc.planning.horizon_s or slot  # P4 on the reachable set over its horizon
    solvers = {n: backends.get(n, "p4") for n in NAMES}
    settings = {n: dict(solvers[n].defaults) for n in NAMES}
    settings["pso"]["seed"] = a.seed
    x_r, x_a = 200.0, 150.0
    out: dict = {"t": {n: [] for n in NAMES}, "f": {n: [] for n in NAMES}, "path": [],
                 "settings": settings, "horizon": hz}
    for _ in range(a.slots):
        where = ((x_r, 100.0), (x_a, 200.0), hz)
        for n in NAMES:
            best = math.inf
            for _ in range(max(1, a.repeat)):
                # a fresh model per solve (built untimed): in the loop every slot's model
                # is solved once, so a backend must not profit from what a model caches
                m = P4Model.from_positions(sc, *where, ris_vel=45.0, ac_vel=60.0)
                t0 = time.process_time()
                res = solvers[n].solve(m, settings[n])
                best = min(best, time.process_time() - t0)
            out["t"][n].append(best)
            out["f"][n].append(res.fun)
            if n == "lattice":
                out["path"].append(lattice_path(res))
        x_r, x_a = x_r + 45.0 * slot, x_a + 60.0 * slot  # nominal flight to the next slot
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--slots", type=int, default=60)
    ap.add_argument("--xi", type=float, default=1 / 3)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--repeat", type=int, default=5, help="solves per slot and backend (min)")
    ap.add_argument("--runs", type=int, default=1, help="whole flights (ranges over them)")
    ap.add_argument("--worst", type=int, default=5, help="slowest slots listed")
    a = ap.parse_args()
    sc = scenario.from_mapping({"schema": "uamopt.problem/1", "ris": {"resolution_xi": a.xi}})
    runs = [fly(sc, a) for _ in range(max(1, a.runs))]
    r0 = runs[0]
    st = r0["settings"]
    print(f"P4 per slot, {a.slots} slots, xi = {a.xi:.6g} (resolution {a.xi:.4g} pi), "
          f"horizon {r0['horizon']:g} s; PSO {st['pso']['particles']} x "
          f"{st['pso']['iterations']}, seed {a.seed}; CPU time, min of {a.repeat} per slot")
    mins = []
    for i, r in enumerate(runs):
        per = np.array(r["t"]["pso"]) / np.array(r["t"]["lattice"])
        k = int(np.argmin(per))
        mins.append(float(per[k]))
        held = "holds" if per[k] >= TARGET_RATIO else "does NOT hold"
        print(f"run {i + 1}: min per-slot ratio PSO / lattice {per[k]:.2f}x at slot {k} "
              f"({r['path'][k]}); median {np.median(per):.2f}x; "
              f"target >= {TARGET_RATIO:g}x in every slot {held}")
        if i == 0:
            print("  slowest slots (lowest ratio), run 1:")
            for j in np.argsort(per)[:max(0, a.worst)]:
                print(f"    slot {j:3d}: {per[j]:6.2f}x  lattice {1e6 * r['t']['lattice'][j]:7.1f} us"
                      f"  pso {1e6 * r['t']['pso'][j]:7.1f} us  {r['path'][j]}")
    if len(runs) > 1:
        print(f"min per-slot ratio over {len(runs)} runs: {min(mins):.2f}-{max(mins):.2f}x")
    print(f"{'backend':<8} {'median time [ms]':>17} {'time / lattice':>15} "
          f"{'per slot: median (range)':>26} {'median objective':>17} "
          f"{'slots at 0 (<=1e-12)':>21}")
    t_lat = np.array(r0["t"]["lattice"])
    t_med = {n: statistics.median(r0["t"][n]) for n in NAMES}
    for n in NAMES:
        per = np.array(r0["t"][n]) / t_lat
        zero = sum(f <= 1e-12 for f in r0["f"][n])
        print(f"{n:<8} {1e3 * t_med[n]:>17.3f} {t_med[n] / t_med['lattice']:>15.2f} "
              f"{np.median(per):>12.2f} ({per.min():.2f}-{per.max():.2f}) "
              f"{statistics.median(r0['f'][n]):>17.3e} {zero:>14d}/{a.slots}")
    below = sum(any(r0["f"][n][i] < r0["f"]["lattice"][i] - 1e-15 for n in ("pso", "ipopt"))
                for i in range(a.slots))
    print(f"slots where PSO or IPOPT beat lattice: {below}")


if __name__ == "__main__":
    np.seterr(all="ignore")
    main()
