"""What ``uamopt validate`` checks: everything the command that reads the file checks.

A file is recognised by its schema line: an instance (``uamopt.problem/1``) is loaded and
then checked as its command would check it (the family's ``[problem]`` table by building
its model, a scenario's initial aircraft for a start in conflict), a suite expands into
its instances, a study is loaded in full (every grid point on every instance), a solver
profile is loaded with its settings checked. Each check raises
:class:`~uamopt.errors.InputError`, one line naming the file and the field.
"""

from __future__ import annotations

from pathlib import Path

from uamopt import scenario as scenario_mod
from uamopt.errors import InputError


def check_instance(sc: scenario_mod.Scenario, source: str) -> None:
    """The checks the reading command adds to the schema's for an instance."""
    from uamopt import formulations

    if sc.family in formulations.FAMILIES:  # solve / compare build the model
        formulations.build(sc, source=source)
    elif sc.family == "scenario":  # simulate, slots, channel start the fleet
        from uamopt.fleet import initial_state

        try:
            initial_state(sc)
        except InputError as exc:
            raise InputError(exc.detail, file=source, field=exc.field) from None


def check_file(path: Path) -> tuple[str, list[Path]]:
    """(what the file is, files it lists to check next); InputError when it is bad."""
    from uamopt.backends import profiles
    from uamopt.study import suite
    from uamopt.study.spec import STUDY_SCHEMA, load_study

    src = str(path)
    data = scenario_mod.read_toml(path)
    schema = data.get("schema")
    if schema == suite.SCHEMA:
        members = suite.load(path)
        return f"suite of {len(members)} instance(s)", members
    if schema == STUDY_SCHEMA:
        st = load_study(path)
        return f"study {scenario_mod.shown(st.spec.name)} of {len(st.instances)} instance(s)", []
    if schema == profiles.SCHEMA:
        prof = profiles.load(path)
        return f"solver profile {scenario_mod.shown(prof.name)} ({prof.backend})", []
    sc = scenario_mod.from_mapping(data, source=src)
    check_instance(sc, src)
    return f"{sc.family} {scenario_mod.shown(sc.name)}", []
