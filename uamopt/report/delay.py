"""Fig. 8 data, plot and claims table for the dual-plane delay analysis (Sec. III-B, V).

:func:`write_delay_bounds` writes into ``out_dir`` (each file atomically: a temporary
name in the same folder, then ``os.replace``):

* ``fig8_abc.csv``   scheme, load_mbps, failure_probability, delay_bound_s (panels a-c);
* ``fig8_d.csv``     scheme, load_mbps, bound (union), mgf, martingale, sim_p, sim_lo,
  sim_hi at the target delay (panel d; sim columns empty at loads not simulated);
* ``bound_vs_sim.csv`` every simulated (scheme, load, delay) with the three bounds and
  the simulation's estimate and interval;
* ``fig8.png``        the four panels;
* ``claims.json``     docs/assumptions.md A14's claims evaluated from the computed curves.

"Failure probability" is ``P{D > d}`` (docs/assumptions.md A13). The claims are evaluated on the
union bound (the paper's method) on a fine load grid reaching past every scheme's
saturation, independent of ``loads_mbps``.
"""

from __future__ import annotations

import json
import logging
import math
import time
from pathlib import Path
from typing import Any

import numpy as np

from uamopt.io import atomic_savefig, atomic_write_csv, atomic_write_text
from uamopt.physics.netcalc import (
    LABELS,
    METHODS,
    SCHEMES,
    Bounds,
    delay_for_probability,
    scheme_bounds,
    schemes,
)
from uamopt.physics.netcalc_mc import simulate
from uamopt.progress import Bar, progress_bar

_log = logging.getLogger(__name__)

# Level at which a failure probability counts as "reached 1" (the bound and the
# simulation approach 1 only asymptotically).
REACHES_ONE = 0.999
# Relative tolerance for a load figure to "match" the paper's, and absolute
# tolerance (percentage points) for a percentage.
LOAD_TOL = 0.10
PCT_TOL = 10.0
# Below this a failure probability is indistinguishable from 0 for a claim of "best".
NEGLIGIBLE = 1e-6


def _write_csv(path: Path, header: list[str], rows: list[list[Any]]) -> None:
    """CSV with floats to 6 significant digits and ``None`` as an empty cell."""
    atomic_write_csv(path, header, (
        ["" if v is None else (f"{v:.6g}" if isinstance(v, float) else v) for v in r]
        for r in rows))


def _crossing(loads: np.ndarray, prob: np.ndarray, level: float) -> float | None:
    """Smallest load (linear interpolation) where ``prob`` first reaches ``level``."""
    hit = np.flatnonzero(prob >= level)
    if hit.size == 0:
        return None
    i = int(hit[0])
    if i == 0:
        return float(loads[0])
    x0, x1, y0, y1 = loads[i - 1], loads[i], prob[i - 1], prob[i]
    return float(x0 + (level - y0) * (x1 - x0) / (y1 - y0)) if y1 > y0 else float(x1)


def _fmt(v: float | None) -> str:
    return "never within the grid" if v is None else f"{v:.1f} Mb/s"


