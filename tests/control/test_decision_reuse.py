"""What one ``assignment`` decision reuses must not change it: the incremental flight of
:meth:`LayerSwitcher.flown` (a cache of the last flight) against a cold flight, on the
decision states of a real flight and on states built to look like a cached one but
differing in one bit."""

from __future__ import annotations

import copy

import numpy as np

from uamopt.control.layer_switch import LayerSwitcher
from uamopt.fleet import SimState
from uamopt.scenario import Scenario
from uamopt.sim import Simulator


def _overcrowded(n: int, duration_s: float) -> Scenario:
    return Scenario.model_validate({
        "time": {"duration_s": duration_s}, "airspace": {"x_max_m": 4000.0},
        "layer_switching": {"policy": "assignment"},
        "aircraft": {"allow_start_in_conflict": True,
                     "generator": {"placement": "uniform", "n_per_layer": n, "seed": 0}}})


def _decision_states(sc: Scenario) -> list[SimState]:
    """The states the simulator's decisions were taken from, in order."""
    states = []
    decide = LayerSwitcher.decide

    def spy(self, st, pairs, d_safe):
        states.append(copy.deepcopy(st))
        return decide(self, st, pairs, d_safe)

    LayerSwitcher.decide = spy  # type: ignore[method-assign]
    try:
        Simulator(sc, planner="none", policy="gradient", seed=0).run()
    finally:
        LayerSwitcher.decide = decide  # type: ignore[method-assign]
    return states


def _count_steps(sw: LayerSwitcher) -> list[int]:
    """Count the steps ``sw`` flies (wraps its ``_fly_step``)."""
    n = [0]
    step = sw._fly_step

    def counted(s, policy):
        n[0] += 1
        step(s, policy)

    sw._fly_step = counted  # type: ignore[method-assign]
    return n


def test_flown_warm_equals_cold_over_a_flight() -> None:
    """Over the decisions of a dense flight, one switcher flying every decision state in
    turn (warm: it reuses its last flight) returns states identical to a fresh switcher's
    (cold), bit for bit in every field, and the reuse happens (fewer steps flown)."""
    sc = _overcrowded(8, 4.0)
    states = _decision_states(sc)
    assert len(states) >= 10
    warm = LayerSwitcher(sc)
    n_warm = _count_steps(warm)
    n_cold = 0
    for k in (10, 3):  # the deferred options' 1 s, and a flight shorter than the cached one
        for st in states:
            before = st.copy()
            cold = LayerSwitcher(sc)
            got, want = warm.flown(st, k), cold.flown(st, k)
            assert got.identical(want), (k, st.step)
            assert st.identical(before)  # the input is not changed
            n_cold += k
    assert n_warm[0] < n_cold / 3, (n_warm[0], n_cold)


def test_flown_never_returns_a_stale_state() -> None:
    """The cache cannot leak: changing what ``flown`` returned, or the state it was given,
    does not change its next answer; a state that differs from a cached one in a single
    bit (a velocity one ulp off, the step, a switching state) is flown from itself; a
    stale answer would be told apart (the nudged state's flight differs from the
    cached one's)."""
    sc = _overcrowded(6, 2.0)
    st = _decision_states(sc)[0]
    sw = LayerSwitcher(sc)

    def cold(s: SimState, k: int) -> SimState:
        return LayerSwitcher(sc).flown(s, k)

    got = sw.flown(st, 10)
    ref = cold(st, 10)
    assert got.identical(ref)
    got.pos += 1.0  # the caller's copy: not the cache's
    got.sw_state[:] = 2
    assert sw.flown(st, 10).identical(ref)
    st1 = sw.flown(st, 1)  # one step on: the cached flight goes on from there
    assert st1.identical(cold(st, 1))
    assert sw.flown(st1, 10).identical(cold(st1, 10))
    # variants of st1 that look like the cached state but are not
    ulp = st1.copy()
    ulp.vel[0, 0] = np.nextafter(ulp.vel[0, 0], np.inf)
    nudged = st1.copy()  # a change the flight does not round away
    nudged.vel[0, 0] += 1e-6
    late = st1.copy()
    late.step += 1
    switched = st1.copy()
    i = int(np.flatnonzero(switched.in_layer)[0])
    switched.target[i] = 3 - switched.layer[i]  # the other of layers 1 and 2
    sw._start(switched, np.array([i]), lambda *a, **k: None)
    for s in (ulp, nudged, late, switched):
        sw.flown(st1, 10)  # the cache holds st1's flight
        assert not s.identical(st1)
        assert sw.flown(s, 10).identical(cold(s, 10))
    assert not sw.flown(nudged, 10).identical(cold(st1, 10))
    # the input, changed in place after the call (as the simulator steps its state), is
    # not mistaken for the state the cached flight started from
    s = st.copy()
    sw.flown(s, 10)
    for k, v in st1.__dict__.items():
        if isinstance(v, np.ndarray):
            getattr(s, k)[...] = v
    s.step = st1.step
    assert sw.flown(s, 10).identical(cold(st1, 10))


