"""The flight figures of the paper (Figs. 10-12), each drawn once.

Every function draws into ``ax`` (a new figure's axes when None) and returns the axes,
so ``uamopt simulate``, ``uamopt reproduce`` and a notebook draw the same picture. The
``flight`` argument is anything with the :class:`~uamopt.sim.logs.SimLog` arrays
``t_s [T]``, ``pos``, ``vel``, ``force``, ``force_goal`` ``[T, N, 2]``, ``fields [T, N,
5]``, ``layer``, ``sw_state`` ``[T, N]`` and ``active [T, N]`` (a SimLog, or the
reproduction's :class:`~uamopt.study.reproduce.flights.Flight`).
"""

from __future__ import annotations

import io
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from uamopt.fleet import SWITCHING
from uamopt.io import atomic_savefig, atomic_write_bytes

__all__ = ["FIELD_PANELS", "FIELD_UNITS", "aircraft_colors", "aircraft_legend", "conflict_samples",
           "field_panel_values", "plot_field", "plot_fields", "plot_space_time", "plot_trajectories",
           "plot_velocity", "save"]

#: Fig. 12's panels: title and what is plotted (weighted field values; (a)/(b) the CPF
#: force magnitude [m/s^2], with and without the goal field)
FIELD_PANELS: tuple[str, ...] = (
    "(a) |total force| [m/s^2]", "(b) |total force without goal| [m/s^2]",
    "(c) repulsive w3 F_repu", "(d) attractive w1 F_attr", "(e) stable w2 F_stab",
    "(f) layered w4 F_layer",
)
#: y-axis label of each Fig. 12 panel: the unit of the plotted quantity (the weights are
#: unitless numbers, so w*F has the unit of F: docs/outputs.md, trajectories.csv)
FIELD_UNITS: tuple[str, ...] = (
    "[m/s^2]", "[m/s^2]", "w3 F_repu [1/m^2]", "w1 F_attr [m^2]", "w2 F_stab [m^2/s^2]",
    "w4 F_layer [m^2]",
)


def _axes(ax: Any, figsize: tuple[float, float] = (9, 4)) -> Any:
    if ax is not None:
        return ax
    import matplotlib.pyplot as plt

    return plt.subplots(figsize=figsize)[1]


MANY_AIRCRAFT = 60  # beyond this, per-aircraft colours are noise: thin grey lines


def aircraft_colors(n: int) -> list[Any]:
    """One colour per aircraft (grey for all beyond :data:`MANY_AIRCRAFT`)."""
    import matplotlib.pyplot as plt

    if n > MANY_AIRCRAFT:
        return ["0.4"] * n
    cmap = plt.get_cmap("tab20" if n > 10 else "tab10")
    return [cmap(i % cmap.N) for i in range(n)]


