"""Large-time-scale planner (Alg. 2, every chi steps): RIS assignment and P4 goals.

* **Which layers.** The RIS carriers fly in the second-highest layer (the paper's low
  layer, index ``n_layers - 2``), the served aircraft in the highest (the high layer).
  With a stationary RIS (``ris.mounting = "stationary"``) every high-layer aircraft is
  served by the building's panel (time-shared: the panel is phased for each aircraft in
  turn, the paper's Fig. 9(c)), and only the aircraft moves in P4.
* **Assignment (airborne).** Each high-layer aircraft is served by at most one low-layer
  aircraft and each carrier serves at most one aircraft (one phase configuration per
  panel). Rule: *best capacity*, greedily. Candidate pairs are the ``n_candidates``
  nearest carriers ahead and behind each high-layer aircraft (found with one sort and
  ``searchsorted``, not all pairs); each pair is scored by its data rate with the
  scenario's phase scheme at the current positions (the ``discrete`` scheme's rates by
  the series of its RIS sum, ``data_rate(..., series_sum=True)``, docs/channel.md);
  pairs are taken in decreasing rate while both ends are free. A high-layer aircraft
  with no free carrier is unserved (rate NaN, no goal). Aircraft switching layers
  neither carry nor are served.
* **Goals.** For each pair a :class:`uamopt.formulations.p4.P4Model` over the P4
  horizon ``planning.horizon_s`` (default one slot ``chi dt`` if unset) from the pair's
  current positions *and velocities* is solved with the chosen backend; the solution
  ``(x_r, x_a)`` gives the goals ``(x_r, h_low)`` and ``(x_a, h_high)``, due at
  ``t + horizon``. Each goal keeps the aircraft out of its same-layer neighbours' d_safe
  over the horizon (``planning.goal_separation``, default on): P4's box is cut to the
  separation-admissible interval (:mod:`uamopt.control.goal_separation`; pairs are
  planned in the assignment's order and each sees the goals planned before it).
  With ``planning.goal = "reference"`` a goal is a reference in time
  (:class:`uamopt.physics.kinematics.Reference` from the current state); P4's tie-break
  point is where the pair's previous references put it at the new due time (the
  continuity rule, docs/planning.md). A backend without that tie-break of its own
  (``pso``, ``ipopt``: their point is anywhere on P4's near-optimal set) gets it applied
  to its solution (:func:`continuity_point`: the same rule as ``lattice``'s, on the
  levels of J where P4's objective equals the backend's value). A failed solve (status
  not successful, or an exception) keeps the pair's previous goals and is logged
  (``planner_failure`` event and the slot record); the aircraft keep flying.
* **Leaving the airspace.** A pair one of whose aircraft cannot be inside the airspace
  at the due time (its P4 box, the positions it can reach with the planning budget,
  starts past ``airspace.x_max_m``) is not planned: it leaves before the goal would be
  due, so no goal of the airspace exists for it. It keeps its previous goals (a
  reference flies at the layer speed after its due time: no change of control law in
  the last seconds) and counts as status ``exiting``, not as a planner failure.
* **Slot record.** It lists every planned
  goal (``goals``: aircraft, x [m], due time [s]) and counts the goals outside the
  reachable set of the whole acceleration set (``out_of_reach``). A reference goal
  stands until it falls due: a pair (same carrier, same served aircraft) whose goals
  are not yet due is not re-planned (status ``kept``; unless an aircraft's same-layer
  neighbours changed since, :mod:`uamopt.control.goal_separation`); so with a horizon of
  several slots P4 is solved about once per horizon per pair.
* **Seeds.** A randomised backend (``pso``) gets a seed derived from the run's seed,
  the slot index and the served aircraft (``numpy.random.SeedSequence``).
* **Phases / rate.** The RIS phases follow the scheme at every step (the phase
  configuration is electronic and cheap; what the large time scale moves is the
  trajectory: P4 places the pair where the discrete phases lose nothing). The logged
  data rate of a served aircraft is ``uamopt.physics.channel.data_rate`` of its pair,
  with ``series_sum=True`` (within about 1e-14 relative of the column sum, a tenth of
  its cost: the rates are logged every step for every served aircraft).
"""

from __future__ import annotations

import math
import time
from dataclasses import replace
from typing import Any

import numpy as np
from numpy.typing import NDArray

