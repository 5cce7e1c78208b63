"""``uamopt simulate``: fly a scenario and write trajectories, events, metrics and figures.

Files (each written atomically: temporary file in the same directory, then ``os.replace``):

* ``trajectories.csv``: one row per sample and active aircraft (state, fields, force, rate);
* ``events.jsonl``: one JSON object per event (conflicts, switching, exits, planner failures);
* ``slots.jsonl``: one record per large time slot (planner status, objective, solve time);
* ``metrics.json``: :func:`uamopt.sim.metrics.summary` (comfort, goal tracking, mean
  rate) plus the run's settings (results only), and ``rate_gain``: the mean rate
  against the same flight (same scenario, policy, switching, seed) with
  ``--planner none``, flown here too;
* ``timings.json``: its wall-clock numbers (:func:`uamopt.io.split_timings`): the
  flight, and where the rest of the command's time goes (the reference flight, writing
  the tables, the metrics, the figures);
* ``trajectories.png`` (Fig. 10 as a space-time plot per layer: x against t, conflicts
  and switches marked), ``velocity.png`` (Fig. 11 a, b), ``fields.png``
  (Fig. 12 a-f), ``data_rate.png`` (Fig. 9-like, with the pairing that explains where a
  line stops or jumps); ``animation.gif`` with ``animate``.
"""

from __future__ import annotations

import json
import time
from pathlib import Path
from typing import Any

import numpy as np

from uamopt.fleet import SWITCHING
from uamopt.io import atomic_write, atomic_write_text, mbps, split_timings, time_stamped
from uamopt.params import FIELD_NAMES, field_weights
from uamopt.progress import progress_bar
from uamopt.report import figures
from uamopt.sim import metrics as metrics_mod

__all__ = ["summary_lines", "write_simulation"]

_CSV_COLS = ("t_s", "aircraft", "x_m", "h_m", "vx_mps", "vy_mps", "ax_mps2", "ay_mps2",
             "layer", "sw_state", "target", "server", "d_safe_m", "goal_x_m", "goal_h_m",
             *(f"F_{n}" for n in FIELD_NAMES), "F_total", "force_x_mps2", "force_y_mps2",
             "rate_mbps")



def _json_default(o: Any) -> Any:
    if isinstance(o, np.integer):
        return int(o)
    if isinstance(o, np.floating):
        return float(o)
    if isinstance(o, np.ndarray):
        return o.tolist()
    return str(o)


def _trajectory_table(log, weights: np.ndarray) -> np.ndarray:
    kk, ii = np.nonzero(log.active)
    total = log.fields[kk, ii] @ weights
    cols = [log.t_s[kk], ii, log.pos[kk, ii, 0], log.pos[kk, ii, 1], log.vel[kk, ii, 0],
            log.vel[kk, ii, 1], log.accel[kk, ii, 0], log.accel[kk, ii, 1], log.layer[kk, ii],
            log.sw_state[kk, ii], log.target[kk, ii], log.server[kk, ii], log.d_safe[kk, ii],
            log.goal[kk, ii, 0], log.goal[kk, ii, 1],
            *(log.fields[kk, ii, j] for j in range(5)), total, log.force[kk, ii, 0],
            log.force[kk, ii, 1], mbps(log.rate_bps[kk, ii])]
    return np.column_stack([np.asarray(c, dtype=float) for c in cols])


