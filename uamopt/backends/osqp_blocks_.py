"""OSQP per aircraft: the batched CPF QP split into its identical per-aircraft blocks.

The CPF QP of a batch of M aircraft is block diagonal, ``P = kron(I_M, P_b)`` and
``A = kron(I_M, A_b)``, with only ``q, l, u`` differing per aircraft. Solved as one
OSQP problem, the whole batch iterates until its slowest aircraft converges, so the
cost per aircraft grows with M (docs/cpf-qp.md). Here each block gets its own OSQP
object (set up once, then ``update`` + warm start), so every aircraft pays only for its
own iterations and the cost per step is linear in M. The blocks come from the model
(``block_matrices()``). It was the QP policy's solver before ``daqp``
(docs/cpf-qp.md); ``benchmarks/bench_sim.py`` flies both in the same run.
"""

from __future__ import annotations

import time
from dataclasses import replace
from typing import Any

import numpy as np
import scipy.sparse as sp

from uamopt.backends.osqp_ import (
    BACKEND,
    finite_or_error,
    full_settings,
    map_status,
    settings_key,
    setup_solver,
)
from uamopt.backends.registry import register, worst
from uamopt.errors import InputError
from uamopt.result import Result, Status

__all__ = ["solve"]


def _n_blocks(model: Any) -> int:
    for name in ("n_aircraft", "M", "m"):
        m = getattr(model, name, None)
        if isinstance(m, (int, np.integer)) and m > 0:
            return int(m)
    raise InputError("osqp-blocks needs a batched model with an aircraft count",
                     field="--solver")


def solve(model: Any, settings: dict[str, Any] | None = None) -> Result:
    """Solve each aircraft's block with its own cached OSQP object; assemble x (raw
    result; its status is the worst of its blocks')."""
    if not hasattr(model, "block_matrices"):
        raise InputError(f"the osqp-blocks backend needs a block-diagonal QP model (family {model.family!r})",
                         field="--solver")
    s = full_settings(settings)
    P, q, A, lo, up = model.qp()
    m = _n_blocks(model)
    cache = getattr(model, "solver_cache", None)
    if cache is None:
        cache = {}
    key = "blocks:" + settings_key(s)
    t0 = time.perf_counter()
    solvers = cache.get(key)
    nb, mb = q.size // m, lo.size // m
    qb, lb, ub = q.reshape(m, nb), lo.reshape(m, mb), up.reshape(m, mb)
    if solvers is None:
        Pb, Ab = model.block_matrices()
        Pb = sp.triu(Pb, format="csc")
        Ab = sp.csc_matrix(Ab)
        # one factorisation per aircraft, once per model
        solvers = [setup_solver(Pb, qb[i], Ab, lb[i], ub[i], s) for i in range(m)]
        cache[key] = solvers
    else:
        for i, so in enumerate(solvers):
            so.update(q=qb[i], l=lb[i], u=ub[i])
    x = np.empty(q.size)
    iters = np.empty(m, dtype=int)
    statuses: list[Status] = []
    for i, so in enumerate(solvers):
        res = so.solve(raise_error=False)
        xi = res.x if res.x is not None else np.full(nb, np.nan)
        x[i * nb:(i + 1) * nb] = xi
        iters[i] = res.info.iter
        statuses.append(map_status(int(res.info.status_val)))
    x, status = finite_or_error(x, worst(statuses))
    result = Result(
        x=x, fun=float("nan"), status=status, nit=int(iters.max(initial=0)),
        solve_time_s=time.perf_counter() - t0, backend="osqp-blocks", settings=s,
        message=f"osqp-blocks: {sum(st.success for st in statuses)}/{m} blocks solved",
        extras=dict(block_iter=iters, block_status=[st.value for st in statuses]),
    )
    return result


# osqp's settings and statuses, its own adapter
register(replace(BACKEND, name="osqp-blocks", run=solve,
                 description="OSQP per aircraft block (batched CPF QP split exactly), "
                             "linear in M"))
