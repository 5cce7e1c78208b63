"""Sweep of the CPF weight defaults (docs/reproduce.md, "Default changes").

Criterion, fixed before looking at any paper claim (claim-independent):

1. *speed*: in the default scenario (5 per layer, 150 m apart, 30 s, planner lattice),
   the layer-mean horizontal speed of the aircraft flying in each layer, averaged over
   t >= 5 s, is within 3 % of the layer's expected speed, for both layers, for every seed;
2. *pull*: the CPF still closes the followers' excess gaps: the mean (gap - d_safe) of
   the adjacent same-layer pairs at the end is at most 95 % of its value at the start
   (the attractive field measurably closes the gaps in 30 s). The first threshold, 80 %,
   is infeasible together with 1 (quasi-steady speed offset = w_attr/w_stab x excess
   gap); both verdicts are printed;
3. *conflicts possible*: in denser traffic (10 per layer, 118 m apart, jitter 2 m, 30 s)
   at least one conflict episode occurs in at least one seed.

Among the candidates meeting all three, the largest w_attr (strongest pull) and then
the largest w_goal (strongest large-time-scale influence) is chosen. Run:
``python benchmarks/cpf_defaults_sweep.py`` (about 2 minutes on 2 cores).
"""

from __future__ import annotations

import itertools
import sys
import time

import numpy as np

from uamopt import scenario as S
from uamopt.physics.safety import layer_neighbours
from uamopt.sim import Simulator
from uamopt.sim.metrics import summary


def _sc(w_attr: float, w_goal: float, seed: int, dense: bool = False) -> S.Scenario:
    gen = {"seed": seed, "jitter_m": 15.0}
    if dense:
        gen.update(n_per_layer=10, spacing_m=118.0, jitter_m=2.0)
    return S.from_mapping({"schema": S.SCHEMA, "cpf": {"w_attr": w_attr, "w_goal": w_goal},
                           "aircraft": {"generator": gen}})


def speed_dev(log, sc) -> list[float]:
    """Relative deviation of the layer-mean speed (t >= 5 s) from v_n, per layer 1, 2."""
    k0 = int(round(5.0 / log.dt_s))
    out = []
    for n in (1, 2):
        sel = (log.layer[k0:] == n) & log.active[k0:] & (log.sw_state[k0:] != 2)
        v = np.where(sel, log.vel[k0:, :, 0], np.nan)
        m = np.nanmean(np.nanmean(v, axis=1))
        out.append(abs(m - sc.layers.speeds_mps[n]) / sc.layers.speeds_mps[n])
    return out


def excess_gap(log, k: int) -> float:
    inl = log.active[k] & (log.sw_state[k] != 2)
    key = np.where(inl, log.layer[k], -1 - np.arange(log.n_aircraft))
    front, _ = layer_neighbours(log.pos[k, :, 0], key)
    f = np.flatnonzero(front >= 0)
    return float(np.mean(log.pos[k, front[f], 0] - log.pos[k, f, 0] - log.d_safe[k, f]))


def main(seeds=(0, 1, 2)) -> None:
    rows = []
    for w_attr, w_goal in itertools.product((0.5, 0.1, 0.05, 0.02, 0.01, 0.005), (0.1, 0.02)):
        t0 = time.perf_counter()
        devs, pulls, n_dense = [], [], 0
        for s in seeds:
            sc = _sc(w_attr, w_goal, s)
            log = Simulator(sc, planner="lattice", seed=s).run()
            devs.append(max(speed_dev(log, sc)))
            last = int(np.max(np.flatnonzero(log.active.sum(axis=1) == log.n_aircraft)))
            pulls.append(excess_gap(log, last) / excess_gap(log, 0))
            scd = _sc(w_attr, w_goal, s, dense=True)
            n_dense += summary(Simulator(scd, planner="lattice", seed=s).run())["n_conflicts"]
        ok80 = max(devs) <= 0.03 and max(pulls) <= 0.8 and n_dense > 0
        ok = max(devs) <= 0.03 and max(pulls) <= 0.95 and n_dense > 0
        rows.append((w_attr, w_goal, max(devs), max(pulls), n_dense, ok))
        print(f"w_attr={w_attr:<6g} w_goal={w_goal:<5g} max speed dev={100 * max(devs):5.1f} % "
              f"excess gap end/start={max(pulls):5.2f} dense conflicts={n_dense:3d} "
              f"0.8: {'OK' if ok80 else '--'} 0.95: {'OK' if ok else '--'}  "
              f"({time.perf_counter() - t0:.1f} s)", flush=True)
    good = [r for r in rows if r[-1]]
    if good:
        best = max(good, key=lambda r: (r[0], r[1]))
        print(f"chosen: w_attr={best[0]:g}, w_goal={best[1]:g}")
    else:
        print("no candidate meets the criterion", file=sys.stderr)


if __name__ == "__main__":
    main()
