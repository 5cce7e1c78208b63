"""Every reproduction of issue 13 as a regression test (docs/limits.md: the error contract).

Each case runs the CLI in-process and asserts the contract: exit 2, one line on
stderr naming the file (or the option), no traceback, nothing written.
"""

from __future__ import annotations

import os
from pathlib import Path

import pytest
from test_fuzz_inputs import assert_refused, run_cli

from uamopt import _toml, scenario
from uamopt.errors import InputError

ROOT = Path(__file__).resolve().parents[1]
S = 'schema = "uamopt.problem/1"\n'
P4 = ROOT / "problems" / "p4" / "airborne-pi3.toml"
P3 = ROOT / "problems" / "p3" / "ris-carrier.toml"


def _file(tmp_path: Path, body: str, name: str = "bad.toml") -> Path:
    f = tmp_path / name
    f.write_text(body)
    return f


def _refused(tmp_path: Path, args: list[str], f: Path | None, words: str = "") -> str:
    out = tmp_path / "out"
    code, stdout, err = run_cli(*args)
    assert_refused(code, err, " ".join(args), f)
    assert words in err, err
    assert not out.exists()
    return err


# ------------------------------------------------------ 1. non-finite and booleans
@pytest.mark.parametrize("body,command", [
    ("[channel]\nbeta_db = nan\n", "channel"),
    ("[channel]\nbeta_db = nan\n", "validate"),
    ("[time]\ndt_s = inf\n", "simulate"),
    ("[netcalc]\nttl_rts_s = inf\n", "delay-bounds"),
    ("[ris]\nn_elements = true\n", "validate"),
    ("[layer_switching]\nenabled = 1\n", "validate"),
])
def test_non_finite_and_booleans_are_refused(tmp_path: Path, body: str, command: str) -> None:
    f = _file(tmp_path, S + body)
    args = [command, str(f)] + ([] if command == "validate" else ["--out", str(tmp_path / "out")])
    if command == "simulate":
        args.append("--no-progress")
    _refused(tmp_path, args, f)


# ------------------------------------------- 2. validate checks what solve checks
def test_validate_checks_the_problem_table(tmp_path: Path) -> None:
    f = _file(tmp_path, P4.read_text() + "no_such_key_xyz = 1\n")
    assert "[problem]" in P4.read_text()
    _refused(tmp_path, ["validate", str(f)], f, "problem.no_such_key_xyz")


@pytest.mark.parametrize("key,value", [("partner", "inf"), ("ego_height_offset_m", "nan"),
                                       ("partner", "true"), ("ego", "1.0")])
def test_p3_problem_values(tmp_path: Path, key: str, value: str) -> None:
    text = "\n".join(line for line in P3.read_text().splitlines()
                     if not line.startswith(f"{key} ="))
    f = _file(tmp_path, text.replace("[problem]", f"[problem]\n{key} = {value}") + "\n")
    for command in (["validate", str(f)], ["solve", str(f), "--json"]):
        _refused(tmp_path, command, f, f"problem.{key}")


def test_validate_checks_a_start_in_conflict(tmp_path: Path) -> None:
    f = _file(tmp_path, S + "[aircraft]\nlist = [{x_m = 100.0, layer = 1}, "
              "{x_m = 130.0, layer = 1}]\n")
    _refused(tmp_path, ["validate", str(f)], f, "start in conflict")


def test_validate_accepts_every_shipped_file() -> None:
    files = sorted(str(p) for p in (ROOT / "problems").glob("*/*.toml"))
    files += sorted(str(p) for p in (ROOT / "solvers").glob("*.toml"))
    assert any("studies" in f for f in files) and any("suites" in f for f in files)
    code, out, err = run_cli("validate", *files)
    assert code == 0, err
    assert err == "" and out.count(": ok (") >= len(files)


# ------------------------------------------------------------------ 3. size limits
@pytest.mark.parametrize("body,field", [
    ("[aircraft.generator]\nn_per_layer = 1_000_000_000\n", "n_per_layer"),
    ("[aircraft.generator]\nn_per_layer = 1e9\n", "n_per_layer"),
    ("[ris]\nn_elements = 1_000_000_000_000_000_000\n", "n_elements"),
    ("[ris]\nresolution_xi = 1e-12\n", "resolution_xi"),
    ("[time]\nduration_s = 1e12\n", "duration_s"),
    ("[time]\ndt_s = 1e-300\n", "duration_s"),
    ("[cpf]\nhorizon_steps = 1_000_000_000\n", "horizon_steps"),
    ("[netcalc]\nsplit_step_s = 1e-9\n", "split_step_s"),
    ("[aircraft.generator]\nn_per_layer = 20000\nspacing_m = 1.0\njitter_m = 0.0\n"
     "[airspace]\nx_max_m = 1e6\n[time]\nduration_s = 1000.0\n", "aircraft-steps"),
])
def test_absurd_sizes_name_the_limit(tmp_path: Path, body: str, field: str) -> None:
    f = _file(tmp_path, S + body)
    err = _refused(tmp_path, ["validate", str(f)], f)
    assert field.split("-")[0] in err and ("limit" in err or "less than" in err or
                                           "valid integer" in err), err