def evaluate_claims(loads: np.ndarray, p_target: dict[str, np.ndarray], target_s: float,
                    sim_note: str = "") -> list[dict[str, Any]]:
    """docs/assumptions.md A14's claims from ``P{D > target}`` curves (L,) per scheme on ``loads``."""
    out: list[dict[str, Any]] = []
    top = float(loads[-1])
    for name, paper in (("control", 30.0), ("direct", 32.0), ("ris", 45.0)):
        m = _crossing(loads, p_target[name], REACHES_ONE)
        holds = m is not None and abs(m - paper) <= LOAD_TOL * paper
        out.append({
            "claim": f"P{{D > {target_s:g} s}} of the {LABELS[name]} reaches 1 past {paper:g} Mb/s",
            "paper": paper, "measured": m, "holds": bool(holds),
            "why": (f"bound first reaches {REACHES_ONE} at {_fmt(m)} (grid up to {top:g}); "
                    f"match means within {LOAD_TOL:.0%} of the paper's load"),
        })
    l_ris, l_dir, l_ctl = (_crossing(loads, p_target[n], 0.2) for n in ("ris", "direct", "control"))
    for other, lo, paper in (("direct", l_dir, 40.0), ("control", l_ctl, 75.0)):
        if l_ris is None or lo is None:
            meas, holds = None, False
            why = f"a load at failure probability 0.2 is missing (RIS {_fmt(l_ris)}, {other} {_fmt(lo)})"
        else:
            meas = 100.0 * (l_ris / lo - 1.0)
            holds = abs(meas - paper) <= PCT_TOL
            why = (f"loads at P = 0.2: RIS {l_ris:.1f}, {other} {lo:.1f} Mb/s; match means within "
                   f"{PCT_TOL:g} percentage points")
        out.append({"claim": f"at failure probability 0.2 the RIS load is {paper:g} % above the "
                             f"{LABELS[other]}", "paper": paper, "measured": meas,
                    "holds": bool(holds), "why": why})
    for best, cond, paper, text in (
            ("control", loads < 15.0, 15.0, "the control plane has the lowest failure probability below 15 Mb/s"),
            ("ris", loads > 24.0, 24.0, "the RIS plane has the lowest failure probability above 24 Mb/s")):
        others = np.min([p_target[n] for n in SCHEMES if n != best], axis=0)
        mine = p_target[best]
        sel = cond & (np.maximum(mine, others) <= 1.0)
        # Differences below NEGLIGIBLE do not decide "lowest" (all ~0 at light load).
        not_worse = bool(np.all(mine[sel] <= others[sel] + NEGLIGIBLE))
        strictly = sel & (others > NEGLIGIBLE) & (mine < others)
        lost = loads[sel & (mine > others + NEGLIGIBLE)]
        holds = not_worse and bool(strictly.any())
        if not not_worse:
            why = (f"{LABELS[best]} is not lowest at {lost.size} of {int(sel.sum())} loads, "
                   f"first at {lost[0]:g} Mb/s")
        elif not strictly.any():
            lo_v = float(np.min(mine[sel])) if sel.any() else math.nan
            hi_v = float(np.max(mine[sel])) if sel.any() else math.nan
            why = (f"never lower by more than {NEGLIGIBLE:g} where another scheme exceeds "
                   f"{NEGLIGIBLE:g} (this scheme's P ranges {lo_v:.3g}..{hi_v:.3g}): "
                   "indistinguishable, so not 'lowest'")
        else:
            why = f"lowest at every load of the range, strictly at {int(strictly.sum())} loads"
        worst_gap = float(np.max(mine[sel] - others[sel])) if sel.any() else None
        out.append({"claim": text, "paper": paper, "measured": worst_gap, "holds": holds,
                    "why": why + "; measured = max over the range of (this scheme - best other)"})
    if sim_note:
        for c in out:
            c["why"] += f"; {sim_note}"
    return out


def _claims_loads(nc: Any, quick: bool) -> np.ndarray:
    rmax = max(sc.server.rate for sc in schemes(nc).values())
    step = 1.0 if quick else 0.5
    hi = max(1.25 * rmax, float(max(nc.loads_mbps)))
    return np.arange(step, hi + step / 2, step)


def _plot(path: Path, nc: Any, b: Bounds, panel_loads: np.ndarray, eps: np.ndarray,
          abc: dict[str, np.ndarray], p_d: dict[str, dict[str, np.ndarray]],
          sim_loads: np.ndarray, sim_d: dict[str, Any]) -> None:
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 4, figsize=(18, 4.2), constrained_layout=True)
    colours = {"ris": "tab:green", "direct": "tab:blue", "control": "tab:red"}
    for ax, name, tag in zip(axes[:3], SCHEMES, "abc", strict=True):
        for j, load in enumerate(panel_loads):
            y = abc[name][j]
            ax.plot(eps, np.where(np.isfinite(y), y, np.nan), marker=".", label=f"{load:g} Mb/s")
        ax.set_xscale("log")
        ax.set_xlabel("failure probability P{D > d}")
        ax.set_ylabel("delay bound d (s)")
        ax.set_title(f"({tag}) {LABELS[name]}")
        ax.legend(fontsize=7, title="load")
    ax = axes[3]
    for k, name in enumerate(SCHEMES):  # colour: the scheme; style: what (labelled once)
        c = colours[name]
        ax.plot(b.loads, p_d[name]["union"], color=c, label=f"{LABELS[name]} (union bound)")
        ax.plot(b.loads, p_d[name]["mgf"], color=c, ls="--", lw=0.8,
                label="MGF bound (dashed)" if k == 0 else None)
        s = sim_d[name]
        ax.errorbar(sim_loads, s["p"], yerr=[s["p"] - s["lo"], s["hi"] - s["p"]], color=c,
                    fmt="o", ms=3, capsize=2, lw=0.8,
                    label="simulation, simultaneous CI (dots)" if k == 0 else None)
    ax.set_xlabel("load (Mb/s offered, Poisson packets)")
    ax.set_ylabel(f"P{{D > {nc.delay_target_s:g} s}}")
    ax.set_title(f"(d) P{{D > {nc.delay_target_s:g} s}} vs load ({nc.service_model} model)")
    ax.set_ylim(-0.02, 1.02)
    ax.legend(fontsize=6)
    atomic_savefig(fig, path, dpi=120)
    plt.close(fig)


