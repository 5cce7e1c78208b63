"""Our vectorised PSO against pyswarms' GlobalBestPSO on the same P4 objective.

Same objective callable (``P4Model.evaluate_batch`` of problems/p4/airborne-pi3.toml),
same budget (30 particles, 30 x 51 objective evaluations each: our 50 iterations
evaluate the initial swarm and then once per iteration; pyswarms evaluates at the top
of each of its iterations, so it gets ``iters = iterations + 1``), same coefficients
(w, c1, c2), same per-coordinate velocity clamp (0.5 x box width) and initial velocity
range, uniform initialisation in the box for both, clipping onto the box (pyswarms
``bh_strategy="nearest"``; ours also zeroes the clipped velocity component, pyswarms has
no such option: its ``vh_strategy="zero"`` looks at the already-clipped position, so it
never fires), seeds 0..K-1 (pyswarms draws from numpy's global generator, seeded per
run). pyswarms has no constraints, so the objective it sees carries an exact penalty
1e6 * violation (the C3 band of 1 mm); ours uses Deb's rules; both are scored by that
penalised value. Time is wall time per run (ours: ``backends.get("pso").solve``, with its
settings check and the model's own re-evaluation of the result; pyswarms: constructor plus
``optimize``). The two alternate run by run, the first of each pair alternating, for
``--rounds`` rounds; the speed-up is reported per round (ratio of the medians over the
seeds) with its spread over the rounds. The objective's own share of a run (the
``(iterations + 1)`` calls, timed alone) is reported beside it, because it bounds the
ratio. pyswarms is not a dependency: ``pip install pyswarms`` to run this. Usage::

    python benchmarks/bench_pso_vs_pyswarms.py [--seeds 20] [--rounds 5]
        [--particles 30] [--iterations 50] [--problem FILE]
"""

from __future__ import annotations

import argparse
import logging
import statistics
import time
from pathlib import Path

import numpy as np

from uamopt import backends, formulations, scenario
from uamopt.backends import pso_

ROOT = Path(__file__).resolve().parents[1]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=20)
    ap.add_argument("--rounds", type=int, default=5)
    ap.add_argument("--particles", type=int, default=30)
    ap.add_argument("--iterations", type=int, default=50)
    ap.add_argument("--problem", default=str(ROOT / "problems/p4/airborne-pi3.toml"))
    a = ap.parse_args()
    try:
        import pyswarms as ps
    except ImportError:
        raise SystemExit("pyswarms is not installed: pip install pyswarms") from None
    logging.getLogger("pyswarms").setLevel(logging.ERROR)
    m = formulations.build(scenario.load(a.problem))
    lo, hi = m.lower.copy(), m.upper.copy()
    vmax = pso_.DEFAULTS["velocity_clamp"] * (hi - lo)
    opts = {"w": pso_.DEFAULTS["w"], "c1": pso_.DEFAULTS["c1"], "c2": pso_.DEFAULTS["c2"]}
    ours_settings = {"particles": a.particles, "iterations": a.iterations,
                     "init_x0": False, "velocity_clamp": pso_.DEFAULTS["velocity_clamp"],
                     **opts}
    n_eval = a.iterations + 1  # objective calls per run, both

    def penalised(X: np.ndarray) -> np.ndarray:
        f, v = m.evaluate_batch(X)
        return f + 1e6 * v

    def ours(seed: int) -> tuple[float, float]:
        t0 = time.perf_counter()
        r = backends.get("pso").solve(m, {**ours_settings, "seed": seed})  # judged
        t = time.perf_counter() - t0
        return t, r.fun + 1e6 * r.max_violation

    def theirs(seed: int) -> tuple[float, float]:
        np.random.seed(seed)  # pyswarms draws from numpy's global generator
        t0 = time.perf_counter()
        opt = ps.single.GlobalBestPSO(n_particles=a.particles, dimensions=lo.size,
                                      options=opts, bounds=(lo, hi), bh_strategy="nearest",
                                      velocity_clamp=(-vmax, vmax))
        cost, _ = opt.optimize(penalised, iters=n_eval, verbose=False)
        t = time.perf_counter() - t0
        return t, float(cost)

    rng = np.random.default_rng(12345)
    swarms = [lo + rng.random((a.particles, lo.size)) * (hi - lo) for _ in range(n_eval)]

    def objective_alone() -> float:  # the objective's share of one run, timed alone
        t0 = time.perf_counter()
        for X in swarms:
            m.evaluate_batch(X)
        return time.perf_counter() - t0

    ours(0), theirs(0)  # warm-up (imports, caches)
    rounds = []
    for _ in range(a.rounds):
        to, fo, tt, ft, tobj = [], [], [], [], []
        for seed in range(a.seeds):
            pair = (ours, theirs) if seed % 2 == 0 else (theirs, ours)
            res = {fn: fn(seed) for fn in pair}
            to.append(res[ours][0]), fo.append(res[ours][1])
            tt.append(res[theirs][0]), ft.append(res[theirs][1])
            tobj.append(objective_alone())
        rounds.append((statistics.median(to), statistics.median(tt),
                       statistics.median(tobj), fo, ft))

    print(f"{m.name}: {a.particles} particles, {n_eval} objective evaluations of the "
          f"swarm per run, {a.seeds} seeds x {a.rounds} rounds, pyswarms {ps.__version__}")
    print(f"{'round':<6} {'uamopt [ms]':>12} {'pyswarms [ms]':>14} {'speed-up':>9} "
          f"{'objective alone [ms]':>21}")
    for k, (t_o, t_t, t_obj, _, _) in enumerate(rounds):
        print(f"{k:<6} {1e3 * t_o:>12.3f} {1e3 * t_t:>14.3f} {t_t / t_o:>8.2f}x "
              f"{1e3 * t_obj:>21.3f}")
    ratios = sorted(t_t / t_o for t_o, t_t, *_ in rounds)
    t_o = statistics.median(r[0] for r in rounds)
    t_t = statistics.median(r[1] for r in rounds)
    t_obj = statistics.median(r[2] for r in rounds)
    print(f"speed-up (pyswarms / uamopt, median over seeds, per round): median "
          f"{statistics.median(ratios):.2f}x, min {ratios[0]:.2f}x, max {ratios[-1]:.2f}x")
    print(f"objective share of a run: uamopt {t_obj / t_o:.0%}, pyswarms {t_obj / t_t:.0%}; "
          f"ratio of the time outside the objective: {(t_t - t_obj) / (t_o - t_obj):.2f}x")
    fo, ft = rounds[0][3], rounds[0][4]  # seeded: every round gives the same objectives
    print(f"{'':<10} {'median objective':>17} {'best':>11} {'worst':>11}")
    for lab, f in (("uamopt", fo), ("pyswarms", ft)):
        print(f"{lab:<10} {statistics.median(f):>17.3e} {min(f):>11.2e} {max(f):>11.2e}")
    print(f"seeds where uamopt's objective <= pyswarms': "
          f"{sum(o <= t for o, t in zip(fo, ft, strict=True))}/{a.seeds}")


if __name__ == "__main__":
    main()
