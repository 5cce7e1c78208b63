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


def test_rates_in_the_assignment_step_are_its_scores():
    """In the step of an assignment the logged rates are its scores of the pairs it took
    (not evaluated twice): equal, bit for bit, to the channel's rate of those pairs; and
    after the pairs move they are the rates at the new positions."""
    from uamopt.control.planner import Planner
    from uamopt.fleet import initial_state
    from uamopt.physics import channel as ch
    from uamopt.scenario import Scenario

    sc = Scenario.model_validate({
        "airspace": {"x_max_m": 200_000.0},
        "aircraft": {"generator": {"n_per_layer": 300, "spacing_m": 150.0, "jitter_m": 15.0}},
    })
    st = initial_state(sc, 0)
    pl = Planner(sc, "none")
    pc, pk = pl.assign(st)
    assert pk.size > 250

    def direct() -> np.ndarray:
        out = np.full(st.n, np.nan)
        out[pk] = ch.data_rate(pl.bs, st.pos[pc], st.pos[pk], pl.params, pl.scheme, pl.res,
                               pl.interferer)
        return out

    assert np.array_equal(pl.rates(st), direct(), equal_nan=True)
    st.pos[pk[::7], 0] += 3.0  # the same step, some served aircraft moved
    assert np.array_equal(pl.rates(st), direct(), equal_nan=True)
    st.pos[pc[::5], 0] -= 2.0  # some carriers moved
    assert np.array_equal(pl.rates(st), direct(), equal_nan=True)
