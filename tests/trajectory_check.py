"""Brute-force recomputations from a ``trajectories.csv`` that share no code with the
package: every pair of aircraft at every sample, the 3-D rule (docs/assumptions.md
"3-D separation") written out by hand, the episodes built here. Used by the tests that
check metrics.json, events.jsonl and report.md's tables against the trajectories.
"""

from __future__ import annotations

import csv
import math
from collections import defaultdict

SWITCHING = 2  # sw_state of an aircraft on a switch manoeuvre (docs/outputs.md)


def samples(path, dt):
    """``{sample: [row, ...]}`` of a trajectories.csv (rows as dicts of strings)."""
    rows = defaultdict(list)
    with open(path) as fh:
        for r in csv.DictReader(fh):
            rows[round(float(r["t_s"]) / dt)].append(r)
    return rows


def conflict_episodes(path, c_vert, vmin, dt):
    """(sorted episodes ``(pair, first sample, end sample, open)``, conflicting
    pair-samples with an aircraft on a switch manoeuvre)."""
    rows = samples(path, dt)
    per_sample = {}
    n_switching = 0  # conflicting pair-samples with an aircraft on a switch manoeuvre
    for k, rs in rows.items():
        cur = set()
        for a in rs:
            for b in rs:
                i, j = int(a["aircraft"]), int(b["aircraft"])
                xi, xj = float(a["x_m"]), float(b["x_m"])
                if i == j or not (xj > xi or (xj == xi and j > i)):
                    continue
                if not xj - xi < float(a["d_safe_m"]):
                    continue
                hi_, hj = float(a["h_m"]), float(b["h_m"])
                vi = (float(a["vx_mps"]), float(a["vy_mps"]))
                vj = (float(b["vx_mps"]), float(b["vy_mps"]))
                s = (xi - xj, hi_ - hj)
                w = (vi[0] - vj[0], vi[1] - vj[1])
                ns, nw = math.hypot(*s), math.hypot(*w)
                cos = 0.0 if nw == 0 else 1.0 if ns == 0 else max(-1.0, min(1.0, -(
                    s[0] * w[0] + s[1] * w[1]) / (ns * nw)))
                if abs(hj - hi_) < max(vmin, c_vert * math.hypot(*vi) * cos):
                    cur.add((min(i, j), max(i, j)))
                    n_switching += int(a["sw_state"]) == SWITCHING or int(b["sw_state"]) == SWITCHING
        per_sample[k] = cur
    last = max(per_sample)
    eps, open_ = [], {}
    for k in range(last + 1):
        cur = per_sample.get(k, set())
        for p in cur - set(open_):
            open_[p] = k
        for p in set(open_) - cur:
            eps.append((p, open_.pop(p), k, False))
    eps += [(p, k0, last + 1, True) for p, k0 in open_.items()]
    return sorted(eps), n_switching


def min_separations(path, dt):
    """(smallest distance between two aircraft [m], the same over pairs with an aircraft
    on a switch manoeuvre [m] or None without one), every pair at every sample."""
    best, best_sw = math.inf, math.inf
    for rs in samples(path, dt).values():
        for i, a in enumerate(rs):
            for b in rs[i + 1:]:
                d = math.hypot(float(a["x_m"]) - float(b["x_m"]), float(a["h_m"]) - float(b["h_m"]))
                best = min(best, d)
                if int(a["sw_state"]) == SWITCHING or int(b["sw_state"]) == SWITCHING:
                    best_sw = min(best_sw, d)
    return best, (None if math.isinf(best_sw) else best_sw)

