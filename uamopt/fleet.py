"""Fleet state as a structure of arrays (one row per aircraft), and the switching states.

Nothing here is module-level mutable state: every simulation owns its
:class:`SimState`, so two simulations can run side by side in one process.

Units: positions ``(x_m, h_m)``, velocities ``(vx, vy)`` in m/s, times in s.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from uamopt.errors import InputError
from uamopt.params import d_safe_of
from uamopt.physics.kinematics import Reference
from uamopt.physics.safety import conflict_pairs

__all__ = ["IDLE", "PENDING", "SWITCHING", "SimState", "detect", "initial_state"]

#: Switching states (column ``sw_state``).
IDLE = 0  # flying in its layer under the CPF policy
PENDING = 1  # a switch request is broadcast; counting down the back-off (still CPF-controlled)
SWITCHING = 2  # flying the closed-form layer-switch profile (Alg. 3), not CPF-controlled

FloatA = NDArray[np.float64]
IntA = NDArray[np.int64]
BoolA = NDArray[np.bool_]


@dataclass
class SimState:
    """All per-aircraft arrays of one simulation (length N each; ``[N, 2]`` for vectors).

    Attributes
    ----------
    pos, vel : ``[N, 2]`` position (x, h) [m] and velocity (vx, vy) [m/s].
    layer : layer index the aircraft belongs to (origin layer while switching).
    active : ``False`` once the aircraft has left the airspace (x > x_max).
    sw_state : IDLE / PENDING / SWITCHING.
    target : target layer of a pending or running switch (-1 none).
    backoff : back-off counter t_r [steps] of a pending request.
    window : back-off window t_r,max [steps] (doubled on competition, capped).
    req_step : step at which the current request was broadcast (-1 none).
    sw_k : steps elapsed in the running switch profile.
    sw_n, sw_ax, sw_ay : discrete switch plan (steps, horizontal accel, signed vertical
        amplitude [m/s^2]) of the running switch.
    goal : ``[N, 2]`` goal position s*_goal of the goal field [m]; NaN rows: no goal.
    goal_due : ``[N]`` due time of the goal [s] (NaN: none).
    ref_t0, ref_x0, ref_v0 : ``[N]`` planning time [s], horizontal position [m] and speed
        [m/s] the goal's reference starts from (:meth:`reference`).
    accel_prev : ``[N, 2]`` acceleration applied over the previous step [m/s^2].
    server : for a high-layer aircraft, the index of the RIS carrier serving it (-1 none).
    step : index of the current small time step.
    """

    pos: FloatA
    vel: FloatA
    layer: IntA
    active: BoolA
    sw_state: IntA
    target: IntA
    backoff: IntA
    window: IntA
    req_step: IntA
    sw_k: IntA
    sw_n: IntA
    sw_ax: FloatA
    sw_ay: FloatA
    goal: FloatA
    server: IntA
    goal_due: FloatA
    ref_t0: FloatA
    ref_x0: FloatA
    ref_v0: FloatA
    accel_prev: FloatA
    layer_speed: FloatA
    step: int = 0

    @property
    def n(self) -> int:
        return int(self.pos.shape[0])

    @property
    def in_layer(self) -> BoolA:
        """Aircraft that are active and flying in a layer (not on a switch profile)."""
        return self.active & (self.sw_state != SWITCHING)

    def reference(self) -> Reference:
        """Every aircraft's goal as a reference in time (NaN fields: no goal); after the
        due time it flies at its layer's speed."""
        return Reference(t0=self.ref_t0, x0=self.ref_x0, v0=self.ref_v0, goal=self.goal[:, 0],
                         t_due=self.goal_due, v_after=self.layer_speed[self.layer])

    def copy(self) -> SimState:
        return SimState(**{k: (v.copy() if isinstance(v, np.ndarray) else v)
                           for k, v in self.__dict__.items()})

    def identical(self, other: SimState, ignore: tuple[str, ...] = ()) -> bool:
        """Is every field of ``other`` but those named in ``ignore`` the same as this
        state's, bit for bit (arrays: shape, dtype and bytes, so NaN equals NaN and -0.0
        differs from 0.0)? A computation that reads only those fields then gives the same
        result from either."""
        if self.step != other.step:
            return False
        mine, theirs = self.__dict__, other.__dict__
        if mine.keys() != theirs.keys():
            return False
        for k, v in mine.items():
            if k in ignore:
                continue
            w = theirs[k]
            if isinstance(v, np.ndarray):
                if not (isinstance(w, np.ndarray) and v.shape == w.shape and v.dtype == w.dtype
                        and v.tobytes() == w.tobytes()):
                    return False
            elif v != w:
                return False
        return True


