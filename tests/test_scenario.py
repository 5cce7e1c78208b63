"""Scenario schema: the preset, strictness, and one-line errors for bad input."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from pydantic import ValidationError
from typer.testing import CliRunner

from uamopt import scenario
from uamopt.cli import app
from uamopt.errors import InputError

ROOT = Path(__file__).resolve().parents[1]
HEAD = 'schema = "uamopt.problem/1"\n'

# (name, file text, expected field path in the message, expected words)
BAD = [
    ("wrong-schema", 'schema = "uamopt.problem/9"\n', "schema", "unknown schema"),
    ("no-schema", "name = 'x'\n", "schema", "missing schema"),
    ("unknown-key", HEAD + "colour = 'red'\n", "colour", "unknown key"),
    ("unknown-nested-key", HEAD + "[ris]\nelements = 4\n", "ris.elements", "unknown key"),
    ("wrong-type", HEAD + "[ris]\nn_elements = 'many'\n", "ris.n_elements", "integer"),
    ("not-square", HEAD + "[ris]\nn_elements = 10\n", "ris.n_elements", "perfect square"),
    ("v1-le-v0", HEAD + "[layers]\nspeeds_mps = [30.0, 30.0, 60.0]\n", "layers.speeds_mps", "increase"),
    ("negative-dt", HEAD + "[time]\ndt_s = -0.1\n", "time.dt_s", "greater than 0"),
    ("chi-zero", HEAD + "[time]\nchi = 0\n", "time.chi", "greater than or equal to 1"),
    ("p-ls-above-one", HEAD + "[layer_switching]\np_ls = 1.5\n", "layer_switching.p_ls", "less than or equal to 1"),
    ("p-ls-negative", HEAD + "[layer_switching]\np_ls = -0.1\n", "layer_switching.p_ls", "greater than or equal to 0"),
    ("resolution-zero", HEAD + "[ris]\nresolution_xi = 0.0\n", "ris.resolution_xi", "greater than 0"),
    ("unknown-scheme", HEAD + "[ris]\nphase_scheme = 'magic'\n", "ris.phase_scheme", "continuous"),
    ("aircraft-outside", HEAD + "[aircraft]\nlist = [{x_m = 5000.0, layer = 1}]\n", "aircraft.list.0.x_m", "outside airspace"),
    ("same-position", HEAD + "[aircraft]\nlist = [{x_m = 10.0, layer = 1}, {x_m = 10.0, layer = 1}]\n", "aircraft.list.1", "same position"),
    ("no-layer", HEAD + "[aircraft]\nlist = [{x_m = 10.0, layer = 7}]\n", "aircraft.list.0.layer", "only 3 layers"),
    ("both-aircraft-forms", HEAD + "[aircraft]\nlist = [{x_m = 10.0, layer = 1}]\n[aircraft.generator]\nn_per_layer = 2\n", "aircraft", "exactly one"),
    ("uneven-layers", HEAD + "[layers]\nheights_m = [0.0, 100.0, 250.0]\n", "layers.heights_m", "equally spaced"),
    ("stationary-no-position", HEAD + "[ris]\nmounting = 'stationary'\n", "ris.stationary_position_m", "required"),
    ("vmax-below-layer", HEAD + "[dynamics]\nv_max_mps = 50.0\n", "dynamics.v_max_mps", "below"),
    ("b-above-B", HEAD + "[safety]\nleader_decel_mps2 = 2.0\nfollower_decel_mps2 = 3.0\n", "safety.follower_decel_mps2", "must not exceed"),
    ("backoff-window", HEAD + "[layer_switching]\nbackoff_window_initial = 64\n", "layer_switching.backoff_window_initial", "cap"),
    ("defer-beyond-horizon", HEAD + "[layer_switching]\nassignment_defer_s = [1e6]\n", "layer_switching.assignment_defer_s", "horizon"),
    ("airspace-empty", HEAD + "[airspace]\nx_min_m = 10.0\nx_max_m = 0.0\n", "airspace.x_max_m", "greater"),
    ("generator-outside", HEAD + "[aircraft.generator]\nn_per_layer = 50\nspacing_m = 100.0\n", "aircraft.generator", "outside the airspace"),
    ("not-toml", "schema = \n[[[", None, "not valid TOML"),
]


@pytest.mark.parametrize("name,text,field,words", BAD, ids=[b[0] for b in BAD])
def test_bad_input_is_one_clear_line(tmp_path: Path, name: str, text: str, field: str | None, words: str) -> None:
    f = tmp_path / f"{name}.toml"
    f.write_text(text)
    with pytest.raises(InputError) as info:
        scenario.load(f)
    msg = str(info.value)
    assert "\n" not in msg
    assert msg.startswith(str(f) + ": ")
    if field is not None:
        assert f": {field}: " in msg, msg
    assert words in msg, msg
    # the command reports the same line and exits 2, no traceback
    res = CliRunner().invoke(app, ["validate", str(f)])
    assert res.exit_code == 2
    assert res.stderr.strip() == msg
    assert "Traceback" not in res.output


def test_missing_file_and_directory(tmp_path: Path) -> None:
    with pytest.raises(InputError, match="no such file"):
        scenario.load(tmp_path / "nope.toml")
    with pytest.raises(InputError, match="is a directory"):
        scenario.load(tmp_path)
    binary = tmp_path / "bin.toml"
    binary.write_bytes(b"\xff\xfe\x00\x01")
    with pytest.raises(InputError, match="not a text file"):
        scenario.load(binary)


def test_preset_is_the_default_and_frozen() -> None:
    sc = scenario.default()
    assert sc.layers.speeds_mps == (30.0, 45.0, 60.0)
    assert sc.channel.tx_power_dbm == 30.0  # docs/assumptions.md A1: 300 dBm corrected
    assert sc.time.n_steps == 300
    with pytest.raises(ValidationError):
        sc.time.dt_s = 1.0  # type: ignore[misc]
    x, layer, v = sc.initial_aircraft()
    assert x.shape == layer.shape == v.shape == (10,)
    assert np.all(v == np.asarray(sc.layers.speeds_mps)[layer])


def test_file_overrides_only_what_it_states(tmp_path: Path) -> None:
    f = tmp_path / "a.toml"
    f.write_text(HEAD + "[ris]\nn_elements = 64\n[time]\nchi = 3\n")
    sc = scenario.load(f)
    assert sc.ris.n_elements == 64 and sc.time.chi == 3
    assert sc.time.dt_s == scenario.default().time.dt_s


def test_generator_is_seeded() -> None:
    a = scenario.from_mapping({"schema": scenario.SCHEMA, "aircraft": {"generator": {"seed": 3}}})
    b = scenario.from_mapping({"schema": scenario.SCHEMA, "aircraft": {"generator": {"seed": 3}}})
    c = scenario.from_mapping({"schema": scenario.SCHEMA, "aircraft": {"generator": {"seed": 4}}})
    assert np.array_equal(a.initial_aircraft()[0], b.initial_aircraft()[0])
    assert not np.array_equal(a.initial_aircraft()[0], c.initial_aircraft()[0])


def test_every_problem_file_loads() -> None:
    files = sorted((ROOT / "problems").rglob("*.toml"))
    assert files, "problems/ holds no instance"
    for f in files:
        if f.parent.name in ("suites", "studies"):
            continue
        scenario.load(f)


def test_schema_command_prints_json_schema() -> None:
    res = CliRunner().invoke(app, ["schema"])
    assert res.exit_code == 0
    js = json.loads(res.stdout)
    assert "ris" in js["properties"]


def test_entry_point_exit_status_two_no_traceback(tmp_path: Path) -> None:
    f = tmp_path / "bad.toml"
    f.write_text(HEAD + "[time]\nchi = 0\n")
    proc = subprocess.run([sys.executable, "-m", "uamopt.cli", "channel", str(f), "--out", str(tmp_path / "o")],
                          capture_output=True, text=True)
    assert proc.returncode == 2
    assert proc.stderr.strip().count("\n") == 0
    assert "time.chi" in proc.stderr and "Traceback" not in proc.stderr
    assert not (tmp_path / "o").exists()  # nothing written on bad input


def test_suite_lists_every_optimisation_instance(tmp_path: Path) -> None:
    from uamopt.study import suite

    listed = set(suite.load(ROOT / "problems/suites/all.toml"))
    families = ("p1", "p2", "p3", "p4", "cpf_qp")
    present = {f.resolve() for fam in families for f in (ROOT / "problems" / fam).glob("*.toml")}
    assert listed == present
    res = CliRunner().invoke(app, ["validate", str(ROOT / "problems/suites/all.toml")])
    assert res.exit_code == 0, res.output
    bad = tmp_path / "bad-suite.toml"
    bad.write_text('schema = "uamopt.suite/1"\nname = "x"\nfiles = ["missing.toml"]\n')
    with pytest.raises(InputError, match="files.0: listed file 'missing.toml' does not exist"):
        suite.load(bad)
    res = CliRunner().invoke(app, ["validate", str(bad)])
    assert res.exit_code == 2 and "files.0" in res.stderr
