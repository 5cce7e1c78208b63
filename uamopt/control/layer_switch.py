r"""Layer switching (paper Sec. IV-B inter-layer optimisation, Alg. 3), vectorised.

Size: over 500 lines on purpose: the state machine, its two triggers, the arrival-gap check
(with the CPF reach it predicts the target layer by) and the hand-off to the assignment
MILP share one per-aircraft state and one event stream.

State machine per aircraft (columns of :class:`uamopt.fleet.SimState`)::

    IDLE --conflict & draw < p--> PENDING --back-off reaches 0, no competitor--> SWITCHING
      ^                             |  separation restored: cancel               | t_ls elapsed:
      +-----------------------------+--------------------------------------------+ completion

* **Policies** (``layer_switching.policy``): ``paper-text`` (this state machine with the
  text's trigger), ``paper-listing`` (the listing's trigger), ``gap-checked`` (paper-text
  with the arrival-gap check below, and a pending request whose landing gap closes is
  aborted: an ``abort`` event, back to IDLE), ``assignment`` (no state machine: at each step
  with a conflict, :meth:`LayerSwitcher.decide` solves the MILP of
  :mod:`uamopt.control.assignment` and starts the chosen switches at once; if HiGHS does
  not return an optimum within the time limit an ``assignment_fallback`` event is logged
  and this state machine, with the arrival-gap check, decides that step).
* **Trigger** (docs/assumptions.md A19). An IDLE aircraft in a 3-D conflict with an aircraft ahead
  (``d_if``) or behind (``d_ir``) requests a switch with probability ``p_ls`` if one
  side is in conflict and ``min(1, 2 p_ls)`` if both are (``paper-text``, the default,
  the paper's prose); ``paper-listing`` swaps the two (Alg. 3 as printed). The listing's
  ``p_ls = 0`` initialisation is read as a typo: the table's 0.4 is used. The draw is made
  once per step (Delta t) while in conflict.
* **Target layer**: the adjacent flight layer (index >= ``min_target_layer``, so the ground
  is not a cruise layer by default) with the lower local traffic density, i.e. the fewer
  aircraft (flying in it or switching into it) within ``density_window_m`` of the aircraft;
  ties go to the upper layer.
* **Arrival-gap check** (``gap-checked`` and ``assignment``; our variants, *not* in the
  paper, whose Alg. 3 lands without looking). The landing slot of a switch started
  now is predicted exactly from the discrete plan (duration ``T = n dt``, landing point
  ``x + (v_x + v_L) T / 2`` at speed ``v_L``) and the target layer's members are predicted
  at ``T``: aircraft flying in it within their reach under the CPF (:meth:`LayerSwitcher.member_reach`),
  aircraft already switching into it
  from their own plan's landing point. The slot is free iff the nearest predicted aircraft
  ahead is >= ``d_safe(v_L)`` ahead and the nearest behind is >= its own ``d_safe`` behind
  (:meth:`LayerSwitcher.arrival_free`). It is applied twice: (1) at the trigger, only
  layers with a free slot are candidates (the lower-density free one is chosen; none free:
  no request, a ``request_blocked`` event, the aircraft stays IDLE and may draw again next
  step); (2) when the back-off reaches 0, a taken slot defers the start exactly like a
  competitor (window doubled, new back-off draw). ``assignment`` also applies the
  leader-departure rule (:meth:`LayerSwitcher.departure_blockers`): members whose
  neighbours may leave in the same decision are judged at the reach they would then
  have, and a slot free only while those neighbours stay is offered on that condition.
  The reach is the gradient CPF's; under any other policy the hard limits
  (:meth:`LayerSwitcher.member_reach`).
* **Control plane**: every request is broadcast and seen by every aircraft. A request
  *competes* with another when both concern the same pair of adjacent layers (the same
  inter-layer corridor: ``{origin, target}`` equal) and they are within
  ``competition_range_m`` horizontally; the paper's "requests of aircraft in different
  layers" are exactly the opposite-direction requests of the same corridor, and same-
  direction requests of the corridor would collide too.
* **Back-off** (the paper's t_r, t_r,max). A new request starts with ``t_r = t_r,max``
  (window, initially ``backoff_window_initial``) and counts down by one per step. A
  competing request *new this step*, or, when the count reaches 0, a competing aircraft
  already switching or also ready this step, makes it reset: ``t_r,max = min(2 t_r,max,
  cap)`` and ``t_r`` uniform in ``[1, t_r,max]`` (drawn from the simulation's Generator).
* **Cancellation**: a PENDING aircraft whose conflict has gone (separation restored) cancels
  and resets ``t_r,max`` to the initial window.
* **Profile**: the closed-form minimum-time manoeuvre of
  :func:`uamopt.physics.kinematics.layer_switch_profile` from the aircraft's current
  horizontal speed to the target layer's speed over the actual height difference,
  discretised exactly by :func:`~uamopt.physics.kinematics.layer_switch_plan` (lands at
  the layer height, at the target speed, with zero vertical speed after ``n dt >= t_ls``).
* **Hand-back**: when the plan is finished the aircraft joins the target layer and the CPF
  takes over (the discrete plan ends exactly at the layer, so "close to the target layer"
  is "plan finished"). While switching the aircraft belongs to no layer for the CPF's
  neighbours, but conflicts are judged in 3-D against everyone (:func:`uamopt.fleet.detect`).
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

from uamopt.control.reach import EXACT_BAND_M, MemberReach
from uamopt.fleet import IDLE, PENDING, SWITCHING, SimState
from uamopt.params import d_safe_of
from uamopt.physics.kinematics import (
    SwitchPlan,
    layer_switch_plan,
    layer_switch_profile,
    schedule_accel,
)
from uamopt.physics.safety import effective_layers, layer_neighbours

__all__ = ["trigger_probability", "count_within", "codes_in", "LayerSwitcher"]

FloatA = NDArray[np.float64]
IntA = NDArray[np.int64]
BoolA = NDArray[np.bool_]
#: Fields of :class:`~uamopt.fleet.SimState` that a step of :meth:`LayerSwitcher.flown`
#: neither reads nor writes (no goal reference, no planner, no back-off): they pass
#: through its flight unchanged, so its reuse of the last flight does not compare them
#: (``server`` changes every slot). Tested: changing them changes nothing else.
FLOWN_PASSES = ("server", "backoff", "goal_due", "ref_t0", "ref_x0", "ref_v0", "layer_speed")
#: Possible neighbours of :meth:`LayerSwitcher._possible_neighbours`, one side:
#: ``(owner, neighbour, start)``.
Chains = tuple[IntA, IntA, IntA]


def trigger_probability(front_c: BoolA, rear_c: BoolA, p_ls: float, rule: str = "text") -> FloatA:
    """Per-step switch probability ``[N]``: text rule p_ls (one side) / 2 p_ls (both sides);
    listing rule the opposite. Capped at 1; 0 without conflict."""
    one = front_c ^ rear_c
    both = front_c & rear_c
    p1, p2 = (p_ls, min(1.0, 2 * p_ls)) if rule == "text" else (min(1.0, 2 * p_ls), p_ls)
    return np.where(one, p1, np.where(both, p2, 0.0))


def count_within(key_q: IntA, x_q: FloatA, key_c: IntA, x_c: FloatA, range_m: float) -> IntA:
    """For each query (key, x), how many candidates have the same key and ``|x_c - x| <=
    range_m``. One sort of the candidates and two ``searchsorted``: O((Q + C) log C)."""
    if key_c.size == 0 or key_q.size == 0:
        return np.zeros(key_q.size, dtype=np.int64)
    allx = np.concatenate([x_q, x_c])
    x0 = float(np.min(allx))
    span = float(np.max(allx)) - x0
    offset = span + 4.0 * range_m + 1.0
    k0 = min(int(key_q.min()), int(key_c.min()))
    cc = np.sort((key_c - k0) * offset + (x_c - x0))
    cq = (key_q - k0) * offset + (x_q - x0)
    return (np.searchsorted(cc, cq + range_m, side="right")
            - np.searchsorted(cc, cq - range_m, side="left")).astype(np.int64)


def codes_in(a: IntA, b: IntA) -> BoolA:
    """``np.isin(a, b)`` for non-negative integer codes, by a lookup table as long as the
    largest code (the pair codes of a decision: ~10^4), without ``isin``'s overhead
    (~15x slower on the few hundred codes of a decision)."""
    a, b = np.asarray(a, dtype=np.int64), np.asarray(b, dtype=np.int64)
    if not a.size or not b.size:
        return np.zeros(a.shape, dtype=bool)
    if int(a.min()) < 0 or int(b.min()) < 0:
        raise ValueError("codes_in: codes must be >= 0")
    table = np.zeros(max(int(a.max()), int(b.max())) + 1, dtype=bool)
    table[b] = True
    return table[a]


def _pair_key(a: IntA, b: IntA) -> IntA:
    """Key of an unordered layer pair (a, b)."""
    return np.minimum(a, b) * 1024 + np.maximum(a, b)


def _chains(key: IntA, x: FloatA, gone: BoolA | None) -> tuple[Chains, Chains]:
    """:meth:`LayerSwitcher._possible_neighbours` of aircraft at ``x`` with adjacency keys
    ``key`` (:func:`~uamopt.physics.safety.effective_layers`): neighbours share a key."""
    n = key.size
    if n == 0:
        e = np.zeros(0, dtype=np.int64)
        return (e, e, e), (e, e, e)
    order = np.lexsort((x, key))  # as layer_neighbours: index breaks ties
    group = np.concatenate([[0], np.cumsum(key[order[1:]] != key[order[:-1]])])
    slot = np.arange(n) + 2 * group + 1  # position in the sequence with sentinels
    m = n + 2 * (int(group[-1]) + 1)
    ids = np.full(m, -1, dtype=np.int64)
    ids[slot] = order
    stop = np.ones(m, dtype=bool)  # sentinels and aircraft that stay end a chain
    if gone is not None:
        stop[slot] = ~gone[order]
    pos = np.empty(n, dtype=np.int64)
    pos[order] = slot
    idx = np.arange(m)
    # first stop after each position, last stop before it
    nxt = np.minimum.accumulate(np.where(stop, idx, m)[::-1])[::-1]
    prv = np.maximum.accumulate(np.where(stop, idx, -1))
    out = []
    for first, count in ((pos + 1, nxt[pos + 1] - pos), (prv[pos - 1], pos - prv[pos - 1])):
        begin = np.cumsum(count) - count
        owner = np.repeat(np.arange(n), count)
        along = np.arange(owner.size) - np.repeat(begin, count) + np.repeat(first, count)
        out.append((owner, ids[along], begin))
    return out[0], out[1]


class LayerSwitcher:
    """Alg. 3 for the whole fleet. No state of its own except configuration and the last
    flight of :meth:`flown` (a cache that cannot change a result, see there)."""

    def __init__(self, scenario, enabled: bool = True, cpf_policy: str = "gradient") -> None:
        self.sc = scenario
        # the small-time-scale policy flying the layers: the reach of the arrival-gap rule
        # is modelled for the gradient CPF; any other gets the hard limits (member_reach)
        self.cpf_policy = cpf_policy
        self.cfg = scenario.layer_switching
        self.enabled = bool(enabled and self.cfg.enabled)
        self.heights = np.asarray(scenario.layers.heights_m, dtype=float)
        self.speeds = np.asarray(scenario.layers.speeds_mps, dtype=float)
        self.dt = scenario.time.dt_s
        self.a_max = scenario.dynamics.a_max_mps2
        self.policy = self.cfg.policy
        self.rule = "listing" if self.policy == "paper-listing" else "text"
        # gap-checked and assignment land only into a gap >= d_safe predicted at arrival
        self.gap_check = self.policy in ("gap-checked", "assignment")
        # the states of the last flight of flown(), from the state it started at; private
        # copies, never handed out
        self._flight: list[SimState] = []

    # ------------------------------------------------------------------ helpers
    def _profile(self, vx: FloatA, h: FloatA, target: IntA):
        return layer_switch_profile(vx, self.speeds[target], self.heights[target] - h, self.a_max)

    def _choose_target(self, st: SimState, idx: IntA) -> IntA:
        """Target layer for aircraft ``idx`` (-1 when none is admissible).

        Paper rule: the adjacent flight layer with the lower local density (ties up).
        With the arrival-gap check a layer is admissible only if its landing slot is free
        (:meth:`arrival_free`); the lower-density free layer is chosen, -1 if none is free.
        """
        nl = self.heights.size
        lo_ok = self.cfg.min_target_layer
        cur = st.layer[idx]
        down, up = cur - 1, cur + 1
        ok_d, ok_u = down >= lo_ok, up <= nl - 1
        # traffic in each layer: aircraft flying in it, or switching into it
        occ_layer = np.where(st.sw_state == SWITCHING, st.target, st.layer)
        occ = st.active & (occ_layer >= 0)
        key_c, x_c = occ_layer[occ], st.pos[occ, 0]
        w = self.cfg.density_window_m
        xq = st.pos[idx, 0]
        n_d = count_within(np.where(ok_d, down, -5), xq, key_c, x_c, w)
        n_u = count_within(np.where(ok_u, up, -5), xq, key_c, x_c, w)
        if self.gap_check and idx.size:
            ok_d &= self.arrival_free(st, idx, np.where(ok_d, down, -1))
            ok_u &= self.arrival_free(st, idx, np.where(ok_u, up, -1))
        return np.where(ok_u & (~ok_d | (n_u <= n_d)), up, np.where(ok_d, down, -1))

    def landing(self, st: SimState, idx: IntA, tgt: IntA) -> tuple[FloatA, FloatA]:
        """Predicted landing of aircraft ``idx`` switching now into layers ``tgt`` (all
        valid): duration ``T = n dt`` of the discrete plan [s] and landing x [m]. Exact for
        the plan (constant ``a_x`` over ``n`` steps): ``x + (v_x + v_target) T / 2``."""
        prof = self._profile(st.vel[idx, 0], st.pos[idx, 1], tgt)
        T = layer_switch_plan(prof, self.dt).n_steps * self.dt
        return T, st.pos[idx, 0] + 0.5 * (st.vel[idx, 0] + self.speeds[tgt]) * T

    def arrival_free(self, st: SimState, idx: IntA, tgt: IntA,
                     gone: BoolA | None = None) -> BoolA:
        """Is the landing slot of aircraft ``idx`` in layers ``tgt`` free (no blocker, see
        :meth:`arrival_blockers`, ``gone`` as there)? ``False`` where ``tgt < 0``."""
        free = tgt >= 0
        req, _ = self.arrival_blockers(st, idx, tgt, gone)
        free[req] = False
        return free

    def arrival_blockers(self, st: SimState, idx: IntA, tgt: IntA,
                         gone: BoolA | None = None) -> tuple[IntA, IntA]:
        """Arrival-gap rule (``gap-checked``, ``assignment``): what blocks the landing slot
        of aircraft ``idx`` in layers ``tgt``? Returns ``(request, blocker)`` pairs:
        positions into ``idx`` and the blocking aircraft (-1: an aircraft already
        switching into the layer). Requests with ``tgt < 0`` are not looked at.

        Aircraft i would start its switch now and land after ``T_i = n_i dt`` at
        ``x_i* = x_i + (v_i + v_L) T_i / 2`` with speed ``v_L`` (the layer's speed).
        Predicted members of layer L at ``T_i``:

        * aircraft flying in L (any switching state but SWITCHING): within their reach
          under the CPF (below), ``[x_j + D_lo(T_i), x_j + D_hi(T_i)]``;
        * aircraft already SWITCHING into L, ``R_k`` [s] of plan left, landing at
          ``e_k``: ``e_k - v_L (R_k - T_i)``, speed ``v_L``. After both have landed both
          fly ``v_L`` and the gap is constant, so this is also right when ``R_k > T_i``.

        The slot is free iff the nearest predicted aircraft ahead is at least
        ``d_safe(v_L)`` ahead (i follows it) and the nearest predicted aircraft behind is
        at least ``d_safe(v_j)`` behind (it follows i) -- the simulator's own conflict
        rule (follower's ``d_safe``, adjacent pairs only) at the landing instant. The
        neighbours are found per target layer by one sort and ``searchsorted`` windows
        (no all-pairs matrix).

        The members flying in L are not held at constant speed but within the **reach**
        of the CPF (:meth:`member_reach`), because the CPF does not fly them at constant
        speed: a follower far behind its leader is pulled up to where the attractive and
        stable fields balance (measured: 45 -> 59 m/s within 8 s, and a lander touched
        down 1.6 m in front of it). Member j occupies ``[x_j + D_lo(T), x_j + D_hi(T)]``
        and blocks the slot if any point of that interval is closer than ``d_safe(v_L)``
        ahead of the landing point or ``d_safe(v_hi)`` behind it (for a single point this
        is the nearest-neighbour rule above).

        ``gone``: aircraft that may leave their layer at this instant (the candidates of an
        assignment decision); the members' reach then covers any of them leaving
        (:meth:`member_reach`), see :meth:`departure_blockers`."""
        return self.arrival_blocker_sets(st, idx, tgt, (gone,))[0]

    def arrival_blocker_sets(self, st: SimState, idx: IntA, tgt: IntA,
                             gones: Sequence[BoolA | None]) -> list[tuple[IntA, IntA]]:
        """:meth:`arrival_blockers` of ``(st, idx, tgt)`` for each ``gone`` of ``gones``, in
        one pass: the landing points, the predicted members and their order along each
        layer do not depend on ``gone`` and are computed once (an ``assignment`` decision
        needs both ``None`` and its candidates).

        The members' reach (:meth:`member_reach`) is read at the requests' landing steps
        only (~10 distinct steps of ~95), in closed form
        (:meth:`~uamopt.control.reach.MemberReach.grid`). A comparison that clears its
        threshold by less than :data:`~uamopt.control.reach.EXACT_BAND_M` (or where the
        closed form does not apply) is decided by the step tables of the members
        concerned (:meth:`~uamopt.control.reach.MemberReach.exact_at`), and so is the
        window's edge, so the pairs and their order are those of the step tables bit for
        bit (tests/control/test_switch_reference.py keeps that pass as the reference)."""
        e = np.zeros(0, dtype=np.int64)
        valid = np.flatnonzero(tgt >= 0)
        if not valid.size:
            return [(e, e.copy()) for _ in gones]
        iv, tv = idx[valid], tgt[valid]
        T, x_arr = self.landing(st, iv, tv)
        ds_own = d_safe_of(self.speeds[tv], self.sc)  # i as follower
        # predicted members: (x0, v) with position x0 + v T at time T
        inl = st.in_layer
        sw = st.active & (st.sw_state == SWITCHING) & (st.target >= 0)
        ks = np.flatnonzero(sw)
        R = (st.sw_n[ks] - st.sw_k[ks]) * self.dt
        vl_k = self.speeds[st.target[ks]]
        e_k = st.pos[ks, 0] + st.vel[ks, 0] * R + 0.5 * st.sw_ax[ks] * R * R
        kT = np.rint(T / self.dt).astype(np.int64)
        steps = np.unique(kT)  # the reach is read at these steps only
        row_of = np.searchsorted(steps, kT)
        # every gone's reach side by side: column g n + i is aircraft i under gones[g]
        n, G = st.n, len(gones)
        reach = self.reach_models(st, gones)
        G_lo, G_hi = reach.grid(steps)
        il = np.flatnonzero(inl)
        m_lay = np.concatenate([st.layer[il], st.target[ks]])
        m_x0 = np.concatenate([st.pos[il, 0], e_k - vl_k * R])
        m_src = np.concatenate([il, np.full(ks.size, -1)])  # reach column; -1: plan
        # per reach, every member's fastest speed and its d_safe as follower at it: [G, M]
        m_v = np.stack([np.concatenate([reach.v_hi[g * n + il], vl_k]) for g in range(G)])
        m_ds = d_safe_of(m_v, self.sc)
        band = EXACT_BAND_M
        # the target layers' members, layer by layer along x (ties in index order)
        layers = np.unique(tv)
        nL = layers.size
        mem = np.flatnonzero(codes_in(m_lay, layers))
        if not mem.size:
            return [(e, e.copy()) for _ in gones]
        order = mem[np.lexsort((m_x0[mem], m_lay[mem]))]
        x0, src = m_x0[order], m_src[order]
        own, src0 = src >= 0, np.maximum(src, 0)
        m_L = np.searchsorted(layers, m_lay[order])  # the member's layer, 0 .. nL - 1
        start = np.searchsorted(m_L, np.arange(nL + 1))  # layer L: members start[L] ..
        vm, ds_m = m_v[:, order], m_ds[:, order]  # [G, M]
        col = np.arange(G)[:, None] * n + src0[None, :]  # [G, M] reach column
        # per layer: its requests' latest landing (step, row, time), largest own d_safe
        q_L = np.searchsorted(layers, tv)
        k_end, r_end = np.zeros(nL, dtype=np.int64), np.zeros(nL, dtype=np.int64)
        T_end, dsq_max = np.full(nL, -np.inf), np.full(nL, -np.inf)
        for acc, val in ((k_end, kT), (r_end, row_of), (T_end, T), (dsq_max, ds_own)):
            np.maximum.at(acc, q_L, val)
        far = np.where(own, G_hi[r_end[m_L], col], vm * T_end[m_L])
        out_cf = np.flatnonzero((own & np.isnan(far)).ravel())  # outside the closed form
        if out_cf.size:
            far.flat[out_cf] = reach.exact_at(np.tile(k_end[m_L], G)[out_cf], col.flat[out_cf])[1]
        # per (gone, layer with members): d_max and the farthest reach (max: exact by parts)
        d_max, far_max = np.zeros((G, nL)), np.zeros((G, nL))
        ne = np.flatnonzero(start[1:] > start[:-1])
        d_max[:, ne] = np.maximum(dsq_max[ne], np.maximum.reduceat(ds_m, start[ne], axis=1))
        far_max[:, ne] = np.maximum.reduceat(far, start[ne], axis=1)
        # every (gone, request) at once, the requests layer by layer: its window, any
        # member that could be within d_max at T, x0 in [x* - d - D_hi, x* + d] (D_lo = 0
        # now), searched on one axis with the layers side by side and widened by the band
        # at both ends (a hit is never beyond the upper end, as D_lo >= 0; at the lower
        # end the tables' window decides: the edge, below)
        qo = np.argsort(q_L, kind="stable")
        Lr, xq = q_L[qo], x_arr[qo]
        dm, fm = d_max[:, Lr], far_max[:, Lr]  # [G, Q]
        x_min = float(min(x0.min(), xq.min()))
        span = float(max(x0.max(), xq.max())) - x_min + 2.0 * float(dm.max() + fm.max()) + 1.0
        axis = m_L * span + (x0 - x_min)
        at = Lr * span - x_min
        lo = np.searchsorted(axis, at + (xq - dm - (fm + band) - 1e-9) - band, side="left")
        hi = np.searchsorted(axis, at + (xq + dm + 1e-9) + band, side="right")
        lo, hi = np.maximum(lo, start[Lr]), np.minimum(hi, start[Lr + 1])
        cnt = np.maximum(hi - lo, 0).ravel()  # [G * Q]: gone-major, then request
        if not np.any(cnt):
            return [(e, e.copy()) for _ in gones]
        gq = np.repeat(np.arange(cnt.size), cnt)
        gi, rq = gq // qo.size, qo[gq % qo.size]  # gone and request of each candidate pair
        j = (np.arange(cnt.sum()) - np.repeat(np.cumsum(cnt) - cnt, cnt)
             + np.repeat(lo.ravel(), cnt))
        # the member's predicted interval relative to the landing point
        gr, cj, oj, x_r, L_r = row_of[rq], col[gi, j], own[j], x_arr[rq], q_L[rq]
        plan_d = vm[gi, j] * T[rq]
        rel_lo = x0[j] + np.where(oj, G_lo[gr, cj], plan_d) - x_r
        rel_hi = x0[j] + np.where(oj, G_hi[gr, cj], plan_d) - x_r
        lim_lo, lim_hi = ds_own[rq], -ds_m[gi, j]
        with np.errstate(invalid="ignore"):  # NaN: outside the closed form
            clear = (np.abs(rel_lo - lim_lo) > band) & (np.abs(rel_hi - lim_hi) > band)
        near = np.flatnonzero(oj & ~clear)
        if near.size:  # the step tables decide
            d_lo, d_hi = reach.exact_at(kT[rq[near]], cj[near])
            rel_lo[near] = x0[j[near]] + d_lo - x_r[near]
            rel_hi[near] = x0[j[near]] + d_hi - x_r[near]
        hit = (rel_lo < lim_lo) & (rel_hi > lim_hi)
        # a hit the widened window took in: is it in the tables' window?
        d_r = d_max[gi, L_r]
        edge = hit & (x0[j] < x_r - d_r - (far_max[gi, L_r] - band) - 1e-9)
        for g, L in set(zip(gi[edge].tolist(), L_r[edge].tolist())):
            in_L = slice(start[L], start[L + 1])
            f_gl = far[g, in_L].copy()
            own_l = own[in_L]
            f_gl[own_l] = reach.exact_at(np.full(np.count_nonzero(own_l), k_end[L]),
                                         col[g, in_L][own_l])[1]
            mine = (gi == g) & (L_r == L)
            hit[mine] &= x0[j[mine]] >= x_r[mine] - d_r[mine] - f_gl.max() - 1e-9
        return [(valid[rq[hit & (gi == g)]], src[j[hit & (gi == g)]]) for g in range(G)]

    def departure_blockers(self, st: SimState, idx: IntA, tgt: IntA, gone: BoolA,
                           blockers: tuple[IntA, IntA] | None = None,
                           widened: tuple[IntA, IntA] | None = None
                           ) -> tuple[IntA, IntA, IntA]:
        """Leader-departure rule (``assignment``, docs/assumptions.md A24): landing slots
        free by :meth:`arrival_blockers` that a member of the target layer may take if
        one of its same-layer neighbours in ``gone`` leaves in the same decision.

        A follower whose leader switches away is pulled up towards the next aircraft
        ahead (or its layer's speed), faster than its reach with that leader allowed
        (measured: 45 -> 65 m/s within 6 s, and a lander touched down 64 m in front of it,
        inside its d_safe; paper geometry, N = 5, seed 8). Returns ``(request, member,
        must_stay)`` triplets: the slot of request ``request`` (a position into ``idx``) is
        free only if ``must_stay`` (a neighbour of ``member`` in ``gone``, just ahead or
        just behind it) stays in its layer. Requiring every such neighbour to stay is
        sufficient: then the member's neighbours, hence its reach, are those the slot was
        judged free with. The widened reach covers every subset of ``gone`` leaving, so a
        pair not returned is free whoever leaves.

        ``blockers``, ``widened``: :meth:`arrival_blockers` of ``(st, idx, tgt)`` and of
        ``(st, idx, tgt, gone)`` if the caller has them."""
        e = np.zeros(0, dtype=np.int64)
        if not np.any(gone):
            return e, e.copy(), e.copy()
        r0, j0 = blockers if blockers is not None else self.arrival_blockers(st, idx, tgt)
        r1, j1 = widened if widened is not None else self.arrival_blockers(st, idx, tgt, gone)
        m = st.n + 1  # pair codes; blocker -1 (a running switch) is never widened
        keep = (j1 >= 0) & ~codes_in(r1 * m + j1 + 1, r0 * m + j0 + 1)
        r1, j1 = r1[keep], j1[keep]
        key = effective_layers(st.layer, st.in_layer)
        front, rear = layer_neighbours(st.pos[:, 0], key)
        out_r, out_j, out_c = [e], [e], [e]
        for nb in (front[j1], rear[j1]):
            hit = (nb >= 0) & gone[np.maximum(nb, 0)]
            out_r.append(r1[hit])
            out_j.append(j1[hit])
            out_c.append(nb[hit])
        return np.concatenate(out_r), np.concatenate(out_j), np.concatenate(out_c)

    def _possible_neighbours(self, st: SimState, gone: BoolA | None) -> tuple[Chains, Chains]:
        """Same-layer neighbours each aircraft may have once any of ``gone`` has left, ahead
        and behind: the current one, then, while it is in ``gone``, the next one along
        (-1: nobody). Without ``gone``: the current neighbours only.

        Returned per side as :data:`Chains` ``(owner, neighbour, start)``: the pairs grouped
        by owner in index order, every aircraft owning at least one (its current
        neighbour, maybe -1), ``start[i]`` the first pair of aircraft ``i``. Computed
        without a loop: in the order of :func:`~uamopt.physics.safety.layer_neighbours`
        (layer, x, index), with a sentinel "nobody" at both ends of each layer, the chain
        of an aircraft runs to the next position that is not in ``gone`` (or a sentinel)."""
        return _chains(effective_layers(st.layer, st.in_layer), st.pos[:, 0], gone)

    def speed_envelope(self, st: SimState, gone: BoolA | None = None,
                       neighbours: tuple[Chains, Chains] | None = None
                       ) -> tuple[FloatA, FloatA]:
        """Speeds ``(v_lo, v_hi)`` [m/s] each aircraft flying in a layer may take over the
        next seconds under the CPF (used for the layer's members by :meth:`arrival_free`).

        Besides its own speed: the speeds of its two same-layer neighbours (the velocity
        consensus pulls towards them) and the quasi-steady speed where the attractive
        field towards its leader balances the stable field,
        ``v_n + (w_attr / w_stab) (gap - d_safe)`` (the stable field's pole, 2 w_stab, is
        fast against the attraction's, so the speed settles there within ~1 s while the
        gap changes slowly), capped at ``v_max``; with ``w_stab = 0``, ``v_max``. It bounds
        both ways: an aircraft faster than it is pulled down to it (a front-most aircraft
        pushed to 58 m/s returns to its layer's 45). The
        leader is the current one unless ``gone`` says who may leave (below): a follower
        whose leader switches away speeds up beyond this. Not a bound on every
        policy (a goal or the QP's own weights can do more), nor of the repulsive field
        (:meth:`member_reach` adds it); a model of the paper's CPF.

        ``gone``: aircraft that may leave their layer now. Each aircraft's envelope then
        also covers every neighbour it may get (the next aircraft ahead / behind that is
        not in ``gone``, and every one of ``gone`` in between, which may stay): their
        speeds, and the balance speed at each possible leader's gap (no leader: the
        layer's speed). The union over every subset of ``gone`` leaving.

        ``neighbours``: :meth:`_possible_neighbours` of ``(st, gone)`` if the caller has it.
        """
        v = st.vel[:, 0]
        if not v.size:
            return v.copy(), v.copy()
        return self._envelope(v, st.pos[:, 0], st.layer,
                              neighbours or self._possible_neighbours(st, gone))

    def _envelope(self, v: FloatA, x: FloatA, layer: IntA, neighbours: tuple[Chains, Chains]
                  ) -> tuple[FloatA, FloatA]:
        """:meth:`speed_envelope` of aircraft with speeds ``v``, at ``x``, in ``layer``, with
        the possible ``neighbours`` (:data:`Chains` into these arrays)."""
        sc = self.sc
        (fo, f, fs), (ro, r, rs) = neighbours
        v_max = float(sc.dynamics.v_max_mps)
        if sc.cpf.w_stab <= 0:
            bal = np.full(fo.size, v_max)
        else:  # quasi-steady speed of each owner behind each possible leader (-1: none)
            v_n = self.speeds[np.clip(layer[fo], 0, self.speeds.size - 1)]
            gap = np.where(f >= 0, x[np.maximum(f, 0)] - x[fo], 0.0)
            e = np.maximum(gap - d_safe_of(v[fo], sc), 0.0)
            bal = np.minimum(v_n + sc.cpf.w_attr / sc.cpf.w_stab * e, v_max)
        vf = np.where(f >= 0, v[np.maximum(f, 0)], v[fo])
        vr = np.where(r >= 0, v[np.maximum(r, 0)], v[ro])
        # max / min are exact, so reducing per owner in any grouping gives the same values
        v_hi = np.maximum(np.maximum(v, np.maximum.reduceat(np.maximum(bal, vf), fs)),
                          np.maximum.reduceat(vr, rs))
        v_lo = np.minimum(np.minimum(v, np.minimum.reduceat(np.minimum(bal, vf), fs)),
                          np.minimum.reduceat(vr, rs))
        return np.maximum(v_lo, 0.0), v_hi

    def _repulsion(self, st: SimState, neighbours: tuple[Chains, Chains]
                   ) -> tuple[FloatA, FloatA, FloatA, FloatA]:
        """The repulsive field on each aircraft from the neighbours it may have
        (:meth:`_possible_neighbours`): ``(c_f, c_r, A_f, A_r)``, how far inside the pair's
        ``d_safe`` it is [m] of one ahead (``c_f``: its own ``d_safe`` minus the gap) and of
        one behind (``c_r``: that follower's ``d_safe`` minus the gap), 0 outside, and the
        field's magnitude there [m/s^2] (:func:`~uamopt.control.cpf_gradient.repulsion_magnitude`;
        ``A_f`` brakes it, ``A_r`` pushes it), the largest over the possible neighbours.
        Where ``c_f`` or ``c_r`` is positive the field acts and the comfort filter is
        lifted (:meth:`member_reach`)."""
        return self._repulsion_of(st.pos[:, 0], st.vel[:, 0], neighbours)

    def _repulsion_of(self, x: FloatA, v: FloatA, neighbours: tuple[Chains, Chains]
                      ) -> tuple[FloatA, FloatA, FloatA, FloatA]:
        """:meth:`_repulsion` of aircraft at ``x`` with speeds ``v`` (the neighbours index
        these arrays)."""
        from uamopt.control.cpf_gradient import repulsion_magnitude

        ds = d_safe_of(v, self.sc)
        w = float(self.sc.cpf.w_repu)
        out: list[FloatA] = []
        for (own, nb, start), ahead in zip(neighbours, (True, False), strict=True):
            if not own.size:
                z = np.zeros(x.size)
                return z, z.copy(), z.copy(), z.copy()
            nb0 = np.maximum(nb, 0)
            gap = np.where(nb >= 0, x[nb0] - x[own] if ahead else x[own] - x[nb0], np.inf)
            d_pair = ds[own] if ahead else ds[nb0]  # the follower's d_safe
            c = np.where(nb >= 0, d_pair - gap, 0.0)
            out += [np.maximum(np.maximum.reduceat(c, start), 0.0),
                    np.maximum.reduceat(repulsion_magnitude(gap, d_pair, w), start)]
        return out[0], out[2], out[1], out[3]

    def member_reach(self, st: SimState, n_steps: int,
                     gone: BoolA | None = None) -> tuple[FloatA, FloatA, FloatA]:
        """How far each aircraft flying in a layer can get under the CPF: displacement
        bounds ``D_lo, D_hi`` ``[n_steps + 1, N]`` [m] after ``k`` steps, and its fastest
        speed ``[N]`` [m/s].

        The speed stays within :meth:`speed_envelope` and changes no faster than the
        gradient policy's comfort filter allows: the acceleration over step ``k`` is within
        ``a_0 -+ (k + 1) jerk_max dt`` (``a_0`` the last applied one) and ``+-a_max``. The
        filter is lifted while the repulsive field acts, so an aircraft in conflict now,
        or ``cpf.jerk_max_mps3 = None``, may use ``+-a_max`` at once. Both bounds are
        monotone in k, so capping the speed at the envelope is exact; displacements by
        the zero-order hold (mean of the step's end speeds times dt). ``gone``: as in
        :meth:`speed_envelope`; the filter is lifted if the aircraft is repelled by any
        neighbour it may have.

        **The repulsive field** (:meth:`_repulsion`) brakes an aircraft inside ``d_safe``
        of one ahead below every speed of the envelope (measured: 45 -> 33 m/s in 2.4 s
        from a gap of 0.3 m) and pushes one with a follower inside ``d_safe`` above it.
        Over ``t`` it can cost the braked one at most

            lost(t) = min(c_f / 2, A_f tau (t - tau (1 - exp(-t / tau))))

        of the displacement it would have flying on at its speed ``v`` (the pushed one
        gains ``won(t)``, the same with ``c_r, A_r``): linearised along x the stable
        field is a lag ``tau = 1 / (2 w_stab)`` on the speed (``0.5 t^2`` without it), so
        a field of at most ``A_f`` (its value at today's gap, which opens) costs at most
        the second term; and the field is internal to the pair (equal and opposite on
        follower and leader), so the pair's displacements change by opposite amounts
        whose sum is the gap's opening, which stops where the field does, at ``d_safe``:
        each takes half of ``c_f = d_safe - gap``. The braked aircraft is then anywhere
        down to ``min(D_lo, v t - lost)`` (the envelope's floor, or the repulsion's, not
        both added: docs/assumptions.md A24 for what adding them costs), never below
        braking at ``a_max`` to a stop; the pushed one up to ``max(D_hi, v t + won)``,
        never above ``a_max`` to ``v_max``. A model, not a proof (chains of aircraft
        inside ``d_safe`` of each other share their openings unevenly); the flown
        displacements it covers: docs/simulator.md.

        Under any policy but the gradient one (``cpf_policy``: ``qp``, or a custom
        callable) the model above does not hold (the QP's attraction is two-sided, its
        optimum couples the horizon, and it has no comfort filter), so the reach is what
        the limits every policy obeys allow (``limit_acceleration``): ``|a_x| <= a_max``
        from the first step (the QP's polyhedron lies inside that disc, and a step that
        falls back to the gradient policy is within it) and ``0 <= v_x <= v_max``."""
        model = self.reach_model(st, gone)
        D_lo, D_hi = model.tables(n_steps)
        return D_lo, D_hi, model.v_hi

    def reach_model(self, st: SimState, gone: BoolA | None = None) -> MemberReach:
        """:meth:`member_reach`'s model for ``st`` (and ``gone``) as its parameters, to be
        evaluated where needed (:class:`~uamopt.control.reach.MemberReach`: its step tables,
        or in closed form at a few steps)."""
        neighbours = self._possible_neighbours(st, gone)  # walked once for both uses
        envelope = self.speed_envelope(st, gone, neighbours) if self.cpf_policy == "gradient" else None
        return self._model(st.vel[:, 0], st.accel_prev[:, 0], envelope,
                           self._repulsion(st, neighbours))

    def reach_models(self, st: SimState, gones: Sequence[BoolA | None]) -> MemberReach:
        """:meth:`reach_model` of ``st`` for each of ``gones``, side by side
        (:meth:`~uamopt.control.reach.MemberReach.stack`: column ``g n + i`` is aircraft
        ``i`` under ``gones[g]``), in one pass: the fleet repeated once per ``gone``, each
        copy in layers of its own (adjacency keys ``G key + g``), so no neighbour is
        across copies; every step is per aircraft or per owner (max and min exact in any
        grouping), so the values are those of separate calls bit for bit (tested)."""
        G, n = len(gones), st.n
        key = effective_layers(st.layer, st.in_layer)
        x, v = np.tile(st.pos[:, 0], G), np.tile(st.vel[:, 0], G)
        gone = np.concatenate([np.zeros(n, dtype=bool) if g is None else g for g in gones])
        neighbours = _chains((key[None, :] * G + np.arange(G)[:, None]).ravel(), x, gone)
        envelope = None
        if self.cpf_policy == "gradient":
            envelope = (self._envelope(v, x, np.tile(st.layer, G), neighbours) if v.size
                        else (v.copy(), v.copy()))
        return self._model(v, np.tile(st.accel_prev[:, 0], G), envelope,
                           self._repulsion_of(x, v, neighbours))

    def _model(self, v: FloatA, a_prev: FloatA, envelope: tuple[FloatA, FloatA] | None,
               repulsion: tuple[FloatA, FloatA, FloatA, FloatA]) -> MemberReach:
        """The :class:`~uamopt.control.reach.MemberReach` of aircraft with speeds ``v``, last
        accelerations ``a_prev``, the gradient CPF's speed ``envelope`` (None: another
        policy, the hard limits) and the ``repulsion`` on them (:meth:`_repulsion`)."""
        sc, dt = self.sc, self.dt
        a_max = float(self.a_max)
        if envelope is not None:
            v_lo, v_hi = envelope
            jerk = sc.cpf.jerk_max_mps3
        else:
            v_lo, v_hi = np.zeros(v.size), np.full(v.size, float(sc.dynamics.v_max_mps))
            jerk = None
        c_f, c_r, A_f, A_r = repulsion
        # the comfort filter's ramp per step, lifted (inf) where the repulsive field acts
        ramp = np.where((c_f > 0) | (c_r > 0), np.inf, np.inf if jerk is None else jerk * dt)
        w_stab = sc.cpf.w_stab
        return MemberReach(
            dt=dt, a_max=a_max, v_max=float(sc.dynamics.v_max_mps),
            gradient=self.cpf_policy == "gradient",
            tau=1.0 / (2.0 * w_stab) if w_stab > 0 else None,
            v=v.copy(), a0=np.clip(a_prev, -a_max, a_max),
            ramp=ramp, v_lo=v_lo, v_hi=v_hi, c_f=c_f, c_r=c_r, A_f=A_f, A_r=A_r)

    def decide(self, st: SimState, pairs: tuple[IntA, IntA], d_safe: FloatA):
        """The ``assignment`` MILP for the current state (:mod:`uamopt.control.assignment`);
        returns its :class:`~uamopt.control.assignment.Decision` (nothing is applied)."""
        from uamopt.control.assignment import (
            SAMPLE_S,
            possible_options,
            predict,
            solve_assignment,
        )

        t0 = time.perf_counter()
        cfg, sc = self.cfg, self.sc
        f, lead = (np.asarray(x, dtype=np.int64) for x in pairs)
        inl = st.in_layer
        cand = np.unique(np.concatenate([f[inl[f]], lead[inl[lead]]]))
        n, C = st.n, cand.size
        where = np.full(n, -1, dtype=np.int64)
        where[cand] = np.arange(C)
        nl = self.heights.size
        # options: every candidate to each adjacent flight layer whose landing slot is
        # free, or blocked only by candidates, which then must leave (s_o + z_j <= 1)
        both_c = np.concatenate([np.arange(C), np.arange(C)])
        both_l = np.concatenate([st.layer[cand] + 1, st.layer[cand] - 1])
        inside = (both_l >= cfg.min_target_layer) & (both_l <= nl - 1)
        # leader departure: slots free only while a candidate neighbour of a member stays
        gone = np.zeros(n, dtype=bool)
        gone[cand] = True
        # deferred options (timing, A24): the switches that are not free now, started
        # after each delay of assignment_defer_s from the state the CPF flies to meanwhile
        # (nobody starting a switch); never started themselves, they value a stay that
        # can end soon
        groups: list[tuple[int, SimState]] = [(0, st)]
        g_c, g_l, g_d, g_req, g_blk, g_dr, g_dj, g_dc = ([] for _ in range(8))
        base = 0
        tied_c, tied_l = both_c[inside], both_l[inside]
        for k in [0] + self._defer_steps():
            oc_k, ol_k = tied_c, tied_l
            if k:
                if not oc_k.size:
                    break
                groups.append((k, self.flown(st, k)))
            s_k = groups[-1][1]
            # the blockers with the members' current neighbours, and with any of gone
            # leaving (the leader-departure rule), in one pass
            (r_k, b_k), (w_r, w_j) = self.arrival_blocker_sets(s_k, cand[oc_k], ol_k,
                                                               (None, gone))
            if k:  # a deferred option blocked by a non-candidate is dropped at once
                out = np.zeros(oc_k.size, dtype=bool)
                out[r_k[(b_k < 0) | (where[np.maximum(b_k, 0)] < 0)]] = True
                renum_k = np.cumsum(~out) - 1
                r_k, b_k = renum_k[r_k[~out[r_k]]], b_k[~out[r_k]]
                w_r, w_j = renum_k[w_r[~out[w_r]]], w_j[~out[w_r]]  # each request on its own
                oc_k, ol_k = oc_k[~out], ol_k[~out]
            dr_k, dj_k, dc_k = self.departure_blockers(s_k, cand[oc_k], ol_k, gone, (r_k, b_k),
                                                       (w_r, w_j))
            g_c.append(oc_k)
            g_l.append(ol_k)
            g_d.append(np.full(oc_k.size, k, dtype=np.int64))
            g_req.append(r_k + base)
            g_blk.append(b_k)
            g_dr.append(dr_k + base)
            g_dj.append(dj_k)
            g_dc.append(dc_k)
            base += oc_k.size
            if not k:  # later, only what is blocked or constrained now
                tied = np.zeros(oc_k.size, dtype=bool)
                tied[r_k] = True
                tied[dr_k] = True
                tied_c, tied_l = oc_k[tied], ol_k[tied]
        oc, ol, od = np.concatenate(g_c), np.concatenate(g_l), np.concatenate(g_d)
        req, blk = np.concatenate(g_req), np.concatenate(g_blk)
        dep_r, dep_j, dep_c = np.concatenate(g_dr), np.concatenate(g_dj), np.concatenate(g_dc)
        hard = np.zeros(oc.size, dtype=bool)
        hard[req[(blk < 0) | (where[np.maximum(blk, 0)] < 0)]] = True
        oc, ol, od = oc[~hard], ol[~hard], od[~hard]
        renum = np.cumsum(~hard) - 1
        soft = ~hard[req]
        need_o, need_j = renum[req[soft]], blk[soft]  # option, aircraft that must leave
        live = ~hard[dep_r]
        stay_o, stay_c, stay_j = renum[dep_r[live]], dep_c[live], dep_j[live]
        ai = cand[oc]
        n_o = oc.size
        # options that no feasible choice can take (their blocker cannot leave) need no
        # prediction: their ghosts take no part (dropped below; same optimum)
        possible = possible_options(C, oc, np.stack([need_o, where[need_j]], axis=1))
        # a ghost starts from its group's state: a deferred one flies level at the speed
        # it has then, from where that puts it now, and starts its plan after the delay
        g_pos, g_vel = st.pos[ai].copy(), st.vel[ai].copy()
        for k, s_k in groups[1:]:
            m = od == k
            g_vel[m] = s_k.vel[ai[m]]
            g_pos[m] = s_k.pos[ai[m]] - g_vel[m] * (k * self.dt)
        plan = layer_switch_plan(self._profile(g_vel[:, 0], g_pos[:, 1], ol), self.dt)
        # points: every aircraft as it flies on, then one ghost per option flying its switch
        sw = st.active & (st.sw_state == SWITCHING)
        v_ghost = np.maximum(np.abs(g_vel[:, 0]), self.speeds[ol])
        a, b, count, dmin = predict(
            np.concatenate([st.pos, g_pos]), np.concatenate([st.vel, g_vel]),
            np.concatenate([st.active, possible]),
            np.concatenate([np.where(sw, st.sw_k, 0), -od]),
            np.concatenate([np.where(sw, st.sw_n, 0), plan.n_steps]),
            np.concatenate([np.where(sw, st.sw_ax, 0.0), plan.a_x]),
            np.concatenate([np.where(sw, st.sw_ay, 0.0), plan.a_y]),
            np.concatenate([d_safe, d_safe_of(v_ghost, sc)]),
            dt=self.dt, horizon_s=cfg.assignment_horizon_s, sample_s=SAMPLE_S,
            c_vert=sc.safety.c_vert_s, vertical_min_m=sc.safety.vertical_min_m)
        tau = count * SAMPLE_S
        ga, gb = a >= n, b >= n  # b > a, so a ghost pair has gb (and maybe ga)
        one = gb & ~ga
        o = b[one] - n
        j = a[one]
        own = j == ai[o]
        # a pair with an aircraft the option requires to leave is not predicted from that
        # aircraft staying (its own manoeuvre is checked as a ghost, below)
        own |= codes_in(o * n + j, need_o * n + need_j)
        o, j, t_o, d_o = o[~own], j[~own], tau[one][~own], dmin[one][~own]
        opt_cost = np.zeros(n_o)
        np.add.at(opt_cost, o, t_o)
        opt_dmin = np.full(n_o, np.inf)
        np.minimum.at(opt_dmin, o, d_o)
        # per pair: the manoeuvre must not bring the aircraft closer to anyone than it is
        # now (or than the protection zone's half-height): staying is predicted at
        # constant velocity, which the CPF does not fly when two are close, so "no closer
        # than staying" alone let a switcher pass 0.4 m from the leader it had 10 m ahead
        d_now = np.hypot(*(st.pos[j] - st.pos[ai[o]]).T)
        closer = d_o < np.minimum(d_now, sc.safety.vertical_min_m) - 1e-9
        worse = np.zeros(n_o, dtype=bool)
        worse[o[closer]] = True
        # a manoeuvre predicted in conflict with a running switch is not offered; two
        # whose ghosts are predicted in conflict with each other exclude each other
        worse[o[sw[j]]] = True
        gg = ga & gb
        ex_a, ex_b = a[gg] - n, b[gg] - n
        real = ~gb
        ra, rb, rt, rd = a[real], b[real], tau[real], dmin[real]
        wa, wb = where[ra], where[rb]
        stay_cost = np.zeros(C)
        stay_dmin = np.full(C, np.inf)
        for wx in (wa, wb):
            k = wx >= 0
            np.minimum.at(stay_dmin, wx[k], rd[k])
        both = (wa >= 0) & (wb >= 0)
        single = (wa >= 0) ^ (wb >= 0)
        np.add.at(stay_cost, np.where(wa >= 0, wa, wb)[single], rt[single])
        pairs_cc = list(zip(wa[both].tolist(), wb[both].tolist(), rt[both].tolist()))
        # a manoeuvre must not be predicted to bring the aircraft closer to anyone than
        # staying would, or than the vertical floor of the protection zone
        keep = (opt_dmin >= np.minimum(stay_dmin[oc], sc.safety.vertical_min_m) - 1e-9) & ~worse
        keep &= possible
        # a deferred option only where its candidate cannot switch into that layer now:
        # the now-option is not kept, or it needs a blocker to leave that must also stay
        # (a neighbour of a member that stays for sure: no option of its own)
        now_ok = keep & (od == 0)
        has_opt = np.bincount(oc[keep], minlength=C) > 0
        j_c = where[stay_j]
        sure = (j_c < 0) | ~has_opt[np.maximum(j_c, 0)]
        now_ok[stay_o[sure & codes_in(stay_o * n + stay_c, need_o * n + need_j)]] = False
        keep &= ~self._superseded(oc, ol, od, now_ok)
        oc, ol, ai, od = oc[keep], ol[keep], ai[keep], od[keep]
        g_pos, g_vel = g_pos[keep], g_vel[keep]
        new_index = np.cumsum(keep) - 1
        both_kept = keep[ex_a] & keep[ex_b]
        exclusive = np.stack([new_index[ex_a[both_kept]], new_index[ex_b[both_kept]]], axis=1)
        kept = keep[need_o]
        requires = np.stack([new_index[need_o[kept]], where[need_j[kept]]], axis=1)
        kept = keep[stay_o]
        stay_if = np.stack([new_index[stay_o[kept]], where[stay_c[kept]], where[stay_j[kept]]],
                           axis=1)
        # landing points, a deferred one as where it would be had it landed with the
        # others (both then fly the layer's speed: the gap is the same)
        v_l = self.speeds[ol]
        x_land = g_pos[:, 0] + 0.5 * (g_vel[:, 0] + v_l) * (plan.n_steps[keep] * self.dt)
        later = od > 0
        x_land[later] += ((g_vel[:, 0] - v_l) * od * self.dt)[later]
        t_pred = time.perf_counter() - t0
        dec = solve_assignment(
            n_cand=C, cand=cand, opt_c=oc, opt_l=ol, opt_land=x_land,
            opt_cost=opt_cost[keep], stay_cost=stay_cost, pairs_cc=pairs_cc,
            exclusive=exclusive, requires=requires, stay_if=stay_if, deferred=od > 0,
            land_sep_m=d_safe_of(self.speeds[ol], sc),
            switch_cost_s=cfg.assignment_switch_cost_s,
            time_limit_s=cfg.assignment_time_limit_s)
        dec.extras["predict_s"] = t_pred
        return dec

    def _defer_steps(self) -> list[int]:
        """Delays [steps] of the assignment's deferred options: ``assignment_defer_s``,
        none under a policy other than the gradient CPF (whose flight :meth:`flown`
        predicts)."""
        if self.cpf_policy != "gradient":
            return []
        return sorted({int(round(d / self.dt)) for d in self.cfg.assignment_defer_s} - {0})

    def flown(self, st: SimState, n_steps: int) -> SimState:
        """The state after ``n_steps`` steps if nobody starts a switch: the aircraft in a
        layer under the gradient CPF (the simulator's fields, comfort filter and limits;
        goals held where they are now), running switches along their plans and handed
        back when done. A copy; ``st`` is not changed.

        Incremental and exact: each step is a function of the state alone (and of this
        switcher's scenario, frozen), so a flight from a state identical bit for bit to
        one the last flight passed through (:meth:`uamopt.fleet.SimState.identical`: every
        field, step included, but those of :data:`FLOWN_PASSES`, which a step neither
        reads nor writes and the result takes from ``st``) goes on from there; only the
        steps beyond the last flight are flown. Decisions come every step while there are
        conflicts, and from one to the next the simulator flies the same steps unless a
        switch starts (or a planner moves the goals, or an aircraft leaves): then the
        states differ and the flight is flown from ``st``. The stored states are copies
        made here, and a copy is returned, so nothing outside can change them."""
        from uamopt.control.cpf_gradient import CpfGradientPolicy

        flight = self._flight
        i = st.step - flight[0].step if flight else -1
        if not (0 <= i < len(flight) and flight[i].identical(st, FLOWN_PASSES)):
            flight, i = [st.copy()], 0
        flight = flight[i:]
        if len(flight) <= n_steps:
            policy = CpfGradientPolicy(self.sc)
            while len(flight) <= n_steps:
                s = flight[-1].copy()
                self._fly_step(s, policy)
                flight.append(s)
        self._flight = flight
        out = flight[n_steps].copy()
        for k in FLOWN_PASSES:  # carried through unchanged: st's own
            setattr(out, k, getattr(st, k).copy())
        return out

    def _fly_step(self, s: SimState, policy) -> None:
        """One step of :meth:`flown`, in place: the simulator's step with nobody starting
        a switch (``policy``: a :class:`~uamopt.control.cpf_gradient.CpfGradientPolicy`)."""
        from uamopt.control.cpf_gradient import evaluate_fields, limit_acceleration
        from uamopt.physics.kinematics import double_integrator_step

        sc, dt = self.sc, self.dt
        ds = d_safe_of(s.vel[:, 0], sc)
        fields = evaluate_fields(s.pos, s.vel, s.layer, s.in_layer, s.goal, sc, ds)
        inl = s.in_layer
        a = limit_acceleration(np.where(inl[:, None], policy(s, fields), 0.0), s.vel, dt,
                               self.a_max, sc.dynamics.v_max_mps)
        sw = s.sw_state == SWITCHING
        a = np.where(sw[:, None], self.accelerations(s), a)
        a[~s.active] = 0.0
        s.accel_prev = a.copy()
        act = s.active
        s.pos[act], s.vel[act] = double_integrator_step(s.pos[act], s.vel[act], a[act], dt)
        s.step += 1
        self.advance(s, 0.0)

    @staticmethod
    def _superseded(oc: IntA, ol: IntA, od: IntA, now_ok: BoolA) -> BoolA:
        """Deferred options (``od > 0``) whose candidate ``oc`` has an option into the same
        layer ``ol`` now that ``now_ok`` says it can take."""
        key = oc * 1024 + ol
        return (od > 0) & codes_in(key, key[now_ok & (od == 0)])

    def _competitors(self, st: SimState, q: IntA, cand: BoolA) -> IntA:
        """Number of competing requests among ``cand`` for each aircraft in ``q`` (self excluded)."""
        ci = np.flatnonzero(cand)
        if q.size == 0 or ci.size == 0:
            return np.zeros(q.size, dtype=np.int64)
        kq = _pair_key(st.layer[q], st.target[q])
        kc = _pair_key(st.layer[ci], st.target[ci])
        n = count_within(kq, st.pos[q, 0], kc, st.pos[ci, 0], self.cfg.competition_range_m)
        return n - cand[q].astype(np.int64)

    # ------------------------------------------------------------------ Alg. 3
    def update(self, st: SimState, front_c: BoolA, rear_c: BoolA, rng: np.random.Generator,
               t_s: float, pairs: tuple[IntA, IntA] | None = None,
               d_safe: FloatA | None = None) -> list[dict[str, Any]]:
        """One decision step before the policy runs; mutates ``st``; returns the events.

        ``front_c`` / ``rear_c``: the 3-D conflict flags of each aircraft (a conflict with
        an aircraft ahead / behind); ``pairs``: the conflicting (followers, leaders) and
        ``d_safe`` the followers' horizontal requirement, both needed by ``assignment``.
        Alg. 3 policies: triggers, back-offs, cancellations and switch starts."""
        events: list[dict[str, Any]] = []
        n = st.n
        u = rng.random(n)  # one draw per aircraft per step: the stream does not depend on the state
        if not self.enabled:
            return events
        cfg = self.cfg
        step = st.step
        in_conf = (front_c | rear_c) & st.in_layer
        w0 = cfg.backoff_window_initial

        def ev(kind: str, idx, **extra) -> None:
            for i in np.atleast_1d(idx):
                i = int(i)
                events.append(dict(t_s=t_s, step=step, type=kind, aircraft=i,
                                   layer=int(st.layer[i]), target=int(st.target[i]),
                                   x_m=float(st.pos[i, 0]), **{k: (v[i] if isinstance(v, np.ndarray) else v)
                                                               for k, v in extra.items()}))

        if self.policy == "assignment":
            if pairs is None or d_safe is None:
                raise ValueError("the assignment policy needs the conflict pairs and d_safe")
            if not np.any(in_conf):
                return events
            dec = self.decide(st, pairs, d_safe)
            events.append(dict(t_s=t_s, step=step, type="decision", policy="assignment",
                               n_candidates=int(dec.candidates.size),
                               n_switch=int(np.count_nonzero(dec.target >= 0)),
                               n_deferred=int(dec.extras.get("n_deferred", 0)),
                               status=dec.status, solve_time_s=dec.solve_time_s,
                               predict_time_s=dec.extras["predict_s"],
                               milp_time_s=dec.extras["milp_s"],
                               predicted_conflict_s=dec.predicted_conflict_s,
                               predicted_stay_s=dec.predicted_stay_s, n_vars=dec.n_vars))
            if dec.ok:
                go = dec.candidates[dec.target >= 0]
                st.target[go] = dec.target[dec.target >= 0]
                self._start(st, go, ev)
                return events
            events.append(dict(t_s=t_s, step=step, type="assignment_fallback",
                               status=dec.status, message=dec.message,
                               solve_time_s=dec.solve_time_s))
            # falls through: Alg. 3 (paper-text with the arrival-gap check) decides this step

        # 1. cancellations: a pending request whose separation is restored, or (gap-checked)
        #    whose predicted landing gap has closed (the request is aborted)
        def drop_request(kind: str, idx: np.ndarray) -> None:
            """Back to IDLE with a fresh back-off window (an abort or a cancel event)."""
            ev(kind, idx)
            st.sw_state[idx] = IDLE
            st.target[idx] = -1
            st.window[idx] = w0
            st.req_step[idx] = -1

        old_pending = (st.sw_state == PENDING) & st.active
        if self.gap_check and np.any(old_pending & in_conf):
            pend = np.flatnonzero(old_pending & in_conf)
            closed = pend[~self.arrival_free(st, pend, st.target[pend])]
            if closed.size:
                drop_request("abort", closed)
                old_pending[closed] = False
        cancel = np.flatnonzero(old_pending & ~in_conf)
        if cancel.size:
            drop_request("cancel", cancel)
        old_pending &= in_conf

        # 2. triggers
        p = trigger_probability(front_c, rear_c, cfg.p_ls, self.rule)
        trig = np.flatnonzero((st.sw_state == IDLE) & in_conf & (u < p))
        if trig.size:
            tgt = self._choose_target(st, trig)
            blocked = trig[tgt < 0]
            if blocked.size:
                ev("request_blocked", blocked)
            trig, tgt = trig[tgt >= 0], tgt[tgt >= 0]
            st.sw_state[trig] = PENDING
            st.target[trig] = tgt
            st.backoff[trig] = st.window[trig]
            st.req_step[trig] = step
            ev("request", trig, backoff_steps=st.backoff)
        new_req = np.zeros(n, dtype=bool)
        new_req[trig] = True

        # 3. competition (every aircraft hears every broadcast): a new request that finds a
        #    competing request already on the air backs off at once; an older pending request
        #    that hears a competing new one resets its back-off
        reset = np.zeros(n, dtype=bool)
        if trig.size:
            on_air = st.active & ((st.sw_state == PENDING) | (st.sw_state == SWITCHING))
            hit_new = trig[self._competitors(st, trig, on_air) > 0]
            old = np.flatnonzero(old_pending)
            hit_old = old[self._competitors(st, old, new_req) > 0]
            hit = np.concatenate([hit_new, hit_old])
            self._backoff(st, hit, rng, ev)
            reset[hit] = True

        # 4. countdown of the other pending aircraft; start at zero unless a competitor is
        #    already switching or also ready now
        cnt = np.flatnonzero(old_pending & ~reset)
        st.backoff[cnt] -= 1
        ready = cnt[st.backoff[cnt] <= 0]
        if ready.size:
            busy = (st.sw_state == SWITCHING) & st.active
            rdy = np.zeros(n, dtype=bool)
            rdy[ready] = True
            clash = (self._competitors(st, ready, busy) > 0) | (self._competitors(st, ready, rdy) > 0)
            if self.gap_check:  # defer (back-off) a start whose landing slot is taken
                # judged with the members' reach widened over the ready aircraft leaving:
                # a member whose leader starts away in this same step speeds up (A24)
                clash |= ~self.arrival_free(st, ready, st.target[ready], gone=rdy)
            self._backoff(st, ready[clash], rng, ev)
            self._start(st, ready[~clash], ev)
        return events

    def _backoff(self, st: SimState, idx: IntA, rng: np.random.Generator, ev) -> None:
        if idx.size == 0:
            return
        st.window[idx] = np.minimum(2 * st.window[idx], self.cfg.backoff_window_cap)
        st.backoff[idx] = rng.integers(1, st.window[idx] + 1)
        ev("backoff", idx, window_steps=st.window, backoff_steps=st.backoff)

    def _start(self, st: SimState, idx: IntA, ev) -> None:
        if idx.size == 0:
            return
        prof = self._profile(st.vel[idx, 0], st.pos[idx, 1], st.target[idx])
        plan = layer_switch_plan(prof, self.dt)
        st.sw_state[idx] = SWITCHING
        st.sw_k[idx] = 0
        st.sw_n[idx] = plan.n_steps
        st.sw_ax[idx] = plan.a_x
        st.sw_ay[idx] = plan.a_y
        t_ls = np.zeros(st.n)
        t_ls[idx] = prof.t_ls
        ev("start", idx, t_ls_s=t_ls, n_steps=st.sw_n)

    def accelerations(self, st: SimState) -> FloatA:
        """Profile accelerations ``[N, 2]`` [m/s^2] of the SWITCHING aircraft (0 elsewhere)."""
        plan = SwitchPlan(n_steps=st.sw_n, a_x=st.sw_ax, a_y=st.sw_ay, dt=self.dt)
        ax, ay, active = schedule_accel(plan, st.sw_k)
        on = active & (st.sw_state == SWITCHING)
        return np.stack([np.where(on, ax, 0.0), np.where(on, ay, 0.0)], axis=1)

    def advance(self, st: SimState, t_s: float) -> list[dict[str, Any]]:
        """After integration: advance the running profiles; hand back finished ones."""
        events: list[dict[str, Any]] = []
        sw = st.sw_state == SWITCHING
        st.sw_k[sw] += 1
        done = np.flatnonzero(sw & (st.sw_k >= st.sw_n))
        for i in done:
            events.append(dict(t_s=t_s, step=st.step, type="complete", aircraft=int(i),
                               layer=int(st.layer[i]), target=int(st.target[i]),
                               x_m=float(st.pos[i, 0]), h_m=float(st.pos[i, 1]),
                               vx_mps=float(st.vel[i, 0]), vy_mps=float(st.vel[i, 1])))
        st.layer[done] = st.target[done]
        st.sw_state[done] = IDLE
        st.target[done] = -1
        st.window[done] = self.cfg.backoff_window_initial
        st.req_step[done] = -1
        st.sw_k[done] = 0
        # The plan ends in level flight at the layer's speed, so the acceleration the CPF's
        # comfort filter starts from is 0, not the plan's last one (its vertical braking,
        # ~a_max): carried over, the rate limit let that braking act on for seconds and the
        # landed aircraft flew 20-70 m back out of its layer (docs/simulator.md "Profile").
        st.accel_prev[done] = 0.0
        return events
