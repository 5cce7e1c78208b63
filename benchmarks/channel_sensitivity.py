"""Sensitivity of the phase-scheme rate gap to L and to the direct-link loss (docs/assumptions.md A4).

Default geometry: BS at (0, 0); the low-layer RIS aircraft flies at h = 100 m over
x in [0, 2000] m (2001 samples, 1 m apart); the high-layer aircraft is 100 m ahead of
it at h = 200 m. For each configuration we print the mean continuous-phase rate and the
mean gap ``rate(continuous) - rate(scheme)`` [Mb/s] for every phase scheme, and save
``docs/figures/channel_sensitivity.png``.

Run:  python benchmarks/channel_sensitivity.py [--out docs/figures/channel_sensitivity.png]
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from uamopt.physics.channel import ChannelParams, data_rate, direct_channel

SCHEMES: dict[str, tuple[str, float | None]] = {
    "pi": ("discrete", np.pi),
    "pi/2": ("discrete", np.pi / 2),
    "pi/3": ("discrete", np.pi / 3),
    "pi/4": ("discrete", np.pi / 4),
    "pi/6": ("discrete", np.pi / 6),
    "pi/12": ("discrete", np.pi / 12),
    "fixed": ("fixed", None),
    "opt pi": ("optimal-discrete", np.pi),
    "opt pi/2": ("optimal-discrete", np.pi / 2),
}
L_VALUES = (64, 256, 1024, 4096, 16384)
LOSS_VALUES = (0.0, 10.0, 20.0, 30.0)


def geometry(n: int = 2001) -> tuple[np.ndarray, np.ndarray]:
    x = np.linspace(0.0, 2000.0, n)
    ris = np.stack([x, np.full_like(x, 100.0)], axis=-1)
    ac = np.stack([x + 100.0, np.full_like(x, 200.0)], axis=-1)
    return ris, ac


def gaps(params: ChannelParams, ris: np.ndarray, ac: np.ndarray) -> dict[str, float]:
    """Mean rates [Mb/s]: 'continuous', 'direct only', and gap per scheme."""
    cont = data_rate(None, ris, ac, params, "continuous")
    # direct link alone (no RIS) for reference
    snr_direct = direct_channel(None, ac, params) ** 2 * params.tx_power_w / params.noise_power_w
    direct_only = params.bandwidth_hz * np.log2(1.0 + snr_direct)
    row = {"continuous": cont.mean() / 1e6}
    for name, (scheme, res) in SCHEMES.items():
        row[name] = (cont - data_rate(None, ris, ac, params, scheme, res)).mean() / 1e6
    row["direct only"] = (cont - direct_only).mean() / 1e6
    return row


def table(rows: list[tuple[str, dict[str, float]]], head: str) -> str:
    cols = list(rows[0][1])
    lines = [
        "| " + head + " | " + " | ".join(cols) + " |",
        "|" + "---|" * (len(cols) + 1),
    ]
    for label, row in rows:
        lines.append("| " + label + " | " + " | ".join(f"{row[c]:.2f}" for c in cols) + " |")
    return "\n".join(lines)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--out", default="docs/figures/channel_sensitivity.png")
    args = ap.parse_args()
    ris, ac = geometry()
    by_l = [(str(L), gaps(ChannelParams(n_elements=L), ris, ac)) for L in L_VALUES]
    by_loss = [
        (f"{loss:g}", gaps(ChannelParams(direct_link_extra_loss_db=loss), ris, ac))
        for loss in LOSS_VALUES
    ]
    print("Mean rate over the flight [Mb/s]: 'continuous' is the absolute rate; every other")
    print("column is the mean gap rate(continuous) - rate(scheme) (0 = as good as continuous).\n")
    print("Against L (direct_link_extra_loss_db = 0):\n")
    print(table(by_l, "L"))
    print("\nAgainst direct_link_extra_loss_db (L = 4096):\n")
    print(table(by_loss, "extra loss [dB]"))

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(11, 4.2), constrained_layout=True)
    names = [*SCHEMES, "direct only"]
    for name in names:
        style = {"linestyle": "--", "marker": "x"} if name.startswith("opt") else {"marker": "o"}
        floor = 1e-3  # log axis: gaps below 1 kb/s are drawn at 1 kb/s
        axes[0].plot(L_VALUES, [max(r[name], floor) for _, r in by_l], label=name, **style)
        axes[1].plot(LOSS_VALUES, [max(r[name], floor) for _, r in by_loss], label=name, **style)
    axes[0].set_xscale("log", base=2)
    axes[0].set_xlabel("number of RIS elements L")
    axes[1].set_xlabel("extra direct-link loss [dB] (L = 4096)")
    for ax in axes:
        ax.set_ylabel("mean gap to continuous [Mb/s]")
        ax.set_yscale("log")
        ax.grid(True, alpha=0.3)
    axes[1].legend(fontsize=8, ncol=2)
    fig.suptitle("Rate gap between RIS phase schemes, default geometry (B = 5 MHz)")
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=120)
    print(f"\nsaved {out}")


if __name__ == "__main__":
    main()
