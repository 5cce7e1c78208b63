"""Every column and key that a command writes is in the data dictionary docs/outputs.md.

Each command runs once on a small input (a few seconds each) through ``python -m uamopt``,
as a user would; then every CSV / JSON / JSON Lines file it wrote is checked by
:func:`outputs_dictionary.undocumented`. ``uamopt reproduce``'s files are checked in
``tests/study/test_reproduce.py`` on its TINY run.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
from outputs_dictionary import columns, documented, undocumented, unit_problems

ROOT = Path(__file__).resolve().parents[1]

# Two aircraft closing in the low layer: conflicts, requests, back-offs and a switch, so
# events.jsonl holds every kind of event the layer-switching logic writes.
CONFLICT = """schema = "uamopt.problem/1"
name = "dictionary-conflict"
[time]
duration_s = 6.0
[aircraft]
list = [
  { x_m = 50.0, layer = 1, speed_mps = 60.0 },
  { x_m = 165.0, layer = 1, speed_mps = 30.0 },
  { x_m = 260.0, layer = 1, speed_mps = 30.0 },
  { x_m = 60.0, layer = 2 },
  { x_m = 400.0, layer = 2 },
]
"""
SHORT = 'schema = "uamopt.problem/1"\n[time]\nduration_s = 4.0\n'
# Overcrowded start with the assignment policy: decisions, 3-D conflicts with switchers.
CROWDED = """schema = "uamopt.problem/1"
name = "dictionary-crowded"
[time]
duration_s = 4.0
[airspace]
x_max_m = 4000.0
[layer_switching]
policy = "assignment"
assignment_horizon_s = 3.0
[aircraft]
allow_start_in_conflict = true
[aircraft.generator]
placement = "uniform"
n_per_layer = 8
seed = 1
"""
STUDY = """schema = "uamopt.study/1"
name = "dictionary"
kind = "solve"
instances = ["{instance}"]
seeds = [0]
backends = ["pso", "lattice"]
[grid]
"ris.resolution_xi" = [0.5, 0.25]
"""


def _run(*args: str, cwd: Path) -> None:
    env = {**os.environ, "MPLBACKEND": "Agg"}
    proc = subprocess.run([sys.executable, "-m", "uamopt", *args], cwd=cwd, env=env,
                          capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-3000:]


@pytest.fixture(scope="module")
def outputs(tmp_path_factory: pytest.TempPathFactory) -> Path:
    d = tmp_path_factory.mktemp("outputs")
    (d / "conflict.toml").write_text(CONFLICT)
    (d / "short.toml").write_text(SHORT)
    (d / "study.toml").write_text(STUDY.format(
        instance=(ROOT / "problems" / "p4" / "airborne-pi3.toml").as_posix()))
    _run("simulate", "conflict.toml", "--out", "simulate", "--no-progress", cwd=d)
    _run("channel", "--out", "channel", cwd=d)
    _run("delay-bounds", "--out", "delay-bounds", "--quick", cwd=d)
    _run("slots", "short.toml", "--out", "slots", "--backends", "pso,lattice", "--quick", cwd=d)
    _run("study", "study.toml", "--out", "study", "--workers", "1", "--no-progress", cwd=d)
    (d / "crowded.toml").write_text(CROWDED)
    _run("simulate", "crowded.toml", "--out", "crowded", "--no-progress", "--planner", "none",
         cwd=d)
    _run("switching", "crowded.toml", "--out", "switching", "--quick", "--every", "2", cwd=d)
    return d


@pytest.mark.parametrize("command", ["simulate", "channel", "delay-bounds", "slots", "study",
                                     "crowded", "switching"])
def test_every_written_column_is_documented(outputs: Path, command: str) -> None:
    out = outputs / command
    tables = [f for f in out.rglob("*") if f.suffix in (".csv", ".json", ".jsonl")]
    assert tables, f"{command} wrote no table"
    assert undocumented(out) == [], "document these in docs/outputs.md"


def test_the_conflict_run_exercises_the_event_keys(outputs: Path) -> None:
    """The simulate run above is not trivially clean: it writes conflicts and switches."""
    events = [json.loads(s) for s in (outputs / "simulate" / "events.jsonl").read_text().split("\n")
              if s]
    kinds = {e["type"] for e in events}
    assert {"conflict_start", "conflict_end", "request", "backoff", "start"} <= kinds


def test_checker_flags_an_undocumented_column_and_an_unknown_file(tmp_path: Path) -> None:
    (tmp_path / "trajectories.csv").write_text("t_s,x_m,brand_new_column\n0,1,2\n")
    (tmp_path / "metrics.json").write_text(json.dumps({"run": {"seed": 0, "new_key": 1}}))
    (tmp_path / "mystery.jsonl").write_text('{"a": 1}\n')
    assert undocumented(tmp_path) == ["metrics.json: run.new_key",
                                      "mystery.jsonl: (no section in docs/outputs.md)",
                                      "trajectories.csv: brand_new_column"]
    assert columns(tmp_path / "metrics.json") == {"run.seed", "run.new_key"}


def test_dictionary_sections_have_columns() -> None:
    doc = documented()
    assert {"trajectories.csv", "events.jsonl", "metrics.json", "slots.csv", "results.csv"} \
        <= set(doc)
    assert all(doc.values()), [k for k, v in doc.items() if not v]


def test_every_documented_name_carries_its_unit() -> None:
    """One unit per quantity, named by its suffix (docs/outputs.md, "Units"): with
    the test above, a written column without its unit's ending fails."""
    assert unit_problems() == []


def test_unit_check_flags_a_unitless_or_foreign_unit_name() -> None:
    doc = """### `x.csv`
| column | unit | meaning |
|---|---|---|
| `milp_solve_ms` | ms | a time in another unit |
| `t_ls` | s | a time without its suffix |
| `gap_m`, `dur_s` | m, – | a suffix on a number without that unit |
| `rate_bps` | bit/s | the other rate unit |
| `window` | steps | steps without the suffix |
| `n_steps`, `ax_mps2`, `time_to_restore_s.max` | steps, m/s², s | fine |
| `goals` | –, m, s | a list of numbers: not checked |
"""
    assert unit_problems(doc) == [
        "`x.csv`: milp_solve_ms: unit 'ms' is not in the unit table",
        "`x.csv`: t_ls: in s but does not end in _s",
        "`x.csv`: dur_s: ends in _s but its unit is '–'",
        "`x.csv`: rate_bps: unit 'bit/s' is not in the unit table",
        "`x.csv`: window: in steps but does not end in _steps"]
