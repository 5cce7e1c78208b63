"""The registry and the one entry point :func:`uamopt.backends.solve`.

Adapters return raw results; :func:`uamopt.backends.solve` (through
:meth:`Backend.solve`) judges them, exactly once, at the entry's ``feas_tol``; no other
code in the package calls ``finalize``. Status maps
have one shape (the solver's code -> :class:`Status`, unknown codes ERROR).
"""

from __future__ import annotations

import ast
from collections.abc import Mapping
from pathlib import Path

import numpy as np
import pytest

import uamopt
from uamopt import backends, formulations, scenario
from uamopt.backends import Backend, profiles, registry
from uamopt.result import FEAS_TOL, Result, Status

PKG = Path(__file__).resolve().parents[2] / "uamopt"


class Square:
    """min x^2 s.t. x <= 1: evaluate(2) = (4, 1) by hand."""

    name, family = "square", "test"

    def evaluate(self, x: np.ndarray) -> tuple[float, float]:
        v = float(np.asarray(x).ravel()[0])
        return v * v, max(v - 1.0, 0.0)


def _claims(status: Status, x: float = 2.0, **kw) -> Backend:
    def run(model, settings):
        return Result(x=np.array([x]), fun=-1.0, status=status, backend="fake",
                      settings=dict(settings), message="fake: claimed")
    return Backend(name="fake", families=("test",), run=run, defaults={"a": 1}, **kw)


def test_a_claimed_success_is_judged_by_the_model() -> None:
    res = backends.solve(Square(), _claims(Status.OPTIMAL), {"b": 2})
    assert (res.fun, res.max_violation) == (4.0, 1.0)  # the model's, not the claim's -1
    assert res.status is Status.INFEASIBLE and res.message == "fake: claimed"
    assert res.settings == {"a": 1, "b": 2}  # settings override the defaults
    assert backends.solve(Square(), _claims(Status.FEASIBLE)).status is Status.ERROR
    assert backends.solve(Square(), _claims(Status.OPTIMAL, x=1.0 + FEAS_TOL / 2)
                          ).status is Status.OPTIMAL
    loose = _claims(Status.OPTIMAL, feas_tol=2.0)  # the entry's own tolerance
    assert backends.solve(Square(), loose).status is Status.OPTIMAL
    failed = backends.solve(Square(), _claims(Status.ITERATION_LIMIT, x=0.5))
    assert failed.status is Status.ITERATION_LIMIT and failed.fun == 0.25


def test_finalize_runs_exactly_once_per_solve(monkeypatch: pytest.MonkeyPatch) -> None:
    calls: list[str] = []
    real = registry.finalize

    def counting(model, result, feas_tol=FEAS_TOL):
        calls.append(result.backend)
        return real(model, result, feas_tol)

    monkeypatch.setattr(registry, "finalize", counting)
    sc = scenario.load("p4/airborne-pi3")
    model = formulations.build(sc)
    prof = profiles.load(profiles.REPO_SOLVERS / "pso.toml")
    for how in ("lattice", "pso-high", prof, backends.get("lattice")):
        calls.clear()
        backends.solve(model, how)
        assert len(calls) == 1, how
    calls.clear()
    backends.get("pso").solve(model, {"seed": 2})
    uamopt.solve("p4/airborne-pi3", solver="lattice")
    assert calls == ["pso", "lattice"]


def test_finalize_returns_what_dataclasses_replace_returns() -> None:
    """finalize copies the raw result's fields (its own replace, without dataclasses'
    per-field machinery): every field equal to dataclasses.replace's, the raw result
    untouched."""
    import dataclasses

    from uamopt.result import finalize

    raw = Result(x=np.array([2.0]), fun=-1.0, status=Status.OPTIMAL, nit=3, solve_time_s=0.5,
                 backend="fake", settings={"a": 1}, message="", extras={"k": [1, 2]})
    got = finalize(Square(), raw)
    ref = dataclasses.replace(raw, fun=4.0, max_violation=1.0, status=Status.INFEASIBLE,
                              message=Status.INFEASIBLE.message)
    assert type(got) is Result and got is not raw
    for f in dataclasses.fields(Result):
        assert repr(getattr(got, f.name)) == repr(getattr(ref, f.name)), f.name
    assert (raw.fun, raw.status, raw.max_violation) == (-1.0, Status.OPTIMAL, 0.0)


def test_no_other_module_calls_finalize() -> None:
    """The registry entry's solve is the only caller (adapters return raw results)."""
    callers = set()
    for path in PKG.rglob("*.py"):
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, ast.Call):
                f = node.func
                name = f.id if isinstance(f, ast.Name) else getattr(f, "attr", None)
                if name == "finalize":
                    callers.add(path.relative_to(PKG).as_posix())
    assert callers == {"backends/registry.py"}


def test_profile_and_caller_settings_stack() -> None:
    sc = scenario.load("p4/airborne-pi3")
    res = backends.solve(formulations.build(sc), "pso-high", {"seed": 5})
    assert res.settings["particles"] == 100 and res.settings["seed"] == 5


@pytest.mark.parametrize("name", backends.names())
def test_status_maps_have_one_shape(name: str) -> None:
    b = backends.get(name)
    assert isinstance(b.status_map, Mapping)
    assert all(isinstance(v, Status) for v in b.status_map.values())
    assert len({type(k) for k in b.status_map}) <= 1  # one kind of code per solver
    assert b.status_of(object()) is Status.ERROR
    for code, st in b.status_map.items():
        assert b.status_of(code) is st
    assert 0 < b.feas_tol < 1e-3


def test_worst_status() -> None:
    assert backends.worst([]) is Status.OPTIMAL
    assert backends.worst([Status.OPTIMAL, Status.FEASIBLE, Status.OPTIMAL]) is Status.FEASIBLE
    assert backends.worst([Status.ITERATION_LIMIT, Status.NUMERICAL_ERROR]) \
        is Status.NUMERICAL_ERROR
    assert set(backends.SEVERITY) == set(Status)


def test_study_outcomes_are_status_values() -> None:
    """A study kind that evaluates is EVALUATED ('ok'), a case that raises CRASHED
    ('crashed'): the values the result files always held, now Status members."""
    from uamopt.study.cases import Case
    from uamopt.study.kinds import CRASHED, run_case

    assert Status("ok") is Status.EVALUATED and Status.EVALUATED.success
    assert Status(CRASHED) is Status.CRASHED and not Status.CRASHED.success
    bad = Case(kind="solve", instance="<none>", scenario={"nope": 1}, grid=(), seed=0,
               backend="lattice", repeat=0, settings={}, case_id="x")
    rec = run_case(bad)
    assert rec["status"] == Status.CRASHED.value and rec["success"] is False
