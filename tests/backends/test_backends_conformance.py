"""Every backend on every family it claims: the contract of the registry, checked alike.

For each registered backend and each family in its ``families``, on the first shipped
instance of that family: the backend's defaults pass the settings rules, the solve
returns a :class:`~uamopt.result.Result` named after the backend, judged by the model's
own ``evaluate`` through :func:`uamopt.backends.solve` (``finalize`` again changes
nothing), with a finite point of the
model's size, and it succeeds (every shipped instance is solvable). A family the
backend does not claim is refused with an InputError.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from uamopt import backends, formulations, scenario
from uamopt.backends.settings import check_settings
from uamopt.errors import InputError
from uamopt.result import Result, Status, finalize

ROOT = Path(__file__).resolve().parents[2]
PAIRS = [(name, fam) for name in backends.names() for fam in backends.get(name).families]


def _instance(family: str) -> Path:
    files = sorted((ROOT / "problems" / family).glob("*.toml"))
    assert files, f"no shipped instance of family {family!r}"
    return files[0]


def test_every_family_has_a_backend_and_a_default() -> None:
    claimed = {fam for _, fam in PAIRS}
    assert set(formulations.FAMILIES) <= claimed
    for fam in formulations.FAMILIES:
        assert fam in backends.get(formulations.default_backend(fam)).families


@pytest.mark.parametrize(("name", "family"), PAIRS, ids=[f"{n}-{f}" for n, f in PAIRS])
def test_backend_solves_what_it_claims(name: str, family: str) -> None:
    b = backends.get(name, family)
    assert check_settings(b, dict(b.defaults)) == b.defaults
    path = _instance(family)
    model = formulations.build(scenario.load(path), source=str(path))
    res = backends.solve(model, b)
    assert isinstance(res, Result) and isinstance(res.status, Status)
    assert res.backend == name
    x = np.asarray(res.x, dtype=float)
    assert x.size > 0 and np.all(np.isfinite(x))
    fun, viol = model.evaluate(x)
    assert (res.fun, res.max_violation) == (float(fun), float(viol))
    again = finalize(model, res)
    assert (again.status, again.fun, again.max_violation) == (res.status, res.fun,
                                                              res.max_violation)
    assert res.success, (path.name, res.status, res.message)


@pytest.mark.parametrize("name", backends.names())
def test_backend_refuses_a_family_it_does_not_claim(name: str) -> None:
    other = [f for f in formulations.FAMILIES if f not in backends.get(name).families]
    for fam in other:
        with pytest.raises(InputError, match="does not solve"):
            backends.get(name, fam)
