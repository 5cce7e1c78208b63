"""The ``uamopt`` command: the typer app and every command's options.

Every command that reads a file goes through :mod:`uamopt.scenario`; bad input is an
:class:`~uamopt.errors.InputError`, printed as one line on stderr with exit status 2 by
:mod:`uamopt.cli.common` (the only place that does). The work behind ``solve`` /
``compare``, ``slots`` and ``study`` lives in :mod:`uamopt.cli.solve`,
:mod:`uamopt.cli.slots` and :mod:`uamopt.cli.study`; everything else calls
:mod:`uamopt.report` directly.
"""

from __future__ import annotations

import errno
import functools
import json
import os
import sys
from pathlib import Path
from typing import Any, NoReturn

import typer
from typer.exceptions import TyperException

from uamopt import scenario as scenario_mod
from uamopt.cli.common import (
    EXIT_INPUT,
    load_scenario,
    out_dir,
    set_verbosity,
    show_progress,
    split_list,
)
from uamopt.control import POLICIES, check_policy
from uamopt.errors import InputError

app = typer.Typer(
    add_completion=False,
    no_args_is_help=True,
    pretty_exceptions_enable=False,
    rich_markup_mode=None,  # plain click help: choices as <a|b>, metavars PATH / INTEGER
    help="RIS-aided trajectory optimisation in layered Urban Air Mobility.",
)


def _quiet(value: bool) -> bool:
    if value:
        set_verbosity(quiet=True)
    return value


def _verbose(value: int) -> int:
    if value:
        set_verbosity(verbose=value)
    return value


#: -q / -v after the command too (``uamopt simulate -q`` = ``uamopt -q simulate``); eager:
#: logging is set before the other options are checked and the command runs
QUIET = typer.Option(False, "--quiet", "-q", callback=_quiet, is_eager=True,
                     help="Only warnings and errors on stderr; no progress.")
VERBOSE = typer.Option(0, "--verbose", "-v", count=True, callback=_verbose, is_eager=True,
                       help="More on stderr: -v steps of long commands (also when stderr is "
                            "not a terminal), -vv debug.")
#: every command that can take over ~2 s has this option
PROGRESS = typer.Option(True, "--progress/--no-progress",
                        help="Progress bar on stderr (only on a terminal; off with -q).")


def _print_version(value: bool) -> None:
    if value:
        from uamopt._version import __version__

        typer.echo(f"uamopt {__version__}")
        raise typer.Exit()


@app.callback()
def _root(
    version: bool = typer.Option(False, "--version", callback=_print_version, is_eager=True,
                                 help="Print the version and exit."),
    quiet: bool = typer.Option(False, "--quiet", "-q",
                               help="Only warnings and errors on stderr; no progress."),
    verbose: int = typer.Option(0, "--verbose", "-v", count=True,
                                help="More on stderr: -v steps of long commands (also "
                                     "when stderr is not a terminal), -vv debug."),
) -> None:
    """RIS-aided trajectory optimisation in layered Urban Air Mobility."""
    set_verbosity(quiet=quiet, verbose=verbose, reset=True)



@app.command()
def validate(files: list[Path] = typer.Argument(..., help="Instance files (TOML)."),
             quiet: bool = QUIET, verbose: int = VERBOSE) -> None:
    """Check instance files (or suites, with every instance they list); one line per file."""
    from uamopt.cli.validate import check_file

    bad = 0
    queue = list(files)
    while queue:
        f = queue.pop(0)
        try:
            what, members = check_file(f)
            typer.echo(f"{f}: ok ({what})")
            queue[:0] = members
        except InputError as exc:
            bad += 1
            typer.echo(str(exc), err=True)
    if bad:
        raise typer.Exit(EXIT_INPUT)


@app.command()
def schema(quiet: bool = QUIET, verbose: int = VERBOSE) -> None:
    """Print the JSON Schema of instance files."""
    typer.echo(json.dumps(scenario_mod.json_schema(), indent=2))


@app.command()
def channel(
    file: Path | None = typer.Argument(None, help="Instance file; default: the paper preset."),
    out: Path = typer.Option(Path("out/channel"), "--out", help="Output directory."),
    progress: bool = PROGRESS,
    quiet: bool = QUIET,
    verbose: int = VERBOSE,
) -> None:
    """Data rate against time for every phase scheme (Fig. 9 a-c): CSV and PNG."""
    out = out_dir(out)  # before any work
    sc = load_scenario(file)
    from uamopt.report.channel import write_channel_report
    from uamopt.report.manifest import recording

    with recording(out, "uamopt channel"):
        written = write_channel_report(sc, out, progress=show_progress(progress))
    for p in written:
        typer.echo(str(p))