def detect(pos: FloatA, vel: FloatA, active: BoolA, d_safe: FloatA, scenario) -> tuple[IntA, IntA]:
    """The scenario's 3-D conflict pairs ``(followers, leaders)``: the one rule used by the
    simulator's decisions, its events and the metrics
    (:func:`uamopt.physics.safety.conflict_pairs` with the scenario's ``c_vert_s`` and
    ``vertical_min_m``; ``d_safe`` is the follower's horizontal requirement)."""
    s = scenario.safety
    return conflict_pairs(pos, vel, d_safe, c_vert=s.c_vert_s, vertical_min_m=s.vertical_min_m,
                          active=active)


def initial_state(scenario, seed: int | None = None) -> SimState:
    """Initial state from ``scenario.initial_aircraft(seed)`` (``seed``: the run's, used
    by an aircraft generator whose file pins none).

    Raises :class:`InputError` (field ``aircraft``) when there are no aircraft or, unless
    ``aircraft.allow_start_in_conflict``, when two aircraft start in conflict (the
    simulation would open with a conflict that no policy caused).
    """
    x, layer, speed = scenario.initial_aircraft(seed)
    x = np.asarray(x, dtype=float)
    layer = np.asarray(layer, dtype=np.int64)
    speed = np.asarray(speed, dtype=float)
    n = x.size
    if n == 0:
        raise InputError("no aircraft to simulate", field="aircraft")
    heights = np.asarray(scenario.layers.heights_m, dtype=float)
    ds = d_safe_of(speed, scenario)
    pos = np.stack([x, heights[layer]], axis=1)
    vel = np.stack([speed, np.zeros(n)], axis=1)
    f, lead = detect(pos, vel, np.ones(n, bool), ds, scenario)
    if f.size and not scenario.aircraft.allow_start_in_conflict:
        i, j = int(f[0]), int(lead[0])
        gap = x[j] - x[i]
        raise InputError(
            f"aircraft {i} and {j} start in conflict in layer {layer[i]}: gap {gap:.1f} m "
            f"< d_safe {ds[i]:.1f} m at {speed[i]:.1f} m/s ({f.size} conflicting pair(s)); "
            "space them further apart, lower the safety parameters or set "
            "aircraft.allow_start_in_conflict = true",
            field="aircraft")
    w0 = scenario.layer_switching.backoff_window_initial
    return SimState(
        pos=pos, vel=vel, layer=layer.copy(), active=np.ones(n, dtype=bool),
        sw_state=np.zeros(n, dtype=np.int64), target=np.full(n, -1, dtype=np.int64),
        backoff=np.zeros(n, dtype=np.int64), window=np.full(n, w0, dtype=np.int64),
        req_step=np.full(n, -1, dtype=np.int64), sw_k=np.zeros(n, dtype=np.int64),
        sw_n=np.zeros(n, dtype=np.int64), sw_ax=np.zeros(n), sw_ay=np.zeros(n),
        goal=np.full((n, 2), np.nan), server=np.full(n, -1, dtype=np.int64),
        goal_due=np.full(n, np.nan), ref_t0=np.full(n, np.nan), ref_x0=np.full(n, np.nan),
        ref_v0=np.full(n, np.nan), accel_prev=np.zeros((n, 2)),
        layer_speed=np.asarray(scenario.layers.speeds_mps, dtype=float), step=0,
    )
