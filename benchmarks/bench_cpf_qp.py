"""CPF-QP benchmark: OSQP (our adapter) against CVXPY (Clarabel, DPP) per solve, and
per-aircraft time of one batched OSQP step for M = 1, 10, 100, 1000 aircraft.

Run:  python benchmarks/bench_cpf_qp.py [--repeat 5] [--sizes 1,10,100,1000]

Each size: one model built once (P, A fixed), then ``repeat`` receding-horizon steps
(new random traffic each step: update q, l, u, warm-started solve). Times are medians
of the steps after the first (the first includes OSQP's setup / CVXPY's compilation,
reported separately).
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
import warnings
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
from conftest import random_traffic  # noqa: E402 - the one traffic generator

from uamopt import scenario
from uamopt.backends import get
from uamopt.formulations import cpf_qp


def traffic(rng: np.random.Generator, scn, m: int) -> cpf_qp.CpfBatch:
    """Separated random traffic in layers 1 and 2 with goals 20-80 m ahead."""
    return random_traffic(rng, scn, m, height_sd_m=1.0, speed_sd_mps=3.0,
                                 vy_sd_mps=0.3, goal_ahead_m=(20.0, 80.0), goal_missing=0.0)


def run(m: int, repeat: int, with_cvxpy: bool, seed: int = 0) -> dict[str, float]:
    scn = scenario.default()
    rng = np.random.default_rng(seed)
    model = cpf_qp.CpfQp(scn, m)
    osqp_t, cvx_t, upd_t, first = [], [], [], {}
    osqp, cvx = get("osqp"), get("cvxpy")
    diffs, statuses, viol = [], [], []
    for k in range(repeat + 1):
        t0 = time.perf_counter()
        model.update(traffic(rng, scn, m))
        upd = time.perf_counter() - t0
        r1 = osqp.solve(model, {})
        if k == 0:
            first["osqp"] = r1.solve_time_s
        else:
            osqp_t.append(r1.solve_time_s)
            upd_t.append(upd)
        if with_cvxpy:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                r2 = cvx.solve(model, {"solver": "CLARABEL"})
            if k == 0:
                first["cvxpy"] = r2.solve_time_s
            else:
                cvx_t.append(r2.solve_time_s)
            diffs.append(abs(r1.fun - r2.fun) / max(1.0, abs(r2.fun)))
        statuses.append(r1.status.value)
        viol.append(r1.max_violation)
    out = dict(m=m, nx=model.nx, nc=model.nc, update_s=statistics.median(upd_t),
               osqp_s=statistics.median(osqp_t), osqp_first_s=first["osqp"],
               n_optimal=statuses.count("optimal"), max_violation=max(viol))
    if with_cvxpy:
        out.update(cvxpy_s=statistics.median(cvx_t), cvxpy_first_s=first["cvxpy"],
                   max_rel_obj_diff=max(diffs))
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--sizes", default="1,10,100,1000")
    ap.add_argument("--cvxpy-max", type=int, default=100,
                    help="largest M also solved with CVXPY/Clarabel")
    args = ap.parse_args()
    print(f"{'M':>5} {'vars':>7} {'rows':>7} {'update ms':>10} {'osqp ms':>9} "
          f"{'osqp us/ac':>11} {'cvxpy ms':>9} {'cvxpy/osqp':>10} {'rel dF':>8} "
          f"{'1st osqp ms':>11} {'1st cvxpy ms':>12} {'optimal':>8} {'max viol':>9}")
    for m in (int(s) for s in args.sizes.split(",")):
        r = run(m, args.repeat, with_cvxpy=m <= args.cvxpy_max)
        cv = r.get("cvxpy_s")
        print(f"{m:>5} {r['nx']:>7} {r['nc']:>7} {1e3 * r['update_s']:>10.2f} "
              f"{1e3 * r['osqp_s']:>9.2f} {1e6 * r['osqp_s'] / m:>11.1f} "
              + (f"{1e3 * cv:>9.2f} {cv / r['osqp_s']:>10.1f} {r['max_rel_obj_diff']:>8.1e} "
                 if cv is not None else f"{'-':>9} {'-':>10} {'-':>8} ")
              + f"{1e3 * r['osqp_first_s']:>11.1f} "
              + (f"{1e3 * r['cvxpy_first_s']:>12.1f}" if cv is not None else f"{'-':>12}")
              + f" {r['n_optimal']:>4}/{args.repeat + 1:<3} {r['max_violation']:>9.1e}")


if __name__ == "__main__":
    main()
