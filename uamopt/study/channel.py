"""The channel alone along a straight pass: data rate against time per phase scheme (Fig. 9).

One low-layer RIS aircraft and one high-layer aircraft fly straight at their layers'
expected speeds from the scenario's first aircraft of each layer, for the scenario's
duration, sampled every Δt. Three cases, as in Fig. 9: (a) airborne RIS, (b) airborne
RIS with the interferer (the scenario's, else the paper's 1 dBm at (800, 100)),
(c) stationary RIS (the scenario's position, else the paper's (400, 100)). No
trajectory optimisation here: this is the channel alone (the simulator adds P4).
"""

from __future__ import annotations

import numpy as np

from uamopt.params import channel_params_from as channel_params
from uamopt.params import interferer_from as interferer
from uamopt.physics.channel import Interferer, rate_timeseries
from uamopt.scenario import Scenario

# Fig. 9's schemes; docs/assumptions.md A7: the paper lists "pi, pi/3, pi/3, ..."; we read pi/2.
RESOLUTIONS = {"pi": 1.0, "pi/2": 1 / 2, "pi/3": 1 / 3, "pi/4": 1 / 4, "pi/6": 1 / 6, "pi/12": 1 / 12}
CASES = ("airborne", "airborne-interference", "stationary")
PAPER_STATIONARY = (400.0, 100.0)  # the paper's stationary RIS [m], when the scenario has none


def schemes_for(sc: Scenario) -> dict[str, tuple[str, float | None]]:
    """Fig. 9's phase schemes by label: (scheme, resolution [rad] or None)."""
    out: dict[str, tuple[str, float | None]] = {"continuous": ("continuous", None),
                                                "fixed": ("fixed", None)}
    for label, xi in RESOLUTIONS.items():
        out[f"discrete {label}"] = ("discrete", xi * np.pi)
    out["optimal-discrete (instance resolution)"] = ("optimal-discrete", sc.ris.resolution_rad)
    return out


def straight_pair(sc: Scenario) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Times [T] and positions [T, 2] of the first low- and first high-layer aircraft."""
    x, layer, speed = sc.initial_aircraft()
    low, high = 1, len(sc.layers.heights_m) - 1
    t = np.arange(sc.time.n_steps + 1) * sc.time.dt_s

    def track(n: int) -> np.ndarray:
        idx = np.flatnonzero(layer == n)
        x0, v = (x[idx[0]], speed[idx[0]]) if idx.size else (sc.airspace.x_min_m, sc.layers.speeds_mps[n])
        return np.stack([x0 + v * t, np.full_like(t, sc.layers.heights_m[n])], axis=-1)

    return t, track(low), track(high)


def rates_by_case(sc: Scenario) -> tuple[np.ndarray, dict[str, dict[str, np.ndarray]], dict[str, np.ndarray]]:
    """(times [s], {case: {scheme: rate [bit/s]}}, {track: positions [T, 2] m})."""
    params = channel_params(sc)
    t, ris_xy, ac_xy = straight_pair(sc)
    schemes = schemes_for(sc)
    jam = interferer(sc) or Interferer()
    fixed_ris = np.asarray(sc.ris.stationary_position_m or PAPER_STATIONARY, dtype=float)
    ris_tracks = {"airborne": ris_xy, "airborne-interference": ris_xy,
                  "stationary": np.broadcast_to(fixed_ris, ris_xy.shape)}
    out = {
        "airborne": rate_timeseries(ris_xy, ac_xy, params, schemes),
        "airborne-interference": rate_timeseries(ris_xy, ac_xy, params, schemes, interference=jam),
        "stationary": rate_timeseries(ris_tracks["stationary"], ac_xy, params, schemes),
    }
    return t, out, {"ac": ac_xy, **ris_tracks}