from uamopt import backends
from uamopt.control.goal_separation import GoalSeparation
from uamopt.errors import InputError
from uamopt.fleet import SimState
from uamopt.params import channel_params_from, interferer_from
from uamopt.physics import channel as ch

__all__ = ["NO_PLANNER", "STATIONARY", "Planner", "check_planner", "continuity_point",
           "planners"]

STATIONARY = -2  # server index meaning "the stationary RIS"
NO_PLANNER = "none"  # assignment and rates only, no P4 goals
# P4 backends whose solution already applies the continuity tie-break (docs/planning.md)
OWN_TIE_BREAK = frozenset({"lattice"})


def planners() -> list[str]:
    """The ``--planner`` choices: every backend that solves P4, then ``none``."""
    return [n for n in backends.names() if "p4" in backends.get(n).families] + [NO_PLANNER]


def check_planner(name: str) -> None:
    """InputError (field ``--planner``) unless ``name`` is a planner (only a wrong name
    imports every backend, to list the planners)."""
    if name == NO_PLANNER:
        return
    try:
        ok = "p4" in backends.get(name).families
    except InputError:
        ok = False
    if not ok:
        known = planners()
        raise InputError(f"unknown planner {name!r}; known: {', '.join(known)}",
                         field="--planner")

FloatA = NDArray[np.float64]
IntA = NDArray[np.int64]


def _descending(score: FloatA) -> IntA:
    """``np.argsort(-score, kind="stable")``: the order of decreasing score, ties by lower
    index. Distinct scores have one order, which the unstable sort (4x faster on 20,000
    floats) finds too; with a tie or a NaN (NaNs sort last, in an order of their own)
    the stable sort decides."""
    neg = -score
    order = np.argsort(neg)
    s = neg[order]
    if s.size and (np.isnan(s[-1]) or np.any(s[1:] == s[:-1])):
        order = np.argsort(neg, kind="stable")
    return order


def greedy_matching(a: IntA, b: IntA, score: FloatA, n: int) -> IntA:
    """The greedy matching of the candidate pairs ``(a[j], b[j])`` (ids < ``n``): pairs
    taken in decreasing ``score`` (ties: lower ``j`` first) while both ends are free.
    Returns the indices ``j`` taken, in that order.

    Rounds of *locally dominant* pairs (first in the order among every pair that shares
    an end with them) first: the sequential greedy takes each of them, and what it does
    with the rest depends only on the pairs left without their ends. In the simulator
    one round settles nearly every pair; the few left go through the sequential loop.
    """
    m = a.size
    order = _descending(score)
    rank = np.empty(m, dtype=np.int64)
    rank[order] = np.arange(m)
    alive = np.ones(m, dtype=bool)
    taken: list[IntA] = []
    for _ in range(4):
        live = np.flatnonzero(alive)
        if live.size < 64:
            break
        r = rank[live]
        best_a = np.full(n, m, dtype=np.int64)
        np.minimum.at(best_a, a[live], r)
        best_b = np.full(n, m, dtype=np.int64)
        np.minimum.at(best_b, b[live], r)
        dom = live[(best_a[a[live]] == r) & (best_b[b[live]] == r)]
        taken.append(dom)
        used_a = np.zeros(n, dtype=bool)
        used_a[a[dom]] = True
        used_b = np.zeros(n, dtype=bool)
        used_b[b[dom]] = True
        alive[live[used_a[a[live]] | used_b[b[live]]]] = False
    rest = order[alive[order]]
    free_a, free_b = set(a[rest].tolist()), set(b[rest].tolist())
    seq = []
    for j, i_, k_ in zip(rest.tolist(), a[rest].tolist(), b[rest].tolist(), strict=True):
        if i_ in free_a and k_ in free_b:
            free_a.discard(i_)
            free_b.discard(k_)
            seq.append(j)
    taken.append(np.asarray(seq, dtype=np.int64))
    pick = np.concatenate(taken)
    return pick[np.argsort(rank[pick])]