def _figures(log, sc, out: Path, title: str) -> list[Path]:
    import matplotlib.pyplot as plt

    n = log.n_aircraft
    colors = figures.aircraft_colors(n)
    few = n <= figures.MANY_AIRCRAFT
    paths = []

    # Fig. 10 as a space-time plot per flight layer: x against t, conflicts and switches
    layers = sorted({int(v) for v in np.unique(log.layer[log.active])}
                    | {int(v) for v in np.unique(log.target[log.active]) if v >= 0})
    fig, axes = plt.subplots(len(layers), 1, figsize=(9, 2.6 * len(layers) + 0.6),
                             sharex=True, squeeze=False)
    for ax, lay in zip(axes[::-1, 0], layers, strict=True):  # the top panel: the top layer
        figures.plot_space_time(log, lay, ax=ax, colors=colors if few else None,
                                lw=1.0 if few else 0.4)
        ax.set_ylabel(f"x [m], layer {lay}\n({sc.layers.heights_m[lay]:.0f} m)")
    axes[0, 0].legend(loc="upper left", fontsize=7, ncol=5)
    n_conf = sum(1 for e in log.events if e["type"] == "conflict_start")
    n_sw = sum(1 for e in log.events if e["type"] == "start")
    axes[0, 0].set_title(f"Space-time per layer ({title}): {n_conf} conflict episodes, "
                         f"{n_sw} switches started", fontsize=9)
    axes[-1, 0].set_xlabel("t [s]")
    paths.append(figures.save(fig, out / "trajectories.png"))

    # Fig. 11: horizontal and vertical velocity
    fig, axs = plt.subplots(1, 2, figsize=(12.5, 4), layout="constrained")
    for c in (0, 1):
        figures.plot_velocity(log, c, axs[c], colors=colors, lw=1.0 if few else 0.4)
    fig.suptitle(title)
    if few:
        figures.aircraft_legend(fig, colors, log.layer[0])
    paths.append(figures.save(fig, out / "velocity.png"))

    # Fig. 12: fields over time
    fig, axs = plt.subplots(2, 3, figsize=(15.5, 7), layout="constrained")
    figures.plot_fields(log, field_weights(sc), axs, colors=colors)
    fig.suptitle(f"Composite potential field over time ({title})")
    if few:
        figures.aircraft_legend(fig, colors, log.layer[0])
    paths.append(figures.save(fig, out / "fields.png"))

    # Fig. 9-like: data rate of the high-layer aircraft, and who serves whom
    paths.append(_rate_figure(log, sc, out, colors, few))
    return paths


LEGEND_MAX = 10  # data_rate.png: aircraft named in the legend / carriers on the y axis


def _rate_figure(log, sc, out: Path, colors: list[Any], few: bool) -> Path:
    """data_rate.png: (a) the rate of each served high-layer aircraft, (b) the RIS carrier
    serving it. A line stops where the aircraft has no carrier (every large slot the
    planner pairs by best capacity, one aircraft per carrier, among the 2 nearest carriers
    ahead and behind, docs/simulator.md "Planner": an aircraft ahead of the carriers can be
    left out) or leaves the airspace; a jump is a change of carrier."""
    import matplotlib.pyplot as plt
    from matplotlib.lines import Line2D

    t = log.t_s
    r = mbps(np.where(log.active, log.rate_bps, np.nan))
    srv = np.where(log.active, log.server, -1)
    airborne = sc.ris.mounting != "stationary"
    if airborne:
        fig, (ax, ax_s) = plt.subplots(2, 1, figsize=(9, 6), sharex=True, height_ratios=(3, 2),
                                       layout="constrained")
    else:
        fig, ax = plt.subplots(figsize=(9, 4), layout="constrained")
    exits = {int(e["aircraft"]): int(e["step"]) for e in log.events if e["type"] == "exit"}
    ever = np.flatnonzero(np.isfinite(r).any(axis=0))
    named = ever.size <= LEGEND_MAX  # a legend entry per aircraft only while it is readable
    for i in ever:
        served = np.isfinite(r[:, i])
        kw = {"color": colors[i], "lw": 1.0}
        ax.plot(t, r[:, i], label=f"aircraft {i}" if named else None, **kw)
        if not few:
            continue
        s = srv[:, i]
        new = np.flatnonzero(served[1:] & served[:-1] & (s[1:] != s[:-1])) + 1
        ax.plot(t[new], r[new, i], "o", ms=3.5, **kw)
        lost = np.flatnonzero(served[:-1] & ~served[1:])  # last sample served
        gone = np.array([k for k in lost if exits.get(int(i)) == int(k) + 1], dtype=np.int64)
        left = np.setdiff1d(lost, gone)
        ax.plot(t[left], r[left, i], "x", ms=5, mew=1.3, **kw)
        ax.plot(t[gone], r[gone, i], ">", ms=5, **kw)
        if airborne:
            ax_s.step(t, np.where(s >= 0, s, np.nan), where="post", **kw)
    handles, labels = ax.get_legend_handles_labels()
    if few and ever.size:
        marks = [("o", "served by another carrier from here"),
                 ("x", "no carrier in reach: not served"), (">", "leaves the airspace")]
        handles += [Line2D([], [], color="0.3", marker=m, ls="", mew=1.3) for m, _ in marks]
        labels += [txt for _, txt in marks]
        ax.legend(handles, labels, fontsize=7, ncol=2)
    ax.set(ylabel="data rate [Mb/s]",
           title=f"Data rate BS -> high-layer aircraft via RIS ({sc.ris.mounting}, "
                 f"{sc.ris.phase_scheme})")
    if airborne:
        carriers = sorted({int(c) for c in np.unique(srv) if c >= 0})
        if len(carriers) <= LEGEND_MAX:
            ax_s.set_yticks(carriers, [f"aircraft {c}" for c in carriers])
            ax_s.set_ylabel("served by RIS carrier")
        else:
            ax_s.set_ylabel("served by RIS carrier\n(aircraft index)")
        ax_s.set_xlabel("t [s]")
        ax_s.set_title("pairing: every large slot, by best capacity, one aircraft per carrier "
                       "(docs/simulator.md, Planner)", fontsize=8)
        ax_s.grid(alpha=0.3)
    else:
        ax.set_xlabel("t [s]")
    return figures.save(fig, out / "data_rate.png")


