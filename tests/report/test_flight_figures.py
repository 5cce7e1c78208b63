"""``uamopt simulate``'s figures and GIF are written (the drawing itself is looked at by
eye: docs/simulator.md says what each one shows)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from PIL import Image

from uamopt import scenario
from uamopt.report import figures
from uamopt.report.simulate import write_simulation


def test_animation_and_figures_are_written(tmp_path: Path) -> None:
    sc = scenario.from_mapping({"schema": "uamopt.problem/1", "time": {"duration_s": 2.0}})
    m = write_simulation(sc, tmp_path, planner="none", animate=True, progress=False)
    names = {Path(f).name for f in m["files"]}
    assert {"trajectories.png", "velocity.png", "fields.png", "data_rate.png",
            "animation.gif"} <= names
    gif = Image.open(tmp_path / "animation.gif")
    assert gif.n_frames > 1


def test_an_off_scale_peak_is_clipped_and_named() -> None:
    import matplotlib

    matplotlib.use("Agg")
    t = np.arange(200) * 0.1
    v = np.ones((200, 3))
    v[2, 1] = 1e6  # a start in conflict: one huge repulsive sample
    ax = figures.plot_field(t, v, "x")
    assert ax.get_ylim()[1] < 10
    texts = [x.get_text() for x in ax.texts]
    assert texts == ["off scale: peak 1e+06 (aircraft 1, t = 0.2 s)"]
    ax = figures.plot_field(t, np.ones((200, 3)), "y")  # nothing off scale: no note
    assert not [x for x in ax.texts if "off scale" in x.get_text()]


def test_a_peak_over_a_zero_bulk_is_not_clipped_to_an_empty_axis() -> None:
    import warnings

    import matplotlib

    matplotlib.use("Agg")
    t = np.arange(200) * 0.1
    v = np.zeros((200, 3))
    v[5, 2] = 3.0  # a repulsive field that acts in one sample only
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # matplotlib warns on identical y limits
        ax = figures.plot_field(t, v, "z")
    assert ax.get_ylim()[1] >= 3.0
    assert not [x for x in ax.texts if "off scale" in x.get_text()]


def test_a_png_drawn_once_is_the_savefig_png(tmp_path: Path) -> None:
    """figures.save draws a PNG once (savefig lays a constrained figure out in a walk of
    its own): the bytes are savefig's, for a constrained and a tight layout."""
    import io

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    def fig(layout):
        f, axs = plt.subplots(1, 2, figsize=(6, 3), layout=layout)
        for i, ax in enumerate(axs):
            ax.plot(np.arange(50) ** (i + 1), label=f"line {i}")
            ax.set(title=f"panel {i}", xlabel="t [s]")
        f.legend(loc="outside right center" if layout else "upper right")
        return f

    for layout in ("constrained", None):
        want = io.BytesIO()
        f = fig(layout)
        if layout is None:
            f.tight_layout()
        f.savefig(want, format="png", dpi=120)
        plt.close(f)
        path = figures.save(fig(layout), tmp_path / "x.png", dpi=120)
        assert path.read_bytes() == want.getvalue()


def test_the_space_time_conflict_marks_are_the_traced_conflicts() -> None:
    """The red samples of the space-time plot (read from the events) are the samples of
    every aircraft in a conflict pair that the metrics trace from the trajectories."""
    from uamopt.sim import Simulator, metrics

    sc = scenario.load("problems/scenario/overcrowded.toml")
    sc = sc.model_copy(update={"time": sc.time.model_copy(update={"duration_s": 8.0})})
    log = Simulator(sc, planner="none", seed=0).run()
    codes = metrics.trace_conflicts(log.pos, log.vel, log.active, log.d_safe,
                                    c_vert_s=log.c_vert_s, vertical_min_m=log.vertical_min_m)
    want = np.zeros(np.asarray(log.active).shape, dtype=bool)
    n = want.shape[1]
    for k, c in enumerate(codes):
        want[k, c // n] = True
        want[k, c % n] = True
    got = figures.conflict_samples(log)
    assert want.any()
    assert np.array_equal(got, want)
