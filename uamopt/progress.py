"""Progress of long work on stderr: the one bar every command draws.

The caller decides whether a bar is drawn (the command line: only when stderr is a
terminal and not ``--quiet``, :func:`uamopt.cli.common.show_progress`); a disabled bar
costs nothing, so library code can report progress unconditionally. Output on stdout
(tables, JSON, the paths written) is never touched.

    with progress_bar("delay bounds", total=8, enabled=show) as bar:
        ...
        bar.advance(description="Monte-Carlo check")
"""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any

__all__ = ["Bar", "progress_bar"]


class Bar:
    """Handle of a running bar; every method is a no-op when the bar is disabled."""

    def __init__(self, progress: Any = None, task: Any = None) -> None:
        self._progress, self._task = progress, task

    def advance(self, n: float = 1, *, description: str | None = None) -> None:
        """``n`` more units done; ``description``: what runs now."""
        if self._progress is not None:
            kw = {} if description is None else {"description": description}
            self._progress.update(self._task, advance=n, **kw)

    def update(self, completed: float | None = None, *, total: float | None = None,
               description: str | None = None) -> None:
        """Set the units done (and the total, or the description)."""
        if self._progress is not None:
            kw: dict[str, Any] = {}
            if completed is not None:
                kw["completed"] = completed
            if total is not None:
                kw["total"] = total
            if description is not None:
                kw["description"] = description
            self._progress.update(self._task, **kw)

    def step(self, k: int, n_steps: int) -> None:
        """The simulator's callback (``Simulator.run(bar.step)``): sample ``k`` of
        ``0 .. n_steps`` recorded."""
        self.update(k + 1, total=n_steps + 1)

    def frame(self, i: int, n: int) -> None:
        """matplotlib's ``Animation.save(progress_callback=bar.frame)``: frame ``i``
        (0-based) of ``n`` written."""
        self.update(i + 1, total=n)


@contextmanager
def progress_bar(description: str, total: float | None = None, *, enabled: bool = True,
                 completed: int = 0, transient: bool = True, eta: bool = True
                 ) -> Iterator[Bar]:
    """A bar on stderr: description, bar, done / total, elapsed and remaining time.

    ``total=None``: an open-ended bar until :meth:`Bar.update` gives one. ``transient``:
    the bar disappears when done (a study keeps its last state on screen). ``eta=False``:
    no remaining time, for units of very different lengths (the phases of a command).
    Log lines printed meanwhile appear above the bar.
    """
    if not enabled:
        yield Bar()
        return
    from rich.console import Console
    from rich.progress import (
        BarColumn,
        MofNCompleteColumn,
        Progress,
        TextColumn,
        TimeElapsedColumn,
        TimeRemainingColumn,
    )

    columns = [TextColumn("[bold]{task.description}"), BarColumn(), MofNCompleteColumn(),
               TimeElapsedColumn(), *([TimeRemainingColumn()] if eta else [])]
    with Progress(*columns, console=Console(stderr=True), transient=transient) as progress:
        yield Bar(progress, progress.add_task(description, total=total, completed=completed))
