r"""How far an aircraft flying in a layer can get under the CPF: the members' reach of the
arrival-gap check (docs/assumptions.md A24, docs/simulator.md "Decisions").

:meth:`uamopt.control.layer_switch.LayerSwitcher.reach_model` derives each aircraft's
parameters (its speed envelope, the comfort filter's ramp, the repulsive field on it);
this module evaluates them, two ways that agree up to rounding:

* :meth:`MemberReach.tables`, the model's definition: the speed bounds stepped over every
  step and their zero-order hold summed step by step (``[n_steps + 1, N]`` tables);
* :meth:`MemberReach.grid`, the same sums in closed form at the steps asked for only
  (the arrival check reads ~10 of ~95 rows: the landing steps of its requests). The
  bounds are piecewise polynomial in the step: the acceleration ramps linearly until
  ``a_max``, the speed is capped once at its envelope, and the zero-order hold of a
  ramp is a sum of a quadratic (:func:`ramp_displacement`).

The closed form equals the tables up to rounding (<= 1e-9 m measured, tested), not bit
for bit: the arrival check decides with it wherever a comparison is farther than
:data:`EXACT_BAND_M` from its threshold and takes the tables' value for the few pairs
nearer (:meth:`LayerSwitcher.arrival_blocker_sets`), so its answers are the tables'
bit for bit.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Any

import numpy as np
from numpy.typing import NDArray

__all__ = ["EXACT_BAND_M", "MemberReach", "ramp_displacement"]

FloatA = NDArray[np.float64]
IntA = NDArray[np.int64]
BoolA = NDArray[np.bool_]

#: A comparison decided by :meth:`MemberReach.grid` (closed form) must clear its threshold
#: by this much [m]; nearer, the step tables decide. 1000 times the largest difference
#: between the two measured (tests/control/test_reach.py), and far above the rounding of
#: either (~1e-11 m over 100 steps at 70 m/s).
EXACT_BAND_M = 1e-6


def ramp_displacement(k: IntA, v: FloatA, a0: FloatA, r: FloatA, a_max: float, vb: FloatA,
                      dt: float) -> tuple[FloatA, BoolA]:
    """Zero-order-hold displacement [m] after ``k`` steps (``[R, 1]`` or ``[R, M]``) of a
    speed ``V_k = min(v + dt S_k, vb)`` where ``S_k`` sums the first ``k`` accelerations
    ``a_i = min(a0 + (i + 1) r, a_max)`` (``r`` per step, ``inf``: ``a_max`` from the first
    step; ``a0 <= a_max``): ``dt sum_{i<k} (V_i + V_{i+1}) / 2`` in closed form, ``[R, M]``.

    The accelerations rise linearly for ``m_s`` steps, then stay at ``a_max``, so the free
    speed ``U_k = v + dt S_k`` is convex in ``k`` and below the cap on one run of steps
    ``[k_1, k_2)`` only (``k_1 = 0`` if ``v < vb``, else 1): the sum is that run's sum of
    ``U`` (a cubic in its end) plus ``vb`` for the rest. Also returned, ``valid [M]``:
    where that holds, ``v <= vb`` or a speed that never falls (``v > vb`` with a falling
    speed leaves and re-enters the cap: not modelled here)."""
    v, a0, r, vb = (np.asarray(x, dtype=float) for x in (v, a0, r, vb))
    A = float(a_max)
    k = np.asarray(k, dtype=float)
    k_big = float(np.max(k)) + 1.0
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        # per column: the ramp, its end, where the speed reaches the cap
        a_first = np.minimum(a0 + r, A)
        valid = (v <= vb) | (a_first >= 0.0)
        finite = np.isfinite(r)
        # ramp steps: i + 1 <= (a_max - a0) / r (0 when lifted, r = inf; r = 0: a0 throughout)
        m_s = np.where(finite & (r > 0), np.floor(np.minimum((A - a0) / r, k_big)), 0.0)
        m_s = np.where(finite & (r <= 0), k_big, m_s)
        re = np.where(m_s > 0, r, 0.0)  # 0 where there is no ramp (no inf * 0)
        S_ms = m_s * a0 + re * m_s * (m_s + 1.0) / 2.0  # sum of the ramp's accelerations
        U_ms = v + dt * S_ms
        # k_2, the first step >= 1 at the cap: on the ramp the larger root of
        # (re / 2) k^2 + (a0 + re / 2) k - (vb - v) / dt (stable forms); beyond it linear
        g = (vb - v) / dt
        b = a0 + 0.5 * re
        s = np.sqrt(np.maximum(b * b + 2.0 * re * g, 0.0))
        root = np.where(b > 0.0, 2.0 * g / (b + s), (s - b) / np.where(re > 0, re, 1.0))
        k2_ramp = np.maximum(1.0, np.ceil(root))
        k2_line = m_s + np.maximum(1.0, np.ceil((vb - U_ms) / (dt * A)))
        rising = (re > 0) | (b > 0)  # re = 0: constant a0, at the cap only if a0 > 0
        k2 = np.where((m_s > 0) & rising & (k2_ramp <= m_s), k2_ramp, k2_line)
        k2 = np.where((v >= vb) & (a_first >= 0.0), 1.0, k2)
        k2 = np.minimum(np.nan_to_num(k2, nan=k_big + 1.0), k_big + 1.0)
        k1 = np.where(v < vb, 0.0, 1.0)  # the first step below the cap
        # per step: the free speed U is summed over [k1, m], m = min(k, k2 - 1) >= 0
        # (for k1 = 1, m = 0: an empty run, the sum below is v - v = 0)
        m = np.minimum(k, k2 - 1.0)
        mm, e = np.minimum(m, m_s), np.maximum(m - m_s, 0.0)
        Q = (mm * (mm + 1.0) * (0.5 * a0 + re * (mm + 2.0) / 6.0)  # sum_{i<=m} S_i
             + e * (S_ms + 0.5 * A * (e + 1.0)))
        W = (m + 1.0 - k1) * v + dt * Q + (k - m + k1) * vb  # V_0 + ... + V_k
        mk, ek = np.minimum(k, m_s), np.maximum(k - m_s, 0.0)
        V_k = np.minimum(v + dt * (mk * (a0 + 0.5 * re * (mk + 1.0)) + ek * A), vb)
        D = dt * (W - 0.5 * (np.minimum(v, vb) + V_k))
    return D, valid


#: :class:`MemberReach`'s per-aircraft fields.
_ARRAYS = ("v", "a0", "ramp", "v_lo", "v_hi", "c_f", "c_r", "A_f", "A_r")


@dataclass(frozen=True)
class MemberReach:
    """Parameters of the reach of ``N`` aircraft (arrays ``[N]``; the model:
    :meth:`uamopt.control.layer_switch.LayerSwitcher.member_reach`).

    The acceleration over step ``k`` lies within ``a0 -+ (k + 1) ramp`` and ``+-a_max``
    (``ramp = inf``: the comfort filter lifted), the speed within ``[v_lo, v_hi]``.
    ``gradient``: the gradient CPF's model, which adds the repulsive field: an aircraft
    ``c_f`` [m] inside ``d_safe`` of one ahead, braked by a field of ``A_f`` [m/s^2], may
    fly up to ``min(c_f / 2, A_f lag(t))`` short of flying on at ``v`` (never below
    braking at ``a_max`` to a stop); one ``c_r`` inside the ``d_safe`` of one behind,
    pushed by ``A_r``, as much beyond (never above ``a_max`` to ``v_max``). ``lag(t) =
    tau (t - tau (1 - e^{-t/tau}))`` (``tau = None``: ``t^2 / 2``). Otherwise (any other
    policy) the hard limits, which the caller has put into the speeds and ramp."""

    dt: float
    a_max: float
    v_max: float
    gradient: bool
    tau: float | None
    v: FloatA
    a0: FloatA
    ramp: FloatA
    v_lo: FloatA
    v_hi: FloatA
    c_f: FloatA
    c_r: FloatA
    A_f: FloatA
    A_r: FloatA

    @staticmethod
    def stack(models: list[MemberReach]) -> MemberReach:
        """The models side by side (of one scenario): column ``g N + i`` is aircraft ``i``
        of ``models[g]`` (``N`` columns each), so one evaluation serves them all."""
        cols: dict[str, Any] = {k: np.concatenate([getattr(m, k) for m in models])
                                for k in _ARRAYS}
        return replace(models[0], **cols)

    def take(self, cols: IntA) -> MemberReach:
        """The same model for aircraft ``cols`` only."""
        part: dict[str, Any] = {k: getattr(self, k)[cols] for k in _ARRAYS}
        return replace(self, **part)

    def _lag(self, t: NDArray[np.floating]) -> FloatA:
        if self.tau is None:
            return 0.5 * t * t
        tau = self.tau
        return tau * (t - tau * (1.0 - np.exp(-t / tau)))

    def tables(self, n_steps: int) -> tuple[FloatA, FloatA]:
        """Displacement bounds ``D_lo, D_hi`` ``[n_steps + 1, N]`` [m] after ``k`` steps:
        the model stepped (bounds monotone in ``k``, so capping the speed at the envelope
        is exact; displacements by the zero-order hold, the mean of a step's end speeds
        times dt). The definition of the reach; a column depends on its aircraft alone
        (per-column arithmetic and sums), so :meth:`take` first gives the same bits."""
        dt, a_max = self.dt, float(self.a_max)
        v, n = self.v, self.v.size
        ramp = np.arange(1, n_steps + 1)[:, None] * self.ramp[None, :]
        a_up = np.minimum(self.a0[None, :] + ramp, a_max)
        a_dn = np.maximum(self.a0[None, :] - ramp, -a_max)
        zero = np.zeros((1, n))

        def displacement(V: FloatA) -> FloatA:  # zero-order hold
            return np.vstack([zero, np.cumsum(0.5 * (V[1:] + V[:-1]), axis=0) * dt])

        V_hi = np.minimum(v + np.vstack([zero, np.cumsum(a_up, axis=0)]) * dt, self.v_hi)
        V_lo = np.maximum(v + np.vstack([zero, np.cumsum(a_dn, axis=0)]) * dt, self.v_lo)
        D_hi, D_lo = displacement(V_hi), displacement(V_lo)
        if not self.gradient:
            return D_lo, D_hi  # the hard limits already
        braked, pushed = self.c_f > 0, self.c_r > 0
        if not np.any(braked | pushed):
            return D_lo, D_hi
        t = np.arange(n_steps + 1)[:, None] * dt
        lag = self._lag(t)
        on = v * t  # flying on at its speed
        ka = np.arange(n_steps + 1)[:, None] * a_max * dt  # the hard limits from now
        if np.any(braked):
            floor = np.minimum(D_lo, on - np.minimum(0.5 * self.c_f, self.A_f * lag))
            stop = displacement(np.maximum(v - ka, 0.0))
            D_lo = np.where(braked, np.maximum(stop, floor), D_lo)
        if np.any(pushed):
            top = np.maximum(D_hi, on + np.minimum(0.5 * self.c_r, self.A_r * lag))
            full = displacement(np.minimum(v + ka, float(self.v_max)))
            D_hi = np.where(pushed, np.minimum(full, top), D_hi)
        return D_lo, D_hi

    def grid(self, steps: IntA) -> tuple[FloatA, FloatA]:
        """:meth:`tables`' rows ``steps`` (``[R]``), in closed form (:func:`ramp_displacement`;
        the repulsive field's terms are elementwise and computed as there): ``D_lo, D_hi``
        ``[R, N]``, NaN in the columns the closed form does not cover (a speed above its
        envelope and falling, e.g. negative speeds)."""
        dt, A = self.dt, float(self.a_max)
        k = np.asarray(steps, dtype=np.int64)[:, None]
        v, n = self.v, self.v.size
        # the four speed bounds in one call: the envelope's top; its floor as the top of
        # the mirrored motion; braking at a_max to a stop (mirrored); a_max up to v_max
        full_a = np.full(n, A)
        inf = np.full(n, np.inf)
        D, ok = ramp_displacement(
            k, np.concatenate([v, -v, -v, v]), np.concatenate([self.a0, -self.a0, full_a, full_a]),
            np.concatenate([self.ramp, self.ramp, inf, inf]), A,
            np.concatenate([self.v_hi, -self.v_lo, np.zeros(n), np.full(n, float(self.v_max))]),
            dt)
        D_hi, D_lo, stop, full = D[:, :n], -D[:, n:2 * n], -D[:, 2 * n:3 * n], D[:, 3 * n:]
        ok_hi, ok_lo, ok_s, ok_f = ok[:n], ok[n:2 * n], ok[2 * n:3 * n], ok[3 * n:]
        ok = ok_hi & ok_lo
        if self.gradient:
            braked, pushed = self.c_f > 0, self.c_r > 0
            if np.any(braked | pushed):
                t = k * dt
                lag = self._lag(t)
                on = v * t
                if np.any(braked):
                    floor = np.minimum(D_lo, on - np.minimum(0.5 * self.c_f, self.A_f * lag))
                    D_lo = np.where(braked, np.maximum(stop, floor), D_lo)
                    ok &= ok_s | ~braked
                if np.any(pushed):
                    top = np.maximum(D_hi, on + np.minimum(0.5 * self.c_r, self.A_r * lag))
                    D_hi = np.where(pushed, np.minimum(full, top), D_hi)
                    ok &= ok_f | ~pushed
        return np.where(ok, D_lo, np.nan), np.where(ok, D_hi, np.nan)

    def exact_at(self, steps: IntA, cols: IntA) -> tuple[FloatA, FloatA]:
        """:meth:`tables`' values at ``(steps[i], cols[i])``: ``D_lo, D_hi`` ``[P]``, from the
        tables of the distinct columns only (the same bits, see there)."""
        steps = np.asarray(steps, dtype=np.int64)
        u, inv = np.unique(np.asarray(cols, dtype=np.int64), return_inverse=True)
        lo, hi = self.take(u).tables(int(steps.max()))
        return lo[steps, inv], hi[steps, inv]
