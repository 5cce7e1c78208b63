r"""``uamopt reproduce``: every figure of the paper's Sec. V, a report and a claims table.

:func:`reproduce` writes into ``out``::

    fig8/                 Fig. 8 a-d (uamopt.delay_report: fig8.png, CSVs, its claims.json)
    fig9.png              Fig. 9 a-c: data rate BS -> high-layer aircraft per phase scheme
    fig9_rates.csv        the fleet-mean rate [Mb/s] per (case, scheme, t)
    fig10.png             Fig. 10 a-c: trajectories (airborne, + interference, stationary)
    fig11.png             Fig. 11 a-b: horizontal / vertical velocity (airborne flight)
    fig12.png             Fig. 12 a-f: composite field over time (airborne flight)
    fig13.png             Fig. 13: IPR vs t_dur, 5/20/30/50 aircraft per layer, +/- switching
    fig13/                the sweep behind Fig. 13 (uamopt.study: study.toml, instances/,
                          results/ with study.json, cases/*.json, results.csv; resumable)
    claims.json           one entry per claim of Sec. V and the abstract
    report.md             claim by claim, the figures, parameters and runtimes

Every ``measured`` value is computed from this run's flights and bounds; nothing is
copied from the paper. Claims are evaluated with numeric tolerances stated in each
entry's ``why`` and in ``docs/reproduce.md``.

How the figures are produced
----------------------------
* **Fig. 9, 10, 11, 12** come from *simulated* flights of the scenario (5 aircraft per
  layer, :class:`uamopt.sim.Simulator`, gradient CPF policy, layer switching on) in three
  configurations: airborne RIS; airborne RIS with the interferer (the scenario's, else
  the paper's 1 dBm at (800, 100)); stationary RIS (the scenario's position, else the
  paper's (400, 100)). One flight per phase scheme: ``continuous`` and ``fixed`` (Θ = 0)
  fly without the large-time-scale planner (the paper: the continuous shift "does not
  need" it; a fixed panel has no phases to align with the trajectory); each discrete
  resolution (π, π/2, π/3, π/4, π/6, π/12) flies with the P4 planner (PSO, the paper's
  method) at that resolution. The plotted rate is the mean over the served high-layer
  aircraft at each time. Fig. 10-12 show the discrete π/3 flights (the scenario's
  default scheme); the Fig. 10 claims use ``n_seeds_flights`` seeds (simulator seed and
  generator seed both ``seed + s``).
* **Fig. 13** is a study (:mod:`uamopt.study`, kind ``simulate``, backend ``pso``): for
  each size N in (5, 20, 30, 50) aircraft per layer and each placement seed one instance
  file, swept over ``layer_switching.enabled`` in {true, false}. N = 5 is the scenario's
  own fleet (the paper's: 150 m apart in [0, 2000] m, jitter 15 m). Larger N cannot fit in 2000 m without starting
  in conflict (d_safe = 72 / 112 m at 45 / 60 m/s), so the layer is packed at
  ``spacing_n = max(150 * 5 / N, 1.1 d_safe(v_n))`` with jitter ``min(15, (spacing_n -
  d_safe)/4)`` and the airspace extended to leave the last aircraft the paper's 1350 m of
  run-out: the traffic density rises from 5 to 20 per layer and then stays at 1.1 d_safe
  (the layer's conflict-free capacity); 30 and 50 are longer platoons. The curve per (N,
  switching) pools the conflict episodes of all seeds (IPR = (Σ n_cfl - Σ n_int)/Σ n_cfl;
  t_dur(IPR=1) = the longest episode over the seeds).

Profiles
--------
``quick=False`` uses :data:`FULL`, ``quick=True`` :data:`QUICK`; tests pass
``profile=TINY`` (seconds per group, not for results). A profile sets flight lengths,
seed counts and the delay report's ``quick`` flag, never a model parameter.
"""

from __future__ import annotations

import json
import math
import os
import platform
import time
from collections.abc import Callable, Iterable
from concurrent.futures import ProcessPoolExecutor
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

from uamopt.io import atomic_savefig, atomic_write_csv, atomic_write_json, atomic_write_text
from uamopt.scenario import Scenario, from_mapping
from uamopt.scenario import default as default_scenario
from uamopt.sim.state import SWITCHING

__all__ = ["FULL", "QUICK", "TINY", "Profile", "reproduce", "scheme_cases", "config_scenario",
           "fly", "fig8_claims", "fig9_claims", "fig10_claims", "fig11_claims",
           "fig12_claims", "fig13_claims", "fig13_fleet", "run_fig13", "FIGURES"]

# ----------------------------------------------------------------------- profiles


@dataclass(frozen=True)
class Profile:
    """Run size. Times in s. Only sizes and seeds, never a model parameter."""

    name: str
    flight_s: float  # Fig. 9-12 flights
    n_seeds_flights: int  # seeds of the pi/3 flights behind the Fig. 10 claims
    fig13_flight_s: float
    fig13_seeds: int
    delay_quick: bool
    fig13_sizes: tuple[int, ...] = (5, 20, 30, 50)
    planner: str = "pso"  # the paper's large-time-scale method


FULL = Profile("full", flight_s=30.0, n_seeds_flights=10, fig13_flight_s=30.0, fig13_seeds=10,
               delay_quick=False)
QUICK = Profile("quick", flight_s=20.0, n_seeds_flights=5, fig13_flight_s=20.0, fig13_seeds=3,
                delay_quick=True)
TINY = Profile("tiny", flight_s=5.0, n_seeds_flights=2, fig13_flight_s=4.0, fig13_seeds=1,
               delay_quick=True)

# --------------------------------------------------------------------- constants
# Fig. 9's schemes; docs/assumptions.md A7: the paper's duplicate "pi/3" is read as pi/2.
RESOLUTIONS: dict[str, float] = {"pi": 1.0, "pi/2": 1 / 2, "pi/3": 1 / 3, "pi/4": 1 / 4,
                                 "pi/6": 1 / 6, "pi/12": 1 / 12}