def test_identical_is_bitwise() -> None:
    """:meth:`SimState.identical`: NaN equals NaN (goals), -0.0 is not 0.0, every field and
    the step count."""
    st = _decision_states(_overcrowded(6, 2.0))[0]
    st.goal[0] = np.nan
    st.accel_prev[0, 0] = 0.0
    assert st.identical(st.copy())
    for field, change in (("step", None), ("accel_prev", -0.0), ("sw_k", 1), ("goal", 0.0),
                          ("active", False)):
        other = st.copy()
        if change is None:
            other.step += 1
        else:
            getattr(other, field).flat[0] = change
        assert not st.identical(other), field
        assert st.identical(other, (field,)) == (field != "step"), field  # step: always


def test_codes_in_is_isin() -> None:
    """:func:`codes_in` (the decision's pair-code membership) is ``np.isin`` on codes >= 0,
    empty inputs included; a negative code is refused."""
    import pytest

    from uamopt.control.layer_switch import codes_in

    rng = np.random.default_rng(5)
    for size_a, size_b, hi in ((300, 200, 20000), (5, 0, 10), (0, 4, 10), (50, 50, 3), (1, 1, 1)):
        a, b = rng.integers(0, hi, size_a), rng.integers(0, hi, size_b)
        np.testing.assert_array_equal(codes_in(a, b), np.isin(a, b))
    with pytest.raises(ValueError):
        codes_in(np.array([1, -2]), np.array([1]))


def test_flown_passes_its_pass_through_fields() -> None:
    """The fields of :data:`FLOWN_PASSES` (``server`` changes every slot) do not enter the
    flight: changing them changes no other field of the result, the result carries the
    given state's, and a state differing from a cached one only there reuses the cached
    flight (one step flown) with its own values in those fields."""
    from uamopt.control.layer_switch import FLOWN_PASSES

    sc = _overcrowded(6, 2.0)
    st = _decision_states(sc)[0]
    rng = np.random.default_rng(2)
    other = st.copy()
    for k in FLOWN_PASSES:
        arr = getattr(other, k)
        arr[...] = rng.integers(-5, 5, arr.shape) if arr.dtype.kind == "i" else rng.normal(size=arr.shape)
    a, b = LayerSwitcher(sc).flown(st, 10), LayerSwitcher(sc).flown(other, 10)
    assert a.identical(b, FLOWN_PASSES) and not a.identical(b)
    for k in FLOWN_PASSES:
        assert getattr(b, k).tobytes() == getattr(other, k).tobytes()
    sw = LayerSwitcher(sc)
    n = _count_steps(sw)
    sw.flown(st, 10)
    st1 = sw.flown(st, 1)
    for k in FLOWN_PASSES:
        getattr(st1, k)[...] = getattr(other, k)
    n[0] = 0
    got = sw.flown(st1, 10)
    assert n[0] == 1  # the cached flight went on
    assert got.identical(LayerSwitcher(sc).flown(st1, 10))


def test_component_labels_are_scipys_components() -> None:
    """:func:`component_labels` partitions like ``scipy.sparse.csgraph.connected_components``
    (random graphs: sparse, chains, dense, none), each label its component's smallest
    node."""
    from scipy import sparse
    from scipy.sparse.csgraph import connected_components

    from uamopt.control.assignment import component_labels

    rng = np.random.default_rng(9)
    cases = [(60, rng.integers(0, 60, (2, 40))), (50, np.array([np.arange(49), np.arange(1, 50)])),
             (30, rng.integers(0, 30, (2, 300))), (7, np.zeros((2, 0), dtype=np.int64)),
             (1, np.zeros((2, 1), dtype=np.int64))]
    for n, (e1, e2) in cases:
        got = component_labels(n, e1, e2)
        _, want = connected_components(sparse.coo_array((np.ones(e1.size), (e1, e2)),
                                                        shape=(n, n)), directed=False)
        # the same partition: a label per component, one-to-one
        pairs = set(zip(got.tolist(), want.tolist(), strict=True))
        assert len(pairs) == len(set(got.tolist())) == len(set(want.tolist()))
        for lab in set(got.tolist()):
            assert lab == int(np.flatnonzero(got == lab).min())
