"""Delay bounds
============

Delay bounds of the three communication schemes (Sec. III-B, Fig. 8 d).

P{D > 1.5 s} against the offered load for the control plane, the direct data plane
and the dual-plane RIS scheme, with the default (``corrected``) service model.
"""

import matplotlib.pyplot as plt
import numpy as np

from uamopt import scenario
from uamopt.physics import netcalc

nc = scenario.default().netcalc
loads = np.array([5.0, 15.0, 25.0, 35.0, 45.0, 60.0])
bounds = netcalc.scheme_bounds(nc, loads).at(nc.delay_target_s)
print("load [Mb/s]   " + "  ".join(f"{x:6.0f}" for x in loads))
for name, p in bounds.items():
    print(f"{name:13} " + "  ".join(f"{v:6.3f}" for v in np.ravel(p)))

# %%
# The bound against the load
# --------------------------
fine = np.linspace(1.0, 70.0, 140)
curves = netcalc.scheme_bounds(nc, fine).at(nc.delay_target_s)
fig, ax = plt.subplots(figsize=(6.5, 4))
for name, p in curves.items():
    ax.plot(fine, np.ravel(p), label=name)
ax.set(xlabel="offered load [Mb/s]", ylabel=f"bound on P{{D > {nc.delay_target_s:g} s}}",
       ylim=(-0.02, 1.02), title="Delay-violation bound per scheme")
ax.legend()
fig.tight_layout()
