"""Solve one instance
==================

P4: where to fly so that discrete phases lose nothing.

Loads a shipped problem by name (``p4/airborne-pi3``; a path to any TOML file works
the same), builds its model once, solves it with the exact ``lattice`` backend and
judges the answer by the model's own evaluation (as ``uamopt solve`` does). The figure
shows the P4 objective over the feasible box of next positions: the lattice solver's
point sits on one of its zero lines.
"""

import matplotlib.pyplot as plt
import numpy as np

from uamopt import backends, formulations, scenario

sc = scenario.load("p4/airborne-pi3")
model = formulations.build(sc)
res = backends.solve(model, "lattice")  # a backend or profile name; judged by the model

print(f"{sc.name}: status {res.status.value}, objective {res.fun:.3e}, "
      f"max violation {res.max_violation:.1e}")
print("next positions (x_RIS, x_aircraft) [m]:", res.x)
print("capacity with pi/3 phases [Mb/s]:", model.report(res.x)["capacity_mbps"])
assert res.success

# %%
# The objective over the feasible box
# -----------------------------------
lo, hi = model.feasible_box()
xr, xa = np.meshgrid(np.linspace(lo[0], hi[0], 200), np.linspace(lo[1], hi[1], 200))
fun = model.objective_batch(np.column_stack([xr.ravel(), xa.ravel()])).reshape(xr.shape)
fig, ax = plt.subplots(figsize=(6, 4.5))
mesh = ax.pcolormesh(xr, xa, fun, shading="auto", cmap="viridis")
fig.colorbar(mesh, ax=ax, label="P4 objective (distance to the phase lattice)")
ax.plot(*res.x, "r*", ms=14, label="lattice solution")
ax.plot(*model.nominal, "wo", ms=6, label="nominal next positions")
ax.set(xlabel="x of the RIS carrier [m]", ylabel="x of the high-layer aircraft [m]",
       title=f"{sc.name}: objective over the feasible box")
ax.legend(loc="upper right", fontsize=8)
fig.tight_layout()
