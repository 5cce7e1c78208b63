"""Per-decision time of the ``assignment`` switching policy: prediction + MILP.

    python benchmarks/bench_assignment.py [--sizes 5,20,50] [--duration 10] [--seed 0]
        [--repeat 3]

Paper geometry (n aircraft per layer uniformly in [0, 2000] m, starting in conflict),
planner none. The flight records every decision: the state it was taken from and the
MILP's inputs. Each is replayed ``--repeat`` times, interleaved:

* the whole decision, :meth:`uamopt.control.layer_switch.LayerSwitcher.decide` on the
  recorded state (the prediction, :func:`uamopt.control.assignment.predict` and the code
  around it, then the MILP as the policy solves it);
* the MILP alone, two ways on the identical instance: as the policy does (by parts:
  forced stays, components, enumeration or HiGHS) and as one HiGHS call over everything
  (the reference), both with a 10 s time limit (:data:`LIMIT_S`). Their objectives must
  agree (1e-9 relative): printed per size, with the number of instances whose choice
  differs (a tie: same objective, another optimum).

Reported per size: median / 95th percentile / max [ms] of the whole decision, its
prediction part and the MILP (both ways), in wall-clock and in CPU time of this process
(``time.process_time``; less sensitive to other jobs on a shared machine). The issue's
target is <= 10 ms per decision at 50 per layer. Repeat and read the ranges.

The decisions are replayed in their order by one switcher, as in the flight: the
deferred options' CPF flight (:meth:`~uamopt.control.layer_switch.LayerSwitcher.flown`)
goes on from the previous decision's when nothing changed in between (one step), and is
flown whole after a switch started. Printed: the CPF steps flown per decision, and the
decision time split by that (a whole flight is most of the 95th percentile).
"""

from __future__ import annotations

import argparse
import copy
import time

import numpy as np

import uamopt.control.assignment as assignment
from uamopt.control.layer_switch import LayerSwitcher
from uamopt.scenario import Scenario
from uamopt.sim import Simulator


def scenario(n: int, duration_s: float, seed: int) -> Scenario:
    return Scenario.model_validate({
        "time": {"duration_s": duration_s}, "airspace": {"x_max_m": 4000.0},
        "layer_switching": {"policy": "assignment"},
        "aircraft": {"allow_start_in_conflict": True,
                     "generator": {"placement": "uniform", "n_per_layer": n, "seed": seed}}})


#: HiGHS time limit of the replayed MILPs [s]: generous, so that on a loaded machine the
#: reference is not cut short and the objectives can be compared on every instance.
LIMIT_S = 10.0


def record(n: int, duration_s: float, seed: int):
    """Fly the instance; returns the scenario, the recorded decision states
    ``(state, pairs, d_safe)`` and the MILP inputs of each decision."""
    sc = scenario(n, duration_s, seed)
    states, calls = [], []
    decide, solve = LayerSwitcher.decide, assignment.solve_assignment

    def spy_decide(self, st, pairs, d_safe):
        states.append((copy.deepcopy(st), copy.deepcopy(pairs), np.array(d_safe)))
        return decide(self, st, pairs, d_safe)

    def spy_solve(**kw):
        calls.append(kw)
        return solve(**kw)

    LayerSwitcher.decide, assignment.solve_assignment = spy_decide, spy_solve
    try:
        Simulator(sc, planner="none", policy="gradient", seed=seed).run()
    finally:
        LayerSwitcher.decide, assignment.solve_assignment = decide, solve
    return sc, states, calls


def _objective(d, kw) -> float:
    return d.predicted_conflict_s + kw["switch_cost_s"] * int(np.count_nonzero(d.target >= 0))


