"""The vectorised chain walk of :class:`uamopt.control.layer_switch.LayerSwitcher`
against the former implementation, kept here as the reference: a Python loop per level
over the possible neighbours (``_possible_neighbours``, ``speed_envelope``,
``_repulsion``), a ``departure_blockers`` that recomputes the arrival blockers, one pass of
the arrival check per ``gone`` (nothing shared) and a ``flown`` that flies every flight
from its state (no flight kept from the last call).
Everything must agree bit for bit: the reach tables, and every decision of the
``assignment`` policy (targets, predicted times, the MILP's size) on random traffic and
on the states of a dense flight."""

from __future__ import annotations

import copy

import numpy as np
import pytest

import uamopt.control.layer_switch as layer_switch
from uamopt.control.layer_switch import LayerSwitcher
from uamopt.fleet import SWITCHING, detect, initial_state
from uamopt.params import d_safe_of
from uamopt.physics.safety import effective_layers, layer_neighbours
from uamopt.scenario import Scenario
from uamopt.sim import Simulator


class FormerSwitcher(LayerSwitcher):
    """The walk level by level, as it was (main f4d72b1), with the model as it is now (the
    balance speed bounding below too, the repulsion's gaps and magnitudes);
    ``member_reach`` is shared and takes the levels through ``_possible_neighbours``,
    ``speed_envelope`` and ``_repulsion``."""

    def departure_blockers(self, st, idx, tgt, gone, blockers=None, widened=None):
        return super().departure_blockers(st, idx, tgt, gone)  # recomputes the blockers

    def arrival_blocker_sets(self, st, idx, tgt, gones):  # one pass per gone: nothing shared
        return [_former_arrival_blockers(self, st, idx, tgt, g) for g in gones]

    def flown(self, st, n_steps):  # always from st (no flight kept from the last call)
        self._flight = []
        return super().flown(st, n_steps)

    def _possible_neighbours(self, st, gone):
        key = effective_layers(st.layer, st.in_layer)
        out = []
        for nb in layer_neighbours(st.pos[:, 0], key):
            levels = [(nb, np.ones(st.n, dtype=bool))]
            while gone is not None:
                cur, ok = levels[-1]
                on = ok & (cur >= 0) & gone[np.maximum(cur, 0)]
                if not np.any(on):
                    break
                levels.append((np.where(on, nb[np.maximum(cur, 0)], -1), on))
            out.append(levels)
        return out[0], out[1]

    def speed_envelope(self, st, gone=None, neighbours=None):
        sc = self.sc
        v = st.vel[:, 0]
        fronts, rears = neighbours or self._possible_neighbours(st, gone)
        v_max = float(sc.dynamics.v_max_mps)
        v_n = self.speeds[np.clip(st.layer, 0, self.speeds.size - 1)]
        ds = d_safe_of(v, sc)

        def balance(f):
            if sc.cpf.w_stab <= 0:
                return np.full(st.n, v_max)
            gap = np.where(f >= 0, st.pos[np.maximum(f, 0), 0] - st.pos[:, 0], 0.0)
            e = np.maximum(gap - ds, 0.0)
            return np.minimum(v_n + sc.cpf.w_attr / sc.cpf.w_stab * e, v_max)

        v_lo, v_hi = v.copy(), v.copy()
        for f, ok in fronts:
            b = balance(f)
            v_hi = np.where(ok, np.maximum(v_hi, b), v_hi)
            v_lo = np.where(ok, np.minimum(v_lo, b), v_lo)
            vf = np.where(ok & (f >= 0), v[np.maximum(f, 0)], v)
            v_lo, v_hi = np.minimum(v_lo, vf), np.maximum(v_hi, vf)
        for r, ok in rears:
            vr = np.where(ok & (r >= 0), v[np.maximum(r, 0)], v)
            v_lo, v_hi = np.minimum(v_lo, vr), np.maximum(v_hi, vr)
        return np.maximum(v_lo, 0.0), v_hi

    def _repulsion(self, st, neighbours):
        fronts, rears = neighbours
        v = st.vel[:, 0]
        ds = d_safe_of(v, self.sc)
        x = st.pos[:, 0]
        w = self.sc.cpf.w_repu
        c_f, c_r, a_f, a_r = (np.zeros(st.n) for _ in range(4))
        for f, ok in fronts:
            on = ok & (f >= 0)
            gap = x[np.maximum(f, 0)] - x
            c_f = np.where(on, np.maximum(c_f, ds - gap), c_f)
            a_f = np.where(on, np.maximum(a_f, _repulsion_by_hand(gap, ds, w)), a_f)
        for r, ok in rears:
            on = ok & (r >= 0)
            r0 = np.maximum(r, 0)
            gap, ds_r = x - x[r0], ds[r0]
            c_r = np.where(on, np.maximum(c_r, ds_r - gap), c_r)
            a_r = np.where(on, np.maximum(a_r, _repulsion_by_hand(gap, ds_r, w)), a_r)
        return c_f, c_r, a_f, a_r


