"""`uamopt channel`: the Fig. 9 straight-flight rates (:mod:`uamopt.study.channel`) as
one CSV per case and ``channel.png``."""

from __future__ import annotations

import re
from pathlib import Path

from uamopt.io import atomic_savefig, atomic_write_csv, mbps, time_stamp
from uamopt.progress import Bar, progress_bar
from uamopt.scenario import Scenario
from uamopt.study.channel import CASES, rates_by_case


def rate_column(scheme_label: str) -> str:
    """The CSV column of a phase scheme's rate: plain snake_case with the unit,
    ``discrete pi/3`` -> ``rate_discrete_pi_3_mbps`` (the parenthesis of a label is dropped)."""
    name = re.sub(r"[^a-z0-9]+", "_", scheme_label.split("(")[0].lower()).strip("_")
    return f"rate_{name}_mbps"


def write_channel_report(sc: Scenario, out_dir: Path, progress: bool = False) -> list[Path]:
    """Write ``channel_<case>.csv`` and ``channel.png`` into ``out_dir``; the paths.
    ``progress``: a bar on stderr (the rates, each case, the figure)."""
    with progress_bar("channel: rates", len(CASES) + 2, enabled=progress, eta=False) as bar:
        return _write(sc, out_dir, bar)


def _write(sc: Scenario, out_dir: Path, bar: Bar) -> list[Path]:
    import matplotlib.pyplot as plt

    t, rates, tracks = rates_by_case(sc)
    bar.advance(description="channel: files and figure")
    written: list[Path] = []
    fig, axes = plt.subplots(1, 3, figsize=(15, 4.2), sharey=False)
    for ax, case in zip(axes, CASES):
        series = rates[case]
        names = list(series)
        rows = zip(map(time_stamp, t), tracks[case][:, 0], tracks["ac"][:, 0],
                   *(mbps(series[n]) for n in names))
        written.append(atomic_write_csv(out_dir / f"channel_{case}.csv",
                                        ["t_s", "x_ris_m", "x_aircraft_m", *map(rate_column, names)],
                                        rows))
        for n in names:
            ax.plot(t, mbps(series[n]), label=n, lw=1.2 if n != "continuous" else 2.0)
        ax.set_title(case)
        ax.set_xlabel("t [s]")
        ax.set_ylabel("data rate [Mb/s]")
        ax.grid(alpha=0.3)
        bar.advance()
    axes[0].legend(fontsize=7)
    fig.suptitle("Data rate from the BS to the high-layer aircraft (straight flight, Fig. 9 setting)")
    fig.tight_layout()
    written.append(atomic_savefig(fig, out_dir / "channel.png", dpi=120))
    plt.close(fig)
    bar.advance()
    return written
