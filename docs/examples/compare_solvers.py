"""Compare solvers on one instance
===============================

The PSO heuristic, the exact lattice, IPOPT on one P4 instance.

Every backend sees the same model; every answer is re-evaluated by the model, so a
backend that claims success on an infeasible point is demoted. The lattice backend
certifies a global optimum; PSO and IPOPT report what they found.
"""

import time

import matplotlib.pyplot as plt

from uamopt import backends, formulations, scenario

sc = scenario.load("p4/airborne-pi12")  # a shipped instance, by name
model = formulations.build(sc)

rows = []
for name in ("pso", "lattice", "ipopt"):
    t0 = time.perf_counter()
    res = backends.solve(model, name)
    rows.append((name, res.status.value, res.fun, res.max_violation, time.perf_counter() - t0))

best = min(r[2] for r in rows)
print(f"{'solver':8} {'status':10} {'objective':>11} {'gap':>10} {'time [ms]':>9}")
for name, status, fun, _viol, dt in rows:
    print(f"{name:8} {status:10} {fun:11.3e} {fun - best:10.2e} {dt * 1e3:9.2f}")
# The lattice solver certifies the global optimum: nobody beats it.
assert rows[1][2] <= best + 1e-12

# %%
# Objective gap and solve time per backend
# ----------------------------------------
fig, (ax0, ax1) = plt.subplots(1, 2, figsize=(8, 3.5))
names = [r[0] for r in rows]
ax0.bar(names, [max(r[2] - best, 1e-16) for r in rows], color=["C0", "C2", "C1"])
ax0.set(yscale="log", ylabel="objective gap to the best (floor 1e-16)",
        title="gap (lower is better)")
ax1.bar(names, [r[4] * 1e3 for r in rows], color=["C0", "C2", "C1"])
ax1.set(ylabel="wall time [ms]", title="solve time, one run")
fig.suptitle(sc.name)
fig.tight_layout()
