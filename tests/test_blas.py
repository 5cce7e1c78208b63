"""The scoped OpenBLAS thread limit restores what it found, also after an error."""

from __future__ import annotations

import numpy as np
import pytest

from uamopt.blas import _openblas, blas_threads


def test_limit_and_restore():
    np.ones((4, 4)) @ np.ones((4, 4))  # numpy's OpenBLAS is loaded
    libs = _openblas()
    if not libs:
        pytest.skip("no OpenBLAS found in this process")
    before = [get() for _, get in libs]
    with blas_threads(1):
        assert [get() for _, get in libs] == [1] * len(libs)
    assert [get() for _, get in libs] == before
    with pytest.raises(RuntimeError), blas_threads(1):
        raise RuntimeError("inside")
    assert [get() for _, get in libs] == before
    with blas_threads(0):  # 0: leave alone
        assert [get() for _, get in libs] == before
