"""3-D conflict detector: time per call against the number of aircraft, one run.

    python benchmarks/bench_conflicts.py [--sizes 100,1000,10000,30000] [--repeat 5]

Traffic: N/2 aircraft in each of the 100 m and 200 m layers at the layers' speeds,
spaced so that about 5 % of them are in a same-layer conflict, 10 % on a switch
manoeuvre between the layers. Reports the smallest of ``repeat`` wall times of
:func:`uamopt.physics.safety.conflict_pairs`, the number of pairs found, the slope of
log(time) vs log(N) (1 = linear) and, up to 3,000 aircraft, the time of the all-pairs
``N x N`` numpy check for the ratio (and that both find the same pairs).
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from uamopt.physics.safety import conflict_pairs, horizontal_safe_distance, vertical_safe_distance


def fleet(n: int, seed: int = 0):
    rng = np.random.default_rng(seed)
    per = n // 2
    layer = np.repeat([1, 2], [per, n - per])
    speed = np.where(layer == 1, 45.0, 60.0)
    x = np.concatenate([np.sort(rng.uniform(0, per * 150.0, per)),
                        np.sort(rng.uniform(0, (n - per) * 150.0, n - per))])
    h = 100.0 * layer
    sw = rng.random(n) < 0.1
    h = np.where(sw, rng.uniform(100, 200, n), h)
    vel = np.stack([speed, np.where(sw, 8.0, 0.0)], 1)
    return np.stack([x, h], 1), vel, horizontal_safe_distance(speed, 4.0, 3.5, 0.3, 0.5)


def all_pairs(pos, vel, dh, c_vert, vmin):
    dx = pos[None, :, 0] - pos[:, None, 0]  # [f, l]
    n = len(pos)
    idx = np.arange(n)
    ahead = (dx > 0) | ((dx == 0) & (idx[None, :] > idx[:, None]))
    dv = np.maximum(vmin, vertical_safe_distance(vel[:, None], pos[:, None], pos[None], vel[None],
                                                 c_vert))
    m = ahead & (dx < dh[:, None]) & (np.abs(pos[None, :, 1] - pos[:, None, 1]) < dv)
    return np.nonzero(m)


def detect(pos, vel, dh):
    return conflict_pairs(pos, vel, dh, c_vert=1.0, vertical_min_m=30.0)


def best(fn, repeat, *args):
    t = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn(*args)
        t.append(time.perf_counter() - t0)
    return min(t), out


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--sizes", default="100,1000,10000,30000")
    ap.add_argument("--repeat", type=int, default=5)
    a = ap.parse_args()
    sizes = [int(s) for s in a.sizes.split(",")]
    ts = []
    print(f"{'N':>7} {'pairs':>7} {'detector ms':>12} {'all-pairs ms':>13} {'ratio':>7}")
    for n in sizes:
        pos, vel, dh = fleet(n)
        t, (f, lead) = best(detect, a.repeat, pos, vel, dh)
        ts.append(t)
        line = f"{n:>7} {f.size:>7} {1e3 * t:>12.2f}"
        if n <= 3000:
            tb, (fb, lb) = best(all_pairs, max(1, a.repeat // 2), pos, vel, dh, 1.0, 30.0)
            assert set(zip(fb.tolist(), lb.tolist())) == set(zip(f.tolist(), lead.tolist()))
            line += f" {1e3 * tb:>13.2f} {tb / t:>7.1f}"
        print(line)
    if len(sizes) > 1:
        slope = np.polyfit(np.log(sizes), np.log(ts), 1)[0]
        print(f"slope of log(time) vs log(N): {slope:.2f}")


if __name__ == "__main__":
    main()