def write_delay_bounds(scenario: Any, out_dir: Path, *, quick: bool = False,
                       seed: int = 0, progress: bool = False) -> dict[str, Any]:
    """Compute Fig. 8's data for ``scenario.netcalc`` and write CSV, PNG, claims.json.

    ``quick`` shrinks the simulation (fewer loads and packets) and the claims' load
    grid; the bounds are always computed on every load of ``loads_mbps``. Returns a
    summary: paths written, the claims, tightness of each bound against the
    simulation, and timings (s). ``progress``: a bar on stderr, one unit per bound
    method, Monte-Carlo scheme, the claims' grid and the figure.
    """
    with progress_bar("delay bounds", len(METHODS) + len(SCHEMES) + 2, enabled=progress,
                      eta=False) as bar:  # phases of unequal length
        return _write_delay_bounds(scenario, out_dir, quick, seed, bar)


def _write_delay_bounds(scenario: Any, out_dir: Path, quick: bool, seed: int,
                        bar: Bar) -> dict[str, Any]:
    t_start = time.perf_counter()
    nc = scenario.netcalc
    out_dir = Path(out_dir)  # created by the first write (uamopt.io), once all is computed
    loads = np.asarray(nc.loads_mbps, dtype=float)
    target = float(nc.delay_target_s)
    d_grid = np.asarray(nc.delay_grid_s, dtype=float)

    _log.info("delay bounds: %d loads x %d server bounds", loads.size, len(METHODS))
    bounds = {}
    for m in METHODS:
        bar.update(description=f"delay bounds: {m} bound")
        bounds[m] = scheme_bounds(nc, loads, method=m)  # type: ignore[arg-type]
        bar.advance()
    t_bounds = time.perf_counter() - t_start

    # Panels (a)-(c): delay bound against failure probability at a few loads.
    picks = np.unique(np.clip(np.round(np.quantile(np.arange(loads.size),
                                                   [0.15, 0.3, 0.45, 0.6, 0.75])), 0,
                              loads.size - 1).astype(int))
    panel_loads = loads[picks]
    eps = np.logspace(-6, 0, 25)
    b = bounds["union"]
    abc = {n: delay_for_probability(b.ccdf[n][picks], b.t, eps) for n in SCHEMES}
    rows_abc = [[n, float(panel_loads[j]), float(e), float(abc[n][j, i]) if np.isfinite(abc[n][j, i]) else "inf"]
                for n in SCHEMES for j in range(picks.size) for i, e in enumerate(eps)]

    # Panel (d) and the bound-vs-simulation table.
    at_target = {m: bounds[m].at(target) for m in METHODS}
    p_d = {n: {m: at_target[m][n][:, 0] for m in METHODS} for n in SCHEMES}
    sim_idx = np.arange(0, loads.size, 5 if quick else 1)
    sim_loads = loads[sim_idx]
    n_packets, n_reps = (3_000, 6) if quick else (12_000, 16)
    t0 = time.perf_counter()
    # Intervals at a Bonferroni level: "no bound below any interval" is then a
    # family-wise 95 % statement over every simulated (scheme, load, delay).
    level = 1 - 0.05 / (len(SCHEMES) * sim_loads.size * d_grid.size)
    _log.info("delay bounds: Monte-Carlo check at %d loads", len(sim_loads))
    bar.update(description="delay bounds: Monte-Carlo check")
    sim = simulate(nc, sim_loads, d_grid, n_packets=n_packets, n_reps=n_reps, seed=seed,
                   level=level, done=lambda _: bar.advance())
    t_sim = time.perf_counter() - t0
    k_t = int(np.searchsorted(d_grid, target - 1e-12))
    on_grid = k_t < d_grid.size and abs(d_grid[k_t] - target) < 1e-9
    if not on_grid:  # simulate the target delay itself so panel (d) is exact
        bar.update(total=len(METHODS) + 2 * len(SCHEMES) + 2)
        sim_t = simulate(nc, sim_loads, np.array([target]), n_packets=n_packets,
                         n_reps=n_reps, seed=seed + 1, level=level, done=lambda _: bar.advance())
    sim_d = {}
    for n in SCHEMES:
        s = sim[n] if on_grid else sim_t[n]
        k = k_t if on_grid else 0
        sim_d[n] = {"p": s.p[:, k], "lo": s.lo[:, k], "hi": s.hi[:, k]}
    pos = {int(i): j for j, i in enumerate(sim_idx)}
    rows_d = []
    for n in SCHEMES:
        for i, load in enumerate(loads):
            j = pos.get(i)
            sim_cols = ([float(sim_d[n][c][j]) for c in ("p", "lo", "hi")] if j is not None
                        else [None, None, None])
            rows_d.append([n, float(load)] + [float(p_d[n][m][i]) for m in METHODS] + sim_cols)

    at_sim = {m: bounds[m].at(d_grid) for m in METHODS}
    rows_bs = []
    tight: dict[str, Any] = {m: {} for m in METHODS}
    violations = {m: 0 for m in METHODS}
    for n in SCHEMES:
        s = sim[n]
        for m in METHODS:
            bm = at_sim[m][n][sim_idx]
            violations[m] += int(np.sum(bm < s.lo))
            # Tightness where both are informative: resolvable simulation, bound < 1.
            ok = (s.p >= 1e-3) & (s.p <= 0.5) & (bm < 1.0)
            r = bm[ok] / s.p[ok]
            tight[m][n] = ({"median": float(np.median(r)), "max": float(r.max()),
                            "points": int(ok.sum())} if r.size else None)
        for j, load in enumerate(sim_loads):
            for k, dd in enumerate(d_grid):
                rows_bs.append([n, float(load), float(dd)]
                               + [float(at_sim[m][n][sim_idx[j], k]) for m in METHODS]
                               + [float(s.p[j, k]), float(s.lo[j, k]), float(s.hi[j, k])])

    # Claims on a fine load grid reaching past every scheme's saturation.
    lc = _claims_loads(nc, quick)
    bar.update(description="delay bounds: claims")
    bc = scheme_bounds(nc, lc, method="union").at(target)
    bar.advance()
    p_claims = {n: bc[n][:, 0] for n in SCHEMES}
    sim_cross = {n: _crossing(sim_loads, sim_d[n]["p"], 0.2) for n in SCHEMES}
    note = "simulation crosses P = 0.2 at " + ", ".join(
        f"{n} {_fmt(v)}" for n, v in sim_cross.items())
    claims = evaluate_claims(lc, p_claims, target, sim_note=note)
    mono = all(bool(np.all(np.diff(bounds["union"].ccdf[n], axis=0) >= -1e-12))
               and bool(np.all(np.diff(bounds["union"].ccdf[n], axis=1) <= 1e-12)) for n in SCHEMES)
    claims.append({"claim": "delay bound and failure probability grow with load and fall with "
                            "delay (Sec. V)", "paper": True, "measured": mono, "holds": mono,
                   "why": "checked on every load and lattice delay of the union bound"})

    files = {
        "fig8_abc": out_dir / "fig8_abc.csv",
        "fig8_d": out_dir / "fig8_d.csv",
        "bound_vs_sim": out_dir / "bound_vs_sim.csv",
        "png": out_dir / "fig8.png",
        "claims": out_dir / "claims.json",
    }
    _write_csv(files["fig8_abc"],
               ["scheme", "load_mbps", "failure_probability", "delay_bound_s"], rows_abc)
    _write_csv(files["fig8_d"],
               ["scheme", "load_mbps", "bound_union", "bound_mgf", "bound_martingale",
                "sim_p", "sim_lo", "sim_hi"], rows_d)
    _write_csv(files["bound_vs_sim"],
               ["scheme", "load_mbps", "delay_s", "bound_union", "bound_mgf", "bound_martingale",
                "sim_p", "sim_lo", "sim_hi"], rows_bs)
    bar.update(description="delay bounds: fig8.png")
    _plot(files["png"], nc, bounds["union"], panel_loads, eps, abc, p_d, sim_loads, sim_d)
    bar.advance()
    atomic_write_text(files["claims"], json.dumps(claims, indent=2, allow_nan=False) + "\n")
    return {
        "files": {k: str(v) for k, v in files.items()},
        "service_model": nc.service_model,
        "claims": claims,
        "tightness": tight,
        "violations_below_ci": violations,
        "simulation": {"loads": int(sim_loads.size), "packets_per_load": n_packets * n_reps},
        "timing_s": {"bounds": round(t_bounds, 3), "simulation": round(t_sim, 3),
                     "total": round(time.perf_counter() - t_start, 3)},
        "nan_free": all(math.isfinite(float(v)) for n in SCHEMES for v in p_d[n]["union"]),
    }
