"""Simulate and plot
=================

Simulate the layered airspace (Alg. 2) and read the metrics.

Flies a shortened version of the paper's scenario (10 s instead of 30 s) with the
paper's composite-potential-field policy and the exact P4 planner, then prints the
intrusion prevention rate and writes the figures, shown below as written.
"""

import os
import tempfile
from pathlib import Path

import matplotlib.pyplot as plt

from uamopt import scenario
from uamopt.report.simulate import write_simulation

sc = scenario.from_mapping({"schema": scenario.SCHEMA, "time": {"duration_s": 10.0}})
out = Path(os.environ.get("UAMOPT_EXAMPLE_OUT", tempfile.mkdtemp())) / "simulate"
summary = write_simulation(sc, out, policy="gradient", planner="lattice", progress=False)

print("conflicts:", summary["n_conflicts"], " layer switches:", summary["n_layer_switches"])
print("min separation [m]:", round(summary["min_separation_m"], 1))
print("IPR at t_dur = 0.3 s:", summary["ipr"][0.3])
print("figures:", sorted(p.name for p in out.glob("*.png")))

# %%
# The figures
# -----------
# Trajectories (Fig. 10), velocities (Fig. 11), the composite field (Fig. 12) and the
# RIS-aided data rate, each as ``uamopt simulate`` writes it into ``--out``.
for name in ("trajectories", "velocity", "fields", "data_rate"):
    fig, ax = plt.subplots(figsize=(9, 4.5))
    ax.imshow(plt.imread(out / f"{name}.png"))
    ax.set_axis_off()
    fig.tight_layout()