SCHEMES: tuple[str, ...] = ("continuous", "fixed", *(f"discrete {r}" for r in RESOLUTIONS))
FINE = ("discrete pi/3", "discrete pi/4", "discrete pi/6", "discrete pi/12")  # "<= pi/3"
DEFAULT_SCHEME = "discrete pi/3"  # the scheme of the Fig. 10-12 flights
CONFIGS: tuple[str, ...] = ("airborne", "interference", "stationary")
CONFIG_TITLES = {"airborne": "(a) airborne RIS", "interference": "(b) airborne RIS + interference",
                 "stationary": "(c) stationary RIS"}
PAPER_INTERFERER = ((800.0, 100.0), 1.0)
PAPER_STATIONARY = (400.0, 100.0)

# Tolerances of the verdicts (docs/reproduce.md). All stated in the entries' "why".
CLOSE_PCT = 5.0  # "close": time-mean rate within 5 % of the reference
SPEED_PCT = 5.0  # "roughly 45 / 60 m/s": time-mean layer speed within 5 %
VERTICAL_PCT = 5.0  # "close to zero": mean |v_y| below 5 % of mean |v_x|
DIP_M = 100.0  # the dip is "near the interferer": carrier within 100 m of it
FEW_FRACTION = 0.2  # "few aircraft switch": 0 < switches per flight <= 20 % of the fleet
SETTLE_S = 3.0  # "settles after ~2 s": settling time (10 % band) at most 3 s
BAND = 0.10  # settling band, fraction of the trace's maximum
TO_ZERO = 0.05  # "converges to 0": final value below 5 % of the trace's maximum
TDUR_TOL_S = 0.1  # t_dur values match within one step (0.1 s)
PCT_TOL = 10.0  # percentages match within 10 percentage points
CV_RATIO = 2.0  # "fixed phase changes intensely": CV at least twice the continuous's

FIGURES: tuple[str, ...] = ("fig8/fig8.png", "fig9.png", "fig10.png", "fig11.png", "fig12.png",
                            "fig13.png")

Claim = dict[str, Any]


def _claim(claim: str, paper: Any, measured: Any, holds: bool, why: str) -> Claim:
    if isinstance(measured, float) and not math.isfinite(measured):
        measured = None  # JSON has no NaN; "why" says what is missing
    return {"claim": claim, "paper": paper, "measured": measured, "holds": bool(holds), "why": why}


# --------------------------------------------------------------------- scenarios
def _mapping(sc: Scenario) -> dict[str, Any]:
    from uamopt.study.spec import instance_mapping

    return instance_mapping(sc)


def _override(sc: Scenario, **sections: dict[str, Any]) -> Scenario:
    """``sc`` with section fields replaced (validated again)."""
    data = _mapping(sc)
    for sec, fields in sections.items():
        if fields is None:
            data.pop(sec, None)
            continue
        cur = data.get(sec) if isinstance(data.get(sec), dict) else {}
        data[sec] = {**cur, **fields}
    return from_mapping(data, source="reproduce")


def config_scenario(sc: Scenario, config: str) -> Scenario:
    """The scenario of one Fig. 9/10 configuration (``airborne``, ``interference``,
    ``stationary``); the interferer and stationary position come from ``sc`` if it
    has them, else from the paper's Table."""
    if config == "airborne":
        return _override(sc, ris={"mounting": "airborne"}, interference=None)
    if config == "interference":
        jam = ({"position_m": list(sc.interference.position_m), "power_dbm": sc.interference.power_dbm}
               if sc.interference is not None else
               {"position_m": list(PAPER_INTERFERER[0]), "power_dbm": PAPER_INTERFERER[1]})
        return _override(sc, ris={"mounting": "airborne"}, interference=jam)
    if config == "stationary":
        pos = sc.ris.stationary_position_m or PAPER_STATIONARY
        return _override(sc, ris={"mounting": "stationary", "stationary_position_m": list(pos)},
                         interference=None)
    raise ValueError(f"unknown configuration {config!r}")


def scheme_cases(sc: Scenario, scheme: str, planner: str) -> tuple[Scenario, str]:
    """(scenario, planner) of one Fig. 9 phase scheme: continuous and fixed fly without
    the large-time-scale planner, the discrete resolutions with it."""
    if scheme in ("continuous", "fixed"):
        return _override(sc, ris={"phase_scheme": scheme}), "none"
    xi = RESOLUTIONS[scheme.removeprefix("discrete ")]
    return _override(sc, ris={"phase_scheme": "discrete", "resolution_xi": xi}), planner


# ----------------------------------------------------------------------- flights
@dataclass
class Flight:
    """What the figures and claims need from one flight (a thin copy of the SimLog)."""

    config: str
    scheme: str
    seed: int
    t_s: np.ndarray
    pos: np.ndarray  # [T, N, 2]
    vel: np.ndarray
    layer: np.ndarray
    sw_state: np.ndarray
    active: np.ndarray
    server: np.ndarray
    rate_bps: np.ndarray  # [T, N]
    rate_noint_bps: np.ndarray  # same pairs and positions, interference removed
    force: np.ndarray  # [T, N, 2]
    force_goal: np.ndarray
    fields: np.ndarray  # [T, N, 5]
    weights: np.ndarray  # [5]
    n_switch_starts: int
    switch_start_t: list[float]
    wall_s: float

    @property
    def in_layer(self) -> np.ndarray:
        """``[T, N]``: active and flying in a layer (not on a switch profile)."""
        return self.active & (self.sw_state != SWITCHING)


