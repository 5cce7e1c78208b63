"""Simulation logs: preallocated per-step arrays, events and per-slot planner records.

Sample ``k`` (``k = 0 .. n_steps``) is the state at ``t_k = k dt`` and the control held
over ``[t_k, t_k+1)`` (the last sample's control is what the policy would apply; it is
not integrated). Aircraft that have left the airspace keep their last row, with
``active`` False.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

__all__ = ["SimLog"]

FloatA = NDArray[np.float64]


@dataclass
class SimLog:
    """Arrays ``[T, N, ...]`` with ``T = n_steps + 1``.

    Attributes
    ----------
    pos, vel, accel : ``[T, N, 2]`` [m], [m/s], [m/s^2] (accel: applied, after limits).
    force : ``[T, N, 2]`` total CPF force ``-grad F_total - consensus`` [m/s^2] before limits.
    force_goal : ``[T, N, 2]`` the goal field's part of ``force``.
    fields : ``[T, N, 5]`` unweighted field values (attr, stab, repu, layer, goal).
    layer, sw_state, target, server : ``[T, N]`` int.
    active : ``[T, N]`` bool.
    d_safe : ``[T, N]`` follower separation [m].
    goal : ``[T, N, 2]`` goal of the goal field [m] (NaN: none).
    rate_bps : ``[T, N]`` data rate of each high-layer aircraft from the BS via its RIS
        [bit/s] (NaN for the other aircraft); :meth:`columns` and ``trajectories.csv``
        give it in Mb/s (``rate_mbps``), the written rate unit (docs/outputs.md).
    events : conflicts (``conflict_start``/``conflict_end``, and ``conflict_open_at_end``
        at the last sample for the episodes still open), ``request``,
        ``request_blocked``, ``backoff``, ``cancel``, ``start``, ``complete``, ``exit``,
        ``planner_failure``; dicts with ``t_s``, ``step``, ``type``, ``aircraft`` ...
    slots : per large slot: ``t_s``, ``step``, ``n_pairs``, ``status`` counts,
        ``objective`` (sum over pairs), ``solve_time_s`` (sum), ``failures``.
    """

    dt_s: float
    t_s: FloatA
    pos: FloatA
    vel: FloatA
    accel: FloatA
    force: FloatA
    force_goal: FloatA
    fields: FloatA
    layer: NDArray[np.int64]
    sw_state: NDArray[np.int64]
    target: NDArray[np.int64]
    server: NDArray[np.int64]
    active: NDArray[np.bool_]
    d_safe: FloatA
    goal: FloatA
    rate_bps: FloatA
    events: list[dict[str, Any]] = field(default_factory=list)
    slots: list[dict[str, Any]] = field(default_factory=list)
    n_written: int = 0
    # the 3-D conflict rule's vertical parameters (scenario.safety), so that the log alone
    # reproduces the simulator's conflicts (uamopt.sim.metrics)
    c_vert_s: float = 1.0
    vertical_min_m: float = 30.0

    @classmethod
    def allocate(cls, n_steps: int, n: int, dt_s: float, *, c_vert_s: float = 1.0,
                 vertical_min_m: float = 30.0) -> SimLog:
        t = n_steps + 1

        def f(*shape: int) -> FloatA:
            return np.full((t, *shape), np.nan)

        def i(*shape: int) -> NDArray[np.int64]:
            return np.zeros((t, *shape), dtype=np.int64)

        t_s = np.asarray(np.arange(t) * dt_s, dtype=np.float64)
        return cls(dt_s=dt_s, t_s=t_s, pos=f(n, 2), vel=f(n, 2), accel=f(n, 2),
                   force=f(n, 2), force_goal=f(n, 2), fields=f(n, 5), layer=i(n),
                   sw_state=i(n), target=i(n), server=i(n), active=np.zeros((t, n), bool),
                   d_safe=f(n), goal=f(n, 2), rate_bps=f(n), c_vert_s=float(c_vert_s),
                   vertical_min_m=float(vertical_min_m))

    def record(self, k: int, st, fields, force: FloatA, accel: FloatA, rate: FloatA,
               d_safe: FloatA) -> None:
        """Write sample ``k`` from the state and this step's quantities."""
        self.pos[k] = st.pos
        self.vel[k] = st.vel
        self.accel[k] = accel
        self.force[k] = force
        self.force_goal[k] = fields.force_goal
        self.fields[k] = fields.values
        self.layer[k] = st.layer
        self.sw_state[k] = st.sw_state
        self.target[k] = st.target
        self.server[k] = st.server
        self.active[k] = st.active
        self.d_safe[k] = d_safe
        self.goal[k] = st.goal
        self.rate_bps[k] = rate
        self.n_written = k + 1

    @property
    def n_samples(self) -> int:
        return int(self.t_s.size)

    @property
    def n_aircraft(self) -> int:
        return int(self.pos.shape[1])

    def events_of(self, kind: str) -> list[dict[str, Any]]:
        return [e for e in self.events if e["type"] == kind]

    def __repr__(self) -> str:  # the arrays are large: say what is in the log, not all of it
        t_end = float(self.t_s[-1]) if self.t_s.size else 0.0
        return (f"SimLog(n_samples={self.n_samples}, n_aircraft={self.n_aircraft}, "
                f"dt_s={self.dt_s:g}, t_end_s={t_end:g}, events={len(self.events)}, "
                f"slots={len(self.slots)})")

    def columns(self) -> dict[str, np.ndarray]:
        """One entry per sample and active aircraft, by column (the names and units of
        ``trajectories.csv``, docs/outputs.md; the weighted ``F_total`` is the writer's)."""
        from uamopt.io import TIME_DECIMALS, mbps
        from uamopt.params import FIELD_NAMES

        kk, ii = np.nonzero(self.active)
        cols: dict[str, np.ndarray] = {
            "t_s": np.round(self.t_s[kk], TIME_DECIMALS), "aircraft": ii,
            "x_m": self.pos[kk, ii, 0], "h_m": self.pos[kk, ii, 1],
            "vx_mps": self.vel[kk, ii, 0], "vy_mps": self.vel[kk, ii, 1],
            "ax_mps2": self.accel[kk, ii, 0], "ay_mps2": self.accel[kk, ii, 1],
            "layer": self.layer[kk, ii], "sw_state": self.sw_state[kk, ii],
            "target": self.target[kk, ii], "server": self.server[kk, ii],
            "d_safe_m": self.d_safe[kk, ii],
            "goal_x_m": self.goal[kk, ii, 0], "goal_h_m": self.goal[kk, ii, 1],
        }
        for j, name in enumerate(FIELD_NAMES):
            cols[f"F_{name}"] = self.fields[kk, ii, j]
        cols["force_x_mps2"] = self.force[kk, ii, 0]
        cols["force_y_mps2"] = self.force[kk, ii, 1]
        cols["rate_mbps"] = mbps(self.rate_bps[kk, ii])
        return cols

    def to_pandas(self) -> Any:
        """The log as a long :class:`pandas.DataFrame`, one row per sample and active
        aircraft (:meth:`columns`). Needs pandas: ``pip install "uamopt[pandas]"``."""
        try:
            import pandas as pd
        except ImportError:  # optional dependency
            raise ImportError('SimLog.to_pandas needs pandas: pip install "uamopt[pandas]"') \
                from None
        return pd.DataFrame(self.columns())
