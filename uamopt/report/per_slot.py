"""The per-slot comparison's files (:mod:`uamopt.study.per_slot`), each written atomically:

* ``slots.csv``: one row per slot x backend (:data:`uamopt.study.per_slot.COLUMNS`);
* ``summary.csv`` and ``summary.json``: one row per kind x backend
  (:data:`uamopt.study.per_slot.SUMMARY_COLUMNS`; the JSON also records the inputs);
* ``performance_profile.png``: Dolan-More profiles of solve time, one panel per kind.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from uamopt.io import atomic_savefig, atomic_write_csv, atomic_write_json
from uamopt.study.per_slot import COLUMNS, SHIFT_FRACTION, SUMMARY_COLUMNS, performance_profile

__all__ = ["plot_performance_profile", "write_per_slot"]


def _csv_value(v: Any) -> Any:
    if v is None:
        return ""
    if isinstance(v, float) and math.isnan(v):
        return ""
    return v


def write_per_slot(out: Path, rows: list[dict[str, Any]], summary: list[dict[str, Any]],
                   inputs: dict[str, Any]) -> list[Path]:
    """Write the folder ``out`` (created); ``inputs`` go into ``summary.json``."""
    out.mkdir(parents=True, exist_ok=True)
    return [
        atomic_write_csv(out / "slots.csv", COLUMNS,
                         ([_csv_value(r.get(c)) for c in COLUMNS] for r in rows)),
        atomic_write_csv(out / "summary.csv", SUMMARY_COLUMNS,
                         ([_csv_value(s.get(c)) for c in SUMMARY_COLUMNS] for s in summary)),
        atomic_write_json(out / "summary.json", {
            **inputs, "shift_fraction_of_deadline": SHIFT_FRACTION,
            "summary": [{k: (None if isinstance(v, float) and not math.isfinite(v) else v)
                         for k, v in s.items()} for s in summary],
        }),
        plot_performance_profile(rows, out / "performance_profile.png"),
    ]


def plot_performance_profile(rows: Sequence[dict[str, Any]], path: Path) -> Path:
    """Write the Dolan-More profiles (one panel per kind) to ``path`` atomically."""
    import matplotlib.pyplot as plt

    kinds = [k for k in ("p4", "cpf") if any(r["kind"] == k for r in rows)] or ["p4"]
    titles = {"p4": "P4 per large slot (deadline χΔt)", "cpf": "CPF per small slot (deadline Δt)"}
    fig, axes = plt.subplots(1, len(kinds), figsize=(5.2 * len(kinds), 3.8), squeeze=False)
    for ax, kind in zip(axes[0], kinds):
        prof = performance_profile(rows, kind)
        for b, (tau, rho) in prof.items():
            t = np.append(tau, tau[-1] * 2.0)  # show the plateau (= success rate)
            ax.step(t, np.append(rho, rho[-1]), where="post", label=b)
        ax.set_xscale("log")
        ax.set_ylim(-0.02, 1.02)
        ax.set_xlabel("τ (solve time / best time in the slot)")
        ax.set_ylabel("share of slots solved within τ")
        ax.set_title(titles.get(kind, kind))
        ax.grid(True, which="both", alpha=0.3)
        if prof:
            ax.legend(loc="lower right")
    fig.tight_layout()
    try:
        return atomic_savefig(fig, path, dpi=120)
    finally:
        plt.close(fig)
