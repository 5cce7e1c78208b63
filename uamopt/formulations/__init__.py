"""Explicit models of the paper's problems, one module per problem family.

The families are :data:`uamopt.scenario.OPTIMISATION_FAMILIES`; the module of family
``F`` is ``uamopt.formulations.F``. Each module offers ``build(scenario) -> Model`` and
``DEFAULT_BACKEND`` (the backend ``uamopt solve`` uses without ``--solver``): the model is built once from a
validated instance (family-specific parameters come from the instance's ``[problem]``
table) and has its own ``evaluate(x) -> (objective, max_violation)``.
NLP models also offer ``casadi_nlp()``; QP models offer ``qp()`` (see the modules).
"""

from __future__ import annotations

from importlib import import_module
from typing import Any

from uamopt.errors import InputError
from uamopt.scenario import OPTIMISATION_FAMILIES as FAMILIES

__all__ = ["FAMILIES", "build", "default_backend"]


def default_backend(family: str) -> str:
    """The backend that solves ``family`` when none is named."""
    return import_module(f"uamopt.formulations.{family}").DEFAULT_BACKEND


def build(scenario: Any, source: str | None = None) -> Any:
    """Build the model of the instance's family."""
    if scenario.family not in FAMILIES:
        raise InputError(f"family {scenario.family!r} has no optimisation model; "
                         f"solvable families: {', '.join(FAMILIES)}", file=source, field="family")
    module = import_module(f"uamopt.formulations.{scenario.family}")
    try:
        return module.build(scenario)
    except InputError as exc:
        if exc.file is None and source is not None:
            raise InputError(exc.detail, file=source, field=exc.field) from None
        raise
