"""Point-mass kinematics and the layer-switch manoeuvre (paper Sec. IV-B, Alg. 3).

Pure numpy, vectorised over aircraft.  Positions ``(x, h)`` [m], velocities
``(vx, vy)`` [m/s], accelerations ``(ax, ay)`` [m/s^2].

Layer-switch kinetic system (paper)::

    v2 - v1          = a_x t_ls            (reach the target layer's speed)
    1/4 a_y* t_ls^2  = H                   (accelerate for t_ls/2, decelerate for t_ls/2)
    a_x^2 + a_y*^2  <= a_max^2

Minimising ``t_ls = 2 sqrt(H / a_y*)`` means maximising ``a_y*``; with
``a_x = dv / t_ls = dv sqrt(a_y* / H) / 2`` the constraint reads
``a_y*^2 + dv^2 a_y* / (4H) <= a_max^2``, whose left side increases in ``a_y* > 0``,
so the optimum makes it tight and ``a_y*`` is the positive root of
``a_y^2 + dv^2/(4H) a_y - a_max^2 = 0``::

    a_y* = (sqrt(dv^4 + 64 H^2 a_max^2) - dv^2) / (8 H)
         = 8 H a_max^2 / (sqrt(dv^4 + 64 H^2 a_max^2) + dv^2)     (cancellation-free)
    a_x* = dv sqrt(a_y* H) / (2 H),     t_ls = 2 sqrt(H / a_y*)

This *confirms* the paper's closed forms (docs/assumptions.md A20); :func:`paper_layer_switch_accelerations`
keeps the literal printed expressions for comparison.  Here ``H = |h_to - h_from|``;
the signs are generalised: ``a_x`` has the sign of ``v_to - v_from`` and the vertical
acceleration is ``+sign(dh) a_y*`` for the first half and ``-sign(dh) a_y*`` for the
second half (the paper writes only the low-to-high case, switching sign at
``h = 3/2 H``, i.e. the midpoint between layers at ``H`` and ``2H``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = [
    "double_integrator_step",
    "clip_norm",
    "LayerSwitchProfile",
    "layer_switch_profile",
    "paper_layer_switch_accelerations",
    "paper_vertical_acceleration",
    "SwitchPlan",
    "layer_switch_plan",
    "layer_switch_schedule",
    "schedule_accel",
    "horizontal_accel_bound",
    "reachable_interval",
    "Reference",
]

FloatArray = NDArray[np.float64]


def _positive_scalar(name: str, value: float) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name} must be a real number, got {value!r}") from exc
    if not np.isfinite(v) or v <= 0.0:
        raise ValueError(f"{name} must be finite and > 0, got {v}")
    return v


def double_integrator_step(
    pos: ArrayLike, vel: ArrayLike, acc: ArrayLike, dt: float
) -> tuple[FloatArray, FloatArray]:
    """Exact zero-order-hold step of the double integrator.

    ``p' = p + v dt + 1/2 a dt^2``, ``v' = v + a dt`` with ``a`` held constant over the
    step.  Exact (no discretisation error) for piecewise-constant acceleration.

    Parameters
    ----------
    pos, vel, acc : array_like, broadcastable (typically ``[N, 2]``)
        Position [m], velocity [m/s], acceleration [m/s^2].
    dt : float
        Step length [s], ``> 0``.

    Returns
    -------
    (pos_next, vel_next) : new arrays (inputs are not modified).
    """
    dt = _positive_scalar("dt", dt)
    p = np.asarray(pos, dtype=float)
    v = np.asarray(vel, dtype=float)
    a = np.asarray(acc, dtype=float)
    return p + v * dt + 0.5 * a * (dt * dt), v + a * dt


def clip_norm(vec: ArrayLike, max_norm: ArrayLike) -> FloatArray:
    """Scale each row (last axis) of ``vec`` down so its Euclidean norm is ``<= max_norm``.

    Rows already within the bound are returned unchanged (zero rows stay zero).
    ``max_norm`` is a scalar or broadcasts against ``vec.shape[:-1]``; must be ``>= 0``.
    """
    v = np.asarray(vec, dtype=float)
    m = np.asarray(max_norm, dtype=float)
    if np.any(~np.isfinite(m) & ~np.isposinf(m)) or np.any(m < 0.0):
        raise ValueError("max_norm must be >= 0 and not NaN")
    if v.ndim == 0:
        raise ValueError("vec must have at least one axis")
    n = np.linalg.norm(v, axis=-1)
    with np.errstate(divide="ignore", invalid="ignore"):
        scale = np.where(n > m, m / np.where(n > 0.0, n, 1.0), 1.0)
    return v * scale[..., None]


@dataclass(frozen=True)
class LayerSwitchProfile:
    """Continuous-time minimum-time layer-switch profile (fields broadcast together).

    Attributes
    ----------
    a_x : horizontal acceleration [m/s^2], constant over the switch, sign of ``dv``.
    a_y : vertical acceleration of the first half [m/s^2], sign of ``dh``; the second
        half uses ``-a_y``.  ``|a_y| = a_y*``.
    t_ls : switch duration [s].
    dv : ``v_to - v_from`` [m/s].
    dh : signed height change ``h_to - h_from`` [m].
    """

    a_x: FloatArray
    a_y: FloatArray
    t_ls: FloatArray
    dv: FloatArray
    dh: FloatArray


def layer_switch_profile(
    v_from: ArrayLike, v_to: ArrayLike, H: ArrayLike, a_max: float
) -> LayerSwitchProfile:
    """Minimum-time layer switch from the paper's kinetic system (closed form).

    Parameters
    ----------
    v_from, v_to : array_like
        Horizontal speeds of the origin and target layers [m/s] (broadcast).
    H : array_like
        Signed height change ``h_to - h_from`` [m] (positive = up), non-zero.
    a_max : float
        Maximum acceleration norm [m/s^2], ``> 0``.

    Returns
    -------
    LayerSwitchProfile
        ``a_x = dv / t_ls``, ``|a_y| = a_y*``, ``t_ls = 2 sqrt(|H| / a_y*)``, with
        ``a_x^2 + a_y^2 = a_max^2`` (tight).
    """
    a_max = _positive_scalar("a_max", a_max)
    v1 = np.asarray(v_from, dtype=float)
    v2 = np.asarray(v_to, dtype=float)
    dh = np.asarray(H, dtype=float)
    v1, v2, dh = np.broadcast_arrays(v1, v2, dh)
    if not (np.all(np.isfinite(v1)) and np.all(np.isfinite(v2)) and np.all(np.isfinite(dh))):
        raise ValueError("v_from, v_to and H must be finite")
    if np.any(dh == 0.0):
        raise ValueError("H (height change) must be non-zero: a switch with H = 0 has t_ls = 0")
    dv = v2 - v1
    habs = np.abs(dh)
    dv2 = dv * dv
    root = np.sqrt(dv2 * dv2 + 64.0 * habs * habs * a_max * a_max)
    a_y_star = 8.0 * habs * a_max * a_max / (root + dv2)  # stable form of the paper's root
    t_ls = 2.0 * np.sqrt(habs / a_y_star)
    a_x = dv / t_ls
    return LayerSwitchProfile(
        a_x=a_x, a_y=np.sign(dh) * a_y_star, t_ls=t_ls, dv=dv.copy(), dh=dh.copy()
    )


def paper_layer_switch_accelerations(
    v1: ArrayLike, v2: ArrayLike, H: ArrayLike, a_max: float
) -> tuple[FloatArray, FloatArray]:
    """The paper's printed closed forms, literally (for comparison only).

    ``a_y* = (sqrt((v2-v1)^4 + 64 H^2 a_max^2) - (v2-v1)^2) / (8H)`` and
    ``a_x* = (v2-v1) sqrt(a_y* H) / (2H)`` with ``H > 0``.  Returns ``(a_x*, a_y*)``.
    These are correct (see module docstring); :func:`layer_switch_profile` evaluates
    the same ``a_y*`` in a cancellation-free form and generalises the signs.
    """
    a_max = _positive_scalar("a_max", a_max)
    Ha = np.asarray(H, dtype=float)
    if np.any(Ha <= 0.0):
        raise ValueError("H must be > 0 in the paper's formula")
    d = np.asarray(v2, dtype=float) - np.asarray(v1, dtype=float)
    a_y = (np.sqrt(d**4 + 64.0 * Ha**2 * a_max**2) - d**2) / (8.0 * Ha)
    a_x = d * np.sqrt(a_y * Ha) / (2.0 * Ha)
    return a_x, a_y


def paper_vertical_acceleration(
    h: ArrayLike, h_from: ArrayLike, h_to: ArrayLike, a_y_star: ArrayLike
) -> FloatArray:
    """The paper's height-triggered vertical rule, generalised to both directions.

    ``+s a_y*`` while the aircraft has not passed the midpoint ``(h_from+h_to)/2``,
    ``-s a_y*`` from the midpoint on, with ``s = sign(h_to - h_from)`` [m/s^2].  For the
    paper's low (H) to high (2H) case this is ``a_y*`` for ``h < 3/2 H``, else ``-a_y*``.
    Note: applied in discrete time this rule does not land exactly with zero vertical
    speed; :func:`layer_switch_plan` gives the exact discrete schedule.
    """
    h = np.asarray(h, dtype=float)
    h0 = np.asarray(h_from, dtype=float)
    h1 = np.asarray(h_to, dtype=float)
    a = np.abs(np.asarray(a_y_star, dtype=float))
    s = np.sign(h1 - h0)
    before_mid = s * (h - 0.5 * (h0 + h1)) < 0.0
    return np.where(before_mid, s * a, -s * a)


@dataclass(frozen=True)
class SwitchPlan:
    """Exact discrete (zero-order-hold) layer-switch schedule, per aircraft.

    Step ``k = 0 .. n_steps-1`` applies horizontal acceleration ``a_x`` and vertical
    acceleration ``+a_y`` for ``k < n_steps // 2``, ``0`` for the middle step when
    ``n_steps`` is odd, ``-a_y`` for ``k >= n_steps - n_steps // 2``.

    Attributes
    ----------
    n_steps : int array, number of steps.
    a_x : horizontal acceleration [m/s^2] (``dv / (n_steps dt)``).
    a_y : signed vertical amplitude [m/s^2] (``dh / (dt^2 floor(n_steps^2 / 4))``).
    dt : step length [s].
    """

    n_steps: NDArray[np.int64]
    a_x: FloatArray
    a_y: FloatArray
    dt: float


def layer_switch_plan(profile: LayerSwitchProfile, dt: float) -> SwitchPlan:
    """Discretise a :class:`LayerSwitchProfile` into an exact ZOH schedule (vectorised).

    With per-step constant vertical accelerations ``a_k`` from rest, after ``n`` steps
    ``v_y = dt sum a_k`` and ``dh = -dt^2 sum k a_k`` (given ``sum a_k = 0``).  With
    ``|a_k| <= a_y*`` the largest rest-to-rest height change in ``n`` steps is
    ``a_y* dt^2 floor(n^2/4)`` (bang-bang; zero middle step if ``n`` is odd).  So
    ``n`` is the smallest integer with ``a_y* dt^2 floor(n^2/4) >= |dh|`` (it is
    ``ceil(t_ls/dt)`` or one more) and the bang-bang pattern is scaled down to amplitude
    ``|dh| / (dt^2 floor(n^2/4)) <= a_y*``, which hits ``dh`` and ``v_y = 0`` exactly.
    Horizontally ``a_x = dv / (n dt)``, ``|a_x| <= |a_x*|`` because ``n dt >= t_ls``.
    Hence ``||a|| <= a_max`` at every step.  The discrete switch lasts ``n dt`` which
    is in ``[t_ls, t_ls + 2 dt)``.
    """
    dt = _positive_scalar("dt", dt)
    t_ls = np.asarray(profile.t_ls, dtype=float)
    a_abs = np.abs(np.asarray(profile.a_y, dtype=float))
    dh = np.asarray(profile.dh, dtype=float)
    dv = np.asarray(profile.dv, dtype=float)
    t_ls, a_abs, dh, dv = np.broadcast_arrays(t_ls, a_abs, dh, dv)
    n0 = np.maximum(np.ceil(t_ls / dt), 1.0).astype(np.int64)
    reach = a_abs * dt * dt * ((n0 * n0) // 4)
    n = np.where(reach < np.abs(dh), n0 + 1, n0)
    quarter = ((n * n) // 4).astype(float)
    return SwitchPlan(
        n_steps=n,
        a_x=dv / (n * dt),
        a_y=dh / (dt * dt * quarter),
        dt=dt,
    )


def schedule_accel(
    plan: SwitchPlan, step_index: ArrayLike
) -> tuple[FloatArray, FloatArray, NDArray[np.bool_]]:
    """Accelerations of each aircraft at step ``step_index`` of its switch (vectorised).

    Parameters
    ----------
    plan : SwitchPlan with array fields (one entry per aircraft, broadcasting).
    step_index : int array_like, steps elapsed since the start of each switch.

    Returns
    -------
    (a_x, a_y, active)
        ``a_x``, ``a_y`` [m/s^2] to hold over that step; ``active`` is ``False`` (and the
        accelerations 0) when ``step_index < 0`` or ``>= n_steps`` (switch finished).
    """
    k = np.asarray(step_index)
    if k.size and not np.issubdtype(k.dtype, np.integer):
        raise ValueError("step_index must be integer")
    n = np.asarray(plan.n_steps)
    half = n // 2
    active = (k >= 0) & (k < n)
    ay = np.where(k < half, plan.a_y, np.where(k >= n - half, -np.asarray(plan.a_y), 0.0))
    ay = np.where(active, ay, 0.0)
    ax = np.where(active, plan.a_x, 0.0)
    return ax, ay, active


def layer_switch_schedule(
    profile: LayerSwitchProfile, dt: float
) -> tuple[FloatArray, FloatArray]:
    """Per-step accelerations ``(a_x[n], a_y[n])`` [m/s^2] for a single (scalar) profile.

    Integrating them with :func:`double_integrator_step` from ``(h_from, v_from)`` with
    zero vertical speed reaches ``h_from + dh``, horizontal speed ``v_to`` and zero
    vertical speed exactly (up to rounding) after ``n`` steps; see :func:`layer_switch_plan`.
    """
    plan = layer_switch_plan(profile, dt)
    if np.ndim(plan.n_steps) != 0:
        raise ValueError("layer_switch_schedule takes a scalar profile; use layer_switch_plan")
    ks = np.arange(int(plan.n_steps))
    ax, ay, _ = schedule_accel(plan, ks)
    return np.asarray(ax, dtype=float), np.asarray(ay, dtype=float)



# --------------------------------------------------------------- reachable set (P4)
def horizontal_accel_bound(a_max: float, accel_set: str = "octagon",
                           a_vertical: ArrayLike = 0.0) -> FloatArray:
    """Largest horizontal acceleration [m/s^2] the policies' common acceleration set
    allows while ``|a_y| = a_vertical`` is spent vertically.

    ``accel_set`` is the CPF QP's inner polyhedron of ``||a|| <= a_max``: ``"box"``
    (``|a_x|, |a_y| <= a_max/sqrt2``), ``"octagon"`` (``|a_x|, |a_y| <= c8``,
    ``|a_x +- a_y| <= sqrt2 c8``, ``c8 = a_max cos(pi/8)``) or ``"disc"``
    (``a_x^2 + a_y^2 <= a_max^2``). The QP's set lies inside the gradient policy's disc,
    so a goal reachable with it is reachable by both policies. 0 where ``a_vertical``
    alone leaves the set.
    """
    a_max = _positive_scalar("a_max", a_max)
    av = np.abs(np.asarray(a_vertical, dtype=float))
    if accel_set == "box":
        c = a_max / np.sqrt(2.0)
        out = np.where(av <= c, c, 0.0)
    elif accel_set == "octagon":
        c8 = a_max * np.cos(np.pi / 8.0)
        out = np.where(av <= c8, np.minimum(c8, np.sqrt(2.0) * c8 - av), 0.0)
    elif accel_set == "disc":
        out = np.sqrt(np.maximum(a_max * a_max - av * av, 0.0))
    else:
        raise ValueError(f"accel_set must be box, octagon or disc, got {accel_set!r}")
    return np.asarray(out, dtype=float)


def _extreme_displacement(v0: FloatArray, a: FloatArray, v_cap: FloatArray, n: int,
                          dt: float) -> FloatArray:
    """Largest displacement in ``n`` ZOH steps of ``dt`` from speed ``v0`` with
    ``a_k <= a`` and the speed after every step ``<= v_cap`` (``v0 <= v_cap``).

    ``x_n - x_0 = n dt v0 + dt^2 sum_k (n - k - 1/2) a_k``: the weights fall with ``k``,
    so the greedy sequence (full ``a`` while the cap allows, one partial step onto the
    cap, then coast at the cap) is optimal by an exchange argument. Closed form."""
    room = v_cap - v0  # >= 0
    # full steps at a (n if a = 0: then nothing ever reaches the cap)
    n1 = np.minimum(np.floor(room / np.maximum(a * dt, 1e-300) + 1e-12), n)
    t1 = n1 * dt
    v1 = v0 + a * t1
    rest = n - n1  # after the full steps: one partial step onto the cap, then coast
    ap = np.minimum(a, (v_cap - v1) / dt)
    tail = v1 * dt + 0.5 * ap * dt * dt + np.maximum(rest - 1.0, 0.0) * dt * (v1 + ap * dt)
    return v0 * t1 + 0.5 * a * t1 * t1 + np.where(rest > 0, tail, 0.0)


def reachable_interval(x: ArrayLike, v: ArrayLike, horizon_s: float, dt: float,
                       a_h: ArrayLike, v_max: float, v_min: float = 0.0
                       ) -> tuple[FloatArray, FloatArray]:
    """Exact reachable horizontal positions ``[lo, hi]`` [m] after ``horizon_s``.

    The discrete double integrator of the simulator (ZOH steps of ``dt``,
    ``n = round(horizon_s / dt)`` of them) from position ``x`` [m] and horizontal speed
    ``v`` [m/s] (clipped into ``[v_min, v_max]``, as the policies do), with
    ``|a_x| <= a_h`` [m/s^2] and ``v_min <= v_x <= v_max`` after every step. The set is
    an interval (the image of a convex set under a linear map); its ends are the
    greedy bang-bang sequences (:func:`_extreme_displacement`), so for ``v`` well inside
    the speed bounds ``[lo, hi] = x + v T -+ a_h T^2 / 2``. Vectorised (broadcast).
    """
    dt = _positive_scalar("dt", dt)
    n = max(int(round(float(horizon_s) / dt)), 1)
    x, v, a = np.broadcast_arrays(np.asarray(x, dtype=float),
                                  np.minimum(np.maximum(np.asarray(v, dtype=float), v_min),
                                             v_max),
                                  np.maximum(np.asarray(a_h, dtype=float), 0.0))
    # both ends in one evaluation: the lowest end is the mirror problem (speed -v,
    # capped at -v_min)
    d = _extreme_displacement(np.concatenate([v.ravel(), -v.ravel()]),
                              np.concatenate([a.ravel(), a.ravel()]),
                              np.concatenate([np.full(v.size, float(v_max)),
                                              np.full(v.size, -float(v_min))]), n, dt)
    hi = x + d[:v.size].reshape(v.shape)
    lo = x - d[v.size:].reshape(v.shape)
    return lo, hi


@dataclass(frozen=True)
class Reference:
    """A goal as a reference in time, per aircraft (fields broadcast, NaN = none).

    From the state ``(x0, v0)`` at the planning time ``t0`` [s] the reference flies the
    constant acceleration ``a = 2 (goal - x0 - v0 T) / T^2`` that reaches ``goal`` [m]
    at the due time ``t_due = t0 + T``; after the due time it flies at ``v_after``
    [m/s] (the layer speed). Horizontal only; the reference height is the layer's.
    """

    t0: FloatArray
    x0: FloatArray
    v0: FloatArray
    goal: FloatArray
    t_due: FloatArray
    v_after: FloatArray

    @property
    def accel(self) -> FloatArray:
        T = np.asarray(self.t_due, dtype=float) - np.asarray(self.t0, dtype=float)
        with np.errstate(divide="ignore", invalid="ignore"):
            return 2.0 * (np.asarray(self.goal) - self.x0 - np.asarray(self.v0) * T) / (T * T)

    def at(self, t: ArrayLike) -> tuple[FloatArray, FloatArray, FloatArray]:
        """(position [m], velocity [m/s], acceleration [m/s^2]) of the reference at
        time(s) ``t`` [s] (broadcast against the fields; NaN where there is none)."""
        t = np.asarray(t, dtype=float)
        a = self.accel
        tau = np.minimum(t, self.t_due) - self.t0
        before = t <= self.t_due
        x_b = self.x0 + self.v0 * tau + 0.5 * a * tau * tau
        v_b = self.v0 + a * tau
        x_a = self.goal + self.v_after * (t - self.t_due)
        x = np.where(before, x_b, x_a)
        v = np.where(before, v_b, self.v_after)
        acc = np.where(before, a, 0.0)
        return x, v, acc
