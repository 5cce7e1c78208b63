"""Reproduce the paper
===================

Every figure of Sec. V and a verdict on each claim.

The real command is ``uamopt reproduce --quick`` (a few minutes on 2 cores; without
``--quick`` the full run, about half an hour). So that the docs build stays fast this
example uses the ``TINY`` profile (5 s flights, one seed per group): its figures are
written and every claim is evaluated, but the verdicts are not meant as results.
"""

import os
import tempfile
from collections import Counter
from pathlib import Path

import matplotlib.pyplot as plt

from uamopt.report.reproduce import reproduce
from uamopt.study.reproduce import TINY

out = Path(os.environ.get("UAMOPT_EXAMPLE_OUT", tempfile.mkdtemp())) / "reproduce"
# workers=1: one process. The command uses a pool of worker processes (spawned), which a
# script run top-level, without an ``if __name__ == "__main__":`` guard, cannot start.
res = reproduce(out, quick=True, profile=TINY, workers=1, progress=False)

claims = res["claims"]
held = Counter(c["holds"] for c in claims)
print(f"profile {res['profile']}: {held[True]} of {len(claims)} claims hold "
      f"({held[False]} do not)")
for c in claims[:5]:
    print(f"  [{'holds' if c['holds'] else 'fails'}] {c['claim']}")
print("files:", sorted(p.name for p in out.iterdir()))

# %%
# Fig. 10 as the command writes it
# --------------------------------
# (trajectories of the airborne, interference and stationary-RIS flights)
fig, ax = plt.subplots(figsize=(9, 4))
ax.imshow(plt.imread(out / "fig10.png"))
ax.set_axis_off()
fig.tight_layout()