def _animation(log, sc, out: Path, max_frames: int = 120, progress: bool = False) -> Path:
    import matplotlib.pyplot as plt
    from matplotlib.animation import FuncAnimation, PillowWriter

    frames = np.unique(np.linspace(0, log.n_samples - 1, min(max_frames, log.n_samples)).astype(int))
    from matplotlib.lines import Line2D

    fig, ax = plt.subplots(figsize=(9, 3.8), layout="constrained")  # room for the x label
    for hl in sc.layers.heights_m:
        ax.axhline(hl, color="0.85", lw=0.8, ls="--", zorder=0)
    ax.set(xlim=(sc.airspace.x_min_m, sc.airspace.x_max_m),
           ylim=(-10, max(sc.layers.heights_m) + 30), xlabel="x [m]", ylabel="height [m]")
    bs = np.asarray(sc.base_station.position_m, dtype=float)
    ax.plot(*bs, "k^", ms=10, clip_on=False, zorder=3)
    if sc.ris.stationary_position_m is not None and sc.ris.mounting == "stationary":
        ax.plot(*sc.ris.stationary_position_m, "gs", ms=8, zorder=3)
    from matplotlib.collections import LineCollection

    links = LineCollection([], colors="tab:green", lw=0.8, alpha=0.6, zorder=2)
    ax.add_collection(links)
    sc_pts = ax.scatter([], [], s=18, zorder=4)
    txt = ax.text(0.01, 0.92, "", transform=ax.transAxes)
    ax.legend(handles=[Line2D([], [], marker="^", color="k", ls="", label="base station"),
                       Line2D([], [], marker="o", color="tab:green", ls="", label="RIS carrier"),
                       Line2D([], [], marker="o", color="tab:blue", ls="", label="aircraft"),
                       Line2D([], [], marker="o", color="tab:red", ls="", label="switching layer"),
                       Line2D([], [], color="tab:green", lw=0.8, label="RIS link (pair)")],
              loc="upper right", fontsize=7, ncol=5)

    def draw(k: int):
        a = log.active[k]
        carriers = np.zeros(log.n_aircraft, dtype=bool)
        srv = log.server[k][log.server[k] >= 0]
        carriers[srv[srv < log.n_aircraft]] = True
        sc_pts.set_offsets(log.pos[k][a])
        color = np.where(carriers[a], "tab:green", "tab:blue")
        sc_pts.set_color(np.where(log.sw_state[k][a] == SWITCHING, "tab:red", color).tolist())
        served = np.flatnonzero(a & (log.server[k] >= 0) & (log.server[k] < log.n_aircraft))
        links.set_segments([[log.pos[k, log.server[k, i]], log.pos[k, i]] for i in served])
        txt.set_text(f"t = {log.t_s[k]:.1f} s")
        return sc_pts, links, txt

    anim = FuncAnimation(fig, draw, frames=frames, blit=False)
    fps = max(1, int(round(len(frames) / max(log.t_s[-1], 1e-9))))
    path = out / "animation.gif"
    with progress_bar("animation.gif", len(frames), enabled=progress) as bar:
        atomic_write(path, lambda p: anim.save(str(p), writer=PillowWriter(fps=min(fps * 2, 20)),
                                               progress_callback=bar.frame))
    plt.close(fig)
    return path


