"""The C library's scalar ``hypot`` on Python floats, with NumPy's values.

NumPy's hypot of doubles calls the C library's; CPython's ``math.hypot`` is its own and
differs from it in the last bit now and then (on random pairs of the P4 geometry's
sizes, about 1 in 200). The float paths that must equal an array computation bit for
bit (:meth:`uamopt.formulations.p4.P4Model.j_point`, the lattice backend's projection)
need NumPy's values; ``np.hypot`` on two Python floats costs ~0.75 us, the C function
through ctypes ~0.45 us, and a lattice slot makes ~20 such calls.
"""

from __future__ import annotations

import ctypes
import ctypes.util
from collections.abc import Callable
from typing import Any

import numpy as np

__all__ = ["scalar_hypot"]


def _numpy_hypot(x: float, y: float) -> float:
    return float(np.hypot(x, y))


def _c_hypot() -> Callable[[float, float], float]:
    """The C library's hypot through ctypes where it returns ``np.hypot``'s values on a
    sample of pairs (among them pairs where ``math.hypot`` differs), else ``np.hypot``
    itself (another platform, another implementation behind NumPy)."""
    try:
        f: Any = ctypes.CDLL(ctypes.util.find_library("m") or "libm.so.6").hypot
        f.restype, f.argtypes = ctypes.c_double, (ctypes.c_double, ctypes.c_double)
    except (OSError, AttributeError):
        return _numpy_hypot
    rng = np.random.default_rng(20261217)
    x = np.concatenate([rng.normal(0.0, 1.0, 500) * 10.0 ** rng.uniform(-3, 4, 500),
                        [0.0, -0.0, 1e-300, 1e300, 3.0, -4.0]])
    y = rng.uniform(-300.0, 300.0, x.size)
    if np.array_equal(np.array([f(a, b) for a, b in zip(x.tolist(), y.tolist())]),
                      np.hypot(x, y)):
        return f
    return _numpy_hypot


#: ``np.hypot`` of two Python floats, bit for bit (:func:`_c_hypot`)
scalar_hypot = _c_hypot()