@app.command("delay-bounds")
def delay_bounds(
    file: Path | None = typer.Argument(None, help="Instance file; default: the paper preset."),
    out: Path = typer.Option(Path("out/delay-bounds"), "--out", help="Output directory."),
    quick: bool = typer.Option(False, "--quick", help="Fewer Monte-Carlo samples."),
    seed: int = typer.Option(0, "--seed", min=0, help="Seed of the Monte-Carlo check."),
    progress: bool = PROGRESS,
    quiet: bool = QUIET,
    verbose: int = VERBOSE,
) -> None:
    """Network-calculus delay bounds with a Monte-Carlo check (Fig. 8), and claims.json."""
    out = out_dir(out)
    sc = load_scenario(file)
    from uamopt.report.delay import write_delay_bounds
    from uamopt.report.manifest import recording

    with recording(out, "uamopt delay-bounds"):
        summary = write_delay_bounds(sc, out, quick=quick, seed=seed,
                                     progress=show_progress(progress))
    typer.echo(json.dumps(summary, indent=2, default=str))


@app.command()
def simulate(
    file: Path | None = typer.Argument(None, help="Scenario file; default: the paper's scenario."),
    out: Path = typer.Option(Path("out/simulate"), "--out", help="Output directory."),
    policy: str = typer.Option("gradient", "--policy", help=f"Small-time-scale policy: {' | '.join(POLICIES)}."),
    planner: str = typer.Option("lattice", "--planner", help="P4 planner: a P4 backend (lattice, pso, ipopt) or none."),
    no_switching: bool = typer.Option(False, "--no-switching", help="Disable layer switching (Alg. 3)."),
    seed: int = typer.Option(0, "--seed", min=0, help="Seed of the run's random generator."),
    animate: bool = typer.Option(False, "--animate", help="Also write animation.gif."),
    progress: bool = PROGRESS,
    json_out: bool = typer.Option(False, "--json", help="Print metrics.json instead of a summary."),
    quiet: bool = QUIET,
    verbose: int = VERBOSE,
) -> None:
    """Fly the layered airspace (Alg. 2): trajectories, events, metrics.json, figures."""
    from uamopt.control.planner import check_planner

    check_policy(policy)
    check_planner(planner)
    out = out_dir(out)
    sc = load_scenario(file)
    from uamopt.report.manifest import recording
    from uamopt.report.simulate import summary_lines, write_simulation

    with recording(out, "uamopt simulate"):
        summary = write_simulation(sc, out, policy=policy, planner=planner,
                                   switching=not no_switching, seed=seed, animate=animate,
                                   progress=show_progress(progress))
    if json_out:
        typer.echo(json.dumps(summary, indent=2, default=str))
    else:
        typer.echo("\n".join(summary_lines(summary, out)))


@app.command()
def solve(
    file: Path = typer.Argument(..., help="Instance file (TOML)."),
    solver: str | None = typer.Option(None, "--solver", help="Backend name, profile name or PROFILE.toml."),
    json_out: bool = typer.Option(False, "--json", help="One JSON object instead of a summary."),
    quiet: bool = QUIET,
    verbose: int = VERBOSE,
) -> None:
    """Solve one instance with one backend. Exit 0 solved, 1 not solved, 2 bad input."""
    from uamopt.cli.solve import solve_one

    raise typer.Exit(solve_one(file, solver, json_out))


@app.command()
def compare(
    file: Path = typer.Argument(..., help="Instance file (TOML)."),
    solvers: str = typer.Option(..., "--solvers", help="Comma-separated backends or profiles."),
    repeat: int = typer.Option(1, "--repeat", min=1, help="Repeats; the median time is reported."),
    json_out: bool = typer.Option(False, "--json", help="A JSON list instead of a table."),
    progress: bool = PROGRESS,
    quiet: bool = QUIET,
    verbose: int = VERBOSE,
) -> None:
    """Solve one instance with several backends on identical inputs; one row each."""
    from uamopt.cli.solve import compare_many

    raise typer.Exit(compare_many(file, split_list(solvers), repeat, json_out,
                                  progress=show_progress(progress)))