def write_simulation(scenario, out_dir: Path, *, policy: str = "gradient",
                     planner: str = "lattice", switching: bool = True, seed: int = 0,
                     animate: bool = False, progress: bool = True) -> dict[str, Any]:
    """Fly ``scenario`` and write everything into ``out_dir``.

    Returns the metrics dict (also in ``metrics.json``) with ``files``: the paths written.
    Raises :class:`uamopt.errors.InputError` for bad input (aircraft starting in conflict,
    a missing RIS carrier, unknown policy or planner) and
    :class:`uamopt.sim.SimulationError` (an ``InputError``) if the state becomes NaN.
    """
    from uamopt.sim import Simulator

    out = Path(out_dir)
    t_start = time.perf_counter()
    sim = Simulator(scenario, policy=policy, planner=planner, switching=switching, seed=seed)
    t0 = time.perf_counter()
    n_steps = sim.n_steps
    show = progress and n_steps * sim.state.n >= 2000  # a short flight is done at once
    with progress_bar(f"simulate ({policy}, {planner})", n_steps + 1, enabled=show) as bar:
        log = sim.run(bar.step)
    wall = time.perf_counter() - t0
    out.mkdir(parents=True, exist_ok=True)  # only once the flight ended well (SimulationError)
    files: list[Path] = []
    phases: dict[str, float] = {}  # wall-clock seconds of the steps after the flight

    t1 = time.perf_counter()
    table = _trajectory_table(log, field_weights(scenario))
    int_cols = {"aircraft", "layer", "sw_state", "target", "server"}
    exact = {"x_m", "h_m", "vx_mps", "vy_mps", "d_safe_m"}  # round-trip: conflicts recompute
    fmt = ["%d" if c in int_cols else "%.17g" if c in exact else "%.9g" for c in _CSV_COLS]
    files.append(atomic_write(out / "trajectories.csv", lambda p: np.savetxt(
        p, table, delimiter=",", header=",".join(_CSV_COLS), comments="", fmt=fmt)))
    files.append(atomic_write_text(out / "events.jsonl", "".join(
        json.dumps(time_stamped(e), default=_json_default) + "\n" for e in log.events)))
    files.append(atomic_write_text(out / "slots.jsonl", "".join(
        json.dumps(time_stamped(s), default=_json_default) + "\n" for s in log.slots)))
    t2 = time.perf_counter()
    phases["write_time_s"] = t2 - t1

    m = metrics_mod.summary(log, a_max=scenario.dynamics.a_max_mps2)
    t3 = time.perf_counter()
    phases["metrics_time_s"] = t3 - t2
    if planner != "none":
        # the rate gain needs the same flight without goals: another flight, not the first
        # one re-read (the goal field changes every trajectory)
        with progress_bar("the same flight without planner (rate gain)", n_steps + 1,
                          enabled=show) as bar:
            base = Simulator(scenario, policy=policy, planner="none", switching=switching,
                             seed=seed).run(bar.step)
        rate0 = metrics_mod.mean_rate(base)
        r0 = None if rate0 is None else float(mbps(rate0))
        phases["reference_flight_time_s"] = time.perf_counter() - t3
    else:
        r0 = m["mean_rate_mbps"]  # this flight is its own reference
    m["rate_gain"] = dict(mean_rate_mbps=m["mean_rate_mbps"], mean_rate_no_planner_mbps=r0,
                          relative=metrics_mod.rate_gain(m["mean_rate_mbps"], r0))
    sim_s = n_steps * log.dt_s
    m["run"] = dict(scenario=scenario.name, policy=policy, planner=planner,
                    switching=bool(switching and scenario.layer_switching.enabled), seed=seed,
                    n_aircraft=log.n_aircraft, n_steps=n_steps, dt_s=log.dt_s,
                    wall_time_s=wall, real_time_factor=sim_s / wall if wall > 0 else None,
                    planner_solve_time_s=float(sum(s["solve_time_s"] for s in log.slots)),
                    qp_fallbacks=getattr(sim.policy, "n_fallbacks", None))
    m["conflict_rule"] = dict(c_vert_s=log.c_vert_s, vertical_min_m=log.vertical_min_m)
    title = f"{scenario.name}, {policy}, {planner}, switching {'on' if switching else 'off'}"
    t4 = time.perf_counter()
    files.extend(_figures(log, scenario, out, title))
    t5 = time.perf_counter()
    phases["figures_time_s"] = t5 - t4
    if animate:
        files.append(_animation(log, scenario, out, progress=progress))
        phases["animation_time_s"] = time.perf_counter() - t5
    phases["total_time_s"] = time.perf_counter() - t_start
    m["run"].update(phases)  # *_time_s: timings.json (split_timings)
    mpath, tpath = out / "metrics.json", out / "timings.json"
    m["files"] = [str(p) for p in [*files, mpath, tpath]]
    # Wall-clock numbers in their own file: metrics.json is the same bytes for the same
    # seed, run to run (uamopt.io.split_timings moves every *_time_s / wall_time_s key).
    results, timings = split_timings(json.loads(json.dumps(m, default=_json_default)))
    atomic_write_text(tpath, json.dumps(timings, indent=2) + "\n")
    atomic_write_text(mpath, json.dumps(results, indent=2) + "\n")
    return m


