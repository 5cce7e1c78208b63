"""The formal small-time-scale policy: the batched receding-horizon CPF QP
(:mod:`uamopt.formulations.cpf_qp`), first step applied, solved per aircraft by the
``daqp`` backend (default) or another ``cpf_qp`` backend (``osqp-blocks``: one OSQP per
aircraft block).

With ``daqp`` the model is :class:`~uamopt.formulations.cpf_condensed.CpfInputQp`: per
step only the aircraft's step parameters are written, and the condensed QP follows per
presence pattern through cached affine maps. With the others it is the full-space
:class:`~uamopt.formulations.cpf_qp.CpfQp` (fixed sparsity, built once for *all* N
aircraft; at each step only ``q, l, u`` change). Aircraft that are not flying in a
layer (switching, or gone) keep their block with their own (harmless, decoupled) data
and their rows are discarded, so the QP size never changes. Neighbours (ahead / behind) and the consensus mean come from
the same per-layer sort as the gradient policy, excluding switching aircraft. If the QP
is not solved to a usable point the step falls back to the gradient policy for that step
and the failure is counted (``n_fallbacks``).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from uamopt.control.cpf_gradient import (
    CpfGradientPolicy,
    FieldEval,
    window_velocity_sums,
)
from uamopt.fleet import SWITCHING
from uamopt.physics.safety import effective_layers, layer_neighbours

__all__ = ["CpfQpPolicy"]

FloatA = NDArray[np.float64]


class CpfQpPolicy:
    """Batched CPF QP policy (``--policy qp``)."""

    name = "qp"

    def __init__(self, scenario, n_aircraft: int, backend: str = "daqp",
                 settings: dict[str, Any] | None = None) -> None:
        from uamopt import backends
        from uamopt.formulations.cpf_condensed import CpfInputQp
        from uamopt.formulations.cpf_qp import CpfQp

        self.sc = scenario
        ref = scenario.planning.goal == "reference"
        # daqp solves the condensed QP; on the QP over the inputs it never writes the
        # full-space q, l, u (docs/cpf-qp.md). The other backends need the full space.
        cls = CpfInputQp if backend == "daqp" else CpfQp
        self.model = cls(scenario, int(n_aircraft),
                         goal_weight=scenario.planning.qp_w_track if ref else None)
        self.backend = backends.get(backend, "cpf_qp")
        self.settings = dict(self.backend.defaults)
        # ADMM (osqp, osqp-blocks): a policy step needs a good point, not 1e-6
        # optimality; looser tolerances keep the per-step cost low (warm start from the
        # previous step does the rest). The cap bounds a step's cost when a block stalls
        # (aircraft near v_max); such a block's point is still judged by its violation
        # below. daqp certifies the exact optimum at no extra cost and needs none of this.
        if backend.startswith("osqp"):
            self.settings.update({"eps_abs": 1e-4, "eps_rel": 1e-4, "polishing": False,
                                  "max_iter": 4000})
        self.accept_violation = 1e-2  # [m, m/s, m/s^2]: rows are in physical units
        self.settings.update(settings or {})
        self.fallback = CpfGradientPolicy(scenario)
        self.reference_goals = scenario.planning.goal == "reference"
        self.n_fallbacks = 0
        self.last_extras: dict[str, Any] = {}

    def batch(self, st):
        from uamopt.formulations.cpf_qp import CpfBatch

        inl = st.in_layer
        key = effective_layers(st.layer, inl)
        x = st.pos[:, 0]
        front, rear = layer_neighbours(x, key)
        has_f, has_r = front >= 0, rear >= 0
        v = st.vel.copy()
        v[:, 0] = np.clip(v[:, 0], 0.0, self.sc.dynamics.v_max_mps)  # keeps the QP feasible
        cnt, vsum = window_velocity_sums(x, v, key, self.sc.cpf.consensus_range_m)
        with np.errstate(invalid="ignore", divide="ignore"):
            cons = np.where(cnt[:, None] > 0, vsum / np.maximum(cnt, 1)[:, None], np.nan)
        lay = np.where(st.sw_state == SWITCHING, np.maximum(st.target, 0), st.layer)
        goal_x_ref = speed_ref = None
        if self.reference_goals:
            # a goal as a reference in time: where the reference is at each predicted
            # step, and its speed as the stable term's target (docs/planning.md)
            n, dt = self.model.n, self.sc.time.dt_s
            tk = st.step * dt + dt * np.arange(1, n + 1)
            r = st.reference()
            rx, rv, _ = type(r)(*(np.asarray(f)[:, None] for f in (
                r.t0, r.x0, r.v0, r.goal, r.t_due, r.v_after))).at(tk[None, :])
            has = inl & np.isfinite(st.goal[:, 0])
            goal_x_ref = np.where(has[:, None], rx, np.nan)
            speed_ref = np.where(has[:, None], rv, np.nan)
        return CpfBatch(
            pos=st.pos.copy(), vel=v, layer=lay.astype(np.int64),
            front_x=np.where(has_f, x[np.maximum(front, 0)], np.nan),
            front_vx=np.where(has_f, v[np.maximum(front, 0), 0], np.nan),
            rear_x=np.where(has_r, x[np.maximum(rear, 0)], np.nan),
            rear_vx=np.where(has_r, v[np.maximum(rear, 0), 0], np.nan),
            consensus_v=cons, goal=np.where(inl[:, None], st.goal, np.nan),
            goal_x_ref=goal_x_ref, speed_ref=speed_ref, accel_prev=st.accel_prev.copy(),
        )

    def __call__(self, st, fields: FieldEval | None = None) -> FloatA:
        """First-step accelerations ``[N, 2]`` [m/s^2] of the aircraft flying in a layer."""
        from uamopt import backends
        from uamopt.blas import blas_threads

        # one OpenBLAS thread for the whole step: its products are small (uamopt.blas),
        # and the model's evaluate (in backends.solve) runs outside the backend's scope
        with blas_threads(1):
            self.model.update(self.batch(st))
            try:
                res = backends.solve(self.model, self.backend, self.settings)
                # The toolkit's finalize() demotes a point whose violation exceeds 1e-6 to
                # "infeasible"; at the policy's tolerance (1e-4) that is normal, so the
                # point is judged by its own violation. limit_acceleration() clips what is
                # applied anyway.
                self.last_extras = res.extras  # how the step was solved (benchmarks read it)
                ok = res.max_violation <= self.accept_violation and np.all(np.isfinite(res.x))
                a = self.model.first_accelerations(res.x) if ok else None
            except Exception:  # noqa: BLE001 - one bad step must not stop the flight
                a = None
        if a is None or not np.all(np.isfinite(a)):
            self.n_fallbacks += 1
            return self.fallback(st, fields)
        return np.where(st.in_layer[:, None], a, 0.0)
