"""P4's goals respect separation: the admissible interval of a planned aircraft's goal.

A P4 goal is a position due at ``t_due = t + T`` (T the P4 horizon), flown as a
reference of constant acceleration ``a = 2 (x - x0 - v0 T) / T^2`` from the aircraft's
position and speed now (``x0``, ``v0``). A goal whose reference puts the aircraft inside
d_safe of a same-layer neighbour's predicted path is a plan no pilot would accept, and
the CPF's repulsive field, weak just inside d_safe, does not undo it (docs/simulator.md,
the pso planner at N = 5). So the planner bounds each planned aircraft's goal ``x``
(docs/planning.md, "Goals respect separation"), at every simulator step ``tau`` of the
horizon:

* behind its leader (the nearest aircraft ahead among those flying in its layer now):
  ``x(tau) + d_safe(v(tau)) <= x_lead(tau)``, its own d_safe at the reference's speed
  ``v(tau) = v0 + a tau``: a quadratic in ``a`` (:func:`accel_bound_behind`, closed form);
* ahead of its follower: ``x(tau) >= x_follow(tau) + d_safe(v_follow(tau))``, the
  follower's own requirement (the conflict rule's: the follower's d_safe), linear in ``a``.

Both bounds are monotone in the goal, so they give one interval of goals (*strict*: every
step; *at the due time*: the last step only). P4's box is cut to the strict one where it
meets what the whole acceleration set reaches, else to the one at the due time
(:func:`uamopt.formulations.p4.separated_box` says how the cut goes, also when no
reachable goal is admissible). The due-time interval is the fallback because a pair
already inside d_safe (or at its edge and closing) cannot be outside it at the first
steps whatever the plan; it can be by the due time.

Neighbours' paths over the horizon (:meth:`GoalSeparation.start`,
:meth:`GoalSeparation.planned`): an aircraft planned earlier in this slot along its new
reference (pairs are planned in the assignment's order, so of two neighbours the later
is bounded by the earlier's actual plan); an aircraft of this slot's pairs with a
reference not yet due along that reference (:meth:`uamopt.fleet.SimState.reference`) to
its due time, then at the speed it ends with; anyone else (a reference due now, to be
re-planned in this slot; no pair: its goal is dropped; fixed goals) at constant velocity. Aircraft switching
layers are nobody's neighbour here (the CPF's adjacency,
:func:`uamopt.physics.safety.effective_layers`): where they land is the switching
decision's arrival check. A standing goal whose aircraft's neighbours changed since it
was planned (a leader switched away, a switcher landed beside it) is re-planned at the
next slot rather than kept: its bounds were another traffic's.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
from numpy.typing import NDArray

from uamopt.fleet import SimState
from uamopt.params import d_safe_coefficients_of
from uamopt.physics.safety import effective_layers, layer_neighbours, safe_distance_at

__all__ = ["GoalSeparation", "accel_bound_behind"]

FloatA = NDArray[np.float64]
IntA = NDArray[np.int64]


def accel_bound_behind(x_lead: FloatA, x0: float, v0: float, tau: FloatA, quad: float,
                       lin: float) -> FloatA:
    """The largest constant acceleration ``a`` [m/s^2] from ``(x0, v0)`` that keeps
    ``x(tau) + d_safe(v(tau)) <= x_lead`` at the times ``tau`` [s] (each its own bound),
    ``x(tau) = x0 + v0 tau + a tau^2 / 2``, ``v(tau) = v0 + a tau``, ``d_safe(v) = quad v^2
    + lin v`` (v >= 0).

    Written out, ``A a^2 + B a - C <= 0`` with ``A = quad tau^2``, ``B = tau^2 / 2 + (2 quad
    v0 + lin) tau``, ``C = x_lead - x0 - v0 tau - d_safe(v0)``; the left side grows with
    ``a`` wherever ``v >= 0``, so the bound is the larger root, written without
    cancellation, ``2 C / (B + sqrt(B^2 + 4 A C))``; ``-inf`` where there is none (no
    acceleration keeps the aircraft behind)."""
    tau = np.asarray(tau, dtype=float)
    A = quad * tau * tau
    B = 0.5 * tau * tau + (2.0 * quad * v0 + lin) * tau
    C = np.asarray(x_lead, dtype=float) - x0 - v0 * tau - (quad * v0 * v0 + lin * v0)
    disc = B * B + 4.0 * A * C
    with np.errstate(invalid="ignore", divide="ignore"):
        a = 2.0 * C / (B + np.sqrt(disc))
    return np.where(disc >= 0.0, a, -np.inf)


class GoalSeparation:
    """The separation-admissible goals of each planning slot (module docstring)."""

    def __init__(self, scenario, horizon_s: float, reference_goals: bool) -> None:
        self.horizon_s = T = float(horizon_s)
        self.reference_goals = bool(reference_goals)
        self.quad, self.lin = d_safe_coefficients_of(scenario)
        n = max(1, int(round(T / scenario.time.dt_s)))
        self.tau = T * np.arange(1, n + 1) / n  # the simulator's steps of the horizon
        z = np.zeros((0, n))
        self.x0, self.v0, self.px, self.pv = z[:, 0], z[:, 0], z, z
        self.front = self.rear = np.zeros(0, dtype=np.int64)
        self._planned_with: dict[int, tuple[int, int]] = {}  # aircraft -> (front, rear)

    def start(self, st: SimState, t_s: float, paired: IntA) -> None:
        """Predict everyone's path over this slot's horizon (before the planner clears
        the goals). ``paired``: the aircraft of this slot's pairs."""
        self.x0, self.v0 = st.pos[:, 0].copy(), st.vel[:, 0].copy()
        self.px = self.x0[:, None] + self.v0[:, None] * self.tau
        self.pv = np.repeat(self.v0[:, None], self.tau.size, axis=1)
        if self.reference_goals:  # standing references: to their due time, then on at
            ref = st.reference()  # the speed they end with (a jump to the layer speed
            # is not what an aircraft re-planned at its due time flies)
            ref = replace(ref, v_after=ref.at(ref.t_due)[1])
            rx, rv, _ = ref.at(t_s + self.tau[:, None])  # [steps, N]
            use = np.zeros(st.n, dtype=bool)
            use[paired[paired >= 0]] = True
            use &= (st.goal_due > t_s + 1e-9) & np.isfinite(rx).all(axis=0)
            self.px[use], self.pv[use] = rx.T[use], rv.T[use]
        self.front, self.rear = layer_neighbours(st.pos[:, 0], effective_layers(st.layer,
                                                                                st.in_layer))

    def _goal(self, a: int, accel: FloatA) -> FloatA:
        T = self.horizon_s
        return self.x0[a] + self.v0[a] * T + 0.5 * accel * T * T

    def intervals(self, a: int) -> tuple[tuple[float, float], tuple[float, float]]:
        """``((lo, hi) strict, (lo, hi) at the due time)`` [m]: the goals of aircraft ``a``
        that keep separation from its follower (``lo``) and its leader (``hi``) at every
        step of the horizon, and at its last step only; +-inf: no neighbour."""
        lo, hi = np.full(2, -math.inf), np.full(2, math.inf)
        f, r = int(self.front[a]), int(self.rear[a])
        x0, v0, tau = float(self.x0[a]), float(self.v0[a]), self.tau
        if f >= 0:
            acc = accel_bound_behind(self.px[f], x0, v0, tau, self.quad, self.lin)
            hi = self._goal(a, np.array([acc.min(), acc[-1]]))
        if r >= 0:
            need = self.px[r] + safe_distance_at(np.abs(self.pv[r]), self.quad, self.lin)
            acc = 2.0 * (need - x0 - v0 * tau) / (tau * tau)
            lo = self._goal(a, np.array([acc.max(), acc[-1]]))
        return (float(lo[0]), float(hi[0])), (float(lo[1]), float(hi[1]))

    def neighbours_changed(self, a: int) -> bool:
        """Are aircraft ``a``'s neighbours now others than those its standing goal was
        bounded by (a leader left the layer, a switcher landed beside it)? Then the goal
        is re-planned, not kept."""
        was = self._planned_with.get(a)
        return was is not None and was != (int(self.front[a]), int(self.rear[a]))

    def planned(self, a: int, x_goal: float) -> None:
        """Aircraft ``a`` got the goal ``x_goal`` in this slot: its neighbours planned
        after it are bounded by its new reference."""
        self._planned_with[a] = (int(self.front[a]), int(self.rear[a]))
        T, x0, v0 = self.horizon_s, self.x0[a], self.v0[a]
        accel = 2.0 * (x_goal - x0 - v0 * T) / (T * T)
        self.px[a] = x0 + v0 * self.tau + 0.5 * accel * self.tau * self.tau
        self.pv[a] = v0 + accel * self.tau
