r"""The ``assignment`` switching policy: which aircraft switch, and to which layer, as a
small MILP per decision step (scipy's ``milp``, HiGHS).

Size: over 500 lines on purpose: the prediction and the MILP share one indexing of
candidates, options and pairs, and the MILP solved by parts keeps its reference (one
HiGHS call over the same model) beside it; splitting the prediction into a module of its
own is the next step if it grows.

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

Solved by parts (:func:`solve_assignment`; exact, the same optimum as one HiGHS call):
forced stays propagated along the ``requires`` constraints, then each connected
component alone, by enumeration when small; ties go to the fewest manoeuvres.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy import sparse
from scipy.optimize import Bounds, LinearConstraint, milp

__all__ = ["ENUMERATE_MAX", "SAMPLE_S", "Decision", "component_labels", "possible_options",
           "predict", "solve_assignment"]

FloatA = NDArray[np.float64]
IntA = NDArray[np.int64]
BoolA = NDArray[np.bool_]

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


#: Steps x points whose accelerations :func:`_samples` holds at once: ~30 steps at 270
#: points, arrays that stay in cache (the fastest of 512 ... 32768 measured; all 100 steps
#: at once, ~0.4 MB per array, was three times slower).
_SAMPLES_CHUNK = 8192


def _samples(pos: FloatA, vel: FloatA, plan_k: IntA, plan_n: IntA, plan_ax: FloatA,
             plan_ay: FloatA, dt: float, n_steps: int, every: int) -> tuple[FloatA, FloatA]:
    """Positions and velocities ``[S, M, 2]`` at every ``every``-th of ``n_steps`` steps
    (and now) of points flying their switch plans (zero-order hold): stepped ``p += v dt +
    a dt^2 / 2; v += a dt`` one step at a time (the simulator's integration, bit for bit),
    keeping only the samples; the accelerations of a few steps at a time
    (:data:`_SAMPLES_CHUNK`). (Two ``cumsum`` over all steps, the same additions in the
    same order, were three times slower: arrays of every step, out of cache.)"""
    from uamopt.physics.kinematics import SwitchPlan, schedule_accel

    m = pos.shape[0]
    on = np.flatnonzero(plan_k < plan_n)  # a plan still running
    plan = SwitchPlan(n_steps=plan_n[on], a_x=plan_ax[on], a_y=plan_ay[on], dt=dt)
    P = np.empty((n_steps // every + 1, m, 2))
    V = np.empty_like(P)
    P[0], V[0] = pos, vel
    p, v = np.array(pos, dtype=float), np.array(vel, dtype=float)
    step = np.empty((m, 2))
    chunk = max(1, _SAMPLES_CHUNK // max(m, 1))
    for k0 in range(0, n_steps, chunk):
        ks = np.arange(k0, min(n_steps, k0 + chunk))
        a = np.zeros((ks.size, m, 2))  # held over each step; 0 without a plan
        if on.size:
            ax, ay, _ = schedule_accel(plan, plan_k[on][None, :] + ks[:, None])
            a[:, on, 0], a[:, on, 1] = ax, ay
        dv = a * dt
        dp = 0.5 * a * dt * dt
        for c, k in enumerate(ks.tolist()):
            np.multiply(v, dt, out=step)
            step += dp[c]
            p += step
            v += dv[c]
            if (k + 1) % every == 0:
                P[(k + 1) // every], V[(k + 1) // every] = p, v
    return P, V


def predict(pos: FloatA, vel: FloatA, active, plan_k: IntA, plan_n: IntA, plan_ax: FloatA,
            plan_ay: FloatA, d_h: FloatA, *, dt: float, horizon_s: float, sample_s: float,
            c_vert: float, vertical_min_m: float):
    """Predicted 3-D conflicts of ``M`` points over ``[0, horizon_s]``.

    Each point flies its discrete switch plan (elapsed ``plan_k`` of ``plan_n`` steps,
    ``plan_ax``, signed ``plan_ay``; ``plan_n = 0``: no plan) exactly (zero-order hold, the
    simulator's integration, :func:`_samples`), then on at constant velocity. Returns
    ``(a, b, count, dmin)``: the point pairs ``a < b`` ever predicted in conflict (sorted),
    the number of samples in conflict and their closest approach [m] around those samples.

    The rule at each sample is :func:`uamopt.physics.safety.conflict_pairs`'s, evaluated on
    the same numbers (x shifted by the sample's index times a span, as if all samples were
    one airspace), but only for the pairs that can meet: in a frame moving at the mean
    speed every point sweeps an interval of x over the horizon, and a pair can be within
    the largest ``d_h`` at some sample only if its two intervals are (one sort and a
    ``searchsorted`` window), and within the vertical band only if their height ranges
    are. Each such pair is tested at every sample at once.

    ``dmin`` is not the distance at the samples, which would miss a pass between two of
    them (0.5 s apart, aircraft closing at up to ~30 m/s): around every conflict sample the
    pair's relative motion is held at that sample's velocities over half a sample each way
    (only forwards from the first sample, only backwards at the last) and its closest
    approach taken. Neglecting the accelerations (``<= a_max`` each) errs by at most
    ``a_max (sample_s / 2)^2`` (0.3 m). A pass below ~25 m is never missed: at the nearest
    sample the pair is then within 30 m vertically and well inside ``d_h``, so in conflict."""
    from uamopt.physics.safety import separation_requirements

    pos, vel = np.asarray(pos, dtype=float), np.asarray(vel, dtype=float)
    d_h = np.asarray(d_h, dtype=float)
    act = np.asarray(active, dtype=bool)
    m = pos.shape[0]
    every = max(1, int(round(sample_s / dt)))
    n_steps = int(np.ceil(horizon_s / dt))
    P, V = _samples(pos, vel, np.asarray(plan_k, dtype=np.int64), np.asarray(plan_n),
                    np.asarray(plan_ax, dtype=float), np.asarray(plan_ay, dtype=float), dt,
                    n_steps, every)
    S = P.shape[0]
    e = np.zeros(0, dtype=np.int64)
    empty = (e, e.copy(), e.copy(), np.zeros(0))
    on = np.flatnonzero(act)
    if on.size < 2:
        return empty
    # per point, its samples in a row: [M, S] (pairs gather rows)
    x, h = np.ascontiguousarray(P[:, :, 0].T), np.ascontiguousarray(P[:, :, 1].T)
    vx, vy = np.ascontiguousarray(V[:, :, 0].T), np.ascontiguousarray(V[:, :, 1].T)
    span = float(np.ptp(x)) + 4.0 * float(np.max(d_h)) + 1.0
    xs = x + (np.arange(S) * span)[None, :]  # the samples side by side, as one airspace
    # pairs that can meet: x intervals in a moving frame within the largest d_h
    t = np.arange(S) * (every * dt)
    v_ref = float(np.mean(x[on, -1] - x[on, 0])) / max(float(t[-1]), dt)
    xr = x[on] - v_ref * t[None, :]
    lo, hi = xr.min(axis=1), xr.max(axis=1)
    reach = float(np.max(d_h[on])) + 1e-3  # + round-off of the shifted and moving frames
    order = np.argsort(lo, kind="stable")
    los = lo[order]
    end = np.searchsorted(los, hi[order] + reach, side="right")
    cnt = end - np.arange(on.size) - 1
    r = np.repeat(np.arange(on.size), cnt)
    q = np.arange(int(cnt.sum())) - np.repeat(np.cumsum(cnt) - cnt, cnt) + np.repeat(np.arange(on.size) + 1, cnt)
    i, j = on[order[r]], on[order[q]]
    # ... and whose height ranges come within the band of the largest vertical requirement
    band = max(float(vertical_min_m), float(c_vert) * float(np.max(np.hypot(vx[on], vy[on]))))
    band = band * (1.0 + 1e-9) + 1e-6
    h_lo, h_hi = h.min(axis=1), h.max(axis=1)
    near = (h_lo[j] - h_hi[i] < band) & (h_lo[i] - h_hi[j] < band)
    i, j = np.minimum(i[near], j[near]), np.maximum(i[near], j[near])
    code = np.sort(i * m + j)
    i, j = code // m, code % m
    if i.size == 0:
        return empty
    # every candidate pair at every sample, [K, S]: the conflict rule (follower f, leader l)
    dx = xs[j] - xs[i]
    fwd = dx >= 0.0  # j leads (on a tie the larger index leads, as conflict_pairs)
    gap = np.where(fwd, dx, -dx)  # x_l - x_f
    dz = h[j] - h[i]
    adz = np.abs(dz)  # |h_l - h_f|
    # |h_l - h_f| < max(vertical_min_m, d_V): sure below the floor, impossible above the
    # band; the closure cosine only for the pairs in between
    close = (gap < np.where(fwd, d_h[i][:, None], d_h[j][:, None])) & (adz < band)
    flat = np.flatnonzero(close)
    kp, ks = flat // S, flat % S
    fw = fwd.ravel()[flat]
    fp = np.where(fw, i[kp], j[kp])  # the follower (a point)
    f = fp * S + ks  # flat indices into the [M, S] samples
    lead = np.where(fw, j[kp], i[kp]) * S + ks
    adz = adz.ravel()[flat]
    hit = adz < float(vertical_min_m)
    maybe = np.flatnonzero(~hit)
    xs_, h_, vx_, vy_ = xs.ravel(), h.ravel(), vx.ravel(), vy.ravel()
    if maybe.size:
        fm, lm = f[maybe], lead[maybe]
        pf = np.stack([xs_[fm], h_[fm]], axis=1)
        pl = np.stack([xs_[lm], h_[lm]], axis=1)
        vf = np.stack([vx_[fm], vy_[fm]], axis=1)
        vl = np.stack([vx_[lm], vy_[lm]], axis=1)
        _, d_v = separation_requirements(pf, vf, pl, vl, d_h[fp[maybe]], c_vert, vertical_min_m)
        hit[maybe] = adz[maybe] < d_v
    if not np.any(hit):
        return empty
    flat, ks, kp, f, lead, fw = flat[hit], ks[hit], kp[hit], f[hit], lead[hit], fw[hit]
    dzf = dz.ravel()[flat]
    dzf = np.where(fw, dzf, -dzf)  # h_l - h_f
    dp = np.stack([gap.ravel()[flat], dzf], axis=1)
    dv = np.stack([vx_[lead] - vx_[f], vy_[lead] - vy_[f]], axis=1)
    half = 0.5 * every * dt
    vv = np.einsum("ij,ij->i", dv, dv)
    tau = np.where(vv > 0.0, -np.einsum("ij,ij->i", dp, dv) / np.where(vv > 0.0, vv, 1.0), 0.0)
    tau = np.clip(tau, np.where(ks == 0, 0.0, -half), np.where(ks == S - 1, 0.0, half))
    dist = np.hypot(dp[:, 0] + dv[:, 0] * tau, dp[:, 1] + dv[:, 1] * tau)
    count = np.bincount(kp, minlength=i.size)
    dmin = np.full(i.size, np.inf)
    np.minimum.at(dmin, kp, dist)
    got = count > 0
    return i[got], j[got], count[got].astype(np.int64), dmin[got]


#: Largest component (number of joint choices) decided by enumeration instead of HiGHS.
ENUMERATE_MAX = 4096


def _possible_options(n_cand: int, opt_c: IntA, requires: IntA) -> BoolA:
    """Options that some feasible choice can take (``[n_o]`` bool): a candidate without
    an option stays (``z_c = 1``), so an option that requires it to leave (``requires``
    row ``(o, c)``, ``s_o + z_c <= 1``) is impossible, which may leave its own candidate
    without an option: repeated until nothing changes. Dropping the others changes no
    optimum; they need no prediction either (:meth:`~uamopt.control.layer_switch.LayerSwitcher.decide`)."""
    opt_c = np.asarray(opt_c, dtype=np.int64).reshape(-1)
    rq = np.asarray(requires, dtype=np.int64).reshape(-1, 2)
    alive = np.ones(opt_c.size, dtype=bool)
    while True:
        free = np.bincount(opt_c[alive], minlength=int(n_cand)) > 0
        dead = alive[rq[:, 0]] & ~free[rq[:, 1]]
        if not np.any(dead):
            return alive
        alive[rq[dead, 0]] = False


#: The options a decision predicts (:meth:`~uamopt.control.layer_switch.LayerSwitcher.decide`);
#: a name of its own so that a test can switch the pruning off and see the same decision.
possible_options = _possible_options


def _model(cost_z: FloatA, opt_c: IntA, cost_s: FloatA, ci: IntA, cj: IntA, tau: FloatA,
           ex: IntA, rq: IntA, sq: IntA):
    """The MILP of the module docstring over ``C`` candidates: ``(cost, A, lb, ub)``;
    variables ``z[0:C], s[C:C+n_o], y[C+n_o:]`` (one ``y`` per pair ``(ci, cj, tau)``),
    ``ex`` option pairs ``s_a + s_b <= 1``, ``rq`` (option, candidate) ``s_o + z_c <= 1``,
    ``sq`` (option, c, j or -1) ``s_o - z_c (+ z_j) <= 0 (1)``."""
    C, n_o, P = cost_z.size, opt_c.size, ci.size
    nv = C + n_o + P
    cost = np.concatenate([cost_z, cost_s, tau])
    rows = [np.arange(C), opt_c]  # one choice per candidate: z_c + sum s_c. = 1
    cols = [np.arange(C), C + np.arange(n_o)]
    vals = [np.ones(C), np.ones(n_o)]
    lb, ub = [np.ones(C)], [np.ones(C)]
    r = C
    rp = r + np.arange(P)  # y_p - z_i - z_j >= -1
    rows += [rp, rp, rp]
    cols += [C + n_o + np.arange(P), ci, cj]
    vals += [np.ones(P), -np.ones(P), -np.ones(P)]
    lb.append(np.full(P, -1.0))
    ub.append(np.full(P, np.inf))
    r += P
    for first, second in ((C + ex[:, 0], C + ex[:, 1]), (C + rq[:, 0], rq[:, 1])):
        rb = r + np.arange(first.size)  # s_a + s_b <= 1, s_o + z_c <= 1
        rows += [rb, rb]
        cols += [first, second]
        vals += [np.ones(rb.size), np.ones(rb.size)]
        lb.append(np.full(rb.size, -np.inf))
        ub.append(np.ones(rb.size))
        r += rb.size
    rs = r + np.arange(sq.shape[0])  # s_o - z_c (+ z_j) <= 0 (1): the neighbour c must stay
    withj = sq[:, 2] >= 0
    rows += [rs, rs, rs[withj]]
    cols += [C + sq[:, 0], sq[:, 1], sq[withj, 2]]
    vals += [np.ones(rs.size), -np.ones(rs.size), np.ones(int(withj.sum()))]
    lb.append(np.full(rs.size, -np.inf))
    ub.append(withj.astype(float))
    r += rs.size
    A = sparse.csr_array((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
                         shape=(r, nv))
    return cost, A, np.concatenate(lb), np.concatenate(ub)


def _highs(cost: FloatA, A, lo: FloatA, up: FloatA, time_limit_s: float):
    """One HiGHS call: ``(status, message, x or None)``."""
    res = milp(cost, integrality=np.ones(cost.size), bounds=Bounds(0.0, 1.0),
               constraints=[LinearConstraint(A, lo, up)],
               options={"time_limit": max(float(time_limit_s), 1e-9), "disp": False})
    x = None if res.status != 0 or res.x is None else np.round(res.x)
    return int(res.status), str(res.message), x


def _enumerate(cost_z: FloatA, opt_c: IntA, cost_s: FloatA, ci: IntA, cj: IntA, tau: FloatA,
               ex: IntA, rq: IntA, sq: IntA) -> tuple[BoolA, BoolA] | None:
    """Every joint choice of a small component at once (vectorised): ``(stay [C], on
    [n_o])`` of the cheapest feasible one; ties (within 1e-9 relative) go to the fewest
    manoeuvres, then to the first in the enumeration (candidate 0's digit slowest, stay
    before its options, options in order), so a lone candidate stays on a tie and
    otherwise takes its first cheapest option. ``None`` when nothing is feasible."""
    C = cost_z.size
    n_ch = 1 + np.bincount(opt_c, minlength=C)  # stay + options per candidate
    rank = np.zeros(opt_c.size, dtype=np.int64)  # 1-based digit of each option
    for c in range(C):
        mine = np.flatnonzero(opt_c == c)
        rank[mine] = 1 + np.arange(mine.size)
    stride = np.concatenate([np.cumprod(n_ch[::-1])[::-1][1:], [1]])  # candidate 0 slowest
    digit = (np.arange(int(np.prod(n_ch)))[:, None] // stride[None, :]) % n_ch[None, :]
    stay = digit == 0
    on = digit[:, opt_c] == rank[None, :]
    total = stay @ cost_z + on @ cost_s + (stay[:, ci] & stay[:, cj]) @ tau
    bad = np.any(on[:, ex[:, 0]] & on[:, ex[:, 1]], axis=1) | np.any(on[:, rq[:, 0]] & stay[:, rq[:, 1]], axis=1)
    j_stays = np.where(sq[:, 2] >= 0, stay[:, np.maximum(sq[:, 2], 0)], True)
    bad |= np.any(on[:, sq[:, 0]] & ~stay[:, sq[:, 1]] & j_stays, axis=1)
    total = np.where(bad, np.inf, total)
    best = float(total.min())
    if not np.isfinite(best):
        return None
    tie = total <= best + 1e-9 * max(1.0, abs(best))
    n_sw = np.where(tie, np.count_nonzero(on, axis=1), np.iinfo(np.int64).max)
    k = int(np.argmin(n_sw))  # first of the fewest manoeuvres among the optima
    return stay[k], on[k]


def solve_assignment(*, n_cand: int, opt_c: IntA, opt_l: IntA, opt_land: FloatA,
                     opt_cost: FloatA, stay_cost: FloatA, pairs_cc: list[tuple[int, int, float]],
                     exclusive: IntA, land_sep_m: FloatA, switch_cost_s: float,
                     time_limit_s: float, requires: IntA | None = None,
                     cand: IntA | None = None, decompose: bool = True,
                     stay_if: IntA | None = None, deferred: BoolA | None = None) -> Decision:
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
    deferred : ``[n_o]`` options that start later (timing options of
        :meth:`~uamopt.control.layer_switch.LayerSwitcher.decide`): modelled like the
        others, but a candidate that chooses one stays now (target -1; counted in
        ``extras["n_deferred"]``).
    time_limit_s : HiGHS's time limit, per call (a component too large to enumerate, or
        the one call with ``decompose=False``); without an optimum within it, status 1
        (the policy falls back to Alg. 3). Enumeration is bounded and not timed.
    decompose : solve by parts (default, exact, below); False: one HiGHS call over
        everything (the benchmark's and the tests' reference).

    Solving by parts (same optimum as one MILP; the tests check it against enumeration
    and against one HiGHS call):

    1. *Forced stays*: a candidate without an option stays (``z_c = 1``), so every option
       that requires it to leave is impossible (``s_o + z_c <= 1``); dropping those may
       leave more candidates without an option: repeated until nothing changes. In dense
       traffic this removes most options (at 50 per layer nearly all).
    2. A pair term with a candidate that stays for sure becomes part of the other's stay
       cost (both fixed: a constant).
    3. The remaining candidates split into connected components of the graph of pair
       terms, exclusions and requirements (``requires``, ``stay_if``; a ``stay_if`` row
       whose ``c`` stays for sure holds already): the objective and the constraints separate,
       so each component is solved alone; one with at most :data:`ENUMERATE_MAX` joint
       choices by enumeration (:func:`_enumerate`, which also fixes how ties go), a
       larger one by HiGHS.
    """
    t0 = time.perf_counter()
    C, n_o, P = int(n_cand), int(np.size(opt_c)), len(pairs_cc)
    opt_c = np.asarray(opt_c, dtype=np.int64).reshape(-1)
    opt_l = np.asarray(opt_l, dtype=np.int64).reshape(-1)
    opt_land = np.asarray(opt_land, dtype=float).reshape(-1)
    land_sep_m = np.asarray(land_sep_m, dtype=float).reshape(-1)
    cc = np.array(pairs_cc, dtype=float).reshape(-1, 3)
    ci, cj, tau_cc = cc[:, 0].astype(np.int64), cc[:, 1].astype(np.int64), cc[:, 2]
    stay_cost = np.asarray(stay_cost, dtype=float).reshape(-1)
    opt_cost = np.asarray(opt_cost, dtype=float).reshape(-1)
    # variables: z[0:C], s[C:C+n_o], y[C+n_o:C+n_o+P]
    nv = C + n_o + P
    conflict_cost = np.concatenate([stay_cost, opt_cost, tau_cc])
    stay_total = float(np.sum(stay_cost) + tau_cc.sum())
    cost_s = opt_cost + switch_cost_s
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
    rq = np.zeros((0, 2), dtype=np.int64) if requires is None else \
        np.asarray(requires, dtype=np.int64).reshape(-1, 2)
    sq = np.zeros((0, 3), dtype=np.int64) if stay_if is None else \
        np.asarray(stay_if, dtype=np.int64).reshape(-1, 3)
    if deferred is not None and np.any(deferred):
        # a candidate on a deferred option stays now: an option that needs it to leave
        # (requires), or that is free only while a member j leaves (stay_if with j),
        # excludes its deferred options (for stay_if's c, s_o <= z_c excludes them already)
        ex = np.concatenate([ex, _with_deferred(rq[:, 0], rq[:, 1], opt_c, deferred),
                             _with_deferred(sq[sq[:, 2] >= 0, 0], sq[sq[:, 2] >= 0, 2], opt_c,
                                            deferred)])
    if ex.size:  # s_a + s_b <= 1, once per pair, not within one candidate
        ex = np.unique(np.sort(ex, axis=1), axis=0)
        ex = ex[opt_c[ex[:, 0]] != opt_c[ex[:, 1]]]
    n_rows = C + P + ex.shape[0] + rq.shape[0] + sq.shape[0]
    x = np.zeros(nv)
    t1 = time.perf_counter()
    status, message = 0, "optimal by parts"
    parts = dict(n_free=0, n_components=0, n_highs=0, largest=0)
    if not decompose:
        cost, A, lo, up = _model(stay_cost, opt_c, cost_s, ci, cj, tau_cc, ex, rq, sq)
        status, message, xs = _highs(cost, A, lo, up, time_limit_s)
        if xs is not None:
            x = xs
    else:
        status, message = _solve_by_parts(x, stay_cost, opt_c, cost_s, ci, cj, tau_cc, ex, rq,
                                          sq, float(time_limit_s), parts)
    elapsed = time.perf_counter() - t0
    target = np.full(C, -1, dtype=np.int64)
    pred = float("nan")
    n_deferred = 0
    if status == 0:
        on = np.flatnonzero(x[C:C + n_o] > 0.5)
        later = np.zeros(n_o, dtype=bool) if deferred is None else np.asarray(deferred, bool)
        target[opt_c[on[~later[on]]]] = opt_l[on[~later[on]]]
        n_deferred = int(np.count_nonzero(later[on]))
        pred = float(conflict_cost @ x)
    return Decision(candidates=np.arange(C) if cand is None else np.asarray(cand),
                    target=target, status=status, message=message,
                    solve_time_s=elapsed, predicted_conflict_s=pred,
                    predicted_stay_s=stay_total, n_vars=nv, n_constraints=n_rows,
                    extras=dict(build_s=t1 - t0, milp_s=elapsed - (t1 - t0),
                                n_deferred=n_deferred, **parts))


def _with_deferred(opt: IntA, who: IntA, opt_c: IntA, deferred) -> IntA:
    """``[K, 2]`` option pairs ``(opt[r], d)`` for every deferred option ``d`` of candidate
    ``who[r]``."""
    dl = np.flatnonzero(np.asarray(deferred, dtype=bool))
    dc = opt_c[dl]
    order = np.argsort(dc, kind="stable")
    dl, dc = dl[order], dc[order]
    lo = np.searchsorted(dc, who, side="left")
    cnt = np.searchsorted(dc, who, side="right") - lo
    at = np.arange(int(cnt.sum())) - np.repeat(np.cumsum(cnt) - cnt, cnt) + np.repeat(lo, cnt)
    return np.stack([np.repeat(opt, cnt), dl[at]], axis=1).astype(np.int64)


def component_labels(n: int, e1: IntA, e2: IntA) -> IntA:
    """Connected components of the undirected graph on ``n`` nodes with edges ``(e1, e2)``:
    each node's label is the smallest node of its component. Hooking every edge's ends on
    the smaller label, then pointer jumping, until nothing changes (a few rounds on a
    decision's graph; ``scipy``'s ``connected_components`` with its sparse graph built
    costs more than the whole MILP by parts)."""
    lab = np.arange(n)
    if not np.size(e1):
        return lab
    while True:
        low = np.minimum(lab[e1], lab[e2])
        new = lab.copy()
        np.minimum.at(new, e1, low)
        np.minimum.at(new, e2, low)
        new = new[new]
        if np.array_equal(new, lab):
            return lab
        lab = new


def _solve_by_parts(x: FloatA, stay_cost: FloatA, opt_c: IntA, cost_s: FloatA, ci: IntA,
                    cj: IntA, tau: FloatA, ex: IntA, rq: IntA, sq: IntA, time_limit_s: float,
                    parts: dict[str, int]) -> tuple[int, str]:
    """:func:`solve_assignment`'s steps 1-3; writes the choice into ``x`` (z, s, y);
    returns ``(status, message)``: HiGHS's, if a component needed it and had no optimum."""
    C, n_o = stay_cost.size, opt_c.size
    alive = _possible_options(C, opt_c, rq)  # 1. forced stays
    free = np.bincount(opt_c[alive], minlength=C) > 0
    # 2. pair terms with a sure stayer move into the other's stay cost
    eff = stay_cost.copy()
    fi, fj = free[ci], free[cj]
    np.add.at(eff, ci[fi & ~fj], tau[fi & ~fj])
    np.add.at(eff, cj[fj & ~fi], tau[fj & ~fi])
    pair_on = fi & fj
    ex = ex[alive[ex[:, 0]] & alive[ex[:, 1]]]
    rq = rq[alive[rq[:, 0]]]
    # s_o <= z_c holds when c stays for sure; a sure stayer j makes it s_o <= z_c
    sq = sq[alive[sq[:, 0]] & free[sq[:, 1]]].copy()
    sq[(sq[:, 2] >= 0) & ~free[np.maximum(sq[:, 2], 0)], 2] = -1
    sj = sq[sq[:, 2] >= 0]
    # 3. components of the free candidates
    e1 = np.concatenate([ci[pair_on], opt_c[ex[:, 0]], opt_c[rq[:, 0]], opt_c[sq[:, 0]], sj[:, 1]])
    e2 = np.concatenate([cj[pair_on], opt_c[ex[:, 1]], rq[:, 1], sq[:, 1], sj[:, 2]])
    comp = component_labels(C, e1, e2)
    stay = ~free  # sure stayers
    on = np.zeros(n_o, dtype=bool)
    fr = np.flatnonzero(free)
    parts["n_free"] = int(fr.size)
    status, message = 0, "optimal by parts"
    if fr.size:
        labels, comp_f = np.unique(comp[fr], return_inverse=True)
        parts["n_components"] = int(labels.size)
        order = np.argsort(comp_f, kind="stable")
        bounds = np.searchsorted(comp_f[order], np.arange(labels.size + 1))
        opt_comp = np.where(alive, comp[opt_c], -1)
        pair_comp = np.where(pair_on, comp[ci], -1)
        ex_comp, rq_comp = comp[opt_c[ex[:, 0]]], comp[opt_c[rq[:, 0]]]
        sq_comp = comp[opt_c[sq[:, 0]]]
        local = np.full(C, -1, dtype=np.int64)
        local_o = np.full(n_o, -1, dtype=np.int64)
        for k, lab in enumerate(labels):
            mem = fr[order[bounds[k]:bounds[k + 1]]]
            parts["largest"] = max(parts["largest"], int(mem.size))
            local[mem] = np.arange(mem.size)
            oo = np.flatnonzero(opt_comp == lab)
            local_o[oo] = np.arange(oo.size)
            pp = np.flatnonzero(pair_comp == lab)
            ee, rr, ss = ex[ex_comp == lab], rq[rq_comp == lab], sq[sq_comp == lab]
            args = (eff[mem], local[opt_c[oo]], cost_s[oo], local[ci[pp]], local[cj[pp]],
                    tau[pp], local_o[ee], np.stack([local_o[rr[:, 0]], local[rr[:, 1]]], axis=1),
                    np.stack([local_o[ss[:, 0]], local[ss[:, 1]],
                              np.where(ss[:, 2] >= 0, local[np.maximum(ss[:, 2], 0)], -1)], axis=1))
            n_joint = float(np.prod(1.0 + np.bincount(args[1], minlength=mem.size)))
            if n_joint <= ENUMERATE_MAX:
                got = _enumerate(*args)
                if got is None:
                    return 2, "infeasible component"
                st_k, on_k = got
            else:
                parts["n_highs"] += int(mem.size)
                cost, A, lo, up = _model(*args)
                status, message, xs = _highs(cost, A, lo, up, time_limit_s)
                if xs is None:
                    return status, message
                st_k, on_k = xs[:mem.size] > 0.5, xs[mem.size:mem.size + oo.size] > 0.5
            stay[mem], on[oo] = st_k, on_k
    x[:C] = stay
    x[C:C + n_o] = on
    x[C + n_o:] = stay[ci] & stay[cj]
    return status, message
