"""Atomic file output: a reader never sees a half-written file.

Each writer writes to a temporary file in the target's folder and renames it into
place with ``os.replace`` (atomic on POSIX), so an interrupted run leaves either the
old file or the new one, never a torn one.
"""

from __future__ import annotations

import contextlib
import csv
import io
import json
import os
import shutil
import sys
import tempfile
from collections.abc import Callable, Iterable, Iterator, Sequence
from pathlib import Path
from typing import Any

from uamopt.errors import InputError

# Written time stamps [s] are rounded to 1 ns, so that t = k * dt shows 22.3, not the
# binary rounding noise 22.300000000000004 (docs/outputs.md); far below any step dt.
TIME_DECIMALS = 9


def time_stamp(t_s: float) -> float:
    """A time [s] as the writers write it: rounded to :data:`TIME_DECIMALS` decimals."""
    return round(float(t_s), TIME_DECIMALS)


# Written data rates are in Mb/s (``*_mbps``, 1 Mb = 10**6 bit): the one rate unit of every
# output file, figure and report (docs/outputs.md). The physics computes in bit/s.
BIT_PER_MB = 1e6


def mbps(rate_bps: Any) -> Any:
    """A data rate [bit/s] (a float or an array) in the written unit Mb/s."""
    return rate_bps / BIT_PER_MB


def time_stamped(record: dict[str, Any]) -> dict[str, Any]:
    """``record`` with its ``t_s`` (if any) rounded by :func:`time_stamp`."""
    if "t_s" not in record:
        return record
    return {**record, "t_s": time_stamp(record["t_s"])}


# Temporary files of atomic_write start with this; one left by a kill is not content.
TEMP_PREFIX = ".uamopt-tmp."


def is_temp(path: Path) -> bool:
    """A leftover temporary file of :func:`atomic_write` (or of an older version's
    ``.NAME.XXXX.SUFFIX`` files) or a lock file of :func:`folder_lock`."""
    name = Path(path).name
    return name.startswith(TEMP_PREFIX) or name == LOCK_NAME or (
        name.startswith(".") and name.count(".") >= 3)


