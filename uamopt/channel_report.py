"""`uamopt channel`: data rate against time per phase scheme, the Fig. 9 setting.

One low-layer RIS aircraft and one high-layer aircraft fly straight at their layers'
expected speeds from the scenario's first aircraft of each layer, for the scenario's
duration, sampled every Δt. Three cases, as in Fig. 9: (a) airborne RIS, (b) airborne
RIS with the interferer (the scenario's, else the paper's 1 dBm at (800, 100)),
(c) stationary RIS (the scenario's position, else the paper's (400, 100)). No
trajectory optimisation here: this is the channel alone (the simulator adds P4).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from uamopt.formulations._common import channel_params_from as channel_params
from uamopt.formulations._common import interferer_from as interferer
from uamopt.io import atomic_savefig, atomic_write_csv
from uamopt.physics.channel import Interferer, rate_timeseries
from uamopt.scenario import Scenario

# Fig. 9's schemes; docs/assumptions.md A7: the paper lists "pi, pi/3, pi/3, ..."; we read pi/2.
RESOLUTIONS = {"pi": 1.0, "pi/2": 1 / 2, "pi/3": 1 / 3, "pi/4": 1 / 4, "pi/6": 1 / 6, "pi/12": 1 / 12}
CASES = ("airborne", "airborne-interference", "stationary")


def schemes_for(sc: Scenario) -> dict[str, tuple[str, float | None]]:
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
    params = channel_params(sc)
    t, ris_xy, ac_xy = straight_pair(sc)
    schemes = schemes_for(sc)
    jam = interferer(sc) or Interferer()
    fixed_ris = np.asarray(sc.ris.stationary_position_m or (400.0, 100.0), dtype=float)
    ris_tracks = {"airborne": ris_xy, "airborne-interference": ris_xy,
                  "stationary": np.broadcast_to(fixed_ris, ris_xy.shape)}
    out = {
        "airborne": rate_timeseries(ris_xy, ac_xy, params, schemes),
        "airborne-interference": rate_timeseries(ris_xy, ac_xy, params, schemes, interference=jam),
        "stationary": rate_timeseries(ris_tracks["stationary"], ac_xy, params, schemes),
    }
    return t, out, {"ac": ac_xy, **ris_tracks}


def write_channel_report(sc: Scenario, out_dir: Path) -> list[Path]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    t, rates, tracks = rates_by_case(sc)
    written: list[Path] = []
    fig, axes = plt.subplots(1, 3, figsize=(15, 4.2), sharey=False)
    for ax, case in zip(axes, CASES):
        series = rates[case]
        names = list(series)
        rows = zip(t, tracks[case][:, 0], tracks["ac"][:, 0], *(series[n] / 1e6 for n in names))
        written.append(atomic_write_csv(out_dir / f"channel_{case}.csv",
                                        ["t_s", "x_ris_m", "x_aircraft_m", *[f"{n} [Mb/s]" for n in names]],
                                        rows))
        for n in names:
            ax.plot(t, series[n] / 1e6, label=n, lw=1.2 if n != "continuous" else 2.0)
        ax.set_title(case)
        ax.set_xlabel("time [s]")
        ax.set_ylabel("data rate [Mb/s]")
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=7)
    fig.suptitle("Data rate from the BS to the high-layer aircraft (straight flight, Fig. 9 setting)")
    fig.tight_layout()
    written.append(atomic_savefig(fig, out_dir / "channel.png", dpi=120))
    plt.close(fig)
    return written
