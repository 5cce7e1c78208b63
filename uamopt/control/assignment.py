r"""The ``assignment`` switching policy: which aircraft switch, and to which layer, as a
small MILP per decision step (scipy's ``milp``, HiGHS).

A decision step is a step with at least one 3-D conflict involving an aircraft flying in
a layer (a *candidate*: active, not on a switch manoeuvre). Each candidate ``i`` gets
binaries ``z_i`` (stay) and ``s_o`` (option ``o``: switch to an adjacent layer now),
exactly one of them 1. Predictions (:func:`predict`), all from the current state over
the horizon ``H`` sampled every ``sample_s``:

* every aircraft not deciding flies on: at constant velocity in its layer, along its own
  plan if it is switching; a candidate that stays flies at constant velocity; an option
  is a *ghost* flying the closed-form switch plan from now (``||a|| <= a_max`` at every
  step by construction, :func:`uamopt.physics.kinematics.layer_switch_plan`), then its
  new layer's speed;
* the predicted conflict time of a pair is ``sample_s`` times the number of samples in
  which the 3-D rule (:func:`uamopt.physics.safety.conflict_pairs`, the simulator's) holds
  for the predicted positions: ``tau_ij`` between two aircraft that stay, ``c_o`` summed
  over everyone for a ghost (its manoeuvre against both layers' traffic), ``c_i`` summed
  over the non-candidates for a candidate that stays;
* an option is admissible only if its landing gap, predicted by
  :meth:`uamopt.control.layer_switch.LayerSwitcher.arrival_blockers` (the target layer's
  members within the CPF's reach, not at constant speed), is ``>= d_safe`` on both
  sides, or blocked only by candidates, which must then leave (``s_o + z_c <= 1``; the
  pair is then not predicted from the blocker staying), and if its ghost's predicted
  closest approach (between samples, :func:`predict`) to every other aircraft ``j`` is
  not below ``min(|s_i - s_j| now, vertical_min_m)`` nor its smallest one below
  ``min(that of staying, vertical_min_m)``: a manoeuvre is never predicted to bring the
  switcher closer to anyone than it is now, or than staying would, unless they stay at
  least the protection zone's half-height apart (docs/assumptions.md A24);
* **leader departure**: a landing slot that is free with the target layer's members
  flying behind (and ahead of) their current neighbours but not if a neighbour that is
  itself a candidate leaves (a follower whose leader switches away is pulled up to the
  next aircraft ahead, :meth:`~uamopt.control.layer_switch.LayerSwitcher.departure_blockers`)
  is taken only if that neighbour stays: ``s_o <= z_c`` (``s_o - z_c + z_j <= 1`` when
  the member ``j`` is a candidate too, which would not block once gone);
* every option's ghost is also predicted against every other option's ghost and every
  running switch: an option predicted in 3-D conflict with a running switch is not
  offered, two options whose ghosts are predicted in conflict with each other exclude each
  other (``s_a + s_b <= 1``), as do two landings in one layer closer than ``d_safe``. (Two
  aircraft starting the same manoeuvre side by side fly parallel plans and may go
  together; an earlier rule excluded every pair of manoeuvres of one corridor within
  ``d_safe`` along x, which serialised platoons into 9 s steps.)

Objective: predicted conflict time plus ``switch_cost_s`` per manoeuvre,

    min  sum_i c_i z_i + sum_o (c_o + switch_cost_s) s_o + sum_{p in C x C} tau_p y_p
    s.t. z_i + sum_{o of i} s_o = 1,   y_p >= z_i + z_j - 1,   s_a + s_b <= 1 (exclusive),
         s_o + z_c <= 1 (blocker c must leave),   s_o <= z_c (neighbour c must stay),
         binaries

(``y_p`` = both candidates of pair ``p`` stay). A pair is counted once when at most one of
its aircraft switches; with both switching each ghost's cost counts it (an overestimate
that only makes the MILP more cautious).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy import sparse
from scipy.optimize import Bounds, LinearConstraint, milp
from scipy.sparse.csgraph import connected_components

__all__ = ["SAMPLE_S", "Decision", "predict", "solve_assignment"]

FloatA = NDArray[np.float64]
IntA = NDArray[np.int64]

#: Sampling of the predictions [s]: conflict times are counted in samples of this length.
SAMPLE_S = 0.5


@dataclass
class Decision:
    """Outcome of one assignment MILP."""

    candidates: IntA  # aircraft indices
    target: IntA  # chosen layer per candidate (-1 stay)
    status: int  # scipy milp status (0 optimal)
    message: str
    solve_time_s: float
    predicted_conflict_s: float  # objective's conflict-time part at the optimum [pair-s]
    predicted_stay_s: float  # the same if nobody switches (the do-nothing baseline)
    n_vars: int
    n_constraints: int
    extras: dict[str, Any] = field(default_factory=dict)

    @property
    def ok(self) -> bool:
        return self.status == 0


def predict(pos: FloatA, vel: FloatA, active, plan_k: IntA, plan_n: IntA, plan_ax: FloatA,
            plan_ay: FloatA, d_h: FloatA, *, dt: float, horizon_s: float, sample_s: float,
            c_vert: float, vertical_min_m: float):
    """Predicted 3-D conflicts of ``M`` points over ``[0, horizon_s]``.

    Each point flies its discrete switch plan (elapsed ``plan_k`` of ``plan_n`` steps,
    ``plan_ax``, signed ``plan_ay``; ``plan_n = 0``: no plan) exactly (zero-order hold, the
    simulator's integration), then on at constant velocity. Returns ``(a, b, count,
    dmin)``: the point pairs ever predicted in conflict, the number of samples in conflict
    and their closest approach [m] around those samples. All samples go into one detector
    call (x shifted per sample), so the cost is one sort.

    ``dmin`` is not the distance at the samples, which would miss a pass between two of
    them (0.5 s apart, aircraft closing at up to ~30 m/s): around every conflict sample the
    pair's relative motion is held at that sample's velocities over half a sample each way
    (only forwards from the first sample, only backwards at the last) and its closest
    approach taken. Neglecting the accelerations (``<= a_max`` each) errs by at most
    ``a_max (sample_s / 2)^2`` (0.3 m). A pass below ~25 m is never missed: at the nearest
    sample the pair is then within 30 m vertically and well inside ``d_h``, so in conflict."""
    from uamopt.physics.kinematics import SwitchPlan, schedule_accel
    from uamopt.physics.safety import conflict_pairs

    m = pos.shape[0]
    every = max(1, int(round(sample_s / dt)))
    n_steps = int(np.ceil(horizon_s / dt))
    plan = SwitchPlan(n_steps=plan_n, a_x=plan_ax, a_y=plan_ay, dt=dt)
    p, v = pos.astype(float).copy(), vel.astype(float).copy()
    snaps_p, snaps_v = [p.copy()], [v.copy()]
    for k in range(n_steps):
        ax, ay, _ = schedule_accel(plan, plan_k + k)
        a = np.stack([ax, ay], axis=1)
        p += v * dt + 0.5 * a * dt * dt
        v += a * dt
        if (k + 1) % every == 0:
            snaps_p.append(p.copy())
            snaps_v.append(v.copy())
    S = len(snaps_p)
    P = np.concatenate(snaps_p)
    V = np.concatenate(snaps_v)
    span = float(np.ptp(P[:, 0])) + 4.0 * float(np.max(d_h)) + 1.0
    P[:, 0] += np.repeat(np.arange(S) * span, m)
    f, lead = conflict_pairs(P, V, np.tile(d_h, S), c_vert=c_vert,
                             vertical_min_m=vertical_min_m, active=np.tile(active, S))
    if f.size == 0:
        e = np.zeros(0, dtype=np.int64)
        return e, e.copy(), e.copy(), np.zeros(0)
    dp, dv = P[lead] - P[f], V[lead] - V[f]
    k = f // m  # sample of the pair
    half = 0.5 * every * dt
    vv = np.einsum("ij,ij->i", dv, dv)
    tau = np.where(vv > 0.0, -np.einsum("ij,ij->i", dp, dv) / np.where(vv > 0.0, vv, 1.0), 0.0)
    tau = np.clip(tau, np.where(k == 0, 0.0, -half), np.where(k == S - 1, 0.0, half))
    dist = np.hypot(dp[:, 0] + dv[:, 0] * tau, dp[:, 1] + dv[:, 1] * tau)
    a, b = f % m, lead % m
    lo, hi = np.minimum(a, b), np.maximum(a, b)
    code = lo * m + hi
    uniq, inv, count = np.unique(code, return_inverse=True, return_counts=True)
    dmin = np.full(uniq.size, np.inf)
    np.minimum.at(dmin, inv, dist)
    return uniq // m, uniq % m, count, dmin


def solve_assignment(*, n_cand: int, opt_c: IntA, opt_l: IntA, opt_land: FloatA,
                     opt_cost: FloatA, stay_cost: FloatA, pairs_cc: list[tuple[int, int, float]],
                     exclusive: IntA, land_sep_m: FloatA, switch_cost_s: float,
                     time_limit_s: float, requires: IntA | None = None,
                     cand: IntA | None = None, decompose: bool = True,
                     stay_if: IntA | None = None) -> Decision:
    """Build and solve the MILP (module docstring).

    Parameters
    ----------
    n_cand : number of candidates ``C``; options ``o`` belong to candidate ``opt_c[o]``,
        go to layer ``opt_l[o]`` and land at ``opt_land`` [m]; ``opt_cost`` their
        predicted conflict time [s].
    stay_cost : ``[C]`` predicted conflict time of staying against non-candidates [s].
    pairs_cc : ``(c_i, c_j, tau)`` predicted conflicts between two candidates that stay.
    exclusive : ``[K, 2]`` option pairs that exclude each other (their manoeuvres are
        predicted in conflict); pairs of one candidate are excluded anyway.
    land_sep_m : ``d_safe`` at the option's target layer speed [m]: two landings in one
        layer closer than the larger of theirs exclude each other.
    requires : ``[R, 2]`` (option, candidate): the option's landing slot is free only if
        that candidate leaves its layer, ``s_o + z_c <= 1``.
    stay_if : ``[S, 3]`` (option, candidate ``c``, candidate ``j`` or -1): the option's
        landing slot is free only if ``c`` stays in its layer (the leader-departure rule:
        ``c`` is a neighbour of member ``j`` of the target layer), ``s_o <= z_c``; with
        ``j >= 0`` (the member is a candidate too) only while ``j`` stays,
        ``s_o - z_c + z_j <= 1``.
    cand : aircraft index per candidate (reported back in the Decision).
    decompose : decide candidates linked to nobody without the solver (default); False:
        one MILP over everything (the benchmark's reference).
    """
    t0 = time.perf_counter()
    C, n_o, P = int(n_cand), int(np.size(opt_c)), len(pairs_cc)
    opt_c = np.asarray(opt_c, dtype=np.int64).reshape(-1)
    opt_l = np.asarray(opt_l, dtype=np.int64).reshape(-1)
    opt_land = np.asarray(opt_land, dtype=float).reshape(-1)
    land_sep_m = np.asarray(land_sep_m, dtype=float).reshape(-1)
    cc = np.array(pairs_cc, dtype=float).reshape(-1, 3)
    ci, cj, tau_cc = cc[:, 0].astype(np.int64), cc[:, 1].astype(np.int64), cc[:, 2]
    # variables: z[0:C], s[C:C+n_o], y[C+n_o:C+n_o+P]
    nv = C + n_o + P
    cost = np.concatenate([np.asarray(stay_cost, dtype=float), np.asarray(opt_cost, dtype=float),
                           tau_cc])
    stay_total = float(np.sum(stay_cost) + tau_cc.sum())
    conflict_cost = cost.copy()
    cost[C:C + n_o] += switch_cost_s
    rows = [np.arange(C), opt_c]  # one choice per candidate: z_c + sum s_c. = 1
    cols = [np.arange(C), C + np.arange(n_o)]
    vals = [np.ones(C), np.ones(n_o)]
    lb = [np.ones(C)]
    ub = [np.ones(C)]
    r = C
    rp = r + np.arange(P)  # y_p - z_i - z_j >= -1
    rows += [rp, rp, rp]
    cols += [C + n_o + np.arange(P), ci, cj]
    vals += [np.ones(P), -np.ones(P), -np.ones(P)]
    lb.append(np.full(P, -1.0))
    ub.append(np.full(P, np.inf))
    r += P
    ex = np.asarray(exclusive, dtype=np.int64).reshape(-1, 2)
    if n_o > 1:  # landings in one layer closer than d_safe: sorted per layer, windows
        order = np.lexsort((opt_land, opt_l))
        sep = float(land_sep_m.max())
        for k in range(1, n_o):  # neighbours in the sorted order until out of reach
            a, b = order[:-k], order[k:]
            near = (opt_l[a] == opt_l[b]) & (opt_land[b] - opt_land[a] < sep)
            if not np.any(near):
                break
            a, b = a[near], b[near]
            close = opt_land[b] - opt_land[a] < np.maximum(land_sep_m[a], land_sep_m[b])
            ex = np.concatenate([ex, np.stack([a[close], b[close]], axis=1)])
    if ex.size:  # s_a + s_b <= 1, once per pair, not within one candidate
        ex = np.unique(np.sort(ex, axis=1), axis=0)
        ex = ex[opt_c[ex[:, 0]] != opt_c[ex[:, 1]]]
        rb = r + np.arange(ex.shape[0])
        rows += [rb, rb]
        cols += [C + ex[:, 0], C + ex[:, 1]]
        vals += [np.ones(rb.size), np.ones(rb.size)]
        lb.append(np.full(rb.size, -np.inf))
        ub.append(np.ones(rb.size))
        r += rb.size
    rq = np.zeros((0, 2), dtype=np.int64) if requires is None else \
        np.asarray(requires, dtype=np.int64).reshape(-1, 2)
    if rq.size:  # s_o + z_c <= 1: the blocking candidate must switch too
        rr = r + np.arange(rq.shape[0])
        rows += [rr, rr]
        cols += [C + rq[:, 0], rq[:, 1]]
        vals += [np.ones(rr.size), np.ones(rr.size)]
        lb.append(np.full(rr.size, -np.inf))
        ub.append(np.ones(rr.size))
        r += rr.size
    sq = np.zeros((0, 3), dtype=np.int64) if stay_if is None else \
        np.asarray(stay_if, dtype=np.int64).reshape(-1, 3)
    if sq.size:  # s_o - z_c (+ z_j) <= 0 (1): the member's neighbour c must stay
        rs = r + np.arange(sq.shape[0])
        withj = sq[:, 2] >= 0
        rows += [rs, rs, rs[withj]]
        cols += [C + sq[:, 0], sq[:, 1], sq[withj, 2]]
        vals += [np.ones(rs.size), -np.ones(rs.size), np.ones(int(withj.sum()))]
        lb.append(np.full(rs.size, -np.inf))
        ub.append(withj.astype(float))
        r += rs.size
    A = sparse.csr_array((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
                         shape=(r, nv))
    lo_r, up_r = np.concatenate(lb), np.concatenate(ub)
    # Independent parts: candidates linked by no constraint and no pair term decide alone.
    # A candidate alone takes its cheapest choice (exact, no solver call); the rest go to
    # HiGHS as one smaller MILP. Same optimum as one MILP over everything.
    var_c = np.concatenate([np.arange(C), opt_c, ci])
    sj = sq[sq[:, 2] >= 0]
    link_a = np.concatenate([ci, opt_c[ex[:, 0]], opt_c[rq[:, 0]], opt_c[sq[:, 0]], sj[:, 1]])
    link_b = np.concatenate([cj, opt_c[ex[:, 1]], rq[:, 1], sq[:, 1], sj[:, 2]])
    graph = sparse.coo_array((np.ones(link_a.size), (link_a, link_b)), shape=(C, C))
    n_comp, comp = connected_components(graph, directed=False)
    alone = np.bincount(comp, minlength=n_comp)[comp] == 1  # per candidate
    alone &= bool(decompose)
    x = np.zeros(nv)
    for c in np.flatnonzero(alone):  # z_c or one of its options: the cheapest (stay on ties)
        mine = np.concatenate([[c], C + np.flatnonzero(opt_c == c)])
        x[mine[np.argmin(cost[mine])]] = 1.0
    joint = ~alone[var_c]
    t1 = time.perf_counter()
    status, message = 0, "every candidate decided alone"
    if np.any(joint):
        cols_j = np.flatnonzero(joint)
        sub = A[:, cols_j]
        rows_j = np.flatnonzero(np.diff(sub.tocsr().indptr) > 0)
        res = milp(cost[cols_j], integrality=np.ones(cols_j.size),
                   bounds=Bounds(np.zeros(cols_j.size), np.ones(cols_j.size)),
                   constraints=[LinearConstraint(sub[rows_j], lo_r[rows_j], up_r[rows_j])],
                   options={"time_limit": float(time_limit_s), "disp": False})
        status, message = int(res.status), str(res.message)
        if res.status == 0 and res.x is not None:
            x[cols_j] = np.round(res.x)
    elapsed = time.perf_counter() - t0
    target = np.full(C, -1, dtype=np.int64)
    pred = float("nan")
    if status == 0:
        on = np.flatnonzero(x[C:C + n_o] > 0.5)
        target[opt_c[on]] = opt_l[on]
        pred = float(conflict_cost @ x)
    return Decision(candidates=np.arange(C) if cand is None else np.asarray(cand),
                    target=target, status=status, message=message,
                    solve_time_s=elapsed, predicted_conflict_s=pred,
                    predicted_stay_s=stay_total, n_vars=nv, n_constraints=r,
                    extras=dict(build_s=t1 - t0, milp_s=elapsed - (t1 - t0),
                                n_joint=int(np.count_nonzero(~alone))))
