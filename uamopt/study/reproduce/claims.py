"""The claims of Figs. 8-12, each measured from this run's bounds and flights."""

from __future__ import annotations

import math

import numpy as np

from uamopt.study.reproduce.config import (
    BAND,
    CLOSE_PCT,
    CONFIG_TITLES,
    CONFIGS,
    CV_RATIO,
    DEFAULT_SCHEME,
    DIP_M,
    FEW_FRACTION,
    FINE,
    PAPER_INTERFERER,
    SCHEMES,
    SETTLE_S,
    SPEED_PCT,
    TO_ZERO,
    VERTICAL_PCT,
    Claim,
    claim,
)
from uamopt.study.reproduce.flights import Flight, fleet_norm, fleet_rate, tmean


def fig8_claims(delay_claims: list[Claim], fig8_rows: list[dict[str, str]]) -> list[Claim]:
    """Fig. 8 from :func:`uamopt.report.delay.write_delay_bounds`: its claims relabelled,
    the monotonicity claim given a numeric measurement (from the rows of its
    ``fig8_abc.csv``), and the abstract's 40 %."""
    out: list[Claim] = []
    for c in delay_claims:
        c = dict(c)
        if isinstance(c["measured"], bool):  # the monotonicity check: give it a number
            rows = fig8_rows
            eps = sorted({float(r["failure_probability"]) for r in rows},
                         key=lambda e: abs(math.log10(e) + 3))[0]
            ratios = []
            for name in sorted({r["scheme"] for r in rows}):
                d = sorted((float(r["load_mbps"]), float(r["delay_bound_s"])) for r in rows
                           if r["scheme"] == name and float(r["failure_probability"]) == eps
                           and r["delay_bound_s"] != "inf")
                if len(d) >= 2 and d[0][1] > 0:
                    ratios.append(d[-1][1] / d[0][1])
            meas = min(ratios) if ratios else math.nan
            c = claim("Fig. 8: " + c["claim"], c["paper"], meas,
                       bool(c["holds"]) and bool(ratios) and meas > 1,
                       c["why"] + f"; measured = min over schemes of delay bound at the highest "
                                  f"/ lowest panel load at P = {eps:.2g} (> 1: grows)")
        else:
            c["claim"] = "Fig. 8: " + c["claim"]
        out.append(c)
    forty = next(c for c in out if "40 %" in c["claim"])
    out.append(claim("Abstract: the communication load of the proposed scheme is 40 % higher",
                      40.0, forty["measured"], forty["holds"],
                      forty["why"] + " (the same measurement as Fig. 8's 40 % claim)"))
    return out




