r"""The ``assignment`` switching policy: which aircraft switch, and to which layer, as a
small MILP per decision step (scipy's ``milp``, HiGHS).

A decision step is a step with at least one 3-D conflict involving an aircraft flying in
a layer (a *candidate*: active, not on a switch manoeuvre). Each candidate ``i`` gets
binaries ``z_i`` (stay) and ``s_iL`` (switch to the adjacent layer ``L`` now), exactly one
of them 1. Predictions, all from the current state (docs/simulator.md, "assignment"):

* ``tau_p`` [s]: remaining conflict time of pair ``p`` if nobody switches, constant
  velocities, capped at the horizon: the first time the horizontal gap reaches the
  follower's ``d_safe`` or the height difference reaches ``vertical_min_m``;
* ``tau_p^i = min(tau_p, t_sep,i)`` if ``i`` switches: ``t_sep,i = sqrt(2 vertical_min_m /
  |a_y,i|)`` is when its closed-form profile (which keeps ``||a|| = a_max``, so the a_max
  limit holds by construction) has put ``vertical_min_m`` between it and its layer;
* the landing slot: a switch option exists only if the gap at arrival, predicted by
  :meth:`uamopt.control.layer_switch.LayerSwitcher.arrival_free` (the target layer's
  traffic and the running switches at the landing time), is at least ``d_safe`` on both
  sides; two switch options (or one and a running switch) in the same inter-layer corridor
  whose manoeuvres overlap along x within ``d_safe`` of the faster layer exclude each other
  (``s_a + s_b <= 1``), as do two landings in one layer closer than ``d_safe``.

Objective: predicted conflict time plus ``switch_cost_s`` per manoeuvre,

    min  sum_{p in C x C} [tau_p y_p + sum_L (tau_p^i s_iL + tau_p^j s_jL)]
       + sum_{p in C x N} [tau_p z_i + tau_p^i sum_L s_iL] + switch_cost_s sum s
    s.t. z_i + sum_L s_iL = 1,   y_p >= z_i + z_j - 1,   incompatibilities,   binaries

(``C x C``: pairs of two candidates, ``y_p`` = both stay; ``C x N``: a candidate and an
aircraft already switching). Only one of a candidate pair can switch (their manoeuvres
overlap), so the pair cost is exact for the prediction.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy import sparse
from scipy.optimize import Bounds, LinearConstraint, milp

__all__ = ["Decision", "remaining_conflict_time", "solve_assignment"]

FloatA = NDArray[np.float64]
IntA = NDArray[np.int64]


def remaining_conflict_time(pos: FloatA, vel: FloatA, f: IntA, lead: IntA, d_h: FloatA,
                            vertical_min_m: float, horizon_s: float) -> FloatA:
    """Time [s] until each pair (f, l) in conflict leaves it under constant velocities:
    the horizontal gap reaching ``d_h[f]`` or the height difference reaching
    ``vertical_min_m``, whichever comes first; ``horizon_s`` if neither within it."""
    gap = pos[lead, 0] - pos[f, 0]
    rate = vel[lead, 0] - vel[f, 0]
    with np.errstate(divide="ignore", invalid="ignore"):
        t_h = np.where(rate > 0, (d_h[f] - gap) / rate, np.inf)
        dh = pos[lead, 1] - pos[f, 1]
        dvy = vel[lead, 1] - vel[f, 1]
        apart = np.where(dh == 0, dvy != 0, np.sign(dh) * dvy > 0)
        t_v = np.where(apart, (vertical_min_m - np.abs(dh)) / np.abs(dvy), np.inf)
    return np.clip(np.minimum(t_h, t_v), 0.0, horizon_s)


@dataclass
class Decision:
    """Outcome of one assignment MILP."""

    candidates: IntA  # aircraft indices
    target: IntA  # chosen layer per candidate (-1 stay)
    status: int  # scipy milp status (0 optimal)
    message: str
    solve_time_s: float
    predicted_conflict_s: float  # objective's conflict-time part at the optimum
    predicted_stay_s: float  # the same if nobody switches (the do-nothing baseline)
    n_vars: int
    n_constraints: int
    extras: dict[str, Any] = field(default_factory=dict)

    @property
    def ok(self) -> bool:
        return self.status == 0


def solve_assignment(*, cand: IntA, options: list[tuple[int, int]], opt_x: FloatA,
                     opt_land: FloatA, opt_tsep: FloatA, opt_corridor: IntA,
                     pairs_cc: list[tuple[int, int, float]], pairs_cn: list[tuple[int, float]],
                     running: list[tuple[int, float, float]], pad_m: float,
                     land_sep_m: FloatA, switch_cost_s: float, time_limit_s: float) -> Decision:
    """Build and solve the MILP (module docstring).

    Parameters
    ----------
    cand : aircraft index of each candidate ``c = 0..C-1``.
    options : ``(c, layer)`` per switch option ``o``; ``opt_x`` start x [m], ``opt_land``
        landing x [m], ``opt_tsep`` ``t_sep`` [s], ``opt_corridor`` corridor key.
    pairs_cc : ``(c_i, c_j, tau)`` conflicts between two candidates.
    pairs_cn : ``(c_i, tau)`` conflicts of a candidate with a non-candidate.
    running : ``(corridor, x_lo, x_hi)`` of the switches already flying.
    pad_m : along-x clearance between two manoeuvres of one corridor [m].
    land_sep_m : ``d_safe`` at the option's target layer speed [m].
    """
    t0 = time.perf_counter()
    C, n_o, P = cand.size, len(options), len(pairs_cc)
    opt_c = np.array([c for c, _ in options], dtype=np.int64).reshape(-1)
    opt_l = np.array([L for _, L in options], dtype=np.int64).reshape(-1)
    cc = np.array(pairs_cc, dtype=float).reshape(-1, 3)
    cn = np.array(pairs_cn, dtype=float).reshape(-1, 2)
    ci, cj, tau_cc = cc[:, 0].astype(np.int64), cc[:, 1].astype(np.int64), cc[:, 2]
    ni, tau_cn = cn[:, 0].astype(np.int64), cn[:, 1]
    # variables: z[0:C], s[C:C+n_o], y[C+n_o:C+n_o+P]
    nv = C + n_o + P
    cost = np.zeros(nv)
    cost[C + n_o:] = tau_cc
    np.add.at(cost, ni, tau_cn)
    if n_o:
        # per option: its pairs are those of its candidate (the other one stays)
        pc = np.concatenate([ci, cj, ni])
        pt = np.concatenate([tau_cc, tau_cc, tau_cn])
        order = np.argsort(pc, kind="stable")
        pc, pt = pc[order], pt[order]
        lo_i = np.searchsorted(pc, opt_c, side="left")
        cnt = np.searchsorted(pc, opt_c, side="right") - lo_i
        r_o = np.repeat(np.arange(n_o), cnt)
        k = np.arange(cnt.sum()) - np.repeat(np.cumsum(cnt) - cnt, cnt) + np.repeat(lo_i, cnt)
        np.add.at(cost, C + r_o, np.minimum(pt[k], opt_tsep[r_o]))
    stay_total = float(tau_cc.sum() + tau_cn.sum())
    conflict_cost = cost.copy()
    cost[C:C + n_o] += switch_cost_s
    # one choice per candidate: z_c + sum s_c. = 1
    rows = [np.arange(C), opt_c]
    cols = [np.arange(C), C + np.arange(n_o)]
    vals = [np.ones(C), np.ones(n_o)]
    lb = [np.ones(C)]
    ub = [np.ones(C)]
    r = C
    # y_p - z_i - z_j >= -1
    rp = r + np.arange(P)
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
    rows, cols, vals = np.concatenate(rows), np.concatenate(cols), np.concatenate(vals)
    lb, ub = np.concatenate(lb), np.concatenate(ub)
    A = sparse.csr_array((vals, (rows, cols)), shape=(r, nv))
    res = milp(cost, integrality=np.ones(nv), bounds=Bounds(np.zeros(nv), upper),
               constraints=[LinearConstraint(A, lb, ub)],
               options={"time_limit": float(time_limit_s), "disp": False})
    dt = time.perf_counter() - t0
    target = np.full(C, -1, dtype=np.int64)
    pred = float("nan")
    if res.status == 0 and res.x is not None:
        x = np.round(res.x)
        on = np.flatnonzero(x[C:C + n_o] > 0.5)
        target[opt_c[on]] = opt_l[on]
        pred = float(conflict_cost @ x)
    return Decision(candidates=cand, target=target, status=int(res.status),
                    message=str(res.message), solve_time_s=dt, predicted_conflict_s=pred,
                    predicted_stay_s=stay_total, n_vars=nv, n_constraints=r)