def _repulsion_by_hand(gap, ds, w):
    """|w_repu d/dx (1/d - 1/d_safe)^2| inside d_safe, d clamped at 1 m, else 0."""
    d = np.maximum(gap, 1.0)
    return np.where(gap < ds, w * 2.0 * (1.0 / d - 1.0 / ds) / (d * d), 0.0)


def _former_arrival_blockers(self, st, idx, tgt, gone=None):
    """``arrival_blockers`` as it was (main e3bb33a): one pass per target layer and per
    ``gone``, its own ``member_reach`` call; the reference of the shared pass, order of
    the pairs included."""
    out_r = [np.zeros(0, dtype=np.int64)]
    out_j = [np.zeros(0, dtype=np.int64)]
    valid = np.flatnonzero(tgt >= 0)
    if not valid.size:
        return out_r[0], out_j[0]
    iv, tv = idx[valid], tgt[valid]
    T, x_arr = self.landing(st, iv, tv)
    ds_own = d_safe_of(self.speeds[tv], self.sc)  # i as follower
    # predicted members: (x0, v) with position x0 + v T at time T
    inl = st.in_layer
    sw = st.active & (st.sw_state == SWITCHING) & (st.target >= 0)
    ks = np.flatnonzero(sw)
    R = (st.sw_n[ks] - st.sw_k[ks]) * self.dt
    vl_k = self.speeds[st.target[ks]]
    e_k = st.pos[ks, 0] + st.vel[ks, 0] * R + 0.5 * st.sw_ax[ks] * R * R
    kT = np.rint(T / self.dt).astype(np.int64)
    D_lo, D_hi, v_top = self.member_reach(st, int(kT.max()), gone)
    il = np.flatnonzero(inl)
    m_lay = np.concatenate([st.layer[il], st.target[ks]])
    m_x0 = np.concatenate([st.pos[il, 0], e_k - vl_k * R])
    m_src = np.concatenate([il, np.full(ks.size, -1)])  # reach table column; -1: plan
    m_v = np.concatenate([v_top[il], vl_k])  # fastest speed: its d_safe as follower
    for L in np.unique(tv):  # few layers
        q = np.flatnonzero(tv == L)
        m = m_lay == L
        if not np.any(m):
            continue
        x0, src, vm = m_x0[m], m_src[m], m_v[m]
        order = np.argsort(x0, kind="stable")
        x0, src, vm = x0[order], src[order], vm[order]
        ds_m = d_safe_of(vm, self.sc)  # a member as follower, at its fastest
        d_max = float(max(ds_own[q].max(), ds_m.max()))
        k_end = int(kT[q].max())
        far = np.where(src >= 0, D_hi[k_end, np.maximum(src, 0)], vm * T[q].max())
        near = np.where(src >= 0, D_lo[0, np.maximum(src, 0)], 0.0)
        # any member that could be within d_max at T: x0 in [x* - d - D_hi, x* + d - D_lo]
        lo = np.searchsorted(x0, x_arr[q] - d_max - far.max() - 1e-9, side="left")
        hi = np.searchsorted(x0, x_arr[q] + d_max - near.min() + 1e-9, side="right")
        cnt = hi - lo
        if not np.any(cnt):
            continue
        r = np.repeat(np.arange(q.size), cnt)  # request of each candidate
        j = np.arange(cnt.sum()) - np.repeat(np.cumsum(cnt) - cnt, cnt) + np.repeat(lo, cnt)
        # the member's predicted interval relative to the landing point
        kr, sj = kT[q][r], np.maximum(src[j], 0)
        plan_d = vm[j] * T[q][r]
        rel_lo = x0[j] + np.where(src[j] >= 0, D_lo[kr, sj], plan_d) - x_arr[q][r]
        rel_hi = x0[j] + np.where(src[j] >= 0, D_hi[kr, sj], plan_d) - x_arr[q][r]
        hit = (rel_lo < ds_own[q][r]) & (rel_hi > -ds_m[j])
        out_r.append(valid[q[r[hit]]])
        out_j.append(src[j[hit]])
    return np.concatenate(out_r), np.concatenate(out_j)