def test_study_sizes_are_refused_before_expanding(tmp_path: Path) -> None:
    inst = ROOT / "problems" / "p4" / "airborne-pi3.toml"
    head = (f'schema = "uamopt.study/1"\nname = "x"\nkind = "solve"\n'
            f'instances = ["{inst}"]\nbackends = ["lattice"]\n')
    f = _file(tmp_path, head + "repeat = 1_000_000_000\n", "repeat.toml")
    _refused(tmp_path, ["study", str(f), "--out", str(tmp_path / "out")], f, "repeat")
    values = ", ".join(str(1.0 + k / 1000) for k in range(100))
    grid = "".join(f'"{k}" = [{values}]\n' for k in
                   ("ris.resolution_xi", "channel.beta_db", "channel.tx_power_dbm",
                    "problem.ris_x_m"))
    f = _file(tmp_path, head + "[grid]\n" + grid, "grid.toml")  # 10^8 grid points
    _refused(tmp_path, ["study", str(f), "--out", str(tmp_path / "out")], f, "limit")


# ------------------------------------------------------------- 4. solver settings
@pytest.mark.parametrize("backend,setting", [
    ("pso", "particles = 0"), ("pso", "particles = -3"), ("pso", "seed = -1"),
    ("pso", "w = nan"), ("pso", "c1 = inf"), ("lattice", "grid = -5"), ("lattice", "grid = 0"),
    ("lattice", "tie_rtol = nan"), ("osqp", "max_iter = -1"), ("ipopt", 'linear_solver = "ma97"'),
    ("cvxpy", 'solver = "CLARABEL"\nmax_iter = -1'),
])
def test_solver_settings_are_range_checked(tmp_path: Path, backend: str, setting: str) -> None:
    f = _file(tmp_path, f'schema = "uamopt.solver/1"\nbackend = "{backend}"\n[settings]\n'
              f"{setting}\n", "prof.toml")
    instance = {"osqp": "cpf_qp/paper.toml", "cvxpy": "cpf_qp/paper.toml",
                "ipopt": "p1/airborne-pi3.toml"}.get(backend, "p4/airborne-pi3.toml")
    err = _refused(tmp_path, ["solve", str(ROOT / "problems" / instance), "--solver", str(f)], f)
    assert "settings." in err
    _refused(tmp_path, ["validate", str(f)], f)


def test_study_settings_are_range_checked(tmp_path: Path) -> None:
    f = _file(tmp_path, f'schema = "uamopt.study/1"\nname = "x"\nkind = "solve"\n'
              f'instances = ["{P4}"]\nbackends = ["pso"]\n[settings.pso]\nparticles = 0\n')
    _refused(tmp_path, ["study", str(f), "--out", str(tmp_path / "out")], f,
             "settings.pso.particles")


# ---------------------------------------------------- 5. no profile names a path
@pytest.mark.parametrize("option", ["write_data_filename", "log_csv_filename", "verbose"])
def test_cvxpy_profile_cannot_write_files(tmp_path: Path, option: str) -> None:
    target = tmp_path / "written"
    value = "true" if option == "verbose" else f'"{target}"'
    f = _file(tmp_path, 'schema = "uamopt.solver/1"\nbackend = "cvxpy"\n[settings]\n'
              f'solver = "SCS"\n{option} = {value}\n', "prof.toml")
    _refused(tmp_path, ["solve", str(ROOT / "problems/cpf_qp/paper.toml"), "--solver", str(f)],
             f, "unknown setting")
    assert not target.exists()


def test_cvxpy_backend_refuses_unlisted_options_from_python(tmp_path: Path) -> None:
    from uamopt import backends, formulations

    model = formulations.build(scenario.load(ROOT / "problems/cpf_qp/paper.toml"))
    target = tmp_path / "written"
    with pytest.raises(InputError, match="write_data_filename"):
        backends.get("cvxpy").solve(model, {"solver": "SCS", "write_data_filename": str(target)})
    assert not target.exists()


