r"""Safety metrics of a simulated trace: IPR (paper), Sunil-style IPR, separations, switches.

All functions take plain arrays (so a synthetic trace can be checked by hand) or a
:class:`uamopt.sim.logs.SimLog` (:func:`summary`).

Definitions (docs/simulator.md, "Metrics")
------------------------------------------
* **Conflict** (3-D, docs/assumptions.md "3-D separation"): a pair of active aircraft
  (follower ``f`` behind leader ``l``) with ``x_l - x_f < d_safe(f)`` (the follower's
  car-following separation at its own speed) and ``|h_l - h_f| < max(vertical_min_m,
  c_vert ||v_f|| cos gamma)``, whatever their layers or switching states
  (:func:`uamopt.fleet.detect`, the simulator's own rule). A conflict *episode* is a
  maximal run of consecutive samples in which the same (follower, leader) pair is in
  conflict; it counts once, however long it lasts. Its duration is ``(number of samples)
  * dt`` (each sample stands for one step). An episode still open at the end of the trace
  is counted with the duration observed so far (censored; ``n_open`` reports how many).
* **Intrusion with threshold t_dur** (paper): a conflict episode whose duration exceeds
  ``t_dur`` (strictly).
* **IPR(t_dur)** (paper eq.): ``(n_cfl - n_int(t_dur)) / n_cfl``; 1 when there is no conflict
  (nothing to prevent). Non-decreasing in ``t_dur`` and 1 for ``t_dur >=`` the longest
  episode: ``t_restore_max_s`` is the smallest ``t_dur`` with IPR = 1 (the paper's
  ``t_dur(IPR=1)``).
* **Sunil-style IPR** (Sunil et al., look-ahead ``t_la``): a *predicted conflict* is a
  pair whose constant-velocity extrapolation is in 3-D conflict at some
  ``tau in {0, 0.5, ..., t_la}`` s (the requirement of the current speeds); episodes as
  above. An *intrusion* is a predicted-conflict episode during which the pair was in
  conflict (tau = 0). ``IPR_sunil = (n_cfl - n_int) / n_cfl`` = the share of predicted
  conflicts resolved before they became losses of separation.
* **Minimum separation**: ``min_separation_m`` the smallest adjacent same-layer gap over
  the trace [m] (and the smallest ratio gap / d_safe) of aircraft flying in a layer;
  ``min_separation_3d_m`` the smallest Euclidean distance between any two active
  aircraft; ``min_separation_3d_switching_m`` the same over pairs with at least one
  aircraft on a switch manoeuvre (None without switches).
* **Total conflict time**: the sum of the episodes' durations [s] (pair-seconds).
* **Metrics = events** (:func:`event_episodes`): ``n_episode_mismatches`` counts the
  episodes (pair, first sample, samples) found in only one of the simulator's
  ``conflict_*`` events and this recomputation from the trace; 0 when they agree.
* **Layer switches**: completed switches (``complete`` events); also started ones.
* **Time to restore separation**: the conflict episodes' durations (mean, median, max).
* **Comfort** (:func:`comfort`), separately for in-layer flight from ``t >= 2 s`` (the
  start-up transient excluded) and for switching manoeuvres: over the aircraft-samples
  of the class (the last sample, never integrated, excluded), RMS and 95th percentile
  of ``||a||`` [m/s^2], RMS jerk ``||a_{k+1} - a_k|| / dt`` [m/s^3] over consecutive
  samples of one aircraft both in the class, the share of samples with
  ``||a|| >= 0.9 a_max``, and ``sum ||a|| dt`` [m/s] (total, and per aircraft).
* **Goal tracking** (:func:`goal_tracking`): every goal the planner set (slot records'
  ``goals``), whose due time falls within the flight with the aircraft still flying in
  its layer: ``x(t_due) - x_goal`` [m] (p95, max of the absolute value); and the goals
  outside the reachable set (``out_of_reach``).
* **Rate** (:func:`mean_rate`): the mean data rate of the served aircraft [bit/s] over
  all their samples (written in Mb/s: ``mean_rate_mbps``); the rate gain of a planner is this mean over the same flight with
  ``--planner none`` (:func:`rate_gain`).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from uamopt.fleet import SWITCHING
from uamopt.io import mbps
from uamopt.physics.safety import (
    effective_layers,
    layer_neighbours,
    separation_requirements,
)

__all__ = [
    "adjacent_pairs",
    "trace_conflicts",
    "episodes",
    "event_episodes",
    "episode_mismatches",
    "ipr",
    "ipr_curve",
    "sunil_ipr",
    "min_separation",
    "min_separation_3d",
    "summary",
    "DEFAULT_T_DUR",
    "comfort",
    "goal_tracking",
    "mean_rate",
    "rate_gain",
    "COMFORT_AFTER_S",
]

#: in-layer comfort metrics start here [s] (the start-up transient of the fields)
COMFORT_AFTER_S = 2.0

#: t_dur grid [s] of the IPR curve written to metrics.json (paper Fig. 13 axis).
DEFAULT_T_DUR: tuple[float, ...] = tuple(round(0.1 * k, 1) for k in range(0, 31))

FloatA = NDArray[np.float64]


def adjacent_pairs(x: FloatA, key: NDArray[np.int64]) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
    """(followers, leaders) of every adjacent pair at one sample; ``key`` is the layer of
    aircraft flying in a layer and a unique negative value for the others."""
    front, _ = layer_neighbours(x, key)
    f = np.flatnonzero(front >= 0)
    return f, front[f]


def episodes(codes_per_sample: list[NDArray[np.int64]], dt_s: float) -> list[dict[str, Any]]:
    """Maximal runs of consecutive samples per pair code.

    Returns dicts ``{code, start, n_samples, duration_s, open}``; ``open`` when the run
    reaches the last sample (censored)."""
    out: list[dict[str, Any]] = []
    openr: dict[int, int] = {}
    t_last = len(codes_per_sample) - 1
    prev: set[int] = set()
    for k, codes in enumerate(codes_per_sample):
        cur = {int(c) for c in codes}
        for c in cur - prev:
            openr[c] = k
        for c in prev - cur:
            k0 = openr.pop(c)
            out.append(dict(code=c, start=k0, n_samples=k - k0, duration_s=(k - k0) * dt_s,
                            open=False))
        prev = cur
    for c, k0 in openr.items():
        n = t_last + 1 - k0
        out.append(dict(code=c, start=k0, n_samples=n, duration_s=n * dt_s, open=True))
    out.sort(key=lambda e: (e["start"], e["code"]))
    return out


def event_episodes(events: list[dict[str, Any]], n_aircraft: int, dt_s: float
                   ) -> list[tuple[int, int, int]]:
    """``(pair code, first sample, samples)`` of every conflict episode as the simulator
    logged it (``conflict_start`` / ``conflict_end`` / ``conflict_open_at_end`` events),
    sorted; an end without its start is an episode of first sample -1 (it can match
    nothing a trace gives)."""
    start: dict[int, int] = {}
    out = []
    for e in events:
        if "leader" not in e:
            continue
        a, b = sorted((int(e["aircraft"]), int(e["leader"])))
        code = a * n_aircraft + b
        if e["type"] == "conflict_start":
            start[code] = int(e["step"])
        elif e["type"] in ("conflict_end", "conflict_open_at_end"):
            out.append((code, start.pop(code, -1), round(e["duration_s"] / dt_s)))
    return sorted(out)


def episode_mismatches(eps: list[dict[str, Any]], logged: list[tuple[int, int, int]]) -> int:
    """Episodes in only one of ``eps`` (:func:`episodes`) and ``logged``
    (:func:`event_episodes`): the size of their multiset symmetric difference."""
    from collections import Counter

    mine = Counter((e["code"], e["start"], e["n_samples"]) for e in eps)
    theirs = Counter(logged)
    return sum(((mine - theirs) + (theirs - mine)).values())


def ipr(durations_s, t_dur: float) -> float:
    """Paper IPR for conflict-episode durations: ``(n_cfl - #(dur > t_dur)) / n_cfl``.

    A tiny tolerance (1e-9 s) keeps ``dur == t_dur`` on a step multiple from counting as
    an intrusion because of round-off."""
    d = np.asarray(durations_s, dtype=float)
    if d.size == 0:
        return 1.0
    return float((d.size - np.count_nonzero(d > t_dur + 1e-9)) / d.size)


def ipr_curve(durations_s, t_durs=DEFAULT_T_DUR) -> dict[float, float]:
    """``{t_dur: IPR(t_dur)}`` over the t_dur grid [s]; keys are floats rounded to 1e-9
    (``curve[0.3]``; JSON writes them as ``"0.3"``)."""
    return {round(float(t), 9): ipr(durations_s, t) for t in t_durs}


def trace_conflicts(pos, vel, active, d_safe, *, c_vert_s: float, vertical_min_m: float,
                    look_ahead_s: float = 0.0, tau_step_s: float = 0.5) -> list[NDArray[np.int64]]:
    """Pair codes (:func:`uamopt.physics.safety.pair_codes`) in 3-D conflict at each
    sample of a trace ``[T, N, ...]``.

    ``look_ahead_s > 0``: predicted conflicts, the union over ``tau`` in ``{0, tau_step_s,
    ..., look_ahead_s}`` of the conflicts of the positions ``pos + vel * tau``.

    Recomputed from the trace, all samples (and all ``tau``) at once, by a search of its
    own (:func:`_horizontal_candidates`; the simulator's detector,
    :func:`uamopt.physics.safety.conflict_pairs`, cuts heights into bands instead): only
    the rule's formula, :func:`uamopt.physics.safety.separation_requirements`, is shared.
    """
    pos = np.nan_to_num(np.asarray(pos, dtype=float))
    vel = np.nan_to_num(np.asarray(vel, dtype=float))
    act = np.asarray(active, dtype=bool)
    ds = np.nan_to_num(np.asarray(d_safe, dtype=float))
    n_t, n = act.shape
    taus = [0.0] if look_ahead_s <= 0 else list(np.arange(0.0, look_ahead_s + 1e-9, tau_step_s))
    keys = []
    for tau in taus:
        p = pos + vel * tau
        k, f, lead = _horizontal_candidates(p[..., 0], act, ds)
        _, dv = separation_requirements(p[k, f], vel[k, f], p[k, lead], vel[k, lead], ds[k, f],
                                        c_vert_s, vertical_min_m)
        hit = np.abs(p[k, lead, 1] - p[k, f, 1]) < dv
        k, f, lead = k[hit], f[hit], lead[hit]
        keys.append(k * (n * n) + np.minimum(f, lead) * n + np.maximum(f, lead))
    key = np.unique(np.concatenate(keys))  # sorted by sample, then pair code
    step, code = np.divmod(key, n * n)
    return np.split(code, np.searchsorted(step, np.arange(1, n_t)))


def _horizontal_candidates(x: FloatA, active: NDArray[np.bool_], d_h: FloatA
                           ) -> tuple[NDArray[np.int64], NDArray[np.int64], NDArray[np.int64]]:
    """(samples, followers, leaders) of every pair of active aircraft with the leader ahead
    (``x_l > x_f``, or ``x_l == x_f`` and ``l > f``) and ``x_l - x_f < d_h[f]``, at every
    sample of ``x [T, N]`` at once.

    Each sample's aircraft sorted by ``x`` (stable: among equal ``x`` the higher index is
    ahead), then the pairs ``o = 1, 2, ...`` places apart in that order, for all samples
    together, until no pair that far apart is within ``d_h`` (the gap only grows with
    ``o``): every pair inside a follower's horizontal window is looked at, whatever the
    heights."""
    n = x.shape[1]
    xa = np.where(active, x, np.inf)  # inactive aircraft sort last and are nobody's leader
    order = np.argsort(xa, axis=1, kind="stable")
    xs = np.take_along_axis(xa, order, axis=1)
    reach = np.take_along_axis(np.where(active, d_h, -np.inf), order, axis=1)
    ks, fs, ls = [], [], []
    for o in range(1, n):
        with np.errstate(invalid="ignore"):  # inf - inf behind an inactive follower
            near = (xs[:, o:] - xs[:, :-o]) < reach[:, :-o]
        if not near.any():
            break
        k, r = np.nonzero(near)
        ks.append(k)
        fs.append(order[k, r])
        ls.append(order[k, r + o])
    if not ks:
        empty = np.zeros(0, dtype=np.int64)
        return empty, empty.copy(), empty.copy()
    return (np.concatenate(ks).astype(np.int64), np.concatenate(fs).astype(np.int64),
            np.concatenate(ls).astype(np.int64))


def sunil_ipr(codes_now: list[NDArray[np.int64]], codes_pred: list[NDArray[np.int64]],
              dt_s: float, look_ahead_s: float) -> dict[str, Any]:
    """Sunil-style IPR from the per-sample conflict codes and predicted-conflict codes
    (:func:`trace_conflicts` with and without look-ahead; see module docstring)."""
    eps = episodes(codes_pred, dt_s)
    loss = [set(c.tolist()) for c in codes_now]
    n_int = 0
    for e in eps:
        ks = range(e["start"], e["start"] + e["n_samples"])
        if any(e["code"] in loss[k] for k in ks):
            n_int += 1
    n = len(eps)
    return dict(look_ahead_s=look_ahead_s, n_conflicts=n, n_intrusions=n_int,
                ipr=1.0 if n == 0 else (n - n_int) / n)


def min_separation(x, layer, in_layer, d_safe) -> tuple[float, float]:
    """(smallest adjacent same-layer gap [m], smallest gap / d_safe(follower)) over ``[T, N]``."""
    g_min, r_min = np.inf, np.inf
    for k in range(x.shape[0]):
        f, lead = adjacent_pairs(x[k], effective_layers(layer[k], in_layer[k]))
        if f.size:
            gap = x[k][lead] - x[k][f]
            g_min = min(g_min, float(gap.min()))
            r_min = min(r_min, float((gap / d_safe[k][f]).min()))
    return g_min, r_min


def _comfort_class(accel: FloatA, mask: NDArray[np.bool_], dt: float,
                   a_max: float) -> dict[str, Any]:
    norm = np.linalg.norm(accel, axis=-1)
    a = norm[mask]
    pair = mask[:-1] & mask[1:]  # consecutive samples of one aircraft, both in the class
    jerk = np.linalg.norm(accel[1:] - accel[:-1], axis=-1)[pair] / dt
    n_ac = int(np.count_nonzero(mask.any(axis=0)))
    if a.size == 0:
        return dict(n_samples=0, rms_accel_mps2=None, p95_accel_mps2=None, rms_jerk_mps3=None,
                    share_near_max=None, accel_integral_mps=0.0, accel_integral_per_aircraft_mps=None)
    return dict(
        n_samples=int(a.size),
        rms_accel_mps2=float(np.sqrt(np.mean(a * a))),
        p95_accel_mps2=float(np.percentile(a, 95)),
        rms_jerk_mps3=float(np.sqrt(np.mean(jerk * jerk))) if jerk.size else None,
        share_near_max=float(np.mean(a >= 0.9 * a_max)),
        accel_integral_mps=float(a.sum() * dt),
        accel_integral_per_aircraft_mps=float(a.sum() * dt / max(n_ac, 1)),
    )


def comfort(log, a_max: float, *, after_s: float = COMFORT_AFTER_S) -> dict[str, Any]:
    """Comfort metrics (module docstring) of in-layer flight from ``after_s`` and of the
    switching manoeuvres, from the logged applied accelerations."""
    acc = log.accel[:-1]
    act = log.active[:-1]
    sw = log.sw_state[:-1] == SWITCHING
    late = (log.t_s[:-1] >= after_s - 1e-9)[:, None]
    return dict(after_s=after_s,
                in_layer=_comfort_class(acc, act & ~sw & late, log.dt_s, a_max),
                switching=_comfort_class(acc, act & sw, log.dt_s, a_max))


def goal_tracking(log) -> dict[str, Any]:
    """Position error at the due time of every planned goal that fell due in flight."""
    err = []
    n_planned = 0
    for rec in log.slots:
        for a, x_goal, t_due in rec.get("goals", []):
            n_planned += 1
            k = int(round(t_due / log.dt_s))
            if k >= log.n_samples or not log.active[k, a] or log.sw_state[k, a] == SWITCHING:
                continue
            err.append(log.pos[k, a, 0] - x_goal)
    e = np.abs(np.asarray(err, dtype=float))
    return dict(n_goals=n_planned, n_due_in_flight=int(e.size),
                out_of_reach=int(sum(r.get("out_of_reach", 0) for r in log.slots)),
                p95_error_m=float(np.percentile(e, 95)) if e.size else None,
                max_error_m=float(e.max()) if e.size else None,
                mean_error_m=float(e.mean()) if e.size else None)


def mean_rate(log) -> float | None:
    """Mean data rate [bit/s] over every sample of a served aircraft (None: nobody)."""
    r = log.rate_bps[np.isfinite(log.rate_bps)]
    return float(r.mean()) if r.size else None


def rate_gain(with_planner: float | None, without: float | None) -> float | None:
    """Relative gain ``with / without - 1`` of two mean rates (None if one is missing)."""
    if with_planner is None or not without:
        return None
    return float(with_planner / without - 1.0)


def min_separation_3d(pos, active, switching) -> tuple[float, float]:
    """(smallest Euclidean distance between active aircraft [m], the same over pairs with
    a switching aircraft [m]) over a trace ``[T, N, 2]``; ``inf`` where there is none.

    All samples at once: each sample's active aircraft sorted by ``x``, then the pairs
    ``o = 1, 2, ...`` places apart, until no pair that far apart is closer in ``x`` than
    the smallest distance found so far at its sample (nothing further can be nearer)."""
    pos = np.asarray(pos, dtype=float)
    act = np.asarray(active, dtype=bool)
    n_t, n = act.shape
    order = np.argsort(np.where(act, pos[..., 0], np.inf), axis=1, kind="stable")
    on = np.take_along_axis(act, order, axis=1)
    xs = np.where(on, np.take_along_axis(pos[..., 0], order, axis=1), np.inf)
    hs = np.where(on, np.take_along_axis(pos[..., 1], order, axis=1), 0.0)
    sw = np.take_along_axis(act & np.asarray(switching, dtype=bool), order, axis=1)
    best = np.full((n_t, 1), np.inf)
    best_sw = np.full((n_t, 1), np.inf)
    for o in range(1, n):
        with np.errstate(invalid="ignore"):  # inf - inf between two inactive aircraft
            dx = xs[:, o:] - xs[:, :-o]
            pair_sw = sw[:, o:] | sw[:, :-o]
            if not ((dx < best) | (pair_sw & (dx < best_sw))).any():
                break
            dh = hs[:, o:] - hs[:, :-o]
            d = np.sqrt(dx * dx + dh * dh)
        d = np.where(np.isfinite(d), d, np.inf)
        best = np.minimum(best, d.min(axis=1, keepdims=True))
        best_sw = np.minimum(best_sw, np.where(pair_sw, d, np.inf).min(axis=1, keepdims=True))
    return float(best.min(initial=np.inf)), float(best_sw.min(initial=np.inf))


def _mbps_or_none(rate_bps: float | None) -> float | None:
    return None if rate_bps is None else float(mbps(rate_bps))


def _finite_or_none(v: float) -> float | None:
    return float(v) if np.isfinite(v) else None


def summary(log, *, t_durs=DEFAULT_T_DUR, look_ahead_s: float = 3.0,
            a_max: float | None = None) -> dict[str, Any]:
    """All metrics of a :class:`~uamopt.sim.logs.SimLog` (recomputed from the trace with
    the simulator's 3-D rule, parameters from ``log.c_vert_s`` / ``log.vertical_min_m``)."""
    x = log.pos[..., 0]
    switching = log.active & (log.sw_state == SWITCHING)
    in_layer = log.active & ~switching
    kw = dict(c_vert_s=log.c_vert_s, vertical_min_m=log.vertical_min_m)
    codes = trace_conflicts(log.pos, log.vel, log.active, log.d_safe, **kw)
    eps = episodes(codes, log.dt_s)
    dur = [e["duration_s"] for e in eps]
    g_min, r_min = min_separation(x, log.layer, in_layer, log.d_safe)
    d3, d3_sw = min_separation_3d(log.pos, log.active, switching)
    n_sw = sum(1 for e in log.events if e["type"] == "complete")
    n_start = sum(1 for e in log.events if e["type"] == "start")
    curve = ipr_curve(dur, t_durs)
    full = [float(t) for t, v in curve.items() if v >= 1.0]
    pred = trace_conflicts(log.pos, log.vel, log.active, log.d_safe, look_ahead_s=look_ahead_s,
                           **kw)
    return dict(
        ipr=curve,
        n_conflicts=len(eps),
        n_conflicts_open_at_end=sum(1 for e in eps if e["open"]),
        t_dur_ipr1_s=max(dur) if dur else 0.0,
        t_dur_ipr1_grid_s=min(full) if full else None,
        total_conflict_s=float(np.sum(dur)) if dur else 0.0,
        n_episode_mismatches=episode_mismatches(
            eps, event_episodes(log.events, log.n_aircraft, log.dt_s)),
        time_to_restore_s=dict(mean=float(np.mean(dur)) if dur else 0.0,
                               median=float(np.median(dur)) if dur else 0.0,
                               max=float(np.max(dur)) if dur else 0.0),
        min_separation_m=_finite_or_none(g_min),
        min_separation_ratio=_finite_or_none(r_min),
        min_separation_3d_m=_finite_or_none(d3),
        min_separation_3d_switching_m=_finite_or_none(d3_sw),
        n_layer_switches=n_sw,
        n_layer_switches_started=n_start,
        n_requests=sum(1 for e in log.events if e["type"] == "request"),
        n_backoffs=sum(1 for e in log.events if e["type"] == "backoff"),
        n_cancellations=sum(1 for e in log.events if e["type"] == "cancel"),
        n_assignment_fallbacks=sum(1 for e in log.events if e["type"] == "assignment_fallback"),
        ipr_sunil=sunil_ipr(codes, pred, log.dt_s, look_ahead_s),
        planner_failures=sum(1 for e in log.events if e["type"] == "planner_failure"),
        max_speed_mps=float(np.nanmax(np.linalg.norm(log.vel, axis=-1))),
        max_accel_mps2=float(np.nanmax(np.linalg.norm(log.accel, axis=-1))),
        mean_rate_mbps=_mbps_or_none(mean_rate(log)),
        goal_tracking=goal_tracking(log),
        **({} if a_max is None else {"comfort": comfort(log, a_max)}),
    )
