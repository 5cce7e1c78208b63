"""A per-slot study
================

Heuristics against formal solvers along one flight.

Flies a short (2 s) version of the paper's scenario with the gradient CPF policy and
the exact ``lattice`` planner. At every large-time-scale slot each listed backend solves
the same P4 instance; at every small slot the gradient action is scored under the QP
policy's cost. The summary gives, per backend, the success rate, the shifted geometric
mean of the solve time (shift 1 % of the slot budget) and the objective gap to the best.
The command line equivalent is ``uamopt slots --out DIR --backends pso,lattice``.
"""

import math

import matplotlib.pyplot as plt
import numpy as np

from uamopt import scenario
from uamopt.study.per_slot import run_per_slot_study, summarize

sc = scenario.default()
rows, instances = run_per_slot_study(sc, ["pso", "lattice"], policy="gradient",
                                     planner="lattice", duration_s=2.0)
summary = summarize(rows)


def _fmt(v: float, spec: str) -> str:
    return "-" if not math.isfinite(v) else format(v, spec)


print(f"{len(rows)} rows, {len(instances)} P4 instances")
print(f"{'kind':5} {'backend':9} {'slots':>5} {'success':>7} {'sgm time [ms]':>13} "
      f"{'p95 [ms]':>9} {'mean gap':>10}")
for s in summary:
    print(f"{s['kind']:5} {s['backend']:9} {s['n_slots']:5d} {s['success_rate']:7.2f} "
          f"{s['sgm_time_s'] * 1e3:13.3f} {s['p95_time_s'] * 1e3:9.3f} "
          f"{_fmt(s['gap_abs_mean'], '10.2e'):>10}")
# the exact lattice solver is never beaten on a P4 slot
lattice = [s for s in summary if s["kind"] == "p4" and s["backend"] == "lattice"]
assert lattice and lattice[0]["success_rate"] == 1.0

# %%
# Solve time of each P4 backend, slot by slot
# -------------------------------------------
fig, ax = plt.subplots(figsize=(7, 3.5))
for backend in ("pso", "lattice"):
    p4 = [r for r in rows if r["kind"] == "p4" and r["backend"] == backend]
    ax.semilogy([r["t_s"] for r in p4], np.array([r["solve_time_s"] for r in p4]) * 1e3,
                "o-", ms=4, label=backend)
ax.axhline(p4[0]["deadline_s"] * 1e3, color="0.4", ls="--", label="slot budget")
ax.set(xlabel="flight time t [s]", ylabel="solve time [ms]", title="P4 per large time slot")
ax.legend()
fig.tight_layout()
