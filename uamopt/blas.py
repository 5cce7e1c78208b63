"""Scoped OpenBLAS thread limit (restored on exit).

The per-aircraft QP products are small (tens of rows times a few thousand aircraft).
On a loaded 2-core machine OpenBLAS's worker threads wait for each other and make them
several times slower: the daqp backend's QP-policy step at 1000 aircraft took 201 ms with
the default threads and 39 ms with one, in the same minute (benchmarks/bench_sim.py).
"""

from __future__ import annotations

import contextlib
import ctypes
from collections.abc import Iterator
from typing import Any

__all__ = ["blas_threads"]

_BLAS_SET = ("openblas_set_num_threads", "scipy_openblas_set_num_threads",
             "scipy_openblas_set_num_threads64_", "openblas_set_num_threads64_")
_BLAS_GET = ("openblas_get_num_threads", "scipy_openblas_get_num_threads",
             "scipy_openblas_get_num_threads64_", "openblas_get_num_threads64_")
_blas_libs: list[tuple[Any, Any]] | None = None


def _openblas() -> list[tuple[Any, Any]]:
    """(set, get) thread-count functions of every OpenBLAS loaded in the process (numpy
    and scipy each bring their own); empty where they cannot be found (non-Linux)."""
    global _blas_libs
    if _blas_libs is None:
        found = []
        try:
            with open("/proc/self/maps", encoding="utf-8") as fh:
                paths = sorted({ln.split()[-1] for ln in fh if "openblas" in ln.lower()
                                and ln.split()[-1].startswith("/")})
        except OSError:
            paths = []
        for path in paths:
            try:
                lib = ctypes.CDLL(path)
            except OSError:
                continue
            fs = next((getattr(lib, n) for n in _BLAS_SET if hasattr(lib, n)), None)
            fg = next((getattr(lib, n) for n in _BLAS_GET if hasattr(lib, n)), None)
            if fs is not None and fg is not None:
                fs.argtypes, fg.restype = [ctypes.c_int], ctypes.c_int
                found.append((fs, fg))
        _blas_libs = found
    return _blas_libs


@contextlib.contextmanager
def blas_threads(n: int) -> Iterator[None]:
    """Limit OpenBLAS to ``n`` threads inside the block (``n <= 0``: no change).
    Process-wide while it lasts; the previous counts are restored on exit."""
    libs = _openblas() if n > 0 else []
    old = [fg() for _, fg in libs]
    for fs, _ in libs:
        fs(int(n))
    try:
        yield
    finally:
        for (fs, _), k in zip(libs, old, strict=True):
            fs(int(k))
