"""The dual-time-scale simulator (paper Alg. 2) with layer switching (Alg. 3).

Per small step ``k`` (``t_k = k dt``), for the whole fleet at once:

1. every ``chi`` steps (large time scale): RIS assignment and P4 goals
   (:class:`uamopt.control.planner.Planner`);
2. 3-D conflicts of the state about to be logged (:func:`uamopt.fleet.detect`: gap
   < d_safe of the follower horizontally and inside the vertical requirement, whatever
   the layers or switching states; episodes logged as ``conflict_start`` /
   ``conflict_end`` events). The metrics recompute the same rule from the logged
   sample, so events and metrics agree by construction;
3. Alg. 3 (:class:`uamopt.control.layer_switch.LayerSwitcher`): triggers, back-offs,
   cancellations, switch starts;
4. the policy (``gradient`` or ``qp``) returns accelerations for every aircraft not on a
   switch profile in one call; switching aircraft follow their closed-form profile;
   policy accelerations are limited to ``||a|| <= a_max``, ``||v|| <= v_max``, ``v_x >= 0``;
5. logs (sample ``k``), then exact zero-order-hold integration of the double integrator;
   finished switches hand back to the CPF; aircraft past ``x_max`` leave the airspace.

All randomness comes from one ``numpy.random.Generator`` seeded by the call
(``seed``); the simulator holds no module-level state.

Observers (``observers=`` or :meth:`Simulator.observe`) see the loop without changing
it: any object with some of these methods, called in this order within a step, with the
simulator first (its ``state`` is the fleet at that moment; an observer reads it, never
writes it):

* ``on_slot(sim, record, solved)``: every ``chi`` steps, after the planner: the slot
  record just logged and the P4 models it solved, ``[(carrier, served, model)]``
  (:attr:`uamopt.control.planner.Planner.solved`);
* ``on_conflicts(sim, pairs, d_safe)``: every step but the last, after the 3-D conflict
  detection and before Alg. 3 decides: ``pairs = (followers, leaders)``, ``d_safe`` [m]
  per aircraft;
* ``on_step(sim, fields, accel)``: every step, after the policy: its accelerations
  ``[N, 2]`` [m/s^2] before limits, switching profiles and logging.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from uamopt.control import check_policy
from uamopt.control.cpf_gradient import (
    CpfGradientPolicy,
    evaluate_fields,
    limit_acceleration,
)
from uamopt.control.layer_switch import LayerSwitcher
from uamopt.control.planner import Planner
from uamopt.errors import InputError
from uamopt.fleet import IDLE, SWITCHING, SimState, detect, initial_state
from uamopt.params import d_safe_of
from uamopt.physics.kinematics import double_integrator_step
from uamopt.physics.safety import pair_codes, pair_flags
from uamopt.sim.logs import SimLog

__all__ = ["SimulationError", "Simulator", "simulate"]


class SimulationError(InputError):
    """The simulation reached an invalid state (e.g. NaN); names the step and aircraft.

    A subclass of :class:`InputError` so the CLI reports it as one line: in practice it
    comes from parameters (weights, limits) that make the dynamics blow up."""


class Simulator:
    """One simulation. Construct, then :meth:`run`.

    Parameters
    ----------
    scenario : validated :class:`uamopt.scenario.Scenario`.
    policy : ``"gradient"`` (the paper's CPF), ``"qp"`` (batched CPF QP with OSQP), or a
        callable ``(state, fields) -> accel [N, 2]``.
    planner : P4 backend name (``pso``, ``lattice``, ``ipopt``) or ``"none"``.
    switching : enable layer switching (also needs ``scenario.layer_switching.enabled``).
    seed : seed of the simulation's ``numpy.random.Generator``.
    planner_settings : overrides of the planner backend's defaults.
    observers : objects with ``on_slot`` / ``on_conflicts`` / ``on_step`` (module docstring).
    start : fly from this fleet state (a copy, its step set to 0) instead of the
        scenario's initial one: a fork of another flight.
    """

    def __init__(self, scenario, *, policy: str | Callable[..., Any] = "gradient",
                 planner: str = "lattice", switching: bool = True, seed: int = 0,
                 planner_settings: dict[str, Any] | None = None,
                 observers: Sequence[Any] = (), start: SimState | None = None) -> None:
        self.sc = scenario
        if start is None:
            self.state: SimState = initial_state(scenario, seed)
        else:
            self.state = start.copy()
            self.state.step = 0
        self._check_layers()
        self.rng = np.random.default_rng(seed)
        self.seed = seed
        if callable(policy):
            self.policy = policy
            self.policy_name = getattr(policy, "name", "custom")
        elif policy == "gradient":
            self.policy = CpfGradientPolicy(scenario)
            self.policy_name = "gradient"
        elif policy == "qp":
            from uamopt.control.cpf_qp_policy import CpfQpPolicy

            self.policy = CpfQpPolicy(scenario, self.state.n)
            self.policy_name = "qp"
        else:
            check_policy(policy)
        self.planner = Planner(scenario, planner, planner_settings, seed=seed)
        self.reference_goals = scenario.planning.goal == "reference"
        self.switcher = LayerSwitcher(scenario, enabled=switching, cpf_policy=self.policy_name)
        self.dt = scenario.time.dt_s
        self.n_steps = scenario.time.n_steps
        self.log = SimLog.allocate(self.n_steps, self.state.n, self.dt,
                                   c_vert_s=scenario.safety.c_vert_s,
                                   vertical_min_m=scenario.safety.vertical_min_m)
        self.observers: list[Any] = list(observers)
        self._open: np.ndarray = np.zeros(0, dtype=np.int64)  # open conflict pair codes
        self._open_start: dict[int, tuple[int, int, int]] = {}  # code -> (step, f, l)

    def _check_layers(self) -> None:
        """The airborne RIS needs a carrier in the low layer and someone to serve above."""
        st, sc = self.state, self.sc
        nl = len(sc.layers.heights_m)
        if nl < 3:
            raise InputError("the simulator needs a ground, a low and a high layer",
                             field="layers.heights_m")
        if not np.any(st.layer == nl - 1):
            raise InputError(f"no aircraft in the high layer {nl - 1}: nobody to serve "
                             "from the base station via the RIS", field="aircraft")
        if sc.ris.mounting == "airborne" and not np.any(st.layer == nl - 2):
            raise InputError(f"no aircraft in the low layer {nl - 2} to carry the airborne "
                             "RIS (use ris.mounting = 'stationary' or add aircraft)",
                             field="aircraft")

    # ------------------------------------------------------------- conflicts
    def _conflicts(self, st: SimState, ds: np.ndarray, t_s: float):
        """3-D conflicts of the current state; logs episode starts / ends; returns the
        conflicting (followers, leaders)."""
        f, lead = detect(st.pos, st.vel, st.active, ds, self.sc)
        codes = pair_codes(f, lead, st.n)  # unordered: an overtaking keeps its episode
        new = np.setdiff1d(codes, self._open)
        gone = np.setdiff1d(self._open, codes)
        ev = self.log.events
        if new.size:  # code -> (follower, leader) of this sample
            raw = np.minimum(f, lead) * st.n + np.maximum(f, lead)
            who = dict(zip(raw.tolist(), zip(f.tolist(), lead.tolist())))
        for c in new:
            i, j = who[int(c)]
            self._open_start[int(c)] = (st.step, i, j)
            ev.append(dict(t_s=t_s, step=st.step, type="conflict_start", aircraft=i, leader=j,
                           layer=int(st.layer[i]), leader_layer=int(st.layer[j]),
                           gap_m=float(st.pos[j, 0] - st.pos[i, 0]),
                           dh_m=float(st.pos[j, 1] - st.pos[i, 1]), d_safe_m=float(ds[i]),
                           switching=bool(st.sw_state[i] == SWITCHING
                                          or st.sw_state[j] == SWITCHING)))
        for c in gone:
            k0, i, j = self._open_start.pop(int(c))
            ev.append(dict(t_s=t_s, step=st.step, type="conflict_end", aircraft=i, leader=j,
                           layer=int(st.layer[i]), duration_s=(st.step - k0) * self.dt))
        self._open = codes
        return f, lead

    def _close_open(self, t_s: float) -> None:
        """Episodes still open at the last sample: censored, duration = samples observed."""
        for c in self._open:
            k0, i, j = self._open_start[int(c)]
            self.log.events.append(dict(t_s=t_s, step=self.state.step,
                                        type="conflict_open_at_end", aircraft=i, leader=j,
                                        duration_s=(self.state.step + 1 - k0) * self.dt))

    def goal_now(self, st: SimState, t: float):
        """(goal [N, 2], reference or None) for the goal field at time ``t``: the fixed
        goal, or, for goals as references in time, where the reference is now
        ``(r, r', r'')`` (docs/planning.md)."""
        if not self.reference_goals:
            return st.goal, None
        x, v, acc = st.reference().at(t)
        return np.column_stack([x, st.goal[:, 1]]), (x, v, acc)

    def observe(self, observer: Any) -> Any:
        """Add an observer (module docstring); returns it."""
        self.observers.append(observer)
        return observer

    def _hooks(self, name: str) -> list[Callable[..., Any]]:
        return [getattr(o, name) for o in self.observers if hasattr(o, name)]

    # ------------------------------------------------------------------- run
    def run(self, progress: Callable[[int, int], None] | bool | None = None) -> SimLog:
        """Fly ``scenario.time.n_steps`` steps; returns the :class:`SimLog`.

        ``progress``: called as ``progress(k, n_steps)`` after every step; ``None`` or
        ``False``: nothing (the command line draws its bar through this callback);
        ``True``: the same as ``False`` here (the library draws nothing itself).
        """
        if isinstance(progress, bool):
            progress = None
        st, log, sc = self.state, self.log, self.sc
        dt, chi = self.dt, sc.time.chi
        a_max, v_max = sc.dynamics.a_max_mps2, sc.dynamics.v_max_mps
        x_max = sc.airspace.x_max_m
        on_slot, on_conflicts, on_step = (self._hooks(n) for n in
                                          ("on_slot", "on_conflicts", "on_step"))
        for k in range(self.n_steps + 1):
            st.step = k
            t = k * dt
            last = k == self.n_steps
            if k % chi == 0 and not last:
                rec, evs = self.planner.plan(st, t)
                log.slots.append(rec)
                log.events.extend(evs)
                for hook in on_slot:
                    hook(self, rec, self.planner.solved)
            ds = d_safe_of(st.vel[:, 0], sc)
            f, lead = self._conflicts(st, ds, t)
            if not last:
                for hook in on_conflicts:
                    hook(self, (f, lead), ds)
                fc, rc = pair_flags(st.n, f, lead)
                log.events.extend(self.switcher.update(st, fc, rc, self.rng, t, (f, lead), ds))
            goal, ref = self.goal_now(st, t)
            fields = evaluate_fields(st.pos, st.vel, st.layer, st.in_layer, goal, sc, ds,
                                     reference=ref)
            a_pol = np.asarray(self.policy(st, fields), dtype=float)
            for hook in on_step:
                hook(self, fields, a_pol)
            bad = _rows_not_finite(st.in_layer, a_pol)
            if bad is not None:
                raise SimulationError(
                    f"the {self.policy_name} policy returned a non-finite acceleration at step "
                    f"{k} (t = {t:.2f} s) for aircraft {np.flatnonzero(bad).tolist()}",
                    field="state")
            a = limit_acceleration(np.where(st.in_layer[:, None], a_pol, 0.0), st.vel, dt,
                                   a_max, v_max)
            sw = st.sw_state == SWITCHING
            if sw.any():
                a = np.where(sw[:, None], self.switcher.accelerations(st), a)
            a[~st.active] = 0.0
            st.accel_prev = a.copy()
            log.record(k, st, fields, fields.accel, a, self.planner.rates(st), ds)
            if progress is not None:
                progress(k, self.n_steps)
            if last:
                self._close_open(t)
                break
            act = st.active
            if act.all():  # the same element-wise step without gathering the rows
                p_new, v_new = double_integrator_step(st.pos, st.vel, a, dt)
                st.pos[:], st.vel[:] = p_new, v_new
            else:
                p_new, v_new = double_integrator_step(st.pos[act], st.vel[act], a[act], dt)
                st.pos[act], st.vel[act] = p_new, v_new
            st.step = k + 1
            log.events.extend(self.switcher.advance(st, t + dt))
            bad = _rows_not_finite(act, st.pos, st.vel)
            if bad is not None:
                raise SimulationError(
                    f"NaN/inf in the state after step {k} (t = {t + dt:.2f} s) for aircraft "
                    f"{np.flatnonzero(bad).tolist()}", field="state")
            gone = np.flatnonzero(act & (st.pos[:, 0] > x_max) & (st.sw_state != SWITCHING))
            for i in gone:
                log.events.append(dict(t_s=t + dt, step=k + 1, type="exit", aircraft=int(i),
                                       layer=int(st.layer[i]), x_m=float(st.pos[i, 0])))
            st.active[gone] = False
            st.sw_state[gone] = IDLE
            st.goal[gone] = np.nan
        return log


def _rows_not_finite(rows: np.ndarray, *arrays: np.ndarray) -> np.ndarray | None:
    """Mask of the ``rows`` where some ``[N, 2]`` array holds NaN or inf, or None if there
    are none. Every step checks; a finite sum of all values means every value is finite
    (one pass, no mask), otherwise the rows are checked one by one."""
    with np.errstate(over="ignore", invalid="ignore"):  # a huge sum only means: check rows
        if all(np.isfinite(np.sum(a)) for a in arrays):
            return None
    ok = np.ones(rows.shape, dtype=bool)
    for a in arrays:
        ok &= np.all(np.isfinite(a), axis=1)
    bad = rows & ~ok
    return bad if np.any(bad) else None


def simulate(scenario, **kw: Any) -> SimLog:
    """Convenience: ``Simulator(scenario, **kw).run(progress)``; ``progress`` as in
    :meth:`Simulator.run` (a callback, or a bool)."""
    progress = kw.pop("progress", None)
    return Simulator(scenario, **kw).run(progress)