@app.command()
def slots(
    file: Path | None = typer.Argument(None, help="Scenario file; default: the paper's scenario."),
    out: Path = typer.Option(Path("out/slots"), "--out", help="Output directory."),
    backends: str = typer.Option("pso,lattice,ipopt", "--backends", help="Comma-separated P4 backends or profiles."),
    policy: str = typer.Option("gradient", "--policy", help=f"Policy that flies the aircraft: {' | '.join(POLICIES)}."),
    planner: str = typer.Option("lattice", "--planner", help="Planner that flies the aircraft."),
    seed: int = typer.Option(0, "--seed", min=0, help="Seed of the run."),
    quick: bool = typer.Option(False, "--quick", help="Only the first 5 s of the flight."),
    progress: bool = PROGRESS,
    quiet: bool = QUIET,
    verbose: int = VERBOSE,
) -> None:
    """Per-slot comparison along one flight: P4 backends per large slot, gradient vs QP per step."""
    from uamopt.cli.slots import run_per_slot

    out_dir(out)
    from uamopt.report.manifest import recording

    with recording(out, "uamopt slots"):
        code = run_per_slot(file, out, split_list(backends), policy, planner, seed, quick,
                            progress=show_progress(progress))
    raise typer.Exit(code)


@app.command()
def switching(
    file: Path | None = typer.Argument(None, help="Scenario file; default: problems/scenario/overcrowded.toml."),
    out: Path = typer.Option(Path("out/switching"), "--out", help="Output directory."),
    every: float = typer.Option(2.0, "--every", help="Seconds between the decision states compared."),
    policy: str = typer.Option("gradient", "--policy", help="Policy that flies the aircraft: gradient | qp."),
    seed: int = typer.Option(0, "--seed", help="Seed of the run."),
    quick: bool = typer.Option(False, "--quick", help="Only the first 4 s of the flight."),
    progress: bool = PROGRESS,
    quiet: bool = QUIET,
    verbose: int = VERBOSE,
) -> None:
    """Alg. 3 vs the assignment MILP on identical states: predicted and realised conflict time."""
    from uamopt.cli.switching import run_switching

    raise typer.Exit(run_switching(file, out, every, seed, policy, quick,
                                   progress=show_progress(progress)))


@app.command()
def study(
    file: Path = typer.Argument(..., help="Study file (TOML, schema uamopt.study/1)."),
    out: Path = typer.Option(..., "--out", help="Results folder (resumed if it holds this study)."),
    workers: int | None = typer.Option(None, "--workers", help="Local processes; with --dask, LocalCluster workers."),
    scheduler: str | None = typer.Option(None, "--scheduler", help="Dask scheduler address, e.g. tcp://host:8786."),
    dask: bool = typer.Option(False, "--dask", help="Run on a Dask LocalCluster (--workers N)."),
    progress: bool = PROGRESS,
    quiet: bool = QUIET,
    verbose: int = VERBOSE,
) -> None:
    """Run or resume a sweep: instances x grid x seeds x backends -> DIR/results.csv."""
    from uamopt.cli.study import run_study

    out_dir(out)
    from uamopt.report.manifest import recording

    with recording(out, "uamopt study", resumable=True):  # earlier cases are kept, not stale
        code = run_study(file, out, workers, scheduler, dask, show_progress(progress))
    raise typer.Exit(code)


@app.command()
def reproduce(
    out: Path = typer.Option(Path("out/reproduce"), "--out", help="Output directory."),
    quick: bool = typer.Option(False, "--quick", help="Fewer seeds, shorter runs (minutes)."),
    seed: int = typer.Option(0, "--seed", min=0, help="Base seed."),
    workers: int | None = typer.Option(None, "--workers", min=1, help="Processes for the Fig. 13 sweep."),
    progress: bool = PROGRESS,
    quiet: bool = QUIET,
    verbose: int = VERBOSE,
    loop: str = typer.Option("both", "--loop",
                             help="Loop of the Fig. 9-12 flights: consistent (the scenario's "
                                  "own), paper (the paper-literal loop) or both, side by side."),
) -> None:
    """Every figure of the paper's Sec. V, report.md and claims.json, measured from our runs."""
    from uamopt.report.manifest import recording
    from uamopt.report.reproduce import reproduce as run
    from uamopt.study.reproduce.config import check_loop

    check_loop(loop)
    out = out_dir(out)  # before any work (and before the manifest looks at it)
    with recording(out, "uamopt reproduce", resumable=True):  # Fig. 13's sweep resumes
        res = run(out, quick=quick, seed=seed, workers=workers,
                  progress=show_progress(progress), loop=loop)
    held = "; ".join(f"{h} of {n} claims hold with the {lp} loop"
                     for lp, (h, n) in res["held"].items())
    typer.echo(f"{out}/report.md: {held} ({res['timing_s'].get('total', float('nan')):.0f} s)")