def aircraft_legend(fig: Any, colors: Sequence[Any], layers: Sequence[int]) -> None:
    """One legend for the figure: a colour per aircraft, with its starting layer."""
    from matplotlib.lines import Line2D

    handles = [Line2D([], [], color=c, lw=1.5) for c in colors]
    labels = [f"aircraft {i} (layer {int(lay)})" for i, lay in enumerate(layers)]
    rows = max(1, int(fig.get_figheight() * 5.5))  # entries of 7 pt that fit the height
    fig.legend(handles, labels, loc="outside right center", fontsize=7, frameon=False,
               ncol=-(-len(labels) // rows))


def _all_zero(values: np.ndarray) -> bool:
    v = np.asarray(values, dtype=float)
    fin = v[np.isfinite(v)]
    return fin.size == 0 or bool(np.all(np.abs(fin) < 1e-12))


def _say_zero(ax: Any) -> None:
    """An identically zero panel says so instead of drawing flat lines."""
    ax.text(0.5, 0.5, "identically 0 in this run", transform=ax.transAxes, ha="center",
            va="center", color="0.4", fontsize=9)
    ax.set_yticks([])


def _line_kw(colors: Sequence[Any] | None, i: int, lw: float) -> dict[str, Any]:
    return {"lw": lw} if colors is None else {"lw": lw, "color": colors[i]}


def _in_layer(flight: Any) -> np.ndarray:
    return np.asarray(flight.active) & (np.asarray(flight.sw_state) != SWITCHING)


def plot_trajectories(flight: Any, heights_m: Sequence[float], ax: Any = None, *,
                      colors: Sequence[Any] | None = None, lw: float = 1.1,
                      switch_starts: Sequence[tuple[float, float]] = ()) -> Any:
    """Fig. 10: height [m] against x [m] of every aircraft while active; dashed layer
    heights; ``switch_starts`` (x_m, h_m) marked with triangles."""
    ax = _axes(ax)
    act = np.asarray(flight.active)
    x = np.where(act, flight.pos[..., 0], np.nan)
    h = np.where(act, flight.pos[..., 1], np.nan)
    for i in range(x.shape[1]):
        ax.plot(x[:, i], h[:, i], **_line_kw(colors, i, lw))
    for hl in heights_m:
        ax.axhline(hl, color="0.8", lw=0.8, ls="--", zorder=0)
    if len(switch_starts):
        xs, hs = zip(*switch_starts, strict=True)
        ax.plot(xs, hs, "kv", ms=5, label="switch start")
        ax.legend(loc="upper left", fontsize=8)
    ax.set(xlabel="x [m]", ylabel="height [m]")
    return ax


def conflict_samples(log: Any) -> np.ndarray:
    """``[T, N]`` bool: aircraft in a conflict episode at each sample (from the events,
    :func:`uamopt.sim.metrics.event_episodes`)."""
    from uamopt.sim.metrics import event_episodes

    n_samples, n = np.asarray(log.active).shape
    m = np.zeros((n_samples, n), dtype=bool)
    for code, k0, count in event_episodes(log.events, n, log.dt_s):
        m[max(k0, 0):k0 + count, [code // n, code % n]] = True
    return m


def plot_space_time(log: Any, layer: int, ax: Any = None, *,
                    colors: Sequence[Any] | None = None, lw: float = 1.0) -> Any:
    """Fig. 10 as a space-time plot of one layer: x [m] against t [s] of the aircraft in
    ``layer`` (solid), switching into or out of it (dashed), samples in a 3-D conflict (red
    dots), switch starts (triangle up, in the origin layer) and landings (triangle down,
    in the target layer), with a legend entry for each."""
    ax = _axes(ax, (9, 3))
    t, x = log.t_s, log.pos[..., 0]
    act = np.asarray(log.active)
    sw = act & (np.asarray(log.sw_state) == SWITCHING)
    in_l = act & ~sw & (np.asarray(log.layer) == layer)
    moving = sw & ((np.asarray(log.layer) == layer) | (np.asarray(log.target) == layer))
    for i in range(x.shape[1]):
        kw = _line_kw(colors, i, lw)
        kw.setdefault("color", "0.45")
        ax.plot(t, np.where(in_l[:, i], x[:, i], np.nan), **kw)
        ax.plot(t, np.where(moving[:, i], x[:, i], np.nan), ls="--", **kw)
    ax.plot([], [], color="0.3", lw=1.0, label="in layer")
    ax.plot([], [], color="0.3", lw=1.0, ls="--", label="switching")
    kk, ii = np.nonzero(conflict_samples(log) & (in_l | moving))
    ax.plot(t[kk], x[kk, ii], ".", color="red", ms=2.5, label="in conflict (3-D)")
    st = [e for e in log.events if e["type"] == "start" and e["layer"] == layer]
    ax.plot([e["t_s"] for e in st], [e["x_m"] for e in st], "k^", ms=5, label="switch start")
    land = [e for e in log.events if e["type"] == "complete" and e["target"] == layer]
    ax.plot([e["t_s"] for e in land], [e["x_m"] for e in land], "kv", ms=5,
            label="switch landed")
    ax.grid(alpha=0.3)
    return ax


def plot_velocity(flight: Any, component: int, ax: Any = None, *,
                  colors: Sequence[Any] | None = None, lw: float = 0.9) -> Any:
    """Fig. 11: velocity component 0 (v_x, a) or 1 (v_y, b) [m/s] against t [s]."""
    ax = _axes(ax)
    v = np.where(np.asarray(flight.active), flight.vel[..., component], np.nan)
    if _all_zero(v):
        _say_zero(ax)
        ax.set_xlim(float(flight.t_s[0]), float(flight.t_s[-1]))  # the other panel's t
    else:
        for i in range(v.shape[1]):
            ax.plot(flight.t_s, v[:, i], **_line_kw(colors, i, lw))
    name = ("(a) horizontal velocity", "(b) vertical velocity")[component]
    ax.set(xlabel="t [s]", ylabel=("v_x [m/s]", "v_y [m/s]")[component], title=name)
    return ax


def field_panel_values(flight: Any, weights: np.ndarray) -> list[np.ndarray]:
    """The ``[T, N]`` values of :data:`FIELD_PANELS`, NaN where an aircraft is not
    flying in a layer (inactive or on a switch profile)."""
    w = np.asarray(weights, dtype=float)
    vals = [np.linalg.norm(flight.force, axis=-1),
            np.linalg.norm(flight.force - flight.force_goal, axis=-1),
            w[2] * flight.fields[..., 2], w[0] * flight.fields[..., 0],
            w[1] * flight.fields[..., 1], w[3] * flight.fields[..., 3]]
    inl = _in_layer(flight)
    return [np.where(inl, v, np.nan) for v in vals]


def plot_field(t_s: np.ndarray, values: np.ndarray, title: str, ax: Any = None, *,
               colors: Sequence[Any] | None = None, lw: float = 0.8,
               fleet_mean: bool = False, ylabel: str = "") -> Any:
    """One Fig. 12 panel: ``values [T, N]`` against t [s], optionally the fleet mean; an
    identically zero panel says so instead of drawing flat lines."""
    ax = _axes(ax)
    ax.set(title=title, xlabel="t [s]", ylabel=ylabel)
    ax.title.set_fontsize(9)
    if _all_zero(values):
        _say_zero(ax)
        ax.set_xlim(float(t_s[0]), float(t_s[-1]))
        return ax
    for i in range(values.shape[1]):
        ax.plot(t_s, values[:, i], **_line_kw(colors, i, lw))
    _clip_outlier(ax, t_s, values)
    if fleet_mean:
        with np.errstate(all="ignore"):
            ax.plot(t_s, np.nanmean(values, axis=1), color="k", lw=2.0, label="fleet mean")
    ax.set(title=title, xlabel="t [s]")
    ax.title.set_fontsize(9)
    return ax


OUTLIER = 20.0  # a peak this many times the 99th percentile would flatten every other line


def _clip_outlier(ax: Any, t_s: np.ndarray, values: np.ndarray) -> None:
    """Keep the bulk readable when a few samples dwarf it (a repulsive field at a near
    collision, a start in conflict): the y axis ends above the 99th percentile and the
    panel says where the peak is and how high."""
    v = np.asarray(values, dtype=float)
    fin = v[np.isfinite(v)]
    if fin.size < 100:
        return
    lo, p99, top = float(fin.min()), float(np.percentile(fin, 99)), float(fin.max())
    if not top > OUTLIER * max(abs(p99), 1e-12):
        return
    if not 1.5 * p99 > min(lo, 0.0):  # a bulk at zero (a field off nearly all flight):
        return  # nothing to keep readable but the peaks themselves, and no empty axis
    k, i = np.unravel_index(np.nanargmax(np.where(np.isfinite(v), v, -np.inf)), v.shape)
    ax.set_ylim(min(lo, 0.0), 1.5 * p99)
    ax.text(0.98, 0.95, f"off scale: peak {top:.3g} (aircraft {i}, t = {t_s[k]:.1f} s)",
            transform=ax.transAxes, ha="right", va="top", fontsize=7, color="0.3")


def plot_fields(flight: Any, weights: np.ndarray, axes: Any = None, *,
                colors: Sequence[Any] | None = None, fleet_mean: bool = False) -> Any:
    """Fig. 12 a-f on a 2 x 3 grid of axes (a new figure when None); the axes."""
    if axes is None:
        import matplotlib.pyplot as plt

        axes = plt.subplots(2, 3, figsize=(14, 7))[1]
    for ax, title, unit, v in zip(np.ravel(axes), FIELD_PANELS, FIELD_UNITS,
                                  field_panel_values(flight, weights), strict=True):
        plot_field(flight.t_s, v, title, ax, colors=colors, fleet_mean=fleet_mean, ylabel=unit)
    if fleet_mean:
        np.ravel(axes)[0].legend(fontsize=7)
    return axes


def save(fig: Any, path: Path, dpi: int = 120) -> Path:
    """Lay out ``fig``, write it to ``path`` atomically, close it; the path.

    A PNG on an Agg canvas is drawn once and its pixels written as ``savefig`` writes
    them (the same bytes): ``savefig`` walks a figure with a layout engine twice, once to
    lay it out and once to render it (about a tenth of a figure's time)."""
    import matplotlib.pyplot as plt

    if fig.get_layout_engine() is None:  # a constrained layout (outside legend) stays
        fig.tight_layout()
    try:
        if Path(path).suffix == ".png" and _drawn_once_is_savefig(fig):
            return atomic_write_bytes(path, _png_drawn_once(fig, dpi))
        return atomic_savefig(fig, path, dpi=dpi)
    finally:
        plt.close(fig)


def _drawn_once_is_savefig(fig: Any) -> bool:
    """An Agg canvas and the default ``savefig`` settings (colours from the figure, no
    crop, not transparent): what ``savefig`` would change is then nothing."""
    import matplotlib as mpl
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    rc = mpl.rcParams
    return (isinstance(fig.canvas, FigureCanvasAgg) and rc["savefig.bbox"] is None
            and not rc["savefig.transparent"]
            and rc["savefig.facecolor"] == "auto" and rc["savefig.edgecolor"] == "auto")


def _png_drawn_once(fig: Any, dpi: float) -> bytes:
    import matplotlib.image as mimage

    fig.set_dpi(dpi)  # the figure is closed after (save)
    fig.canvas.draw()  # lays out (the layout engine) and renders in one walk
    buf = io.BytesIO()
    mimage.imsave(buf, fig.canvas.buffer_rgba(), format="png", origin="upper", dpi=fig.dpi)
    return buf.getvalue()
