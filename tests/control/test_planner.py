"""The planner's RIS assignment: the vectorised greedy is the sequential greedy."""

from __future__ import annotations

import numpy as np
import pytest

from uamopt.control.planner import greedy_matching


def _sequential(a, b, score):
    """The rule as written: pairs in decreasing score (stable), both ends free."""
    taken_a, taken_b, out = set(), set(), []
    for j in np.argsort(-score, kind="stable"):
        if a[j] in taken_a or b[j] in taken_b:
            continue
        taken_a.add(a[j])
        taken_b.add(b[j])
        out.append(j)
    return np.array(out, dtype=np.int64)


@pytest.mark.parametrize("kind", ["normal", "ties", "chain", "line"])
def test_greedy_matching_is_the_sequential_greedy(kind):
    rng = np.random.default_rng(["normal", "ties", "chain", "line"].index(kind))
    for _ in range(150):
        n = int(rng.integers(2, 300))
        m = int(rng.integers(0, 1500))
        a, b = rng.integers(0, n, m), rng.integers(0, n, m)
        if kind == "normal":
            s = rng.normal(size=m)
        elif kind == "ties":
            s = rng.integers(0, 4, m).astype(float)
        elif kind == "chain":  # strictly decreasing along a path: one pair per round
            a, b = np.arange(m) // 2 % n, (np.arange(m) + 1) // 2 % n
            s = -np.arange(m, dtype=float)
        else:  # the simulator's shape: 4 nearest carriers per served aircraft on a line
            k = np.repeat(np.arange(m // 4 + 1), 4)[:m]
            a = np.clip(k + np.tile([-2, -1, 0, 1], m // 4 + 1)[:m], 0, n - 1)
            b = k % n
            s = -0.01 * k + rng.normal(scale=0.02, size=m)
        assert np.array_equal(greedy_matching(a, b, s, n), _sequential(a, b, s))
