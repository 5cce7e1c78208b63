r"""The paper's small-time-scale policy: composite potential field (CPF) + velocity consensus.

For every aircraft ``i`` flying in a layer (paper eqs. F_attr ... F_goal, F_total, a_i)::

    a_i = -grad F_total(i) - g * sum_{j in N_i} (v_i - v_j)
    F_total = w1 F_attr + w2 F_stab + w3 F_repu + w4 F_layer + w5 F_goal

with

* ``F_attr = (d_{i,pre} - d_safe)^2`` if ``d_{i,pre} >= d_safe`` else 0 (``d_{i,pre}``: gap to
  the aircraft ahead in the same layer; ``d_safe`` from the follower ``i``'s own speed);
* ``F_stab = (v_x - v_n)^2 + v_y^2`` (``v_n``: expected speed of ``i``'s layer);
* ``F_repu = sum over the adjacent aircraft j (ahead and behind) with d_ij < d_safe of
  (1/d_ij - 1/d_safe)^2``; the pair's ``d_safe`` is the follower's, as in
  :func:`uamopt.physics.safety.conflicts`;
* ``F_layer = (h - h_m)^2`` with ``h_m`` the nearest layer height (the paper's piecewise
  definition for three layers, generalised to any number);
* ``F_goal = ||s_i - s*_goal||^2`` for aircraft with a large-time-scale goal (the RIS carrier
  and the aircraft it serves), 0 otherwise. With goals as references in time
  (``planning.goal = "reference"``, docs/planning.md) the simulator passes
  ``reference = (r(t), r'(t), r''(t))``, where the aircraft should be now; then the goal
  force is the critically damped tracking law ``r'' - k_p (x - r) - k_d (v_x - r')``
  with ``k_p = 1/tau^2``, ``k_d = 2/tau`` (``tau = planning.track_time_s``) instead of
  ``-w5 grad F_goal`` (F_goal is still logged as ``||s - r(t)||^2``), and it replaces the
  attractive, stable and consensus terms along x for that aircraft: the reference is a
  plan the aircraft can fly (P4's reachable set), so it is flown, not traded against
  fields that were not part of the plan. The repulsive field still acts (separation
  first) and the vertical fields are unchanged. The layer speed comes back through the
  plan: P4's continuation point flies at the layer speed after the due time
  (docs/planning.md).

Comfort (:class:`CpfGradientPolicy`): the change of the in-layer acceleration between
steps is rate limited, ``|a_k - a_{k-1}| <= cpf.jerk_max_mps3 dt`` (a documented filter;
the paper's field has none); the limit is lifted for an aircraft whose repulsive field
acts (separation first).

docs/assumptions.md A18 (how ``-grad F`` mixes position and velocity fields) - decision:
``F_attr, F_repu, F_layer, F_goal`` depend on position and their negative gradient with
respect to the aircraft's own position ``s_i`` (neighbours held fixed) is an acceleration;
``F_stab`` depends on velocity and its negative gradient with respect to ``v_i``,
``-2 (v_x - v_n, v_y)``, acts as a velocity-error feedback. The weights absorb the units
(m^-1 s^-2 for position fields, s^-1 for the stable field). This is the only reading under
which the stable field can "push aircraft to maintain the layer speed" (a position
gradient of a velocity-only field is zero).

Velocity consensus: ``N_i`` is every aircraft of the same layer (flying in it, not on a
switch profile) within ``cpf.consensus_range_m`` horizontally, ``g = cpf.consensus_gain``
[1/s]. The sums are computed per layer with sorted positions and prefix sums, so the
cost is O(N log N) with no all-pairs matrix.

Everything is vectorised over aircraft; a call evaluates the whole batch.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from uamopt.params import d_safe_of, field_weights
from uamopt.physics.safety import effective_layers, layer_neighbours, layer_of_height

__all__ = [
    "FieldEval",
    "CpfGradientPolicy",
    "evaluate_fields",
    "total_potential",
    "consensus_acceleration",
    "window_velocity_sums",
    "limit_acceleration",
    "repulsion_magnitude",
]

_D_MIN_M = 1.0  # repulsive distances are clamped here: (1/d)^2 is singular at d = 0

FloatA = NDArray[np.float64]


@dataclass(frozen=True)
class FieldEval:
    """The five fields and their gradients for a batch of N aircraft.

    Attributes
    ----------
    values : ``[N, 5]`` unweighted field values (order :data:`FIELD_NAMES`); 0 for aircraft
        not flying in a layer.
    grad : ``[N, 5, 2]`` unweighted gradients: position fields w.r.t. ``s_i`` [field/m],
        the stable field w.r.t. ``v_i`` [field/(m/s)].
    weights : ``[5]`` (w1..w5).
    consensus : ``[N, 2]`` consensus acceleration ``-g sum_j (v_i - v_j)`` [m/s^2].
    accel : ``[N, 2]`` ``-sum_k w_k grad_k + consensus`` (goal term: see goal_force) [m/s^2], before
        any limit.
    d_safe : ``[N]`` the follower separation used [m].
    goal_force : ``[N, 2]`` the goal force when references are given [m/s^2] (else None).
    """

    values: FloatA
    grad: FloatA
    weights: FloatA
    consensus: FloatA
    accel: FloatA
    d_safe: FloatA
    goal_force: FloatA | None = None

    @property
    def force_goal(self) -> FloatA:
        """Acceleration contributed by the goal field alone [m/s^2] (the tracking law for
        aircraft with a reference goal)."""
        return -self.weights[4] * self.grad[:, 4, :] if self.goal_force is None \
            else self.goal_force

    @property
    def total(self) -> FloatA:
        """Weighted F_total per aircraft."""
        return self.values @ self.weights


def window_velocity_sums(x: FloatA, vel: FloatA, key: NDArray[np.int64],
                         range_m: float) -> tuple[NDArray[np.int64], FloatA]:
    """For each aircraft: the number ``m_i`` of *other* aircraft with the same key within
    ``range_m`` [m] along x, and the sum of their velocities ``[N, 2]``.

    One sort on (key, x); the window sums come from ``searchsorted`` on a combined
    coordinate and prefix sums of the velocities: O(N log N), no all-pairs matrix.
    """
    n = x.size
    if n == 0:
        return np.zeros(0, dtype=np.int64), np.zeros((0, 2))
    span = float(np.max(x) - np.min(x))
    offset = span + 4.0 * range_m + 1.0  # separates keys by more than the window
    kk = (key - key.min()).astype(float)
    comb = kk * offset + (x - np.min(x))
    order = np.argsort(comb, kind="stable")
    cs = comb[order]
    lo = np.searchsorted(cs, cs - range_m, side="left")
    hi = np.searchsorted(cs, cs + range_m, side="right")
    cnt = np.empty(n, dtype=np.int64)
    tot = np.empty((n, 2))
    cnt[order] = hi - lo - 1  # exclude self
    pref = np.zeros(n + 1)
    for d in (0, 1):  # per component: 1-D gathers are several times faster than row gathers
        vs = vel[:, d][order]
        np.cumsum(vs, out=pref[1:])
        tot[order, d] = pref[hi] - pref[lo] - vs
    return cnt, tot


def consensus_acceleration(x: FloatA, vel: FloatA, key: NDArray[np.int64], range_m: float,
                           gain: float) -> FloatA:
    """``-gain * sum_{j: key_j = key_i, |x_j - x_i| <= range_m, j != i} (v_i - v_j)``
    [m/s^2] = ``-gain (m_i v_i - sum_j v_j)``."""
    if x.size == 0 or gain == 0.0:
        return np.zeros((x.size, 2))
    cnt, tot = window_velocity_sums(x, vel, key, range_m)
    return -gain * (cnt[:, None] * vel - tot)


def evaluate_fields(pos: FloatA, vel: FloatA, layer: NDArray[np.int64],
                    in_layer: NDArray[np.bool_], goal: FloatA, scenario,
                    d_safe: FloatA | None = None,
                    reference: tuple[FloatA, FloatA, FloatA] | None = None) -> FieldEval:
    """Evaluate the five fields, their gradients and the consensus term for all aircraft.

    Parameters
    ----------
    pos, vel : ``[N, 2]`` positions [m] and velocities [m/s].
    layer : ``[N]`` layer index; in_layer : ``[N]`` mask of aircraft flying in a layer.
    goal : ``[N, 2]`` goal positions [m], NaN rows for aircraft without a goal.
    scenario : the :class:`uamopt.scenario.Scenario` (weights, layers, safety).
    d_safe : optional ``[N]`` follower separations [m]; default from each own speed.
    reference : optional ``(r, r_dot, r_ddot)`` ([N] each): the horizontal reference
        position [m], speed [m/s] and acceleration [m/s^2] now (NaN: no reference); ``goal`` carries ``(r, h)``.
    """

    n = pos.shape[0]
    c = scenario.cpf
    w = field_weights(scenario)
    heights = np.asarray(scenario.layers.heights_m, dtype=float)
    speeds = np.asarray(scenario.layers.speeds_mps, dtype=float)
    x, h = pos[:, 0], pos[:, 1]
    ds = d_safe_of(vel[:, 0], scenario) if d_safe is None else np.asarray(d_safe, dtype=float)
    key = effective_layers(layer, in_layer)
    front, rear = layer_neighbours(x, key)
    has_f, has_r = front >= 0, rear >= 0
    d_f = np.where(has_f, x[np.maximum(front, 0)] - x, np.inf)
    d_r = np.where(has_r, x - x[np.maximum(rear, 0)], np.inf)
    ds_r = np.where(has_r, ds[np.maximum(rear, 0)], 0.0)  # rear pair judged by the rear's d_safe

    # stored field-major ([5, N], [5, 2, N]: every column written is contiguous) and
    # handed out as the [N, 5] / [N, 5, 2] views FieldEval documents
    values_t = np.zeros((5, n))
    grad_t = np.zeros((5, 2, n))
    # attractive: chase the aircraft ahead down to d_safe; d = x_pre - x_i, dd/dx_i = -1
    att = has_f & (d_f >= ds)
    e = np.where(att, d_f - ds, 0.0)
    values_t[0] = e * e
    grad_t[0, 0] = -2.0 * e
    # stable (velocity field)
    vref = speeds[np.clip(layer, 0, speeds.size - 1)]
    ex, ey = vel[:, 0] - vref, vel[:, 1]
    values_t[1] = ex * ex + ey * ey
    grad_t[1, 0], grad_t[1, 1] = 2.0 * ex, 2.0 * ey
    # repulsive: ahead (dd/dx_i = -1) and behind (dd/dx_i = +1)
    u_f, dfc = _repulsion_terms(d_f, ds, has_f & (d_f < ds))
    u_r, drc = _repulsion_terms(d_r, ds_r, has_r & (d_r < ds_r))
    values_t[2] = u_f * u_f + u_r * u_r
    # d/dx_i (1/d - 1/ds)^2 = 2 u * (-1/d^2) * dd/dx_i
    grad_t[2, 0] = 2.0 * u_f / (dfc * dfc) - 2.0 * u_r / (drc * drc)
    # layer: nearest layer height
    hm = heights[layer_of_height(h, heights)]
    values_t[3] = (h - hm) ** 2
    grad_t[3, 1] = 2.0 * (h - hm)
    # goal
    g_ok = np.isfinite(goal[:, 0]) & np.isfinite(goal[:, 1])
    dgx = np.where(g_ok, x - np.where(g_ok, goal[:, 0], 0.0), 0.0)
    dgh = np.where(g_ok, h - np.where(g_ok, goal[:, 1], 0.0), 0.0)
    values_t[4] = dgx * dgx + dgh * dgh
    grad_t[4, 0], grad_t[4, 1] = 2.0 * dgx, 2.0 * dgh

    off = ~in_layer
    values_t[:, off] = 0.0
    grad_t[:, :, off] = 0.0
    values, grad = values_t.T, grad_t.transpose(2, 0, 1)
    cons = consensus_acceleration(x, vel, key, c.consensus_range_m, c.consensus_gain)
    cons[off] = 0.0
    accel = -_weighted_sum(w, grad) + cons
    goal_force = None
    if reference is not None:
        r_x, r_v, r_a = (np.asarray(a_, dtype=float) for a_ in reference)
        has_ref = np.isfinite(r_x) & in_layer
        tau = float(scenario.planning.track_time_s)
        e = np.where(has_ref, x - np.where(has_ref, r_x, 0.0), 0.0)
        de = np.where(has_ref, vel[:, 0] - np.where(has_ref, r_v, 0.0), 0.0)
        goal_force = -w[4] * grad[:, 4, :]
        goal_force[has_ref, 0] = (r_a - e / (tau * tau) - 2.0 * de / tau)[has_ref]
        goal_force[has_ref, 1] = 0.0
        accel = accel + w[4] * grad[:, 4, :] + goal_force
        accel[has_ref, 0] = goal_force[has_ref, 0] - w[2] * grad[has_ref, 2, 0]
    return FieldEval(values=values, grad=grad, weights=w, consensus=cons, accel=accel, d_safe=ds,
                     goal_force=goal_force)


def _repulsion_terms(d: FloatA, d_safe: FloatA, inside: NDArray[np.bool_]) -> tuple[FloatA, FloatA]:
    """``u = 1/d - 1/d_safe`` where ``inside`` (else 0) and the clamped distance ``d_c``
    (``d`` at least 1 m where ``inside``, else 1): the repulsive term of one side of
    every aircraft, ``F_repu = u^2`` with gradient ``2 u / d_c^2`` per unit of ``dd/dx``."""
    dc = np.maximum(np.where(inside, d, 1.0), _D_MIN_M)
    return np.where(inside, 1.0 / dc - 1.0 / np.where(inside, d_safe, 1.0), 0.0), dc


def repulsion_magnitude(gap: FloatA, d_safe: FloatA, w_repu: float) -> FloatA:
    """The magnitude of ``w_repu * dF_repu/dx`` [m/s^2] for one adjacent pair ``gap`` [m]
    apart with the follower's ``d_safe`` [m]: ``2 w (1/d - 1/d_safe) / d^2`` (``d``
    clamped at 1 m as in :func:`evaluate_fields`) inside ``d_safe``, 0 outside. The pair's
    two aircraft get it in opposite directions (the follower braked, the leader pushed)."""
    gap, d_safe = np.asarray(gap, dtype=float), np.asarray(d_safe, dtype=float)
    u, dc = _repulsion_terms(gap, d_safe, gap < d_safe)
    return w_repu * 2.0 * u / (dc * dc)


def _weighted_sum(w: FloatA, grad: FloatA) -> FloatA:
    """``einsum("k,nkd->nd", w, grad)`` [N, 2] bit for bit (einsum adds the products in
    order from 0.0) without its overhead: along x the layer field has no gradient, along
    h the attractive and repulsive ones (exact zeros: adding them changes no sum that
    starts from 0.0)."""
    out = np.empty((grad.shape[0], 2))
    out[:, 0] = 0.0 + w[0] * grad[:, 0, 0] + w[1] * grad[:, 1, 0] + w[2] * grad[:, 2, 0] \
        + w[4] * grad[:, 4, 0]
    out[:, 1] = 0.0 + w[1] * grad[:, 1, 1] + w[3] * grad[:, 3, 1] + w[4] * grad[:, 4, 1]
    return out


def total_potential(pos: FloatA, vel: FloatA, layer, in_layer, goal, scenario,
                    d_safe: FloatA | None = None) -> FloatA:
    """Weighted ``F_total`` per aircraft ``[N]`` (used by the finite-difference check)."""
    return evaluate_fields(pos, vel, layer, in_layer, goal, scenario, d_safe).total


def limit_acceleration(accel: FloatA, vel: FloatA, dt: float, a_max: float,
                       v_max: float) -> FloatA:
    """Make ``accel`` admissible: ``||v + a dt|| <= v_max``, ``v_x + a_x dt >= 0`` (paper
    P4 C3: fly ahead) and ``||a|| <= a_max``.

    The next velocity is projected onto the admissible set (the v_max disc cut by
    v_x >= 0, convex and containing ``v``), which never lengthens ``a``; then ``a`` is
    scaled into the a_max disc, which keeps the next velocity admissible because the
    set is convex and contains ``v``.
    """
    # clip_norm's operations written per component (the simulator's per-step hot path:
    # [N, 2] row operations cost several times the two 1-D ones)
    for lim in (a_max, v_max):
        if not lim >= 0.0:
            raise ValueError("max_norm must be >= 0 and not NaN")
    vx = np.maximum(vel[:, 0] + accel[:, 0] * dt, 0.0)
    vy = vel[:, 1] + accel[:, 1] * dt
    s = _clip_scale(vx, vy, v_max)
    ax, ay = (vx * s - vel[:, 0]) / dt, (vy * s - vel[:, 1]) / dt
    s = _clip_scale(ax, ay, a_max)
    out = np.empty(accel.shape)
    out[:, 0], out[:, 1] = ax * s, ay * s
    return out


def _clip_scale(x: FloatA, y: FloatA, m: float) -> FloatA:
    """:func:`~uamopt.physics.kinematics.clip_norm`'s factor for the rows (x, y)."""
    n = np.sqrt(x * x + y * y)
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(n > m, m / np.where(n > 0.0, n, 1.0), 1.0)