#: metavars by parameter name: what the value is, not its Python type
_METAVARS = {"out": "DIR", "file": "FILE", "files": "FILE...", "solver": "NAME|PROFILE",
             "solvers": "A,B,...", "backends": "A,B,...", "scheduler": "ADDR", "seed": "N",
             "workers": "N", "repeat": "K"}


def _choices(name: str) -> tuple[str, ...] | None:
    if name == "policy":
        return POLICIES
    if name == "loop":
        from uamopt.study.reproduce.config import LOOP_CHOICES

        return LOOP_CHOICES
    if name == "planner":
        from uamopt.control.planner import planners

        return tuple(planners())
    return None


#: options whose choices cost imports (``--planner``: every solver backend): their metavar
#: is worked out only for a help text
_COSTLY_CHOICES = frozenset({"planner", "loop"})


def _set_metavars(cmd: Any, help_text: bool) -> None:
    """Sane metavars everywhere (``--out DIR``, ``--seed N``, ``--policy [gradient|qp]``):
    typer would print the Python type (``<path>``, ``<int range>``, ``<str>``). Without
    ``help_text``, not those of :data:`_COSTLY_CHOICES` (only a help text shows them)."""
    for sub in getattr(cmd, "commands", {}).values():
        _set_metavars(sub, help_text)
    for prm in cmd.params:
        if getattr(prm, "is_flag", False) or prm.name is None:
            continue
        if not help_text and prm.name in _COSTLY_CHOICES:
            continue
        choices = _choices(prm.name)
        if choices:
            prm.metavar = "[" + "|".join(choices) + "]"
        elif prm.name in _METAVARS:
            prm.metavar = _METAVARS[prm.name]


@functools.cache
def command(help_text: bool = True) -> Any:
    """The click command behind the app, built once (typer builds it on every call);
    ``help_text=False`` for a command line that asks for no help (:func:`_set_metavars`)."""
    cmd = typer.main.get_command(app)
    _set_metavars(cmd, help_text)
    return cmd


def _asks_for_help(args: list[str]) -> bool:
    """``--help`` anywhere, or no command at all (the app prints its help)."""
    return "--help" in args or not [a for a in args if not a.startswith("-")]


def _fail(message: str, code: int = EXIT_INPUT) -> NoReturn:
    print(f"uamopt: error: {' '.join(message.split())}", file=sys.stderr)
    sys.exit(code)


def main(argv: list[str] | None = None) -> None:
    """Entry point. Every failure is one line on stderr: bad input (a file, a field, an
    option, a usage error) exit 2; the exit status of a command otherwise."""
    # The command writes figures to files and never shows them: a file backend, unless the
    # user chose one. (Library code leaves the backend to its caller.)
    os.environ.setdefault("MPLBACKEND", "Agg")
    try:
        args = sys.argv[1:] if argv is None else list(argv)
        rv = command(_asks_for_help(args)).main(args=args, prog_name="uamopt",
                                                standalone_mode=False)
        sys.stdout.flush()  # a full or closed stdout is reported here, not at exit
    except InputError as exc:
        _fail(str(exc))
    except typer.Abort:
        _fail("aborted", 1)
    except TyperException as exc:  # click's usage errors: one line, not a box
        _fail(exc.format_message() if hasattr(exc, "format_message") else str(exc),
              getattr(exc, "exit_code", EXIT_INPUT))
    except OSError as exc:
        if exc.errno == errno.EPIPE:  # the reader went away (uamopt schema | head)
            sys.stderr.close()
            sys.exit(1)
        _fail(f"cannot write the output: {exc.strerror or exc}")
    sys.exit(rv if isinstance(rv, int) else 0)


if __name__ == "__main__":  # pragma: no cover
    main()