def _rate_line(m: dict[str, Any]) -> str:
    """The mean rate, and the rate gain with the extra flight it took (its wall time)."""
    rate, gain = m.get("mean_rate_mbps"), m.get("rate_gain", {})
    ref_s = m["run"].get("reference_flight_time_s")
    if rate is None:
        return "mean data rate -: no aircraft served"
    if ref_s is None:
        return f"mean data rate {rate:.1f} Mb/s (planner none: no rate gain to measure)"
    rel, r0 = gain.get("relative"), gain.get("mean_rate_no_planner_mbps")
    against = "-" if rel is None else f"{rel:+.1%}"
    base = "-" if r0 is None else f"{r0:.1f} Mb/s"
    return (f"mean data rate {rate:.1f} Mb/s: {against} over the same flight with --planner "
            f"none, {base}, flown too for it ({ref_s:.1f} s wall)")


def summary_lines(m: dict[str, Any], out: Path) -> list[str]:
    """What ``uamopt simulate`` prints: what happened, in a few lines, and where it is."""
    r = m["run"]
    sep = m.get("min_separation_m")
    ratio = m.get("min_separation_ratio")
    t_end = r["n_steps"] * r["dt_s"]
    lines = [
        f"flew {r['scenario']!r} for {t_end:g} s: {r['n_aircraft']} aircraft, policy "
        f"{r['policy']}, planner {r['planner']}, layer switching "
        f"{'on' if r['switching'] else 'off'}, seed {r['seed']} ({r['wall_time_s']:.1f} s wall)",
        f"conflicts {m['n_conflicts']} (longest {m['t_dur_ipr1_s']:.1f} s), layer switches "
        f"{m['n_layer_switches']} of {m['n_layer_switches_started']} started, min separation "
        + ("-" if sep is None else f"{sep:.1f} m ({ratio:.2f} x d_safe)"),
        f"IPR = 1 for t_dur >= {m['t_dur_ipr1_s']:.1f} s; planner failures "
        f"{m['planner_failures']}",
    ]
    lines.append(_rate_line(m))
    files = [Path(f) for f in m.get("files", [])]
    figs = [f.name for f in files if f.suffix in (".png", ".gif")]
    tables = [f.name for f in files if f.suffix not in (".png", ".gif")]
    lines.append(f"wrote {out}/: {', '.join(tables)}; figures {', '.join(figs)}")
    lines.append(f"columns and units: {out}/README.md (docs/outputs.md); all metrics: "
                 f"{out}/metrics.json")
    return lines
