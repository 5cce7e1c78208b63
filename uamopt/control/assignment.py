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
  :meth:`uamopt.control.layer_switch.LayerSwitcher.arrival_free`, is ``>= d_safe`` on both
  sides, and if its predicted smallest distance to any other aircraft during the horizon is
  not below ``min(that of staying, vertical_min_m)`` (a manoeuvre is never predicted to
  bring anyone closer than staying would, unless it stays at least the protection zone's
  half-height away);
* two options (or an option and a running switch) of one inter-layer corridor whose
  manoeuvres overlap along x within ``d_safe`` of the faster layer exclude each other
  (``s_a + s_b <= 1``), as do two landings in one layer closer than ``d_safe``.

Objective: predicted conflict time plus ``switch_cost_s`` per manoeuvre,

    min  sum_i c_i z_i + sum_o (c_o + switch_cost_s) s_o + sum_{p in C x C} tau_p y_p
    s.t. z_i + sum_{o of i} s_o = 1,   y_p >= z_i + z_j - 1,   incompatibilities,   binaries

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
    and their smallest Euclidean distance [m] over those samples. All samples go into one
    detector call (x shifted per sample), so the cost is one sort."""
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
    dist = np.hypot(P[lead, 0] - P[f, 0], P[lead, 1] - P[f, 1])
    a, b = f % m, lead % m
    lo, hi = np.minimum(a, b), np.maximum(a, b)
    code = lo * m + hi
    uniq, inv, count = np.unique(code, return_inverse=True, return_counts=True)
    dmin = np.full(uniq.size, np.inf)
    np.minimum.at(dmin, inv, dist)
    return uniq // m, uniq % m, count, dmin


def solve_assignment(*, n_cand: int, opt_c: IntA, opt_l: IntA, opt_x: FloatA,
                     opt_land: FloatA, opt_corridor: IntA, opt_cost: FloatA,
                     stay_cost: FloatA, pairs_cc: list[tuple[int, int, float]],
                     running: list[tuple[int, float, float]], pad_m: float,
                     land_sep_m: FloatA, switch_cost_s: float, time_limit_s: float,
                     cand: IntA | None = None) -> Decision:
    """Build and solve the MILP (module docstring).

    Parameters
    ----------
    n_cand : number of candidates ``C``; options ``o`` belong to candidate ``opt_c[o]``
        and go to layer ``opt_l[o]``, start at ``opt_x`` and land at ``opt_land`` [m] in
        corridor ``opt_corridor``; ``opt_cost`` their predicted conflict time [s].
    stay_cost : ``[C]`` predicted conflict time of staying against non-candidates [s].
    pairs_cc : ``(c_i, c_j, tau)`` predicted conflicts between two candidates that stay.
    running : ``(corridor, x_lo, x_hi)`` of the switches already flying.
    pad_m : along-x clearance between two manoeuvres of one corridor [m].
    land_sep_m : ``d_safe`` at the option's target layer speed [m].
    cand : aircraft index per candidate (reported back in the Decision).
    """
    t0 = time.perf_counter()
    C, n_o, P = int(n_cand), int(np.size(opt_c)), len(pairs_cc)
    opt_c = np.asarray(opt_c, dtype=np.int64).reshape(-1)
    opt_l = np.asarray(opt_l, dtype=np.int64).reshape(-1)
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
    upper = np.ones(nv)
    if n_o:
        lo = np.minimum(opt_x, opt_land) - pad_m
        hi = np.maximum(opt_x, opt_land) + pad_m
    if n_o > 1:  # incompatible switch options: s_a + s_b <= 1
        a, b = np.triu_indices(n_o, 1)
        overlap = (opt_corridor[a] == opt_corridor[b]) & (lo[a] < hi[b]) & (lo[b] < hi[a])
        landing = (opt_l[a] == opt_l[b]) & (
            np.abs(opt_land[a] - opt_land[b]) < np.maximum(land_sep_m[a], land_sep_m[b]))
        bad = (opt_c[a] != opt_c[b]) & (overlap | landing)
        a, b = a[bad], b[bad]
        rb = r + np.arange(a.size)
        rows += [rb, rb]
        cols += [C + a, C + b]
        vals += [np.ones(a.size), np.ones(a.size)]
        lb.append(np.full(a.size, -np.inf))
        ub.append(np.ones(a.size))
        r += a.size
    if running and n_o:  # options overlapping a running switch of the same corridor: none
        for corr, xl, xh in running:
            upper[C + np.flatnonzero((opt_corridor == corr) & (lo < xh) & (xl < hi))] = 0.0
    A = sparse.csr_array((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
                         shape=(r, nv))
    t1 = time.perf_counter()
    res = milp(cost, integrality=np.ones(nv), bounds=Bounds(np.zeros(nv), upper),
               constraints=[LinearConstraint(A, np.concatenate(lb), np.concatenate(ub))],
               options={"time_limit": float(time_limit_s), "disp": False})
    elapsed = time.perf_counter() - t0
    target = np.full(C, -1, dtype=np.int64)
    pred = float("nan")
    if res.status == 0 and res.x is not None:
        x = np.round(res.x)
        on = np.flatnonzero(x[C:C + n_o] > 0.5)
        target[opt_c[on]] = opt_l[on]
        pred = float(conflict_cost @ x)
    return Decision(candidates=np.arange(C) if cand is None else np.asarray(cand),
                    target=target, status=int(res.status), message=str(res.message),
                    solve_time_s=elapsed, predicted_conflict_s=pred,
                    predicted_stay_s=stay_total, n_vars=nv, n_constraints=r,
                    extras=dict(build_s=t1 - t0, milp_s=elapsed - (t1 - t0)))
