"""The one progress helper (uamopt.progress): silent when disabled, counts when drawn."""

from __future__ import annotations

import io

import pytest

from uamopt import progress


def test_disabled_bar_draws_nothing(capsys: pytest.CaptureFixture[str]) -> None:
    with progress.progress_bar("work", 3, enabled=False) as bar:
        bar.advance()
        bar.update(2, total=4, description="more")
        bar.step(5, 10)
        bar.frame(1, 2)
    out = capsys.readouterr()
    assert out.out == "" and out.err == ""


def test_callbacks_count_what_is_done(monkeypatch: pytest.MonkeyPatch) -> None:
    """``step`` (the simulator: sample k of 0..n_steps) and ``frame`` (matplotlib: frame i
    of n) end at total = done; ``advance`` adds."""
    import rich.console

    buf = io.StringIO()
    real = rich.console.Console
    monkeypatch.setattr(rich.console, "Console",
                        lambda **kw: real(file=buf, force_terminal=False, width=100))
    with progress.progress_bar("flight", transient=False) as bar:
        for k in range(11):
            bar.step(k, 10)
        task = bar._progress.tasks[0]
        assert (task.completed, task.total) == (11, 11)
        for i in range(4):
            bar.frame(i, 4)
        assert (task.completed, task.total) == (4, 4)
        bar.update(0, total=3, description="phases")
        bar.advance(2)
        assert (task.completed, task.total, task.description) == (2, 3, "phases")
    assert "phases" in buf.getvalue()
