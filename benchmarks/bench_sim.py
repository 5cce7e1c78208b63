"""Time per simulated step against the number of aircraft, both policies, one run.

    python benchmarks/bench_sim.py [--sizes 100,1000,10000] [--steps 20] [--planner none]
                                   [--repeat 1] [--osqp-max 1000] [--main-job] [--json FILE]

Traffic: N/2 aircraft in each of the low and high layers, 150 m apart (no conflicts at
the start), airspace long enough for all. Every step is the whole simulator step: RIS
assignment and rates, neighbour search, conflict detection, layer switching (Alg. 3),
the policy, limits, integration and the columnar log. Policies: ``gradient``, ``qp``
(its default backend, ``daqp``) and, up to ``--osqp-max`` aircraft, ``qp/osqp-blocks``
(the former default) on the same traffic in the same run.

Reports the median wall time per step (the first step, which sets up the solvers, is
excluded; with ``--repeat R`` the smallest of the R medians, which filters out other
load on a shared machine, and the range of the R medians), microseconds per
aircraft-step, the real-time factor (simulated seconds per wall second), the slope of
log(time) vs log(N) for N >= 100 (1 means linear), the median wall time of the policy
call alone, the median CPU time of the process per step (``time.process_time``: what the
step costs this process, less sensitive to other load on a shared machine than the wall
clock) and its mean (which, unlike the median, includes the steps that run the RIS
assignment, every ``chi``-th), the osqp-blocks / daqp ratios per N (whole step and policy call) and, for the
QP policy, the steps that fell back to the gradient policy and how the QPs
were solved (certified from the cached working set / by DAQP). ``--main-job`` also
times ``uamopt simulate``'s flight (paper scenario, 30 s, gradient policy, lattice
planner) end to end, planner included.
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np

from uamopt import scenario as scenario_mod
from uamopt.control.cpf_qp_policy import CpfQpPolicy
from uamopt.scenario import Scenario
from uamopt.sim import Simulator


def scenario_for(n: int, steps: int) -> Scenario:
    per = max(1, n // 2)
    return Scenario.model_validate({
        "time": {"duration_s": steps * 0.1},
        "airspace": {"x_max_m": 100.0 + per * 150.0 + 10_000.0},
        "aircraft": {"generator": {"n_per_layer": per, "spacing_m": 150.0, "jitter_m": 5.0}},
    })


class _Timed:
    """A policy with the wall time of each of its calls recorded (the rest of the step is
    the simulator's: channel, assignment, conflicts, switching, log)."""

    def __init__(self, policy):
        self.inner, self.name, self.times = policy, policy.name, []

    def __call__(self, st, fields):
        t0 = time.perf_counter()
        a = self.inner(st, fields)
        self.times.append(time.perf_counter() - t0)
        return a


def _policy(name: str, sc: Scenario):
    n = 2 * max(1, sc.aircraft.generator.n_per_layer)
    if name == "gradient":
        from uamopt.control.cpf_gradient import CpfGradientPolicy

        return _Timed(CpfGradientPolicy(sc))
    p = CpfQpPolicy(sc, n, backend="osqp-blocks" if name == "qp/osqp-blocks" else "daqp")
    p.name = name
    return _Timed(p)


def _one(sc: Scenario, policy: str, planner: str) -> dict:
    pol = _policy(policy, sc)
    sim = Simulator(sc, policy=pol, planner=planner, seed=0)
    stamps: list[tuple[float, float]] = []
    sim.run(lambda k, _n, out=stamps: out.append((time.perf_counter(), time.process_time())))
    per_step = np.diff(np.array(stamps), axis=0)[1:]  # drop the first step (solver setup)
    extras = getattr(pol.inner, "last_extras", None) or {}
    return dict(
        wall=float(np.median(per_step[:, 0])), cpu=float(np.median(per_step[:, 1])),
        # the mean counts the steps that run the RIS assignment (every chi-th), the median
        # does not
        cpu_mean=float(np.mean(per_step[:, 1])), policy=float(np.median(pol.times[1:-1])),
        fallbacks=int(getattr(pol.inner, "n_fallbacks", 0)),
        info={k: extras[k] for k in ("n_warm", "n_seeded", "n_daqp") if k in extras},
        n=sim.state.n)


def bench(n: int, policies: list[str], steps: int, planner: str, repeat: int = 1) -> list[dict]:
    """Every policy at one size, interleaved within each repeat (so a change of the
    machine's other load hits all of them alike; ratios come from the same repeats)."""
    sc = scenario_for(n, steps)
    runs: dict[str, list[dict]] = {p: [] for p in policies}
    for _ in range(max(1, repeat)):
        for p in policies:
            runs[p].append(_one(sc, p, planner))
    rows = []
    for p in policies:
        rs = runs[p]
        med = min(r["wall"] for r in rs)
        n_ac = rs[-1]["n"]
        rows.append(dict(n=n_ac, policy=p, planner=planner, step_s=med,
                         step_s_repeats=[r["wall"] for r in rs],
                         policy_s_repeats=[r["policy"] for r in rs],
                         cpu_step_s_repeats=[r["cpu"] for r in rs],
                         cpu_mean_step_s_repeats=[r["cpu_mean"] for r in rs],
                         us_per_aircraft_step=1e6 * med / n_ac,
                         real_time_factor=sc.time.dt_s / med, qp_fallbacks=rs[-1]["fallbacks"],
                         last_step=rs[-1]["info"]))
    return rows


def slope(rows: list[dict], policy: str) -> float:
    """Slope of log t vs log N for N >= 100 (overheads no longer dominate)."""
    ns = np.array([r["n"] for r in rows if r["policy"] == policy], float)
    ts = np.array([r["step_s"] for r in rows if r["policy"] == policy])
    big = ns >= 100
    return float(np.polyfit(np.log(ns[big]), np.log(ts[big]), 1)[0]) if big.sum() >= 2 \
        else float("nan")


def main_job(repeat: int) -> dict:
    """Wall time of the main job's flight (uamopt simulate: paper preset, defaults)."""
    sc = scenario_mod.default()
    walls, planner = [], []
    for _ in range(max(1, repeat)):
        t0 = time.perf_counter()
        sim = Simulator(sc, policy="gradient", planner="lattice", seed=0)
        log = sim.run()
        walls.append(time.perf_counter() - t0)
        planner.append(float(sum(s["solve_time_s"] for s in log.slots)))
    return dict(wall_s=walls, planner_solve_s=planner, duration_s=sc.time.duration_s)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--sizes", default="100,1000,10000")
    ap.add_argument("--steps", type=int, default=20)
    ap.add_argument("--planner", default="none")
    ap.add_argument("--repeat", type=int, default=1)
    ap.add_argument("--osqp-max", type=int, default=1000,
                    help="largest N also flown with the qp policy on osqp-blocks")
    ap.add_argument("--policies", default="gradient,qp,qp/osqp-blocks")
    ap.add_argument("--main-job", action="store_true")
    ap.add_argument("--json", default=None)
    a = ap.parse_args()
    sizes = [int(s) for s in a.sizes.split(",")]
    rows = []
    policies = a.policies.split(",")
    for n in sizes:
        use = [p for p in policies if not (p == "qp/osqp-blocks" and n > a.osqp_max)]
        for r in bench(n, use, a.steps, a.planner, a.repeat):
            rows.append(r)
            rep = "/".join(f"{1e3 * t:.1f}" for t in r["step_s_repeats"])
            prep = "/".join(f"{1e3 * t:.1f}" for t in r["policy_s_repeats"])
            crep = "/".join(f"{1e3 * t:.1f}" for t in r["cpu_step_s_repeats"])
            mrep = "/".join(f"{1e3 * t:.1f}" for t in r["cpu_mean_step_s_repeats"])
            fb = f"  fallbacks {r['qp_fallbacks']} {r['last_step']}" if "qp" in r["policy"] else ""
            print(f"{r['policy']:15s} N={r['n']:6d}  {1e3 * r['step_s']:9.2f} ms/step ({rep})  "
                  f"{r['us_per_aircraft_step']:8.2f} us/ac-step  "
                  f"real-time x{r['real_time_factor']:8.2f}  policy ms ({prep})  "
                  f"cpu ms/step ({crep}) mean ({mrep}){fb}", flush=True)
    for policy in policies:
        if sum(r["policy"] == policy for r in rows) >= 2:
            print(f"{policy:15s} slope d log t / d log N (N >= 100): {slope(rows, policy):.2f}")
    rep = {(r["policy"], r["n"]): np.array(r["step_s_repeats"]) for r in rows}
    pol = {(r["policy"], r["n"]): np.array(r["policy_s_repeats"]) for r in rows}
    for n in sizes:
        if ("qp", n) in rep and ("qp/osqp-blocks", n) in rep:
            ratio = rep[("qp/osqp-blocks", n)] / rep[("qp", n)]  # repeat by repeat
            pr = pol[("qp/osqp-blocks", n)] / pol[("qp", n)]
            print(f"N={n:6d}  osqp-blocks / daqp per step: min-of-repeats "
                  f"{rep[('qp/osqp-blocks', n)].min() / rep[('qp', n)].min():.1f}x, "
                  f"per repeat {ratio.min():.1f}-{ratio.max():.1f}x; policy call alone "
                  f"per repeat {pr.min():.1f}-{pr.max():.1f}x")
    out = dict(rows=rows)
    if a.main_job:
        mj = main_job(a.repeat)
        out["main_job"] = mj
        print("main job (paper, 30 s, gradient, lattice): wall "
              + "/".join(f"{w:.2f}" for w in mj["wall_s"]) + " s, planner solves "
              + "/".join(f"{p:.2f}" for p in mj["planner_solve_s"]) + " s")
    if a.json:
        with open(a.json, "w") as f:
            json.dump(out, f, indent=2)


if __name__ == "__main__":
    main()