def continuity_point(model: Any, x: Any, tie_rtol: float = 1e-3) -> FloatA:
    """The continuity tie-break applied to a P4 solution ``x`` of any backend.

    P4's objective depends on x only through J, and ``f(J)`` is even and
    ``xi``-periodic (``u (J + xi)`` moves every column term by a lattice step), so
    ``f`` takes the value ``f(J(x))`` on every level ``J = +-J(x) + k xi`` in the feasible
    box's J range. Among those levels' points, the ``lattice`` backend's rule
    (:mod:`uamopt.backends.lattice_`): on each level the point closest to the
    continuation ``model.nominal``; between levels the highest capacity with the
    quantised phases (within ``tie_rtol``, relative), then the closest. The objective
    value is the backend's: only *which* of its equally good points is taken changes.
    """
    from uamopt.backends.continuity import FEW_TARGETS, closest_few, closest_on_levels, pick_between

    x = np.asarray(x, dtype=float).reshape(2)
    lo, hi = model.feasible_box()
    if lo[0] > hi[0] or lo[1] > hi[1]:
        return x
    j_min, j_max = (float(v) for v in model.j_of(np.array([lo[0], hi[0]]),
                                                 np.array([hi[1], lo[1]])))
    j, xi = float(model.j_of(x[0], x[1])), model.xi
    levels = [s + xi * np.arange(math.ceil((j_min - s) / xi - 1e-12),
                                 math.floor((j_max - s) / xi + 1e-12) + 1) for s in (j, -j)]
    targets = np.unique(np.clip(np.concatenate(levels), j_min, j_max))
    if targets.size == 0:  # rounding at a range end: keep the backend's point
        return x
    c = model.nominal
    top, bottom = targets >= j_max, targets <= j_min
    inner = ~(top | bottom)
    X = np.empty((targets.size, 2))
    X[top] = (hi[0], lo[1])  # the range ends are the box corners
    X[bottom] = (lo[0], hi[1])
    n_inner = int(inner.sum())
    if n_inner:
        closest = closest_few if n_inner <= FEW_TARGETS else closest_on_levels
        X[inner] = closest(model, targets[inner], lo, hi, c)
    pick = pick_between(model, X, c, tie_rtol)[0] if len(X) > 1 else 0
    return X[pick].copy()


