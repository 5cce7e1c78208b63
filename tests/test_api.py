"""The Python API as a user meets it: results read like scipy's, instances by name."""

from __future__ import annotations

import numpy as np
import pytest

from uamopt import backends, formulations, scenario
from uamopt.result import Result, Status


def _solve(name: str, solver: str) -> Result:
    sc = scenario.load(name)
    model = formulations.build(sc)
    return backends.solve(model, backends.get(solver, sc.family))


def test_result_is_subscriptable_like_optimize_result() -> None:
    res = _solve("p4/airborne-pi3", "lattice")
    assert res["status"] is Status.OPTIMAL and res["success"] is True
    np.testing.assert_array_equal(res["x"], res.x)
    assert res["fun"] == res.fun and "max_violation" in res and "nope" not in res
    assert {k: res[k] for k in res.keys()}["backend"] == "lattice"
    with pytest.raises(KeyError):
        res["nope"]


@pytest.mark.parametrize("profile", ["cvxpy", "cvxpy-clarabel", "cvxpy-osqp"])
def test_shipped_cvxpy_profiles_solve_to_optimality_without_warnings(profile: str) -> None:
    """A shipped profile must not ask for more than its solver attains (Clarabel at
    tol_feas = 1e-10 stopped 'almost solved': optimal_inaccurate and a raw UserWarning)."""
    import warnings

    sc = scenario.load("cpf_qp/paper")
    model = formulations.build(sc)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        res = backends.solve(model, profile)
    assert res.status is Status.OPTIMAL, res.message


@pytest.mark.parametrize("solver", ["OSQP", "CLARABEL"])
def test_cvxpy_warnings_go_into_the_result_message(solver: str) -> None:
    """Any CVXPY UserWarning (here: an iteration limit far too small, "Solution may be
    inaccurate") is said by the result, not printed on stderr."""
    import warnings

    sc = scenario.load("cpf_qp/paper")
    model = formulations.build(sc)
    b = backends.get("cvxpy", sc.family)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # a warning escaping the backend fails here
        res = b.solve(model, {"solver": solver, "max_iter": 5})
    assert res.status is not Status.OPTIMAL
    assert "cvxpy warned: Solution may be inaccurate" in res.message, res.message
    assert res.extras["warnings"] and all("inaccurate" in w for w in res.extras["warnings"])
