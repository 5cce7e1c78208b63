"""The Fig. 9-12 flights: one simulated flight per (configuration, scheme, seed), run
in worker processes, and the fleet summaries the claims and figures read."""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from typing import Any

import numpy as np

from uamopt.fleet import SWITCHING
from uamopt.io import mbps
from uamopt.scenario import Scenario, from_mapping
from uamopt.study.reproduce.config import config_scenario, scheme_cases
from uamopt.study.spec import instance_mapping
from uamopt.study.sweep import pool_map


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


def fly_one(args: tuple[dict[str, Any], str, str, int, str, float]) -> Flight:
    """One flight (runs in a worker process; arguments are plain data)."""
    from uamopt.control.planner import STATIONARY
    from uamopt.params import channel_params_from, field_weights
    from uamopt.physics.channel import data_rate
    from uamopt.sim import Simulator

    data, config, scheme, seed, planner, duration = args
    data = {**data, "time": {**data.get("time", {}), "duration_s": duration}}
    data["aircraft"] = with_generator_seed(data["aircraft"], seed)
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


def with_generator_seed(aircraft: dict[str, Any], seed: int) -> dict[str, Any]:
    if aircraft.get("generator") is not None:
        return {**aircraft, "generator": {**aircraft["generator"], "seed": int(seed)}}
    return aircraft


def fly(sc: Scenario, jobs: Iterable[tuple[str, str, int]], *, duration_s: float,
        planner: str = "pso", workers: int = 1, done: Callable[[], None] | None = None
        ) -> dict[tuple[str, str, int], Flight]:
    """Fly each (config, scheme, seed) job of ``sc``; returns the flights by job
    (``done()`` after each flight: a progress bar)."""
    jobs = list(jobs)
    args = []
    for config, scheme, seed in jobs:
        s, p = scheme_cases(config_scenario(sc, config), scheme, planner)
        args.append((instance_mapping(s), config, scheme, int(seed), p, float(duration_s)))
    return dict(zip(jobs, pool_map(fly_one, args, workers, done), strict=True))


def fleet_rate(f: Flight, noint: bool = False) -> np.ndarray:
    """Mean over the served high-layer aircraft at each sample [Mb/s] (NaN: nobody)."""
    r = mbps(f.rate_noint_bps if noint else f.rate_bps)
    with np.errstate(all="ignore"):
        cnt = np.sum(np.isfinite(r), axis=1)
        return np.where(cnt > 0, np.nansum(r, axis=1) / np.maximum(cnt, 1), np.nan)


def tmean(x: np.ndarray) -> float:
    x = x[np.isfinite(x)]
    return float(x.mean()) if x.size else math.nan


def fleet_norm(f: Flight, vec: np.ndarray) -> np.ndarray:
    """Mean over in-layer aircraft of ||vec|| at each sample."""
    inl = f.in_layer
    v = np.where(inl, np.linalg.norm(vec, axis=-1), np.nan)
    with np.errstate(all="ignore"):
        return np.nanmean(v, axis=1)