class Planner:
    """RIS assignment + P4 goals with a named backend (``pso``, ``lattice``, ``ipopt``) or
    ``none`` (assignment and rate only, no goals)."""

    def __init__(self, scenario, backend: str = "lattice", settings: dict[str, Any] | None = None,
                 n_candidates: int = 2, seed: int = 0) -> None:
        self.sc = scenario
        nl = len(scenario.layers.heights_m)
        if nl < 3:
            raise InputError("the simulator needs a ground, a low and a high layer",
                             field="layers.heights_m")
        self.high = nl - 1
        self.low = nl - 2
        self.heights = np.asarray(scenario.layers.heights_m, dtype=float)
        self.stationary = scenario.ris.mounting == "stationary"
        self.params = channel_params_from(scenario)
        self.interferer = interferer_from(scenario)
        self.bs = np.asarray(scenario.base_station.position_m, dtype=float)
        self.scheme = scenario.ris.phase_scheme
        self.res = scenario.ris.resolution_rad
        slot = scenario.time.chi * scenario.time.dt_s
        hz = scenario.planning.horizon_s
        self.horizon_s = float(slot if hz is None else hz)
        self.reference_goals = scenario.planning.goal == "reference"
        #: the separation-admissible goals (None: ``planning.goal_separation`` off)
        self.separation = (GoalSeparation(scenario, self.horizon_s, self.reference_goals)
                           if scenario.planning.goal_separation else None)
        self.seed = int(seed)
        self.n_candidates = int(n_candidates)
        self.backend_name = backend
        if backend == NO_PLANNER:
            self.backend = None
            self.settings: dict[str, Any] = {}
        else:
            self.backend = backends.get(backend, "p4")
            self.settings = dict(self.backend.defaults)
            self.settings.update(settings or {})
        self._pair_of: dict[int, int] = {}  # served aircraft -> carrier of its goals
        #: the P4 models handed to the backend in the last :meth:`plan`, as
        #: ``(carrier, served, model)`` (carrier :data:`STATIONARY` for the building's RIS)
        self.solved: list[tuple[int, int, Any]] = []
        self._seeded = self.backend is not None and "seed" in self.backend.defaults
        # the last assignment: (step, served [sorted], carrier and served positions, scores)
        self._scored: tuple[int, IntA, FloatA, FloatA, FloatA] | None = None
        # per-aircraft last successful goals are kept in state.goal

    # ------------------------------------------------------------------ rates
    def rates(self, st: SimState) -> FloatA:
        """Data rate [bit/s] of every served high-layer aircraft (NaN elsewhere), batched.

        In the step of an assignment, with the pairs and their positions as the
        assignment left them, these are its scores of the pairs it took (the same
        function of the same geometry, element by element): they are not evaluated twice.
        """
        out = np.full(st.n, np.nan)
        k = np.flatnonzero((st.server != -1) & st.active)
        if k.size == 0:
            return out
        scored = self._scored_rates(st, k)
        if scored is not None:
            out[k] = scored
            return out
        if self.stationary:
            ris = np.broadcast_to(np.asarray(self.sc.ris.stationary_position_m, float), (k.size, 2))
        else:
            ris = st.pos[st.server[k]]
        out[k] = ch.data_rate(self.bs, ris, st.pos[k], self.params, self.scheme, self.res,
                              self.interferer, series_sum=True)
        return out

    # ------------------------------------------------------------- assignment
    def assign(self, st: SimState) -> tuple[IntA, IntA]:
        """(carriers, served) index arrays of the pairs; also writes ``st.server``."""
        st.server[:] = -1
        self._scored = None
        inl = st.in_layer
        served = np.flatnonzero(inl & (st.layer == self.high))
        if self.stationary:
            st.server[served] = STATIONARY
            return np.full(served.size, STATIONARY, dtype=np.int64), served
        carriers = np.flatnonzero(inl & (st.layer == self.low))
        if served.size == 0 or carriers.size == 0:
            return np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64)
        cx = st.pos[carriers, 0]
        order = np.argsort(cx)
        cxs = carriers[order]
        pos = np.searchsorted(cx[order], st.pos[served, 0])
        c = self.n_candidates
        offs = np.arange(-c, c)
        cand = pos[:, None] + offs[None, :]
        ok = (cand >= 0) & (cand < cxs.size)
        kk = np.broadcast_to(served[:, None], cand.shape)[ok]
        ii = cxs[np.clip(cand, 0, cxs.size - 1)][ok]
        # greedy best capacity over every candidate pair (about 4 K), each scored by its
        # rate (the series of the rounded sum: cheaper than bounding the rates first)
        score = ch.data_rate(self.bs, st.pos[ii], st.pos[kk], self.params, self.scheme,
                             self.res, self.interferer, series_sum=True)
        pick = greedy_matching(ii, kk, score, st.n)
        rate = score[pick]
        pc, pk = ii[pick].astype(np.int64), kk[pick].astype(np.int64)
        st.server[pk] = pc
        by_k = np.argsort(pk)
        self._scored = (st.step, pk[by_k], st.pos[pc[by_k]], st.pos[pk[by_k]], rate[by_k])
        return pc, pk

    def _scored_rates(self, st: SimState, k: IntA) -> FloatA | None:
        """The last assignment's scores of the served ``k`` (sorted), if it was made in
        this step and its pairs and their positions are still those of ``st``; else None."""
        if self._scored is None:
            return None
        step, served, pos_c, pos_k, rate = self._scored
        if (step != st.step or not np.array_equal(served, k)
                or not np.array_equal(st.pos[st.server[k]], pos_c)
                or not np.array_equal(st.pos[k], pos_k)):
            return None
        return rate

    # ------------------------------------------------------------------ plan
    def plan(self, st: SimState, t_s: float) -> tuple[dict[str, Any], list[dict[str, Any]]]:
        """Assign, solve P4 per pair and update ``st.goal``. Returns (slot record, events)."""
        from uamopt.formulations.p4 import P4Model

        carriers, served = self.assign(st)
        self.solved = []
        events: list[dict[str, Any]] = []
        # goals only for the current pairs; everyone else loses the goal field
        keep = (st.goal.copy(), st.goal_due.copy(), st.ref_t0.copy(), st.ref_x0.copy(),
                st.ref_v0.copy())
        plan_goals = self.backend is not None  # without a backend: the assignment only
        cont_x = (st.reference().at(t_s + self.horizon_s)[0]
                  if self.reference_goals and plan_goals else None)
        sep = self.separation if plan_goals else None
        if sep is not None:
            sep.start(st, t_s, np.concatenate([carriers, served]))
        st.goal[:] = np.nan
        for a in (st.goal_due, st.ref_t0, st.ref_x0, st.ref_v0):
            a[:] = np.nan

        def restore(who: list[int]) -> None:  # these aircraft keep their previous goals
            for arr, old in zip((st.goal, st.goal_due, st.ref_t0, st.ref_x0, st.ref_v0), keep,
                                strict=True):
                arr[who] = old[who]
        statuses: dict[str, int] = {}
        obj, t_solve, failures, out_of_reach = 0.0, 0.0, 0, 0
        goals: list[list[float]] = []
        x_max = self.sc.airspace.x_max_m
        slot = int(round(t_s / (self.sc.time.chi * self.sc.time.dt_s)))
        t_due = t_s + self.horizon_s
        eps = 1e-9
        for i, k in zip(carriers, served, strict=False) if plan_goals else ():
            fixed = i == STATIONARY
            if (self.reference_goals and self._pair_of.get(int(k)) == int(i)
                    and keep[1][k] > t_s + eps and (fixed or keep[1][i] > t_s + eps)
                    and not (sep is not None and any(sep.neighbours_changed(int(a))
                                                     for a in ((k,) if fixed else (i, k))))):
                # the same pair with goals not yet due: they stand (a goal is a position
                # with a due time, re-planned when it falls due, the pair changes or, with
                # the separation bounds, an aircraft's neighbours change)
                restore([k] if fixed else [i, k])
                statuses["kept"] = statuses.get("kept", 0) + 1
                continue
            ris_xy = (self.sc.ris.stationary_position_m if fixed else st.pos[i])
            settings = dict(self.settings)
            if self._seeded:
                ss = np.random.SeedSequence([self.seed, slot, int(k)])
                settings["seed"] = int(ss.generate_state(1)[0])
            cont = None
            if cont_x is not None:
                cont = (np.nan if fixed else cont_x[i], cont_x[k])
            who = [k] if fixed else [i, k]
            bounds = None
            if sep is not None:  # strict, then at the due time: [[lo_r, lo_a], [hi_r, hi_a]]
                free = ((-np.inf, np.inf),) * 2
                bounds = np.transpose([free if fixed else sep.intervals(i), sep.intervals(k)],
                                      (1, 2, 0))
            t0 = time.perf_counter()
            try:
                model = P4Model(self.sc, ris_xy, st.pos[k], self.horizon_s, x_max_m=x_max,
                                ris_layer=self.low, ac_layer=self.high,
                                ris_vel=None if fixed else st.vel[i], ac_vel=st.vel[k],
                                continuation=cont, separation=bounds)
                if x_max is not None and np.any(model.moving & (model.lower > x_max)):
                    # it leaves the airspace before the goal is due (module docstring)
                    restore(who)
                    statuses["exiting"] = statuses.get("exiting", 0) + 1
                    t_solve += time.perf_counter() - t0
                    continue
                self.solved.append((int(i), int(k), model))
                res = backends.solve(model, self.backend, settings)
                ok = bool(res.success) and np.all(np.isfinite(res.x))
                status = res.status.value
                msg = res.message
                if ok and self.reference_goals and self.backend_name not in OWN_TIE_BREAK:
                    # the same objective value on a point of the box: nothing to re-judge
                    res = replace(res, x=continuity_point(model, res.x))
            except Exception as exc:  # noqa: BLE001 - a planner failure must not stop the flight
                ok, status, msg, res = False, "exception", f"{type(exc).__name__}: {exc}", None
            t_solve += time.perf_counter() - t0
            statuses[status] = statuses.get(status, 0) + 1
            if ok and res is not None:
                x = np.asarray(res.x, dtype=float).ravel()
                obj += float(res.fun)
                tol = 1e-6
                out_of_reach += int(np.sum((x < model.full_lower - tol)
                                           | (x > model.full_upper + tol)))
                for a, xa, h in zip((i, k), x, (self.heights[self.low], self.heights[self.high]),
                                    strict=True):
                    if a == STATIONARY:
                        continue
                    st.goal[a] = (xa, h)
                    st.goal_due[a] = t_due
                    st.ref_t0[a] = t_s
                    st.ref_x0[a], st.ref_v0[a] = st.pos[a, 0], st.vel[a, 0]
                    goals.append([int(a), float(xa), float(t_due)])
                    if sep is not None:
                        sep.planned(int(a), float(xa))
                self._pair_of[int(k)] = int(i)
            else:
                failures += 1
                restore(who)
                events.append(dict(t_s=t_s, step=st.step, type="planner_failure", aircraft=int(k),
                                   carrier=int(i), status=status, message=msg))
        rec = dict(t_s=t_s, step=st.step, backend=self.backend_name, n_pairs=int(served.size),
                   status=statuses, objective=obj, solve_time_s=t_solve, failures=failures,
                   horizon_s=self.horizon_s, out_of_reach=out_of_reach, goals=goals)
        return rec, events
