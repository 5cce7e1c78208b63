"""metrics.json = events.jsonl = a brute-force recomputation from trajectories.csv.

The recomputation (tests/trajectory_check.py) shares no code with the package: it reads
the CSV, checks every pair of aircraft at every sample against the 3-D rule written out
by hand, and builds the episodes itself.
"""

from __future__ import annotations

import json

import pytest
from trajectory_check import conflict_episodes

from uamopt.report.simulate import write_simulation
from uamopt.scenario import Scenario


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
    want, n_switching = conflict_episodes(tmp_path / "trajectories.csv", m["conflict_rule"]["c_vert_s"],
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
    assert m["n_episode_mismatches"] == 0
