"""Decisions: the small-time-scale policies (the paper's CPF gradient, the batched CPF
QP), layer switching (Alg. 3) and the large-time-scale planner (RIS assignment and P4
goals; the only place the loop calls a backend). Never imports :mod:`uamopt.sim`."""

from uamopt.errors import InputError

#: the small-time-scale policies, by name (``--policy``)
POLICIES: tuple[str, ...] = ("gradient", "qp")


def check_policy(name: str) -> None:
    """InputError (field ``--policy``) unless ``name`` is a policy."""
    if name not in POLICIES:
        raise InputError(f"unknown policy {name!r}; known: {', '.join(POLICIES)}",
                         field="--policy")
