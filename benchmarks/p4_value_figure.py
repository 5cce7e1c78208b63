"""Figure and table of the p4-value study (problems/studies/p4-value.toml).

Pairs every ``lattice`` case with its ``none`` twin (same instance, grid point and
seed), and reports the rate gain (mean rate of the served aircraft over the twin's,
minus 1) against the manoeuvre cost the planner adds (in-layer integral of ||a|| dt
and RMS jerk, planner minus twin). Writes ``p4_value.png`` and ``p4_value.csv`` into
the study folder. Usage::

    uamopt study problems/studies/p4-value.toml --out out/p4-value
    python benchmarks/p4_value_figure.py out/p4-value
"""

from __future__ import annotations

import csv
import sys
from pathlib import Path

RATE = "metric.mean_rate_mbps"
COST = "metric.comfort.in_layer.accel_integral_per_aircraft_mps"
JERK = "metric.comfort.in_layer.rms_jerk_mps3"
SKIP = {"case_id", "backend", "status", "success", "fun", "max_violation", "solve_time_s",
        "wall_time_s", "nit", "message", "kind", "repeat"}


def main() -> None:
    import matplotlib.pyplot as plt

    out = Path(sys.argv[1])
    with open(out / "results.csv") as f:
        rows = list(csv.DictReader(f))
    keys = [k for k in rows[0] if k not in SKIP and not k.startswith("metric.")]
    by: dict[tuple, dict[str, dict]] = {}
    for r in rows:
        by.setdefault(tuple(r[k] for k in keys), {})[r["backend"]] = r
    table = []
    for key, pair in sorted(by.items()):
        if "none" not in pair or "lattice" not in pair:
            continue
        a, b = pair["lattice"], pair["none"]
        gain = float(a[RATE]) / float(b[RATE]) - 1.0
        table.append({**dict(zip(keys, key, strict=True)), "rate_gain_pct": 100 * gain,
                      "extra_accel_integral_mps": float(a[COST]) - float(b[COST]),
                      "extra_rms_jerk_mps3": float(a[JERK]) - float(b[JERK])})
    with open(out / "p4_value.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(table[0]))
        w.writeheader()
        w.writerows(table)
    fig, ax = plt.subplots(figsize=(6, 4))
    for inst in sorted({t["instance"] for t in table}):
        sel = [t for t in table if t["instance"] == inst]
        ax.scatter([t["extra_accel_integral_mps"] for t in sel],
                   [t["rate_gain_pct"] for t in sel], label=Path(inst).stem, s=14)
    ax.axhline(0.0, color="0.5", lw=0.8)
    ax.set(xlabel="manoeuvre cost added by P4: in-layer ∫‖a‖dt per aircraft [m/s]",
           ylabel="rate gain over --planner none [%]", title="What P4 buys (p4-value study)")
    ax.legend()
    fig.tight_layout()
    fig.savefig(out / "p4_value.png", dpi=120)
    for t in table:
        print(", ".join(f"{k}={v:.3g}" if isinstance(v, float) else f"{k}={v}"
                        for k, v in t.items()))


if __name__ == "__main__":
    main()
