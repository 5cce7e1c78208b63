"""The planner's RIS assignment: the vectorised greedy is the sequential greedy, the
assignment is the greedy on every candidate's rate, and the assignment step's rates are
its scores."""

from __future__ import annotations

import numpy as np
import pytest

from uamopt.control.planner import _descending, greedy_matching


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


KINDS = ["normal", "ties", "chain", "line"]


def _instances(kind, count, n_max, m_max):
    """Random candidate pairs ``(n, a, b, score)`` of one kind."""
    rng = np.random.default_rng(KINDS.index(kind) + 100 * n_max)
    for _ in range(count):
        n = int(rng.integers(2, n_max))
        m = int(rng.integers(0, m_max))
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
        yield n, a, b, s, rng


@pytest.mark.parametrize("kind", KINDS)
def test_greedy_matching_is_the_sequential_greedy(kind):
    for n, a, b, s, _ in _instances(kind, 150, 300, 1500):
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
                               pl.interferer, series_sum=True)
        return out

    assert np.array_equal(pl.rates(st), direct(), equal_nan=True)
    st.pos[pk[::7], 0] += 3.0  # the same step, some served aircraft moved
    assert np.array_equal(pl.rates(st), direct(), equal_nan=True)
    st.pos[pc[::5], 0] -= 2.0  # some carriers moved
    assert np.array_equal(pl.rates(st), direct(), equal_nan=True)


@pytest.mark.parametrize("seed", range(4))
def test_descending_is_the_stable_order(seed):
    """The greedy's order: decreasing score, ties (also -0.0 against 0.0) by lower index,
    NaNs last in index order; distinct scores, ties, NaNs and infinities."""
    rng = np.random.default_rng(seed)
    for m in (0, 1, 2, 7, 500, 20_000):
        for kind in ("distinct", "ties", "nan", "zeros"):
            s = rng.normal(size=m)
            if kind == "ties" and m:
                s = np.round(s, 1)
            if kind == "nan" and m:
                s[rng.random(m) < 0.1] = np.nan
                s[rng.random(m) < 0.05] = np.inf
            if kind == "zeros" and m:
                z = rng.random(m) < 0.5
                s[z] = np.where(rng.random(int(z.sum())) < 0.5, 0.0, -0.0)
            want = np.argsort(-s, kind="stable")
            assert np.array_equal(_descending(s), want)


def test_assignment_is_the_greedy_on_every_candidates_rate():
    """Planner.assign against the rule written out: every candidate's rate, then the
    greedy; the same pairs as with the column sum's rates (series and column sum agree
    within about 1e-14: no two candidates' rates are that close here)."""
    from uamopt.control.planner import Planner
    from uamopt.fleet import initial_state
    from uamopt.physics import channel as ch
    from uamopt.scenario import Scenario

    for xi, seed in ((1 / 3, 0), (1 / 4, 1), (1 / 12, 2), (0.3, 3)):
        sc = Scenario.model_validate({
            "airspace": {"x_max_m": 200_000.0},
            "ris": {"resolution_xi": xi},  # 0.3: levels not uniform, no bounds
            "aircraft": {"generator": {"n_per_layer": 400, "spacing_m": 150.0,
                                       "jitter_m": 15.0}},
        })
        st = initial_state(sc, seed)
        st.pos[:, 0] += np.random.default_rng(seed).uniform(-20.0, 20.0, st.n)
        pl = Planner(sc, "none")
        pc, pk = pl.assign(st)
        # the rule: the candidates (2 nearest carriers ahead and behind), all evaluated
        served = np.flatnonzero(st.in_layer & (st.layer == pl.high))
        carriers = np.flatnonzero(st.in_layer & (st.layer == pl.low))
        cxs = carriers[np.argsort(st.pos[carriers, 0])]
        pos = np.searchsorted(st.pos[cxs, 0], st.pos[served, 0])
        cand = pos[:, None] + np.arange(-2, 2)[None, :]
        ok = (cand >= 0) & (cand < cxs.size)
        kk = np.broadcast_to(served[:, None], cand.shape)[ok]
        ii = cxs[np.clip(cand, 0, cxs.size - 1)][ok]
        score = ch.data_rate(pl.bs, st.pos[ii], st.pos[kk], pl.params, pl.scheme, pl.res,
                             pl.interferer, series_sum=True)
        want = greedy_matching(ii, kk, score, st.n)
        assert np.array_equal(pc, ii[want]) and np.array_equal(pk, kk[want])
        assert np.array_equal(pl.rates(st)[pk], score[want])
        columns = ch.data_rate(pl.bs, st.pos[ii], st.pos[kk], pl.params, pl.scheme, pl.res,
                               pl.interferer)
        assert np.array_equal(greedy_matching(ii, kk, columns, st.n), want)