def _random_state(rng, n_per_layer: int, cpf: dict | None = None):
    """Three layers of random traffic (ties in x included), some aircraft switching, some
    inactive, random last accelerations."""
    sc = Scenario.model_validate({
        "layer_switching": {"policy": "assignment", "assignment_time_limit_s": 10.0},
        "aircraft": {"allow_start_in_conflict": True,
                     "generator": {"placement": "uniform", "n_per_layer": n_per_layer,
                                   "seed": int(rng.integers(1000))}},
        "airspace": {"x_max_m": 4000.0}, **({"cpf": cpf} if cpf else {})})
    st = initial_state(sc)
    n = st.n
    st.pos[:, 0] = np.round(rng.uniform(0, 100.0 * n_per_layer, n), 0)  # some ties
    speeds = np.asarray(sc.layers.speeds_mps)
    st.vel[:, 0] = speeds[st.layer] + rng.uniform(-8, 8, n)
    st.accel_prev[:, 0] = rng.uniform(-3, 3, n)
    sw = LayerSwitcher(sc)
    for i in rng.choice(n, n // 10, replace=False):
        if 1 <= st.layer[i] + 1 <= speeds.size - 1:
            st.target[i] = st.layer[i] + 1
            sw._start(st, np.array([i]), lambda *a, **k: None)
            st.sw_k[i] = rng.integers(0, st.sw_n[i])
    st.active[rng.random(n) < 0.05] = False
    return sc, st


@pytest.mark.parametrize("seed", range(6))
def test_reach_equals_the_former_walk_bit_for_bit(seed):
    rng = np.random.default_rng(seed)
    sc, st = _random_state(rng, int(rng.integers(2, 60)),
                           {"w_stab": 0.0} if seed == 5 else None)
    for policy in ("gradient", "qp"):
        new, old = LayerSwitcher(sc, cpf_policy=policy), FormerSwitcher(sc, cpf_policy=policy)
        for p_gone in (None, 0.2, 0.7, 1.0):
            gone = None if p_gone is None else rng.random(st.n) < p_gone
            np.testing.assert_array_equal(new.speed_envelope(st, gone),
                                          old.speed_envelope(st, gone))
            for got, want in zip(new.member_reach(st, 93, gone), old.member_reach(st, 93, gone),
                                 strict=True):
                np.testing.assert_array_equal(got, want)


def test_possible_neighbours_are_the_former_levels():
    """The pairs are exactly the (aircraft, neighbour) of the former levels, -1 included."""
    rng = np.random.default_rng(11)
    sc, st = _random_state(rng, 40)
    gone = rng.random(st.n) < 0.6
    new, old = LayerSwitcher(sc), FormerSwitcher(sc)
    for (own, nb, start), levels in zip(new._possible_neighbours(st, gone),
                                        old._possible_neighbours(st, gone), strict=True):
        want = sorted((int(i), int(nb_l[i])) for nb_l, ok in levels for i in np.flatnonzero(ok))
        assert sorted(zip(own.tolist(), nb.tolist(), strict=True)) == want
        assert np.all(np.diff(own) >= 0) and np.array_equal(own[start], np.arange(st.n))
    assert len(old._possible_neighbours(st, gone)[0]) > 3  # chains over several levels


def _same_decision(a, b):
    assert a.status == b.status and a.ok == b.ok
    np.testing.assert_array_equal(a.candidates, b.candidates)
    np.testing.assert_array_equal(a.target, b.target)
    assert a.predicted_conflict_s == b.predicted_conflict_s
    assert a.predicted_stay_s == b.predicted_stay_s
    assert a.n_vars == b.n_vars


@pytest.mark.parametrize("seed", range(4))
def test_decide_equals_the_former_walk_on_random_traffic(seed):
    rng = np.random.default_rng(100 + seed)
    sc, st = _random_state(rng, (5, 20, 30, 50)[seed])
    d_safe = d_safe_of(st.vel[:, 0], sc)
    pairs = detect(st.pos, st.vel, st.active, d_safe, sc)  # the simulator's 3-D rule
    assert pairs[0].size
    _same_decision(LayerSwitcher(sc).decide(st, pairs, d_safe),
                   FormerSwitcher(sc).decide(st, pairs, d_safe))


def test_decide_equals_the_former_walk_on_a_dense_flight():
    """Every decision state of a dense flight (paper geometry, 30 per layer)."""
    sc = Scenario.model_validate({
        "time": {"duration_s": 3.0}, "airspace": {"x_max_m": 4000.0},
        "layer_switching": {"policy": "assignment", "assignment_time_limit_s": 10.0},
        "aircraft": {"allow_start_in_conflict": True,
                     "generator": {"placement": "uniform", "n_per_layer": 30, "seed": 0}}})
    states = []
    decide = LayerSwitcher.decide

    def spy(self, st, pairs, d_safe):
        states.append((copy.deepcopy(st), pairs, np.array(d_safe)))
        return decide(self, st, pairs, d_safe)

    LayerSwitcher.decide = spy
    try:
        Simulator(sc, planner="none", seed=0).run()
    finally:
        LayerSwitcher.decide = decide
    assert len(states) > 5
    new, old = LayerSwitcher(sc), FormerSwitcher(sc)
    for st, pairs, d_safe in states:
        _same_decision(new.decide(st, pairs, d_safe), old.decide(st, pairs, d_safe))


@pytest.mark.parametrize("band", [None, 0.0, 1e3])
@pytest.mark.parametrize("seed", range(5))
def test_arrival_blocker_sets_equal_the_former_pass(monkeypatch, seed, band):
    """The shared pass gives the former per-``gone`` passes' pairs, in their order, bit for
    bit (random traffic in three layers, running switches, many ties in x). It reads the
    reach in closed form and leaves comparisons within ``EXACT_BAND_M`` to the step tables:
    with the band at 0 the closed form decides every one, at 1 km the tables do."""
    if band is not None:
        monkeypatch.setattr(layer_switch, "EXACT_BAND_M", band)
    rng = np.random.default_rng(200 + seed)
    sc, st = _random_state(rng, int(rng.integers(3, 50)))
    st.pos[:, 0] = np.round(st.pos[:, 0] / 60.0) * 60.0  # many ties in x: their order counts
    sw = LayerSwitcher(sc)
    q = np.flatnonzero(st.in_layer)
    tgt = np.where(rng.random(q.size) < 0.5, st.layer[q] + 1, st.layer[q] - 1)
    tgt[(tgt < 1) | (tgt > 2)] = -1  # ground is no target; some requests not looked at
    gones = (None, rng.random(st.n) < 0.3, rng.random(st.n) < 0.9)
    got = sw.arrival_blocker_sets(st, q, tgt, gones)
    for (r, j), g in zip(got, gones, strict=True):
        want_r, want_j = _former_arrival_blockers(sw, st, q, tgt, g)
        np.testing.assert_array_equal(r, want_r)
        np.testing.assert_array_equal(j, want_j)
    assert sum(r.size for r, _ in got) > 0