def fig9_claims(flights: dict[tuple[str, str, int], Flight], seed: int,
                jammer: tuple[float, float] = PAPER_INTERFERER[0]) -> list[Claim]:
    """Fig. 9's claims from the seed-``seed`` flight of every (configuration, scheme);
    ``jammer`` is the interferer's position [m]."""
    mean = {(c, s): tmean(fleet_rate(flights[(c, s, seed)])) for c in CONFIGS for s in SCHEMES}
    out: list[Claim] = []
    disc = [s for s in SCHEMES if s.startswith("discrete")]
    gaps = {s: mean[("airborne", s)] - mean[("airborne", "fixed")] for s in disc}
    worst = min(gaps, key=lambda s: gaps[s])
    out.append(claim(
        "Fig. 9(a): every discrete phase scheme outperforms the fixed phase Θ = 0 (airborne RIS)",
        "discrete > fixed", gaps[worst], gaps[worst] > 0,
        f"measured = min over resolutions of (time-mean rate discrete - fixed) [Mb/s], worst "
        f"{worst}; fixed {mean[('airborne', 'fixed')]:.2f}, continuous "
        f"{mean[('airborne', 'continuous')]:.2f} Mb/s; holds if > 0"))
    spread = (max(mean[("airborne", s)] for s in disc) - min(mean[("airborne", s)] for s in disc))
    spread_pct = 100 * spread / mean[("airborne", "continuous")]
    out.append(claim(
        "Fig. 9(a): the discrete phase schemes' rates are close to each other",
        "close", spread_pct, spread_pct <= CLOSE_PCT,
        f"measured = (max - min) of the discrete schemes' time-mean rates, % of the continuous "
        f"rate (pi: {mean[('airborne', 'discrete pi')]:.2f}, pi/12: "
        f"{mean[('airborne', 'discrete pi/12')]:.2f} Mb/s); close means <= {CLOSE_PCT:g} %"))
    for config, tag in (("airborne", "a"), ("interference", "b"), ("stationary", "c")):
        cont = fleet_rate(flights[(config, "continuous", seed)])
        short = {s: 100 * (1 - mean[(config, s)] / mean[(config, "continuous")]) for s in FINE}
        w = max(short, key=lambda s: short[s])
        corr = []
        for s in FINE:
            r = fleet_rate(flights[(config, s, seed)])
            ok = np.isfinite(r) & np.isfinite(cont)
            corr.append(float(np.corrcoef(r[ok], cont[ok])[0, 1]) if ok.sum() > 2 else math.nan)
        out.append(claim(
            f"Fig. 9({tag}): with resolution <= pi/3 the discrete rate is close to the continuous "
            f"rate ({CONFIG_TITLES[config][4:]})",
            "close", short[w], short[w] <= CLOSE_PCT,
            f"measured = max over pi/3, pi/4, pi/6, pi/12 of the time-mean shortfall vs "
            f"continuous [%] (worst {w}); close means <= {CLOSE_PCT:g} %; correlation of the "
            f"time series with the continuous one {min(corr):.3f}..{max(corr):.3f}"))
    rel = {s: 100 * (mean[("interference", s)] / mean[("airborne", s)] - 1) for s in SCHEMES}
    w = max(rel, key=lambda s: rel[s])
    out.append(claim(
        "Fig. 9(b): the interference lowers the rate (every scheme)", "lower", rel[w], rel[w] < 0,
        f"measured = max over schemes of the time-mean rate change with vs without the "
        f"interferer [%] (least affected: {w}; continuous "
        f"{rel['continuous']:.1f} %); holds if < 0"))
    f = flights[("interference", DEFAULT_SCHEME, seed)]
    dists, times = [], []
    jam = np.asarray(jammer, dtype=float)
    with np.errstate(all="ignore"):
        ratio = f.rate_bps / f.rate_noint_bps
    for k in range(ratio.shape[1]):
        ok = np.isfinite(ratio[:, k]) & (f.server[:, k] >= 0)
        if ok.sum() < 2:
            continue
        j = int(np.flatnonzero(ok)[np.argmin(ratio[ok, k])])
        c = int(f.server[j, k])
        dists.append(float(np.hypot(*(f.pos[j, c] - jam))))
        times.append(float(f.t_s[j]))
    med = float(np.median(dists)) if dists else math.nan
    out.append(claim(
        "Fig. 9(b): the rate dips when the RIS carrier passes near the interference source",
        "dip near (800, 100), [10 s, 12 s]", med, bool(dists) and med <= DIP_M,
        f"measured = median over served aircraft of the carrier-interferer distance [m] at the "
        f"minimum of rate(with)/rate(without) along the {DEFAULT_SCHEME} flight (dips at t = "
        f"{', '.join(f'{t:.1f}' for t in times)} s); holds if <= {DIP_M:g} m (our start "
        "positions differ from the paper's, so the dip time is not compared)"))
    cv = {}
    for s in ("fixed", "continuous"):
        r = fleet_rate(flights[("stationary", s, seed)])
        r = r[np.isfinite(r)]
        cv[s] = float(np.std(r) / np.mean(r)) if r.size else math.nan
    ratio_cv = cv["fixed"] / cv["continuous"] if cv["continuous"] > 0 else math.nan
    out.append(claim(
        "Fig. 9(c): with a stationary RIS the fixed-phase rate changes intensely over time",
        "intense changes", ratio_cv, bool(ratio_cv >= CV_RATIO),
        f"measured = coefficient of variation of the fixed-phase rate / that of the continuous "
        f"rate ({cv['fixed']:.3f} / {cv['continuous']:.3f}); holds if >= {CV_RATIO:g}"))
    return out


# ----------------------------------------------------------------- Fig. 10 claims
def fig10_claims(flights: dict[tuple[str, str, int], Flight], seeds: list[int]) -> list[Claim]:
    """Layer-switch counts of the default-scheme flights, averaged over ``seeds``."""
    starts = {c: [flights[(c, DEFAULT_SCHEME, s)].n_switch_starts for s in seeds] for c in CONFIGS}
    mean = {c: float(np.mean(v)) for c, v in starts.items()}
    n_ac = int(flights[("airborne", DEFAULT_SCHEME, seeds[0])].pos.shape[1])
    few = FEW_FRACTION * n_ac
    tail = f" (started switches per flight, {DEFAULT_SCHEME} flights, seeds {seeds[0]}..{seeds[-1]})"
    return [
        claim("Fig. 10(a): few aircraft perform layer switching (airborne RIS)", "few",
               mean["airborne"], 0 < mean["airborne"] <= few,
               f"measured = mean {starts['airborne']}{tail}; 'few' means > 0 and <= "
               f"{FEW_FRACTION:.0%} of the {n_ac} aircraft"),
        # measured is the count with interference, not the difference: in this model the
        # difference is structurally 0 (see why), and a constant would not show it is computed
        claim("Fig. 10(b): interference increases the number of layer switches",
               f"more than without ({mean['airborne']:g})", mean["interference"],
               mean["interference"] > mean["airborne"],
               f"measured = mean with interference {starts['interference']}, compared with the "
               f"mean without {starts['airborne']}{tail}; holds if larger. The interferer enters "
               "only the rate: P4 (a phase-lattice problem) and the best-capacity assignment "
               "give the same goals, so the flights coincide unless the pairing changes"),
        claim("Fig. 10(c): a stationary RIS gives no layer switching", 0, mean["stationary"],
               mean["stationary"] == 0,
               f"measured = mean {starts['stationary']}{tail}; holds if 0"),
    ]