def _fly_one(args: tuple[dict[str, Any], str, str, int, str, float]) -> Flight:
    """One flight (runs in a worker process; arguments are plain data)."""
    from uamopt.control.cpf_gradient import field_weights
    from uamopt.formulations._common import channel_params_from
    from uamopt.physics.channel import data_rate
    from uamopt.sim import Simulator
    from uamopt.sim.planner import STATIONARY

    data, config, scheme, seed, planner, duration = args
    data = {**data, "time": {**data.get("time", {}), "duration_s": duration}}
    data["aircraft"] = _with_generator_seed(data["aircraft"], seed)
    sc = from_mapping(data, source=f"{config}/{scheme}")
    t0 = time.perf_counter()
    log = Simulator(sc, planner=planner, seed=seed).run()
    wall = time.perf_counter() - t0
    noint = log.rate_bps.copy()
    if sc.interference is not None:  # the same pairs at the same positions, no interferer
        kk, ii = np.nonzero(np.isfinite(log.rate_bps))
        srv = log.server[kk, ii]
        ris = np.where((srv == STATIONARY)[:, None],
                       np.asarray(sc.ris.stationary_position_m or (0.0, 0.0), float),
                       log.pos[kk, np.maximum(srv, 0)])
        noint[kk, ii] = data_rate(np.asarray(sc.base_station.position_m, float), ris,
                                  log.pos[kk, ii], channel_params_from(sc), sc.ris.phase_scheme,
                                  sc.ris.resolution_rad, None)
    starts = [e for e in log.events if e["type"] == "start"]
    return Flight(config, scheme, seed, log.t_s, log.pos, log.vel, log.layer, log.sw_state,
                  log.active, log.server, log.rate_bps, noint, log.force, log.force_goal,
                  log.fields, field_weights(sc), len(starts), [float(e["t_s"]) for e in starts],
                  wall)


def _with_generator_seed(aircraft: dict[str, Any], seed: int) -> dict[str, Any]:
    if aircraft.get("generator") is not None:
        return {**aircraft, "generator": {**aircraft["generator"], "seed": int(seed)}}
    return aircraft


def _pool_map(fn: Callable[[Any], Any], items: list[Any], workers: int) -> list[Any]:
    if workers <= 1 or len(items) <= 1:
        return [fn(x) for x in items]
    import multiprocessing

    ctx = multiprocessing.get_context("spawn")  # no fork of a process holding threads
    with ProcessPoolExecutor(max_workers=min(workers, len(items)), mp_context=ctx) as ex:
        return list(ex.map(fn, items))


def fly(sc: Scenario, jobs: Iterable[tuple[str, str, int]], *, duration_s: float,
        planner: str = "pso", workers: int = 1) -> dict[tuple[str, str, int], Flight]:
    """Fly each (config, scheme, seed) job of ``sc``; returns the flights by job."""
    jobs = list(jobs)
    args = []
    for config, scheme, seed in jobs:
        s, p = scheme_cases(config_scenario(sc, config), scheme, planner)
        args.append((_mapping(s), config, scheme, int(seed), p, float(duration_s)))
    return dict(zip(jobs, _pool_map(_fly_one, args, workers), strict=True))


# ------------------------------------------------------------------ Fig. 9 claims
def _fleet_rate(f: Flight, noint: bool = False) -> np.ndarray:
    """Mean over the served high-layer aircraft at each sample [Mb/s] (NaN: nobody)."""
    r = (f.rate_noint_bps if noint else f.rate_bps) / 1e6
    with np.errstate(all="ignore"):
        cnt = np.sum(np.isfinite(r), axis=1)
        return np.where(cnt > 0, np.nansum(r, axis=1) / np.maximum(cnt, 1), np.nan)


def _tmean(x: np.ndarray) -> float:
    x = x[np.isfinite(x)]
    return float(x.mean()) if x.size else math.nan