class CpfGradientPolicy:
    """``a = -grad F_total - sum I_ij (v_i - v_j)`` for the whole batch in one call, with
    the comfort rate limit (module docstring)."""

    name = "gradient"

    def __init__(self, scenario) -> None:
        self.scenario = scenario
        self.jerk_max = scenario.cpf.jerk_max_mps3
        self.dt = scenario.time.dt_s

    def __call__(self, state, fields: FieldEval | None = None) -> FloatA:
        """Accelerations ``[N, 2]`` [m/s^2] for every aircraft flying in a layer (rows of
        other aircraft are 0). ``fields`` may pass a precomputed :class:`FieldEval`."""
        if fields is None:
            fields = evaluate_fields(state.pos, state.vel, state.layer, state.in_layer,
                                     state.goal, self.scenario)
        a = fields.accel
        if self.jerk_max is None:
            out = a.copy()
        else:  # prev + clip_norm(a - prev, jerk dt), per component (1-D passes)
            prev = state.accel_prev
            dx, dy = a[:, 0] - prev[:, 0], a[:, 1] - prev[:, 1]
            s = _clip_scale(dx, dy, self.jerk_max * self.dt)
            free = fields.values[:, 2] > 0.0  # the repulsive field acts: no rate limit
            out = np.empty(a.shape)
            out[:, 0] = np.where(free, a[:, 0], prev[:, 0] + dx * s)
            out[:, 1] = np.where(free, a[:, 1], prev[:, 1] + dy * s)
        out[~state.in_layer] = 0.0
        return out