# ----------------------------------------------------------------- Fig. 11 claims
def fig11_claims(f: Flight, flights_for_switch: list[Flight], speeds: tuple[float, ...]
                 ) -> list[Claim]:
    inl = f.in_layer
    out = []
    for n, name in ((1, "low"), (2, "high")):
        sel = inl & (f.layer == n)
        with np.errstate(all="ignore"):
            per_t = np.nanmean(np.where(sel, f.vel[..., 0], np.nan), axis=1)
        m = tmean(per_t)
        dev = 100 * abs(m / speeds[n] - 1)
        paper_v = {1: 45, 2: 60}[n]
        out.append(claim(f"Fig. 11(a): the {name}-layer aircraft fly at roughly {paper_v} m/s",
                          speeds[n], m, dev <= SPEED_PCT,
                          f"measured = time-mean of the layer-mean horizontal speed [m/s] of the "
                          f"aircraft flying in layer {n}, {dev:.1f} % off the scenario's expected "
                          f"{speeds[n]:g} m/s; holds within {SPEED_PCT:g} %"))
    act = f.active
    vy = np.abs(f.vel[..., 1])[act]
    vx = np.abs(f.vel[..., 0])[act]
    pct = 100 * float(vy.mean() / vx.mean())
    out.append(claim("Fig. 11(b): the vertical velocities are close to zero", "≈ 0", pct,
                      pct <= VERTICAL_PCT,
                      f"measured = mean |v_y| / mean |v_x| over every active aircraft and sample "
                      f"[%] (max |v_y| {float(vy.max()):.2f} m/s); holds if <= {VERTICAL_PCT:g} %"))
    n37 = sum(1 for g in flights_for_switch for t in g.switch_start_t if 3.0 <= t <= 7.0)
    out.append(claim("Fig. 11: some aircraft switch layers between 3 s and 7 s", "some", n37,
                      n37 > 0, f"measured = switch starts in [3, 7] s summed over the "
                               f"{len(flights_for_switch)} airborne {DEFAULT_SCHEME} flights; "
                               "holds if > 0"))
    return out


# ----------------------------------------------------------------- Fig. 12 claims
def _settling(t: np.ndarray, y: np.ndarray) -> tuple[float, float]:
    """(settling time [s], final value): the first time after which ``y`` stays within
    ``BAND * max|y|`` of its final value (median of the last quarter)."""
    ok = np.isfinite(y)
    t, y = t[ok], y[ok]
    final = float(np.median(y[int(0.75 * y.size):]))
    out = np.abs(y - final) > BAND * float(np.max(np.abs(y)))
    idx = np.flatnonzero(out)
    ts = float(t[min(idx[-1] + 1, t.size - 1)]) if idx.size else float(t[0])
    return ts, final


def fig12_claims(f: Flight) -> list[Claim]:
    tot = fleet_norm(f, f.force)
    ng = fleet_norm(f, f.force - f.force_goal)
    goal = fleet_norm(f, f.force_goal)
    ts, final = _settling(f.t_s, tot)
    q = slice(int(0.75 * tot.size), None)
    ng_ratio = tmean(ng[q]) / float(np.nanmax(ng)) if np.nanmax(ng) > 0 else 0.0
    share = tmean(goal[q]) / tmean(tot[q]) if tmean(tot[q]) > 0 else math.nan
    return [
        claim("Fig. 12(a): the total force fluctuates for ~2 s, then settles to a stable value",
               2.0, ts, ts <= SETTLE_S,
               f"measured = settling time [s] of the fleet-mean |force| (stays within "
               f"{BAND:.0%} of its maximum around its final value {final:.3g} m/s^2); holds if "
               f"<= {SETTLE_S:g} s"),
        claim("Fig. 12(b): without the goal field the total force converges to 0", 0.0, ng_ratio,
               ng_ratio <= TO_ZERO,
               f"measured = mean over the last quarter of the fleet-mean |force - goal force| / "
               f"its maximum over the flight; holds if <= {TO_ZERO:g}"),
        claim("Fig. 12(a, b): the settled total force is the goal field's", "goal field", share,
               bool(abs(share - 1) <= TO_ZERO),
               f"measured = mean |goal force| / mean |force| over the last quarter; holds if "
               f"within {TO_ZERO:g} of 1 (> 1: the other fields oppose the goal field)"),
    ]
