"""metrics.json = events.jsonl = a brute-force recomputation from trajectories.csv.

The recomputation here shares no code with the package: it reads the CSV, checks every
pair of aircraft at every sample against the 3-D rule written out by hand, and builds
the episodes itself.
"""

from __future__ import annotations

import csv
import json
import math
from collections import defaultdict

import pytest

from uamopt.report.simulate import write_simulation
from uamopt.scenario import Scenario


def _recompute(path, c_vert, vmin, dt):
    rows = defaultdict(list)
    with open(path) as fh:
        for r in csv.DictReader(fh):
            rows[round(float(r["t_s"]) / dt)].append(r)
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
                    n_switching += int(a["sw_state"]) == 2 or int(b["sw_state"]) == 2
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


@pytest.mark.parametrize("seed", [0, 1])
def test_metrics_events_trajectories_agree(tmp_path, seed):
    sc = Scenario.model_validate({
        "time": {"duration_s": 12.0},
        "airspace": {"x_max_m": 4000.0},
        "layer_switching": {"p_ls": 0.8},
        "aircraft": {"allow_start_in_conflict": True,
                     "generator": {"placement": "uniform", "n_per_layer": 12, "seed": seed}}})
    m = write_simulation(sc, tmp_path, planner="none", seed=seed, progress=False)
    dt = sc.time.dt_s
    want, n_switching = _recompute(tmp_path / "trajectories.csv", m["conflict_rule"]["c_vert_s"],
                      m["conflict_rule"]["vertical_min_m"], dt)
    assert len(want) >= 3, "the crowded start must give conflicts"
    ev = [json.loads(line) for line in open(tmp_path / "events.jsonl")]
    assert any(e["type"] == "start" for e in ev), "some switch must happen"
    assert n_switching > 0, "a conflict involving a switching aircraft must be seen"
    starts = {}
    got = []
    for e in ev:
        p = (min(e["aircraft"], e["leader"]), max(e["aircraft"], e["leader"])) \
            if "leader" in e else None
        if e["type"] == "conflict_start":
            starts[p] = e["step"]
        elif e["type"] in ("conflict_end", "conflict_open_at_end"):
            k0 = starts.pop(p)
            n = round(e["duration_s"] / dt)
            got.append((p, k0, k0 + n, e["type"] == "conflict_open_at_end"))
    assert not starts
    assert sorted(got) == want
    dur = [(k1 - k0) * dt for _, k0, k1, _ in want]
    assert m["n_conflicts"] == len(want)
    assert m["n_conflicts_open_at_end"] == sum(o for *_, o in want)
    assert m["t_dur_ipr1_s"] == pytest.approx(max(dur))
    assert m["total_conflict_s"] == pytest.approx(sum(dur))