def atomic_write(path: Path, write: Callable[[Path], object]) -> Path:
    """Call ``write(tmp)`` on a temporary file next to ``path``, then rename it into place.

    For writers that want a file name (``numpy.savetxt``, matplotlib animations).
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f"{TEMP_PREFIX}{path.name}.", suffix=path.suffix,
                               dir=path.parent)
    os.close(fd)
    try:
        write(Path(tmp))
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)  # mkstemp creates 0600; give the usual file mode
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path


def atomic_write_bytes(path: Path, data: bytes) -> Path:
    return atomic_write(path, lambda p: p.write_bytes(data))


def atomic_write_text(path: Path, text: str) -> Path:
    return atomic_write_bytes(path, text.encode("utf-8"))


def atomic_write_json(path: Path, obj: Any) -> Path:
    return atomic_write_text(path, json.dumps(obj, indent=2, default=_jsonable) + "\n")


def atomic_write_csv(path: Path, header: Sequence[str], rows: Iterable[Sequence[Any]]) -> Path:
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(header)
    w.writerows(rows)
    return atomic_write_text(path, buf.getvalue())


def atomic_savefig(fig: Any, path: Path, **kwargs: Any) -> Path:
    """Save a matplotlib figure atomically (format from the suffix)."""
    buf = io.BytesIO()
    fig.savefig(buf, format=Path(path).suffix.lstrip(".") or "png", **kwargs)
    return atomic_write_bytes(path, buf.getvalue())


def _jsonable(o: Any) -> Any:
    try:
        import numpy as np

        if isinstance(o, np.generic):
            return o.item()
        if isinstance(o, np.ndarray):
            return o.tolist()
    except ImportError:  # pragma: no cover
        pass
    if isinstance(o, Path):
        return str(o)
    raise TypeError(f"not JSON serialisable: {type(o).__name__}")


# ------------------------------------------------------------------ the --out folder
_NAME_MAX = 255  # bytes of one path component on Linux, macOS and Windows file systems


def check_out_dir(out: Path, field: str = "--out") -> Path:
    """Check that ``out`` can be the output folder, before any work, without creating it.

    Refused (:class:`InputError`): a path that exists and is not a folder, a dangling
    symlink, a path under a file, a name over the file system's limit, and a folder
    that cannot be written (tried by creating and removing a temporary folder in the
    nearest existing ancestor, which also catches read-only file systems and holds for
    root, whom permission bits do not stop).
    """
    out = Path(out)
    where = dict(file=str(out), field=field)
    for part in out.parts:  # before any system call, which would fail on it anyway
        if len(os.fsencode(part)) > _NAME_MAX:
            raise InputError(f"a name of {len(os.fsencode(part))} bytes, over the file "
                             f"system's limit of {_NAME_MAX}", **where)
    try:
        if out.is_symlink() and not out.exists():
            raise InputError("a dangling symlink (its target does not exist)", **where)
        if out.exists() and not out.is_dir():
            raise InputError("exists and is not a directory", **where)
        probe = out
        while not probe.exists():  # the nearest ancestor that exists
            if probe.is_symlink():
                raise InputError(f"{probe} is a dangling symlink", **where)
            probe = probe.parent
        if not probe.is_dir():
            raise InputError(f"{probe} is a file, not a folder", **where)
        shutil.rmtree(tempfile.mkdtemp(prefix=".uamopt-probe-", dir=probe))
    except OSError as exc:  # a symlink loop, a read-only or full file system, permissions
        raise InputError(f"cannot write here: {exc.strerror or exc}", **where) from None
    return out


def remove_if_empty(out: Path) -> None:
    """Remove ``out`` if it is an empty folder (a run that failed before writing)."""
    with contextlib.suppress(OSError):
        Path(out).rmdir()


# ------------------------------------------------------------- results vs timings
TIMING_KEYS = ("wall_time_s", "real_time_factor", "timing_s")


def is_timing(key: str) -> bool:
    """Keys that hold wall-clock measurements: they differ run to run."""
    return key in TIMING_KEYS or key.endswith("_time_s") or key.endswith("_wall_s")


def split_timings(obj: Any) -> tuple[Any, Any]:
    """(results, timings) of a JSON-able tree: every timing key (:func:`is_timing`)
    moves to the second tree at the same place, so the first is the same bytes run
    to run for the same seed. Works for any field added later that follows the
    naming convention."""
    if isinstance(obj, dict):
        res: dict[str, Any] = {}
        tim: dict[str, Any] = {}
        for k, v in obj.items():
            if is_timing(str(k)):
                tim[k] = v
                continue
            r, t = split_timings(v)
            res[k] = r
            if t not in (None, {}, []):
                tim[k] = t
        return res, tim
    if isinstance(obj, list):
        pairs = [split_timings(v) for v in obj]
        tims = [t for _, t in pairs]
        return [r for r, _ in pairs], (tims if any(t not in (None, {}) for t in tims) else None)
    return obj, None


# --------------------------------------------------------------- solver chatter
@contextlib.contextmanager
def stdout_to_stderr() -> Iterator[None]:
    """Send everything written to standard output, including by C libraries (IPOPT,
    OSQP, CVXPY's solvers), to standard error while the block runs: a command's own
    output (``--json``) stays the only thing on stdout."""
    sys.stdout.flush()
    try:
        fd = sys.stdout.fileno()
        err = sys.stderr.fileno()
    except (AttributeError, OSError, io.UnsupportedOperation):  # not a real file (tests)
        with contextlib.redirect_stdout(sys.stderr):
            yield
        return
    saved = os.dup(fd)
    try:
        os.dup2(err, fd)
        with contextlib.redirect_stdout(sys.stderr):
            yield
    finally:
        with contextlib.suppress(OSError):
            sys.stderr.flush()
        with contextlib.suppress(Exception):  # C stdio buffers, before fd 1 is restored
            import ctypes

            ctypes.CDLL(None).fflush(None)
        os.dup2(saved, fd)
        os.close(saved)


# ------------------------------------------------------------------ folder lock
LOCK_NAME = ".uamopt.lock"


@contextlib.contextmanager
def folder_lock(folder: Path, field: str = "--out") -> Iterator[None]:
    """Hold an exclusive lock on ``folder`` (a lock file in it) while the block runs.

    A second run into the same folder is refused at once (:class:`InputError`) instead
    of computing everything twice. The lock is the kernel's (``fcntl.flock``): it ends
    with the process, so a killed run leaves no stale lock behind.
    """
    import fcntl

    folder.mkdir(parents=True, exist_ok=True)
    fh = open(folder / LOCK_NAME, "a+")  # noqa: SIM115 - held for the whole block
    try:
        try:
            fcntl.flock(fh.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            fh.seek(0)
            holder = fh.read().strip() or "?"
            raise InputError(f"another uamopt run (pid {holder}) is writing into this folder; "
                             "wait for it or choose another --out", file=str(folder),
                             field=field) from None
        fh.seek(0)
        fh.truncate()
        fh.write(f"{os.getpid()}\n")
        fh.flush()
        yield
    finally:
        fh.close()
