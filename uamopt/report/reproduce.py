"""``uamopt reproduce``: run :mod:`uamopt.study.reproduce` and write every Sec. V figure,
``fig9_rates.csv``, ``claims.json`` and ``report.md`` (layout in that module's docstring)."""

from __future__ import annotations

import csv
import json
import logging
import math
import os
import platform
import time
from dataclasses import asdict
from pathlib import Path
from typing import Any

from uamopt.io import atomic_write_csv, atomic_write_json, atomic_write_text, time_stamp
from uamopt.params import point_xy
from uamopt.progress import progress_bar
from uamopt.report import figures
from uamopt.report.delay import write_delay_bounds
from uamopt.scenario import Scenario
from uamopt.scenario import default as default_scenario
from uamopt.study.policy_table import POLICIES, STUDY_TIME_LIMIT_S, policy_table
from uamopt.study.reproduce import config as reproduce_config
from uamopt.study.reproduce import (
    fig8_claims,
    fig9_claims,
    fig10_claims,
    fig11_claims,
    fig12_claims,
    fig13_claims,
    fly,
    run_fig13,
)
from uamopt.study.reproduce.config import (
    CONFIG_TITLES,
    CONFIGS,
    DEFAULT_SCHEME,
    FIGURES,
    LOOP_FOLDERS,
    LOOP_TITLES,
    LOOPS,
    SCHEMES,
    Claim,
    Profile,
    check_loop,
    config_scenario,
    loop_scenario,
)
from uamopt.study.reproduce.fig13 import fig13_table
from uamopt.study.reproduce.flights import Flight, fleet_rate
from uamopt.study.spec import instance_mapping

_log = logging.getLogger(__name__)

__all__ = ["fig8", "reproduce"]


def _plt():
    import matplotlib.pyplot as plt

    return plt


def _save(fig, path: Path) -> Path:
    return figures.save(fig, path, dpi=110)


