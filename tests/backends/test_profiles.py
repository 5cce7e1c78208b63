"""Solver profiles: every file loads; bad ones fail with file and field."""

from __future__ import annotations

from pathlib import Path

import pytest

from uamopt import backends
from uamopt.backends import profiles
from uamopt.errors import InputError

ROOT = Path(__file__).resolve().parents[2]
FILES = sorted((ROOT / "solvers").glob("*.toml"))
HEAD = 'schema = "uamopt.solver/1"\n'


@pytest.mark.parametrize("path", FILES, ids=lambda p: p.stem)
def test_every_profile_loads(path: Path) -> None:
    p = profiles.load(path)
    b = backends.get(p.backend)
    assert set(p.families) <= set(b.families)


def test_required_profiles_exist() -> None:
    names = {p.stem for p in FILES}
    assert {"pso", "pso-high", "ipopt", "ipopt-high", "lattice"} <= names


BAD = [
    ("unknown-key", HEAD + 'backend = "pso"\ncolour = 1\n', "colour", "unknown key"),
    ("unknown-setting", HEAD + 'backend = "pso"\n[settings]\nswarm = 3\n', "settings.swarm",
     "unknown setting"),
    ("wrong-type", HEAD + 'backend = "pso"\n[settings]\nparticles = 2.5\n',
     "settings.particles", "valid integer"),
    ("wrong-family", HEAD + 'backend = "lattice"\nfamilies = ["p1"]\n', "families",
     "does not solve"),
    ("unknown-backend", HEAD + 'backend = "gurobi"\n', "backend", "unknown backend"),
    ("no-schema", 'backend = "pso"\n', "schema", "missing schema"),
    ("bad-schema", 'schema = "uamopt.solver/9"\nbackend = "pso"\n', "schema", "unknown schema"),
    ("not-toml", "backend = \n", None, "not valid TOML"),
]


@pytest.mark.parametrize("name,text,field,words", BAD, ids=[b[0] for b in BAD])
def test_bad_profiles(tmp_path: Path, name, text, field, words) -> None:
    f = tmp_path / f"{name}.toml"
    f.write_text(text)
    with pytest.raises(InputError) as exc:
        profiles.load(f)
    msg = str(exc.value)
    assert "\n" not in msg and msg.startswith(str(f)) and words in msg
    if field:
        assert exc.value.field == field and f": {field}: " in msg


def test_profile_for_the_wrong_family(tmp_path: Path) -> None:
    f = tmp_path / "p4only.toml"
    f.write_text(HEAD + 'backend = "pso"\nfamilies = ["p4"]\n')
    with pytest.raises(InputError) as exc:
        profiles.resolve(str(f), "p1")
    assert exc.value.field == "families" and exc.value.file == str(f)


def test_resolve_names_paths_and_unknowns() -> None:
    b, s, label = profiles.resolve("pso", "p4")
    assert b.name == "pso" and s == b.defaults and label == "pso"
    b, s, label = profiles.resolve("pso-high", "p4")
    assert b.name == "pso" and s["particles"] == 100 and label == "pso-high"
    b, s, label = profiles.resolve(str(ROOT / "solvers" / "ipopt-high.toml"), "p1")
    assert b.name == "ipopt" and s["tol"] == 1e-10
    with pytest.raises(InputError) as exc:
        profiles.resolve("simplex", "p4")
    assert "known backends:" in str(exc.value) and "lattice" in str(exc.value)
