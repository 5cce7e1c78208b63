"""What every ``uamopt`` command shares: exit codes and argument helpers.

Bad input anywhere below a command is an :class:`~uamopt.errors.InputError`; it reaches
the user only through :func:`uamopt.cli.app.main` (one line ``uamopt: error: FILE:
FIELD: what``, exit status :data:`EXIT_INPUT`).
"""

from __future__ import annotations

import sys
from pathlib import Path

from uamopt import scenario as scenario_mod
from uamopt.io import check_out_dir

#: Exit status: done / a solver or case ran but did not succeed / bad input.
EXIT_OK, EXIT_FAILED, EXIT_INPUT = 0, 1, 2


def load_scenario(file: Path | None) -> scenario_mod.Scenario:
    """The instance in ``file``, or the built-in paper preset when no file is given."""
    return scenario_mod.default() if file is None else scenario_mod.load(file)


def out_dir(out: Path) -> Path:
    """Check ``--out`` before any work (:func:`uamopt.io.check_out_dir`: under a file,
    unwritable, a name too long, a dangling symlink); the writers create it only once
    their input is valid, so bad input leaves no folder behind."""
    return check_out_dir(out)


def split_list(text: str) -> list[str]:
    """``a, b,c`` -> ``["a", "b", "c"]`` (empty items dropped)."""
    return [s.strip() for s in text.split(",") if s.strip()]


#: ``-q`` / ``-v`` of this invocation, given before the command or after it
#: (``uamopt -q simulate`` or ``uamopt simulate -q``): the root resets it, a command adds
_VERBOSITY = {"quiet": False, "verbose": 0}


def set_verbosity(*, quiet: bool | None = None, verbose: int | None = None,
                  reset: bool = False) -> None:
    """Record ``--quiet`` / ``--verbose`` (``reset``: the root of a new invocation) and
    configure logging from what was given so far."""
    if reset:
        _VERBOSITY.update(quiet=False, verbose=0)
    if quiet:
        _VERBOSITY["quiet"] = True
    if verbose:
        _VERBOSITY["verbose"] = max(int(_VERBOSITY["verbose"]), verbose)
    configure_logging(quiet=bool(_VERBOSITY["quiet"]), verbose=int(_VERBOSITY["verbose"]))


def configure_logging(*, quiet: bool = False, verbose: int = 0) -> None:
    """The ``uamopt`` logger on stderr, one line per message (``uamopt: ...``).

    Default: the steps of long commands (INFO) when stderr is a terminal, warnings only
    otherwise (logs and CI stay clean); ``--quiet``: warnings only; ``-v``: INFO also
    when not a terminal; ``-vv``: DEBUG. Library code only logs; this is the one place
    that decides what is shown.
    """
    import logging

    if quiet:
        level = logging.WARNING
    elif verbose >= 2:
        level = logging.DEBUG
    elif verbose == 1 or sys.stderr.isatty():
        level = logging.INFO
    else:
        level = logging.WARNING
    log = logging.getLogger("uamopt")
    log.setLevel(level)
    if not any(getattr(h, "_uamopt", False) for h in log.handlers):
        handler = logging.StreamHandler(_CurrentStderr())
        handler.setFormatter(logging.Formatter("uamopt: %(message)s"))
        handler._uamopt = True  # type: ignore[attr-defined]
        log.addHandler(handler)
    log.propagate = False


class _CurrentStderr:
    """``sys.stderr`` as it is at each write: a test runner may have swapped it, and a
    progress bar (:mod:`uamopt.progress`) redirects it to print log lines above itself."""

    def write(self, text: str) -> int:
        return sys.stderr.write(text)

    def flush(self) -> None:
        sys.stderr.flush()


def show_progress(requested: bool) -> bool:
    """Draw a progress bar only when asked, stderr is a terminal and not ``--quiet``."""
    import logging

    return bool(requested and sys.stderr.isatty()
                and logging.getLogger("uamopt").getEffectiveLevel() <= logging.INFO)