def _plot_fig9(path: Path, flights: dict, seed: int) -> Path:
    plt = _plt()
    fig, axs = plt.subplots(1, 3, figsize=(16, 4.4))
    for ax, c in zip(axs, CONFIGS, strict=True):
        for s in SCHEMES:
            f = flights[(c, s, seed)]
            ax.plot(f.t_s, fleet_rate(f), lw=2.0 if s == "continuous" else 1.0,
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
        figures.plot_trajectories(f, heights, ax)
        ax.set(title=f"{CONFIG_TITLES[c]}: {f.n_switch_starts} switch(es) started", xlabel="")
    axs[-1].set_xlabel("x [m]")
    fig.suptitle(f"Fig. 10: trajectories ({DEFAULT_SCHEME}, seed {seed})")
    return _save(fig, path)


def _plot_fig11(path: Path, f: Flight) -> Path:
    plt = _plt()
    fig, axs = plt.subplots(1, 2, figsize=(12, 4))
    colors = ["tab:blue" if f.layer[0, i] == 1 else "tab:red" for i in range(f.pos.shape[1])]
    for c in (0, 1):
        figures.plot_velocity(f, c, axs[c], colors=colors)
    axs[0].set_title("(a) horizontal velocity (blue: started low, red: high)")
    fig.suptitle(f"Fig. 11: airborne RIS, {DEFAULT_SCHEME}, seed {f.seed}")
    return _save(fig, path)


def _plot_fig12(path: Path, f: Flight) -> Path:
    plt = _plt()
    fig, axs = plt.subplots(2, 3, figsize=(14, 7))
    figures.plot_fields(f, f.weights, axs, fleet_mean=True)
    fig.suptitle(f"Fig. 12: composite potential field over time (airborne, {DEFAULT_SCHEME})")
    return _save(fig, path)


def _plot_fig13(path: Path, pooled: dict, reading: str = "") -> Path:
    plt = _plt()
    sizes = sorted({n for n, _ in pooled})
    fig, axs = plt.subplots(1, len(sizes), figsize=(4.2 * len(sizes), 3.8), squeeze=False)
    for ax, n in zip(axs[0], sizes, strict=True):
        for sw, style in ((True, "-o"), (False, "--s")):
            p = pooled[(n, "paper-text" if sw else "none")]
            td = [float(k) for k in p["ipr"]]
            ax.plot(td, list(p["ipr"].values()), style, ms=3,
                    label=f"{'with' if sw else 'without'} switching: t_dur(IPR=1) = "
                          f"{p['t_dur_ipr1_s']:.1f} s ({p['n_conflicts']} conflicts)")
        ax.set(title=f"{n} aircraft per layer", xlabel="t_dur [s]", ylabel="IPR", ylim=(-0.02, 1.05))
        ax.legend(fontsize=7)
        ax.grid(alpha=0.3)
    fig.suptitle(f"Fig. 13: IPR vs duration threshold t_dur (pooled over seeds){reading}")
    return _save(fig, path)


def _fmt(v: Any) -> str:
    if isinstance(v, float):
        return f"{v:.4g}"
    return "—" if v is None else str(v)


def _claim_rows(claims: list[Claim], loops: tuple[str, ...]) -> list[str]:
    """The claims table: one row per claim; with two loops the Fig. 9-12 claims side by
    side (measured, holds and why of each loop), the others once."""
    def cells(c: Claim | None) -> list[str]:
        if c is None:
            return ["—", "—", "—"]
        return [_fmt(c["measured"]), "yes" if c["holds"] else "**no**",
                c["why"].replace("|", "/")]

    if len(loops) == 1:
        head = ["| # | claim | paper | measured | holds | why |", "|---|---|---|---|---|---|"]
        return head + [f"| {i} | {c['claim']} | {_fmt(c['paper'])} | " + " | ".join(cells(c)) + " |"
                       for i, c in enumerate(claims, 1)]
    first, second = loops
    other = {c["claim"]: c for c in claims if c.get("loop") == second}
    t1, t2 = LOOP_TITLES[first], LOOP_TITLES[second]
    lines = [f"| # | claim | paper | {t1}: measured | holds | {t2}: measured | holds | "
             f"why ({t1}) | why ({t2}) |", "|---|---|---|---|---|---|---|---|---|"]
    i = 0
    for c in claims:
        if c.get("loop") == second:
            continue
        i += 1
        a, b = cells(c), cells(other.get(c["claim"]) if c.get("loop") == first else None)
        lines.append(f"| {i} | {c['claim']} | {_fmt(c['paper'])} | {a[0]} | {a[1]} | {b[0]} | "
                     f"{b[1]} | {a[2]} | {b[2]} |")
    return lines


def _report(out: Path, claims: list[Claim], params: dict[str, Any], timing: dict[str, float],
            fig13_readings: dict[str, list[str]] | None = None,
            loops: tuple[str, ...] = ("consistent",),
            held: dict[str, tuple[int, int]] | None = None) -> str:
    """``held``: per loop, (claims that hold, claims) counting the shared ones (Fig. 8, 13)."""
    held = held or {loops[0]: (sum(c["holds"] for c in claims), len(claims))}
    verdict = "; ".join(f"{held[lp][0]} of {held[lp][1]} claims hold with the {LOOP_TITLES[lp]}"
                        for lp in loops)
    lines = [
        "# Reproduction of Sec. V (`uamopt reproduce`)", "",
        f"Profile **{params['profile']['name']}**, seed {params['seed']}, "
        f"{params['workers']} worker(s); {verdict}. "
        f"Total runtime {timing['total']:.0f} s. Every measured value below is computed by this "
        "run (`claims.json`); the paper's figures are empty boxes, so only its text is compared.",
        "", "**Loops** (docs/planning.md, docs/reproduce.md): the Fig. 9-12 flights are flown "
        + " and ".join(f"with the {LOOP_TITLES[lp]}" for lp in loops)
        + ". The consistent loop is the scenario's own (P4 on the reachable set, goals "
          "tracked as references in time, comfort terms); the paper-literal loop is "
          "`scenario.paper_literal_loop` (P4 on the C1 ball over one slot, the goal a fixed "
          "point, no comfort terms). Fig. 8 is not a flight and the Fig. 13 study flies the "
          "scenario's own loop: their rows have no second value (—).", "", "## Claims", "", *_claim_rows(claims, loops)]
    if fig13_readings:
        lines += ["", "## Fig. 13: both readings", "",
                  "**Paper geometry** (the claims above): N aircraft per layer placed uniformly "
                  "in [0, 2000] m (seeded), starting in conflict where they must; conflicts "
                  "judged in 3-D (docs/assumptions.md A23); switching = the paper's Alg. 3.", "",
                  *fig13_readings["paper"], "",
                  "**Second reading, packed at >= 1.1 d_safe** (conflict-free starts, the "
                  "airspace lengthened; docs/reproduce.md):", "", *fig13_readings["packed"]]
    if fig13_readings and "policies" in fig13_readings:
        lines += ["", "## Fig. 13 geometry: the five switching policies", "",
                  "Paper geometry, the Fig. 13 instances above; no switching / Alg. 3 "
                  "(`paper-text`, `paper-listing`) / `gap-checked` / `assignment` "
                  "(docs/simulator.md, \"Switching policies\"; the assignment MILP given "
                  f"{STUDY_TIME_LIMIT_S:g} s per decision, so the machine's load does not "
                  "change decisions; a decision without an optimum in time falls back to "
                  "Alg. 3 and is counted in `fallbacks`). Per N and policy over the seeds: "
                  "t_dur(IPR=1) max and median, total conflict time (mean, pair-s), the "
                  "smallest 3-D separation overall and during switch manoeuvres (– without "
                  "switches), switches started (mean), and the runs whose conflict episodes "
                  "in the events differ from the metrics' recomputation (must be 0).", "",
                  *fig13_readings["policies"]]
    lines += ["", "## Figures", ""]
    caps = {"fig8/fig8.png": "Fig. 8 a–d: delay bound vs failure probability, P{D > 1.5 s} vs load",
            "fig9.png": "Fig. 9 a–c: data rate per phase scheme (simulated flights)",
            "fig10.png": "Fig. 10 a–c: trajectories",
            "fig11.png": "Fig. 11 a–b: horizontal / vertical velocity",
            "fig12.png": "Fig. 12 a–f: composite potential field over time",
            "fig13.png": "Fig. 13: IPR vs t_dur per fleet size, with and without switching "
                         "(paper geometry)",
            "fig13-packed.png": "Fig. 13, second reading: layers packed at 1.1 d_safe"}
    for fname in FIGURES:
        if fname in LOOP_FIGURES:
            for lp in loops:
                rel = _loop_path(lp, fname)
                cap = f"{caps[fname]}, {LOOP_TITLES[lp]}"
                lines += [f"### {cap}", "", f"![{cap}]({rel})", ""]
        else:
            lines += [f"### {caps[fname]}", "", f"![{caps[fname]}]({fname})", ""]
    lines += ["## Parameters", "", "```json", json.dumps(params, indent=2, default=str), "```", "",
              "## Runtime [s]", "", "| part | seconds |", "|---|---|"]
    lines += [f"| {k} | {v:.1f} |" for k, v in timing.items()]
    lines += ["", "Method and tolerances: `docs/reproduce.md` and the `uamopt.study.reproduce` docstring."]
    return "\n".join(lines) + "\n"


def _pooled_rows(pooled: dict[tuple[int, str], dict[str, Any]]) -> list[dict[str, Any]]:
    """``pooled.json``: one object per (N, policy), N ascending, policies in table order."""
    keys = sorted(pooled, key=lambda k: (k[0], POLICIES.index(k[1])))
    return [{"n_per_layer": n, "policy": p, "switching": p != "none", **pooled[(n, p)]}
            for n, p in keys]


LOOP_FIGURES = ("fig9.png", "fig10.png", "fig11.png", "fig12.png")  # one set per loop


def _loop_path(loop: str, name: str) -> str:
    """Where a loop's Fig. 9-12 file goes, relative to ``out``."""
    folder = LOOP_FOLDERS[loop]
    return f"{folder}/{name}" if folder else name


# ----------------------------------------------------------------------- reproduce
def fig8(sc: Scenario, folder: Path, *, quick: bool, seed: int,
         progress: bool = False) -> list[Claim]:
    """Write Fig. 8 (:func:`uamopt.report.delay.write_delay_bounds`) into ``folder``; its
    claims as :func:`uamopt.study.reproduce.fig8_claims` states them."""
    rep = write_delay_bounds(sc, folder, quick=quick, seed=seed, progress=progress)
    with open(folder / "fig8_abc.csv", encoding="utf-8") as fh:
        return fig8_claims(rep["claims"], list(csv.DictReader(fh)))


def reproduce(out: Path, *, quick: bool, seed: int = 0, workers: int | None = None,
              progress: bool = True, profile: Profile | None = None,
              scenario: Scenario | None = None, loop: str = "both") -> dict[str, Any]:
    """Write every Sec. V figure, ``report.md`` and ``claims.json`` into ``out``.

    Parameters
    ----------
    out : results folder (created). Re-running into it resumes the Fig. 13 study.
    quick : :data:`~uamopt.study.reproduce.config.QUICK` (a few minutes on 2 cores)
        instead of :data:`~uamopt.study.reproduce.config.FULL`.
    seed : base seed; flights use ``seed .. seed + n - 1``.
    workers : processes for the flights and the study (default: the CPU count).
    progress : progress bars on stderr (Fig. 8, the flights, the studies).
    profile : overrides ``quick`` (tests use :data:`TINY`).
    scenario : the base scenario (default: the paper preset).
    loop : the loop of the Fig. 9-12 flights: ``consistent`` (the scenario's own),
        ``paper`` (:func:`uamopt.scenario.paper_literal_loop`) or ``both`` (default;
        ``report.md`` shows them side by side). Each claim in ``claims.json`` records
        its ``loop`` (null for Fig. 8, which is not a flight).

    Returns
    -------
    dict
        ``{"claims": [...], "files": {...}, "timing_s": {...}, "profile": ..., "loops": [...],
        "held": {loop: [claims that hold, claims]}}`` (Fig. 8 and 13 counted in each loop).
    """
    check_loop(loop)
    loops = LOOPS if loop == "both" else (loop,)
    t_all = time.perf_counter()
    prof = profile or (reproduce_config.QUICK if quick else reproduce_config.FULL)
    sc = scenario or default_scenario()
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    nw = max(1, workers or os.cpu_count() or 1)
    timing: dict[str, float] = {}

    t0 = time.perf_counter()
    _log.info("reproduce (%s): Fig. 8, delay bounds and their Monte-Carlo check", prof.name)
    shared = [{**c, "loop": None} for c in fig8(sc, out / "fig8", quick=prof.delay_quick,
                                                 seed=seed, progress=progress)]
    timing["fig8 (delay bounds + Monte Carlo)"] = time.perf_counter() - t0

    seeds = list(range(seed, seed + prof.n_seeds_flights))
    jobs = [(c, s, seed) for c in CONFIGS for s in SCHEMES]
    jobs += [(c, DEFAULT_SCHEME, s) for c in CONFIGS for s in seeds[1:]]
    jam = config_scenario(sc, "interference").interference
    assert jam is not None  # the "interference" configuration always has an interferer
    files: dict[str, Path] = {}
    by_loop: dict[str, list[Claim]] = {}
    flight_wall = 0.0
    for lp in loops:
        t0 = time.perf_counter()
        _log.info("reproduce: Fig. 9-12 (%s), %d flights of %g s on %d worker(s)",
                  LOOP_TITLES[lp], len(jobs), prof.flight_s, nw)
        with progress_bar(f"Fig. 9-12 flights ({LOOP_TITLES[lp]})", len(jobs),
                          enabled=progress) as bar:
            flights = fly(loop_scenario(sc, lp), jobs, duration_s=prof.flight_s,
                          planner=prof.planner, workers=nw, done=bar.advance)
        timing[f"fig9-12 flights ({LOOP_TITLES[lp]})"] = time.perf_counter() - t0
        flight_wall += sum(f.wall_s for f in flights.values())
        by_loop[lp] = [{**c, "loop": lp} for c in _flight_claims(flights, seed, seeds, jam, sc)]
        files.update(_flight_files(out, lp, flights, seed, sc))
    t0 = time.perf_counter()
    _log.info("reproduce: Fig. 13, the IPR sweep over fleet sizes on the paper geometry (resumable study)")
    pooled = run_fig13(sc, out / "fig13", prof, seed, workers=nw, progress=progress,
                       geometry="paper")
    timing["fig13 study (paper geometry)"] = time.perf_counter() - t0
    fig13 = [{**c, "loop": "consistent"} for c in fig13_claims(pooled)]  # its own loop
    files["fig13"] = _plot_fig13(out / "fig13.png", pooled,
                                 ", paper geometry: N per layer in [0, 2000] m")
    t0 = time.perf_counter()
    _log.info("reproduce: Fig. 13, second reading (layers packed at 1.1 d_safe)")
    packed = run_fig13(sc, out / "fig13-packed", prof, seed, workers=nw, progress=progress,
                       geometry="packed")
    timing["fig13 study (packed at 1.1 d_safe)"] = time.perf_counter() - t0
    files["fig13-packed"] = _plot_fig13(out / "fig13-packed.png", packed,
                                        ", second reading: packed at >= 1.1 d_safe")
    readings = {"paper": fig13_table(pooled), "packed": fig13_table(packed),
                "policies": policy_table(pooled)}
    for folder, pool in (("fig13", pooled), ("fig13-packed", packed)):
        atomic_write_json(out / folder / "pooled.json", _pooled_rows(pool))

    timing["total"] = time.perf_counter() - t_all
    claims = shared + [c for lp in loops for c in by_loop[lp]] + fig13
    held = {lp: (sum(c["holds"] for c in shared + by_loop[lp] + fig13),
                 len(shared) + len(by_loop[lp]) + len(fig13)) for lp in loops}
    params = {"profile": asdict(prof), "seed": seed, "workers": nw, "loops": list(loops),
              "flight_wall_s": round(flight_wall, 2),
              "scenario": instance_mapping(sc),
              "paper_loop_changes": _paper_loop_changes(sc) if "paper" in loops else None,
              "machine": f"{platform.machine()}, {os.cpu_count()} CPUs, "
                         f"Python {platform.python_version()}"}
    files["claims"] = atomic_write_json(out / "claims.json", claims)
    files["report"] = atomic_write_text(out / "report.md", _report(out, claims, params, timing,
                                                                  readings, loops, held))
    files["fig8"] = out / "fig8" / "fig8.png"
    return {"claims": claims, "files": {k: str(v) for k, v in files.items()},
            "timing_s": {k: round(v, 2) for k, v in timing.items()}, "profile": prof.name,
            "loops": list(loops), "held": {lp: list(v) for lp, v in held.items()}}


def _flight_claims(flights: dict, seed: int, seeds: list[int], jam: Any,
                   sc: Scenario) -> list[Claim]:
    """The Fig. 9-12 claims of one loop's flights."""
    main = flights[("airborne", DEFAULT_SCHEME, seed)]
    return (fig9_claims(flights, seed, point_xy(jam.position_m)) + fig10_claims(flights, seeds)
            + fig11_claims(main, [flights[("airborne", DEFAULT_SCHEME, s)] for s in seeds],
                           tuple(sc.layers.speeds_mps))
            + fig12_claims(main))


def _flight_files(out: Path, loop: str, flights: dict, seed: int,
                  sc: Scenario) -> dict[str, Path]:
    """``fig9_rates.csv`` and Figs. 9-12 of one loop (:data:`LOOP_FOLDERS`)."""
    folder = out / LOOP_FOLDERS[loop] if LOOP_FOLDERS[loop] else out
    folder.mkdir(parents=True, exist_ok=True)
    tag = "" if not LOOP_FOLDERS[loop] else f"{loop}_"
    rows = [(c, s, time_stamp(t), _fmt_rate(r)) for c in CONFIGS for s in SCHEMES
            for t, r in zip(flights[(c, s, seed)].t_s, fleet_rate(flights[(c, s, seed)]),
                            strict=True)]
    main = flights[("airborne", DEFAULT_SCHEME, seed)]
    return {
        f"{tag}fig9_rates": atomic_write_csv(folder / "fig9_rates.csv",
                                             ["case", "scheme", "t_s", "mean_rate_mbps"], rows),
        f"{tag}fig9": _plot_fig9(folder / "fig9.png", flights, seed),
        f"{tag}fig10": _plot_fig10(folder / "fig10.png", flights, seed,
                                   tuple(sc.layers.heights_m)),
        f"{tag}fig11": _plot_fig11(folder / "fig11.png", main),
        f"{tag}fig12": _plot_fig12(folder / "fig12.png", main),
    }


def _paper_loop_changes(sc: Scenario) -> dict[str, Any]:
    """The settings :func:`uamopt.scenario.paper_literal_loop` changes, before -> after."""
    a, b = instance_mapping(sc), instance_mapping(loop_scenario(sc, "paper"))
    return {f"{sec}.{k}": [a.get(sec, {}).get(k), v] for sec in ("planning", "cpf")
            for k, v in (b.get(sec) or {}).items() if (a.get(sec) or {}).get(k) != v}


def _fmt_rate(r: float) -> str:
    return "" if not math.isfinite(r) else f"{r:.6g}"