def fig9_claims(flights: dict[tuple[str, str, int], Flight], seed: int,
                jammer: tuple[float, float] = PAPER_INTERFERER[0]) -> list[Claim]:
    """Fig. 9's claims from the seed-``seed`` flight of every (configuration, scheme);
    ``jammer`` is the interferer's position [m]."""
    mean = {(c, s): _tmean(_fleet_rate(flights[(c, s, seed)])) for c in CONFIGS for s in SCHEMES}
    out: list[Claim] = []
    disc = [s for s in SCHEMES if s.startswith("discrete")]
    gaps = {s: mean[("airborne", s)] - mean[("airborne", "fixed")] for s in disc}
    worst = min(gaps, key=lambda s: gaps[s])
    out.append(_claim(
        "Fig. 9(a): every discrete phase scheme outperforms the fixed phase Θ = 0 (airborne RIS)",
        "discrete > fixed", gaps[worst], gaps[worst] > 0,
        f"measured = min over resolutions of (time-mean rate discrete - fixed) [Mb/s], worst "
        f"{worst}; fixed {mean[('airborne', 'fixed')]:.2f}, continuous "
        f"{mean[('airborne', 'continuous')]:.2f} Mb/s; holds if > 0"))
    spread = (max(mean[("airborne", s)] for s in disc) - min(mean[("airborne", s)] for s in disc))
    spread_pct = 100 * spread / mean[("airborne", "continuous")]
    out.append(_claim(
        "Fig. 9(a): the discrete phase schemes' rates are close to each other",
        "close", spread_pct, spread_pct <= CLOSE_PCT,
        f"measured = (max - min) of the discrete schemes' time-mean rates, % of the continuous "
        f"rate (pi: {mean[('airborne', 'discrete pi')]:.2f}, pi/12: "
        f"{mean[('airborne', 'discrete pi/12')]:.2f} Mb/s); close means <= {CLOSE_PCT:g} %"))
    for config, tag in (("airborne", "a"), ("interference", "b"), ("stationary", "c")):
        cont = _fleet_rate(flights[(config, "continuous", seed)])
        short = {s: 100 * (1 - mean[(config, s)] / mean[(config, "continuous")]) for s in FINE}
        w = max(short, key=lambda s: short[s])
        corr = []
        for s in FINE:
            r = _fleet_rate(flights[(config, s, seed)])
            ok = np.isfinite(r) & np.isfinite(cont)
            corr.append(float(np.corrcoef(r[ok], cont[ok])[0, 1]) if ok.sum() > 2 else math.nan)
        out.append(_claim(
            f"Fig. 9({tag}): with resolution <= pi/3 the discrete rate is close to the continuous "
            f"rate ({CONFIG_TITLES[config][4:]})",
            "close", short[w], short[w] <= CLOSE_PCT,
            f"measured = max over pi/3, pi/4, pi/6, pi/12 of the time-mean shortfall vs "
            f"continuous [%] (worst {w}); close means <= {CLOSE_PCT:g} %; correlation of the "
            f"time series with the continuous one {min(corr):.3f}..{max(corr):.3f}"))
    rel = {s: 100 * (mean[("interference", s)] / mean[("airborne", s)] - 1) for s in SCHEMES}
    w = max(rel, key=lambda s: rel[s])
    out.append(_claim(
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
    out.append(_claim(
        "Fig. 9(b): the rate dips when the RIS carrier passes near the interference source",
        "dip near (800, 100), [10 s, 12 s]", med, bool(dists) and med <= DIP_M,
        f"measured = median over served aircraft of the carrier-interferer distance [m] at the "
        f"minimum of rate(with)/rate(without) along the {DEFAULT_SCHEME} flight (dips at t = "
        f"{', '.join(f'{t:.1f}' for t in times)} s); holds if <= {DIP_M:g} m (our start "
        "positions differ from the paper's, so the dip time is not compared)"))
    cv = {}
    for s in ("fixed", "continuous"):
        r = _fleet_rate(flights[("stationary", s, seed)])
        r = r[np.isfinite(r)]
        cv[s] = float(np.std(r) / np.mean(r)) if r.size else math.nan
    ratio_cv = cv["fixed"] / cv["continuous"] if cv["continuous"] > 0 else math.nan
    out.append(_claim(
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
        _claim("Fig. 10(a): few aircraft perform layer switching (airborne RIS)", "few",
               mean["airborne"], 0 < mean["airborne"] <= few,
               f"measured = mean {starts['airborne']}{tail}; 'few' means > 0 and <= "
               f"{FEW_FRACTION:.0%} of the {n_ac} aircraft"),
        # measured is the count with interference, not the difference: in this model the
        # difference is structurally 0 (see why), and a constant would not show it is computed
        _claim("Fig. 10(b): interference increases the number of layer switches",
               f"more than without ({mean['airborne']:g})", mean["interference"],
               mean["interference"] > mean["airborne"],
               f"measured = mean with interference {starts['interference']}, compared with the "
               f"mean without {starts['airborne']}{tail}; holds if larger. The interferer enters "
               "only the rate: P4 (a phase-lattice problem) and the best-capacity assignment "
               "give the same goals, so the flights coincide unless the pairing changes"),
        _claim("Fig. 10(c): a stationary RIS gives no layer switching", 0, mean["stationary"],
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
        m = _tmean(per_t)
        dev = 100 * abs(m / speeds[n] - 1)
        paper_v = {1: 45, 2: 60}[n]
        out.append(_claim(f"Fig. 11(a): the {name}-layer aircraft fly at roughly {paper_v} m/s",
                          speeds[n], m, dev <= SPEED_PCT,
                          f"measured = time-mean of the layer-mean horizontal speed [m/s] of the "
                          f"aircraft flying in layer {n}, {dev:.1f} % off the scenario's expected "
                          f"{speeds[n]:g} m/s; holds within {SPEED_PCT:g} %"))
    act = f.active
    vy = np.abs(f.vel[..., 1])[act]
    vx = np.abs(f.vel[..., 0])[act]
    pct = 100 * float(vy.mean() / vx.mean())
    out.append(_claim("Fig. 11(b): the vertical velocities are close to zero", "≈ 0", pct,
                      pct <= VERTICAL_PCT,
                      f"measured = mean |v_y| / mean |v_x| over every active aircraft and sample "
                      f"[%] (max |v_y| {float(vy.max()):.2f} m/s); holds if <= {VERTICAL_PCT:g} %"))
    n37 = sum(1 for g in flights_for_switch for t in g.switch_start_t if 3.0 <= t <= 7.0)
    out.append(_claim("Fig. 11: some aircraft switch layers between 3 s and 7 s", "some", n37,
                      n37 > 0, f"measured = switch starts in [3, 7] s summed over the "
                               f"{len(flights_for_switch)} airborne {DEFAULT_SCHEME} flights; "
                               "holds if > 0"))
    return out


# ----------------------------------------------------------------- Fig. 12 claims
def _fleet_norm(f: Flight, vec: np.ndarray) -> np.ndarray:
    """Mean over in-layer aircraft of ||vec|| at each sample."""
    inl = f.in_layer
    v = np.where(inl, np.linalg.norm(vec, axis=-1), np.nan)
    with np.errstate(all="ignore"):
        return np.nanmean(v, axis=1)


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
    tot = _fleet_norm(f, f.force)
    ng = _fleet_norm(f, f.force - f.force_goal)
    goal = _fleet_norm(f, f.force_goal)
    ts, final = _settling(f.t_s, tot)
    q = slice(int(0.75 * tot.size), None)
    ng_ratio = _tmean(ng[q]) / float(np.nanmax(ng)) if np.nanmax(ng) > 0 else 0.0
    share = _tmean(goal[q]) / _tmean(tot[q]) if _tmean(tot[q]) > 0 else math.nan
    return [
        _claim("Fig. 12(a): the total force fluctuates for ~2 s, then settles to a stable value",
               2.0, ts, ts <= SETTLE_S,
               f"measured = settling time [s] of the fleet-mean |force| (stays within "
               f"{BAND:.0%} of its maximum around its final value {final:.3g} m/s^2); holds if "
               f"<= {SETTLE_S:g} s"),
        _claim("Fig. 12(b): without the goal field the total force converges to 0", 0.0, ng_ratio,
               ng_ratio <= TO_ZERO,
               f"measured = mean over the last quarter of the fleet-mean |force - goal force| / "
               f"its maximum over the flight; holds if <= {TO_ZERO:g}"),
        _claim("Fig. 12(a, b): the settled total force is the goal field's", "goal field", share,
               bool(abs(share - 1) <= TO_ZERO),
               f"measured = mean |goal force| / mean |force| over the last quarter; holds if "
               f"within {TO_ZERO:g} of 1 (> 1: the other fields oppose the goal field)"),
    ]


# ------------------------------------------------------------------------ Fig. 13
def fig13_fleet(sc: Scenario, n: int, seed: int) -> tuple[list[dict[str, Any]], float]:
    """Aircraft list and airspace end [m] of the Fig. 13 instance with ``n`` per layer
    (see the module docstring). N = 5 keeps the scenario's generator spacing."""
    from uamopt.sim.state import d_safe_of

    g = sc.aircraft.generator
    base_s = g.spacing_m if g is not None else 150.0
    base_j = g.jitter_m if g is not None else 15.0
    base_n = g.n_per_layer if g is not None else 5
    x0 = g.x0_m if g is not None else 50.0
    layers = g.layers if g is not None else (1, 2)
    rng = np.random.default_rng(seed)
    out, last = [], x0
    for layer in layers:
        v = sc.layers.speeds_mps[layer]
        ds = float(d_safe_of(np.array([v]), sc)[0])
        if n <= base_n:  # the scenario's own fleet (the paper's 5 per layer)
            s, j = base_s, base_j
        else:  # packed into the same length, but never below 1.1 d_safe
            s = max(base_s * base_n / n, 1.1 * ds)
            j = min(base_j, 0.25 * (s - ds))
        xs = x0 + s * np.arange(n) + rng.uniform(-j, j, n)
        last = max(last, float(xs[-1]))
        out += [{"x_m": round(float(x), 3), "layer": int(layer)} for x in xs]
    run_out = sc.airspace.x_max_m - (x0 + (base_n - 1) * base_s)  # the paper's 1350 m
    return out, max(sc.airspace.x_max_m, last + run_out)


def _toml_value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (int, float)):
        return repr(float(v)) if isinstance(v, float) else str(v)
    if isinstance(v, str):
        return json.dumps(v)
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    raise TypeError(f"cannot write {type(v).__name__} to TOML")


def _toml(data: dict[str, Any]) -> str:
    """Minimal TOML writer for scenario mappings (scalars, arrays, tables, arrays of tables)."""
    lines: list[str] = []
    tables: list[tuple[str, dict[str, Any]]] = []
    aot: list[tuple[str, list[dict[str, Any]]]] = []
    for k, v in data.items():
        if v is None:
            continue
        if isinstance(v, dict):
            tables.append((k, v))
        elif isinstance(v, list) and v and all(isinstance(x, dict) for x in v):
            aot.append((k, v))
        else:
            lines.append(f"{k} = {_toml_value(v)}")

    def emit(prefix: str, tbl: dict[str, Any]) -> None:
        scal = {k: v for k, v in tbl.items() if v is not None and not isinstance(v, dict)
                and not (isinstance(v, list) and v and all(isinstance(x, dict) for x in v))}
        lines.append(f"\n[{prefix}]")
        lines.extend(f"{k} = {_toml_value(v)}" for k, v in scal.items())
        for k, v in tbl.items():
            if isinstance(v, dict):
                emit(f"{prefix}.{k}", v)
            elif isinstance(v, list) and v and all(isinstance(x, dict) for x in v):
                for row in v:
                    lines.append(f"\n[[{prefix}.{k}]]")
                    lines.extend(f"{kk} = {_toml_value(vv)}" for kk, vv in row.items()
                                 if vv is not None)

    for k, v in tables:
        emit(k, v)
    for k, rows in aot:
        for row in rows:
            lines.append(f"\n[[{k}]]")
            lines.extend(f"{kk} = {_toml_value(vv)}" for kk, vv in row.items() if vv is not None)
    return "\n".join(lines) + "\n"


def write_fig13_study(sc: Scenario, folder: Path, profile: Profile, seed: int) -> Path:
    """Write the Fig. 13 study (instances and study file) into ``folder``; returns the
    study file. Deterministic bytes, so a re-run finds the same study identity."""
    inst_dir = folder / "instances"
    labels = []
    for n in profile.fig13_sizes:
        for s in range(seed, seed + profile.fig13_seeds):
            data = _mapping(sc)
            ac, x_max = fig13_fleet(sc, n, s)
            data["aircraft"] = {"list": ac}
            data["airspace"] = {**data["airspace"], "x_max_m": float(x_max)}
            data["time"] = {**data["time"], "duration_s": float(profile.fig13_flight_s)}
            data["name"] = f"fig13-n{n}-s{s}"
            data.pop("netcalc", None)  # not used by the simulator; keeps the files short
            label = f"instances/n{n:03d}-s{s}.toml"
            path = inst_dir / Path(label).name
            text = _toml(data)
            if not path.is_file() or path.read_text(encoding="utf-8") != text:
                atomic_write_text(path, text)
            labels.append(label)
    study = (f'schema = "uamopt.study/1"\nname = "fig13-{profile.name}"\n'
             f'description = "Fig. 13: IPR vs t_dur per fleet size, with and without layer '
             f'switching"\nkind = "simulate"\ninstances = {_toml_value(labels)}\n'
             f'seeds = [{int(seed)}]\nbackends = [{json.dumps(profile.planner)}]\n\n[grid]\n'
             f'"layer_switching.enabled" = [true, false]\n')
    path = folder / "study.toml"
    if not path.is_file() or path.read_text(encoding="utf-8") != study:
        atomic_write_text(path, study)
    return path


def run_fig13(sc: Scenario, folder: Path, profile: Profile, seed: int, *,
              workers: int | None, progress: bool) -> dict[tuple[int, bool], dict[str, Any]]:
    """Run (or resume) the Fig. 13 study; returns pooled results per (N, switching):
    ``n_conflicts``, ``ipr`` {t_dur: IPR}, ``t_dur_ipr1_s``, ``per_seed`` t_dur values."""
    from uamopt.study import load_study, run
    from uamopt.study.sweep import expand, load_done

    study = load_study(write_fig13_study(sc, folder, profile, seed))
    res_dir = folder / "results"
    run(study, res_dir, workers=workers, progress=progress)
    recs = load_done(res_dir, expand(study))
    pooled: dict[tuple[int, bool], dict[str, Any]] = {}
    for case in expand(study):
        r = recs.get(case.case_id)
        if r is None or r.get("status") != "ok":
            raise RuntimeError(f"Fig. 13 case {case.case_id} ({case.instance}) did not finish: "
                               f"{(r or {}).get('message')}")
        n = int(Path(case.instance).stem.split("-")[0][1:])
        sw = bool(dict(case.grid)["layer_switching.enabled"])
        m = r["metrics"]
        p = pooled.setdefault((n, sw), {"n_conflicts": 0, "ipr_num": {}, "per_seed": [],
                                        "switches": 0})
        nc = int(m["n_conflicts"])
        p["n_conflicts"] += nc
        p["per_seed"].append(float(m["t_dur_ipr1_s"]))
        p["switches"] += int(m.get("n_layer_switches_started", 0))
        for key, v in m.items():
            if key.startswith("ipr.") and key.count(".") == 2:
                td = key[4:]
                p["ipr_num"][td] = p["ipr_num"].get(td, 0.0) + nc * float(v)
    for p in pooled.values():
        nc = p["n_conflicts"]
        p["ipr"] = {td: (v / nc if nc else 1.0) for td, v in sorted(p.pop("ipr_num").items(),
                                                                   key=lambda kv: float(kv[0]))}
        p["t_dur_ipr1_s"] = round(max(p["per_seed"]), 6)
    return pooled


def fig13_claims(pooled: dict[tuple[int, bool], dict[str, Any]]) -> list[Claim]:
    sizes = sorted({n for n, _ in pooled})
    t = {k: v["t_dur_ipr1_s"] for k, v in pooled.items()}
    n0 = min(sizes)
    out: list[Claim] = []
    desc = "; ".join(f"N={n}: {t[(n, True)]:.1f} s with / {t[(n, False)]:.1f} s without "
                     f"({pooled[(n, True)]['n_conflicts']}/{pooled[(n, False)]['n_conflicts']} "
                     "conflicts)" for n in sizes)
    out.append(_claim(f"Fig. 13: t_dur(IPR=1) = 0.3 s with {n0} aircraft per layer (layer switching)",
                      0.3, t[(n0, True)], abs(t[(n0, True)] - 0.3) <= TDUR_TOL_S + 1e-9,
                      f"measured = longest conflict episode over the seeds [s], pooled curve; "
                      f"holds within {TDUR_TOL_S:g} s. {desc}"))
    red = {n: (100 * (1 - t[(n, True)] / t[(n, False)]) if t[(n, False)] > 0 else math.nan)
           for n in sizes}
    why66 = (f"measured = 100 (1 - t_dur(IPR=1) with / without switching) at N = {n0} [%] "
             f"(with {t[(n0, True)]:.1f} s, without {t[(n0, False)]:.1f} s"
             + ("; no conflict without switching, so no reduction is defined" if t[(n0, False)] == 0
                else "") + f"); holds within {PCT_TOL:g} points")
    ok66 = math.isfinite(red[n0]) and abs(red[n0] - 66.0) <= PCT_TOL
    out.append(_claim(f"Fig. 13: with {n0} per layer, layer switching shortens t_dur(IPR=1) by 66 %",
                      66.0, red[n0], ok66, why66))
    out.append(_claim("Abstract: the time of safe separation restoration is lessened by 66 %",
                      66.0, red[n0], ok66, why66 + " (the same measurement as Fig. 13's)"))
    if 20 in sizes:
        out.append(_claim("Fig. 13: the airline is not saturated below 20 per layer "
                          "(t_dur(IPR=1) < 0.8 s at 20)", "< 0.8", t[(20, True)],
                          t[(20, True)] < 0.8, "measured = t_dur(IPR=1) at N = 20 with switching"
                                               " [s]; holds if < 0.8 s"))
    big = [n for n in sizes if n >= 30]
    if big:
        lo = min(t[(n, True)] for n in big)
        out.append(_claim("Fig. 13: t_dur(IPR=1) >= 0.8 s above 30 aircraft per layer", 0.8, lo,
                          lo >= 0.8 - 1e-9,
                          f"measured = min over N in {big} of t_dur(IPR=1) with switching [s] "
                          "(the paper's panels (c), (d)); holds if >= 0.8 s"))
    diff = {n: t[(n, True)] - t[(n, False)] for n in sizes}
    w = max(diff, key=lambda n: diff[n])
    out.append(_claim("Fig. 13: layer switching reduces t_dur(IPR=1) at every fleet size", "< 0",
                      diff[w], diff[w] < 0,
                      f"measured = max over N of (with - without switching) [s] (worst N = {w}); "
                      "holds if < 0"))
    return out


# ------------------------------------------------------------------------- Fig. 8
def fig8_claims(sc: Scenario, folder: Path, *, quick: bool, seed: int) -> list[Claim]:
    """Fig. 8 via :func:`uamopt.delay_report.write_delay_bounds`, its claims relabelled,
    the monotonicity claim given a numeric measurement, and the abstract's 40 %."""
    import csv

    from uamopt.delay_report import write_delay_bounds

    rep = write_delay_bounds(sc, folder, quick=quick, seed=seed)
    out: list[Claim] = []
    for c in rep["claims"]:
        c = dict(c)
        if isinstance(c["measured"], bool):  # the monotonicity check: give it a number
            with open(folder / "fig8_abc.csv", encoding="utf-8") as fh:
                rows = list(csv.DictReader(fh))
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
            c = _claim("Fig. 8: " + c["claim"], c["paper"], meas,
                       bool(c["holds"]) and bool(ratios) and meas > 1,
                       c["why"] + f"; measured = min over schemes of delay bound at the highest "
                                  f"/ lowest panel load at P = {eps:.2g} (> 1: grows)")
        else:
            c["claim"] = "Fig. 8: " + c["claim"]
        out.append(c)
    forty = next(c for c in out if "40 %" in c["claim"])
    out.append(_claim("Abstract: the communication load of the proposed scheme is 40 % higher",
                      40.0, forty["measured"], forty["holds"],
                      forty["why"] + " (the same measurement as Fig. 8's 40 % claim)"))
    return out


# ------------------------------------------------------------------------ figures
def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _save(fig, path: Path) -> Path:
    """Lay out ``fig``, write it to ``path`` atomically and close it."""
    fig.tight_layout()
    atomic_savefig(fig, path, dpi=110)
    _plt().close(fig)
    return path


def _plot_fig9(path: Path, flights: dict, seed: int) -> Path:
    plt = _plt()
    fig, axs = plt.subplots(1, 3, figsize=(16, 4.4))
    for ax, c in zip(axs, CONFIGS, strict=True):
        for s in SCHEMES:
            f = flights[(c, s, seed)]
            ax.plot(f.t_s, _fleet_rate(f), lw=2.0 if s == "continuous" else 1.0,
                    ls="--" if s == "fixed" else "-", label=s)
        ax.set(title=CONFIG_TITLES[c], xlabel="t [s]", ylabel="mean rate of served aircraft [Mb/s]")
        ax.grid(alpha=0.3)
    axs[0].legend(fontsize=7)
    fig.suptitle("Fig. 9: data rate BS -> high-layer aircraft during navigation (simulated flights)")
    return _save(fig, path)


def _plot_fig10(path: Path, flights: dict, seed: int, heights: tuple[float, ...]) -> Path:
    plt = _plt()
    fig, axs = plt.subplots(3, 1, figsize=(10, 9), sharex=True)
    for ax, c in zip(axs, CONFIGS, strict=True):
        f = flights[(c, DEFAULT_SCHEME, seed)]
        x = np.where(f.active, f.pos[..., 0], np.nan)
        h = np.where(f.active, f.pos[..., 1], np.nan)
        for i in range(x.shape[1]):
            ax.plot(x[:, i], h[:, i], lw=1.1)
        for hl in heights:
            ax.axhline(hl, color="0.8", ls="--", lw=0.8, zorder=0)
        ax.set(title=f"{CONFIG_TITLES[c]}: {f.n_switch_starts} switch(es) started",
               ylabel="height [m]")
    axs[-1].set_xlabel("x [m]")
    fig.suptitle(f"Fig. 10: trajectories ({DEFAULT_SCHEME}, seed {seed})")
    return _save(fig, path)


def _plot_fig11(path: Path, f: Flight) -> Path:
    plt = _plt()
    fig, axs = plt.subplots(1, 2, figsize=(12, 4))
    for i in range(f.pos.shape[1]):
        col = "tab:blue" if f.layer[0, i] == 1 else "tab:red"
        axs[0].plot(f.t_s, np.where(f.active[:, i], f.vel[:, i, 0], np.nan), color=col, lw=0.9)
        axs[1].plot(f.t_s, np.where(f.active[:, i], f.vel[:, i, 1], np.nan), color=col, lw=0.9)
    axs[0].set(title="(a) horizontal velocity (blue: started low, red: high)", xlabel="t [s]",
               ylabel="v_x [m/s]")
    axs[1].set(title="(b) vertical velocity", xlabel="t [s]", ylabel="v_y [m/s]")
    fig.suptitle(f"Fig. 11: airborne RIS, {DEFAULT_SCHEME}, seed {f.seed}")
    return _save(fig, path)


def _plot_fig12(path: Path, f: Flight) -> Path:
    plt = _plt()
    inl = f.in_layer
    w = f.weights
    panels = [("(a) |total force| [m/s^2]", np.linalg.norm(f.force, axis=-1)),
              ("(b) |total force without goal| [m/s^2]",
               np.linalg.norm(f.force - f.force_goal, axis=-1)),
              ("(c) repulsive w3 F_repu", w[2] * f.fields[..., 2]),
              ("(d) attractive w1 F_attr", w[0] * f.fields[..., 0]),
              ("(e) stable w2 F_stab", w[1] * f.fields[..., 1]),
              ("(f) layered w4 F_layer", w[3] * f.fields[..., 3])]
    fig, axs = plt.subplots(2, 3, figsize=(14, 7))
    for ax, (name, val) in zip(axs.ravel(), panels, strict=True):
        v = np.where(inl, val, np.nan)
        for i in range(v.shape[1]):
            ax.plot(f.t_s, v[:, i], lw=0.8)
        with np.errstate(all="ignore"):
            ax.plot(f.t_s, np.nanmean(v, axis=1), color="k", lw=2.0, label="fleet mean")
        ax.set(title=name, xlabel="t [s]")
        ax.title.set_fontsize(9)
    axs[0, 0].legend(fontsize=7)
    fig.suptitle(f"Fig. 12: composite potential field over time (airborne, {DEFAULT_SCHEME})")
    return _save(fig, path)


def _plot_fig13(path: Path, pooled: dict) -> Path:
    plt = _plt()
    sizes = sorted({n for n, _ in pooled})
    fig, axs = plt.subplots(1, len(sizes), figsize=(4.2 * len(sizes), 3.8), squeeze=False)
    for ax, n in zip(axs[0], sizes, strict=True):
        for sw, style in ((True, "-o"), (False, "--s")):
            p = pooled[(n, sw)]
            td = [float(k) for k in p["ipr"]]
            ax.plot(td, list(p["ipr"].values()), style, ms=3,
                    label=f"{'with' if sw else 'without'} switching: t_dur(IPR=1) = "
                          f"{p['t_dur_ipr1_s']:.1f} s ({p['n_conflicts']} conflicts)")
        ax.set(title=f"{n} aircraft per layer", xlabel="t_dur [s]", ylabel="IPR", ylim=(-0.02, 1.05))
        ax.legend(fontsize=7)
        ax.grid(alpha=0.3)
    fig.suptitle("Fig. 13: IPR vs duration threshold t_dur (pooled over seeds)")
    return _save(fig, path)


# ------------------------------------------------------------------------- report
def _fmt(v: Any) -> str:
    if isinstance(v, float):
        return f"{v:.4g}"
    return "—" if v is None else str(v)


def _report(out: Path, claims: list[Claim], params: dict[str, Any], timing: dict[str, float]
            ) -> str:
    n_ok = sum(c["holds"] for c in claims)
    lines = [
        "# Reproduction of Sec. V (`uamopt reproduce`)", "",
        f"Profile **{params['profile']['name']}**, seed {params['seed']}, "
        f"{params['workers']} worker(s); {n_ok} of {len(claims)} claims hold. "
        f"Total runtime {timing['total']:.0f} s. Every measured value below is computed by this "
        "run (`claims.json`); the paper's figures are empty boxes, so only its text is compared.",
        "", "## Claims", "", "| # | claim | paper | measured | holds | why |", "|---|---|---|---|---|---|"]
    for i, c in enumerate(claims, 1):
        why = c["why"].replace("|", "/")
        lines.append(f"| {i} | {c['claim']} | {_fmt(c['paper'])} | {_fmt(c['measured'])} | "
                     f"{'yes' if c['holds'] else '**no**'} | {why} |")
    lines += ["", "## Figures", ""]
    caps = {"fig8/fig8.png": "Fig. 8 a–d: delay bound vs failure probability, P{D > 1.5 s} vs load",
            "fig9.png": "Fig. 9 a–c: data rate per phase scheme (simulated flights)",
            "fig10.png": "Fig. 10 a–c: trajectories",
            "fig11.png": "Fig. 11 a–b: horizontal / vertical velocity",
            "fig12.png": "Fig. 12 a–f: composite potential field over time",
            "fig13.png": "Fig. 13: IPR vs t_dur per fleet size, with and without switching"}
    for fname in FIGURES:
        lines += [f"### {caps[fname]}", "", f"![{caps[fname]}]({fname})", ""]
    lines += ["## Parameters", "", "```json", json.dumps(params, indent=2, default=str), "```", "",
              "## Runtime [s]", "", "| part | seconds |", "|---|---|"]
    lines += [f"| {k} | {v:.1f} |" for k, v in timing.items()]
    lines += ["", "Method and tolerances: `docs/reproduce.md` and the `uamopt.reproduce` docstring."]
    return "\n".join(lines) + "\n"


# ----------------------------------------------------------------------- reproduce
def reproduce(out: Path, *, quick: bool, seed: int = 0, workers: int | None = None,
              progress: bool = True, profile: Profile | None = None,
              scenario: Scenario | None = None) -> dict[str, Any]:
    """Write every Sec. V figure, ``report.md`` and ``claims.json`` into ``out``.

    Parameters
    ----------
    out : results folder (created). Re-running into it resumes the Fig. 13 study.
    quick : :data:`QUICK` (a few minutes on 2 cores) instead of :data:`FULL`.
    seed : base seed; flights use ``seed .. seed + n - 1``.
    workers : processes for the flights and the study (default: the CPU count).
    progress : a progress bar for the study (stderr).
    profile : overrides ``quick`` (tests use :data:`TINY`).
    scenario : the base scenario (default: the paper preset).

    Returns
    -------
    dict
        ``{"claims": [...], "files": {...}, "timing_s": {...}, "profile": ...}``.
    """
    t_all = time.perf_counter()
    prof = profile or (QUICK if quick else FULL)
    sc = scenario or default_scenario()
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    nw = max(1, workers or os.cpu_count() or 1)
    timing: dict[str, float] = {}

    t0 = time.perf_counter()
    claims = fig8_claims(sc, out / "fig8", quick=prof.delay_quick, seed=seed)
    timing["fig8 (delay bounds + Monte Carlo)"] = time.perf_counter() - t0

    t0 = time.perf_counter()
    seeds = list(range(seed, seed + prof.n_seeds_flights))
    jobs = [(c, s, seed) for c in CONFIGS for s in SCHEMES]
    jobs += [(c, DEFAULT_SCHEME, s) for c in CONFIGS for s in seeds[1:]]
    flights = fly(sc, jobs, duration_s=prof.flight_s, planner=prof.planner, workers=nw)
    jam = config_scenario(sc, "interference").interference
    timing["fig9-12 flights"] = time.perf_counter() - t0
    rows = [(c, s, float(t), _fmt_rate(r)) for c in CONFIGS for s in SCHEMES
            for t, r in zip(flights[(c, s, seed)].t_s, _fleet_rate(flights[(c, s, seed)]),
                            strict=True)]
    files = {"fig9_rates": atomic_write_csv(out / "fig9_rates.csv",
                                            ["case", "scheme", "t_s", "mean_rate_mbps"], rows)}
    claims += fig9_claims(flights, seed, tuple(jam.position_m))
    claims += fig10_claims(flights, seeds)
    main = flights[("airborne", DEFAULT_SCHEME, seed)]
    claims += fig11_claims(main, [flights[("airborne", DEFAULT_SCHEME, s)] for s in seeds],
                           tuple(sc.layers.speeds_mps))
    claims += fig12_claims(main)
    files["fig9"] = _plot_fig9(out / "fig9.png", flights, seed)
    files["fig10"] = _plot_fig10(out / "fig10.png", flights, seed, tuple(sc.layers.heights_m))
    files["fig11"] = _plot_fig11(out / "fig11.png", main)
    files["fig12"] = _plot_fig12(out / "fig12.png", main)

    t0 = time.perf_counter()
    pooled = run_fig13(sc, out / "fig13", prof, seed, workers=nw, progress=progress)
    timing["fig13 study"] = time.perf_counter() - t0
    claims += fig13_claims(pooled)
    files["fig13"] = _plot_fig13(out / "fig13.png", pooled)
    atomic_write_json(out / "fig13" / "pooled.json",
                      [{"n_per_layer": n, "switching": sw, **v} for (n, sw), v in sorted(pooled.items())])

    timing["total"] = time.perf_counter() - t_all
    params = {"profile": asdict(prof), "seed": seed, "workers": nw,
              "flight_wall_s": round(sum(f.wall_s for f in flights.values()), 2),
              "scenario": _mapping(sc), "machine": f"{platform.machine()}, {os.cpu_count()} CPUs, "
                                                    f"Python {platform.python_version()}"}
    files["claims"] = atomic_write_json(out / "claims.json", claims)
    files["report"] = atomic_write_text(out / "report.md", _report(out, claims, params, timing))
    files["fig8"] = out / "fig8" / "fig8.png"
    return {"claims": claims, "files": {k: str(v) for k, v in files.items()},
            "timing_s": {k: round(v, 2) for k, v in timing.items()}, "profile": prof.name}


def _fmt_rate(r: float) -> str:
    return "" if not math.isfinite(r) else f"{r:.6g}"