# ------------------------------------------------------- 7. awkward input paths
def test_awkward_input_paths(tmp_path: Path) -> None:
    fifo = tmp_path / "fifo.toml"
    os.mkfifo(fifo)
    long = tmp_path / ("a" * 300 + ".toml")
    for f in (fifo, Path("/dev/zero"), long):
        for args in (["validate", str(f)], ["solve", str(f)], ["simulate", str(f), "--out",
                     str(tmp_path / "out")], ["study", str(f), "--out", str(tmp_path / "out")],
                     ["solve", str(P4), "--solver", str(f)]):
            _refused(tmp_path, args, None)


def test_input_size_limit(tmp_path: Path) -> None:
    f = _file(tmp_path, S + "#" * (_toml.MAX_FILE_BYTES + 1) + "\n")
    _refused(tmp_path, ["validate", str(f)], f, "limit")


def test_deep_nesting(tmp_path: Path) -> None:
    f = _file(tmp_path, S + "x = " + "[" * 100_000 + "]" * 100_000 + "\n")
    _refused(tmp_path, ["validate", str(f)], f, "nested")


# ------------------------------------------------------------------- 8. suites
def test_suite_that_lists_itself(tmp_path: Path) -> None:
    a = _file(tmp_path, 'schema = "uamopt.suite/1"\nname = "a"\nfiles = ["a.toml"]\n', "a.toml")
    _refused(tmp_path, ["validate", str(a)], a, "cycle")
    b = _file(tmp_path, 'schema = "uamopt.suite/1"\nname = "b"\nfiles = ["c.toml"]\n', "b.toml")
    _file(tmp_path, 'schema = "uamopt.suite/1"\nname = "c"\nfiles = ["b.toml"]\n', "c.toml")
    _refused(tmp_path, ["validate", str(b)], None, "cycle")


# -------------------------------------------------------------- 9. negative seeds
@pytest.mark.parametrize("args", [
    ["simulate", "--seed", "-1"], ["delay-bounds", "--seed", "-1"], ["slots", "--seed", "-1"],
    ["reproduce", "--seed", "-1"], ["reproduce", "--workers", "0"], ["reproduce", "--workers", "-4"],
])
def test_negative_seeds_and_workers(tmp_path: Path, args: list[str]) -> None:
    _refused(tmp_path, [*args, "--out", str(tmp_path / "out")], None, args[1])


def test_negative_seed_in_files(tmp_path: Path) -> None:
    f = _file(tmp_path, S + "[aircraft.generator]\nseed = -1\n")
    _refused(tmp_path, ["simulate", str(f), "--out", str(tmp_path / "out")], f, "seed")
    st = _file(tmp_path, f'schema = "uamopt.study/1"\nname = "x"\nkind = "solve"\n'
               f'instances = ["{P4}"]\nbackends = ["lattice"]\nseeds = [-1]\n', "st.toml")
    _refused(tmp_path, ["study", str(st), "--out", str(tmp_path / "out")], st, "seeds")


# -------------------------------------------------------------------- 11. smaller
def test_usage_errors_are_one_line(tmp_path: Path) -> None:
    for args in (["simulate", "--seed", "x"], ["nosuch"], ["solve"], ["simulate", "--bogus"]):
        _refused(tmp_path, args, None)


def test_names_are_echoed_escaped(tmp_path: Path) -> None:
    f = _file(tmp_path, S + 'name = "a\\u001b[31mred"\n')
    code, out, err = run_cli("validate", str(f))
    assert code == 0 and "\x1b" not in out and "\\x1b" in out


def test_schema_to_a_full_device() -> None:
    import subprocess
    import sys

    if not Path("/dev/full").exists():
        pytest.skip("no /dev/full")
    with open("/dev/full", "w") as full:
        res = subprocess.run([sys.executable, "-m", "uamopt.cli", "schema"], stdout=full,
                             stderr=subprocess.PIPE, text=True, timeout=120)
    assert res.returncode == 2 and res.stderr.count("\n") == 1, res.stderr
    assert "Traceback" not in res.stderr


def test_limits_page_states_every_limit() -> None:
    """docs/limits.md names every MAX_* constant with its value (one home: the code)."""
    from uamopt.backends import settings
    from uamopt.study import spec

    page = (ROOT / "docs" / "limits.md").read_text()
    for mod in (_toml, scenario, spec, settings):
        for name in dir(mod):
            if not name.startswith("MAX_"):
                continue
            value = getattr(mod, name)
            assert f"`{name}`" in page, name
            shown = {"MAX_FILE_BYTES": "16 MiB", "MAX_INT": "2^53", "MAX_BACKOFF_WINDOW": "2^20",
                     "MAX_ABS": "1e12", "MAX_DB": "300"}.get(name, f"{value:,}")
            assert shown in page, (name, shown)