def _fmt(x) -> str:
    p = np.percentile(x, [50, 95, 100])
    return f"{p[0]:6.2f} /{p[1]:6.2f} /{p[2]:6.2f}"


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--sizes", default="5,20,50")
    ap.add_argument("--duration", type=float, default=10.0)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--repeat", type=int, default=3)
    a = ap.parse_args()
    solve = assignment.solve_assignment
    for n in map(int, a.sizes.split(",")):
        sc, states, calls = record(n, a.duration, a.seed)
        if not calls:
            print(f"N={n}: no decision")
            continue
        sw = LayerSwitcher(sc)
        keys = ("decision", "prediction", "MILP by parts", "MILP one call")
        wall: dict[str, list[float]] = {k: [] for k in keys}
        cpu: dict[str, list[float]] = {k: [] for k in keys}
        inner: list[tuple[float, float]] = []

        def timed_solve(inner=inner, **kw):
            c0, t0 = time.process_time(), time.perf_counter()
            d = solve(**kw)
            inner.append((time.perf_counter() - t0, time.process_time() - c0))
            return d

        steps = [0]  # CPF steps the deferred options' flight took in this decision
        fly = sw._fly_step

        def counted(s, policy, fly=fly, steps=steps):
            steps[0] += 1
            fly(s, policy)

        sw._fly_step = counted  # type: ignore[method-assign]
        flew: list[int] = []
        worst, differ, n_ok = 0.0, 0, 0
        for rep in range(a.repeat):
            for (st, pairs, ds), kw in zip(states, calls):  # interleaved: same load for all
                assignment.solve_assignment = timed_solve
                steps[0] = 0
                try:
                    c0, t0 = time.process_time(), time.perf_counter()
                    sw.decide(st, pairs, ds)
                    w, c = time.perf_counter() - t0, time.process_time() - c0
                finally:
                    assignment.solve_assignment = solve
                mw, mc = inner.pop()
                flew.append(steps[0])
                wall["decision"].append(1e3 * w)
                cpu["decision"].append(1e3 * c)
                wall["prediction"].append(1e3 * (w - mw))
                cpu["prediction"].append(1e3 * (c - mc))
                got = {}
                for key, way in (("MILP by parts", True), ("MILP one call", False)):
                    c0, t0 = time.process_time(), time.perf_counter()
                    got[way] = solve(**{**kw, "time_limit_s": LIMIT_S}, decompose=way)
                    wall[key].append(1e3 * (time.perf_counter() - t0))
                    cpu[key].append(1e3 * (time.process_time() - c0))
                if rep == 0 and got[True].ok and got[False].ok:
                    o1, o0 = _objective(got[True], kw), _objective(got[False], kw)
                    worst = max(worst, abs(o1 - o0) / max(1.0, abs(o0)))
                    differ += not np.array_equal(got[True].target, got[False].target)
                    n_ok += 1
        ex = [solve(**kw) for kw in calls]
        print(f"N={n}/layer: {len(calls)} decisions, {np.mean([k['n_cand'] for k in calls]):.0f} "
              f"candidates, {np.mean([e.n_vars for e in ex]):.0f} MILP variables; by parts "
              f"{np.mean([e.extras.get('n_free', np.nan) for e in ex]):.1f} candidates left free, largest "
              f"component {max(e.extras.get('largest', -1) for e in ex)}, "
              f"{sum(e.extras.get('n_highs', 1) > 0 for e in ex)} decisions needed HiGHS")
        agree = "agree" if worst <= 1e-9 else "DISAGREE"
        print(f"  objectives by parts vs one call: {agree} on {n_ok} instances (max relative "
              f"difference {worst:.1e}); choice differs (ties) on {differ}")
        print(f"  {'ms median / p95 / max':<22} {'wall':>24} {'CPU':>24}")
        for k in keys:
            print(f"  {k:<22} {_fmt(wall[k]):>24} {_fmt(cpu[k]):>24}")
        fl, dc = np.array(flew), np.array(cpu["decision"])
        split = "; ".join(f"{lab} {np.count_nonzero(m)}, CPU median {np.median(dc[m]):.2f} ms"
                          for lab, m in (("one step or none", fl <= 1), ("more", fl > 1))
                          if np.any(m))
        print(f"  CPF steps flown per decision: mean {fl.mean():.1f}, max {fl.max()}; "
              f"decisions that flew {split}")


if __name__ == "__main__":
    main()
