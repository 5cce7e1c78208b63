"""Monte-Carlo check of the network-calculus delay bounds (paper Sec. III-B).

The simulated system is exactly the one the bounds of :mod:`uamopt.physics.netcalc`
describe, so a bound below the simulated violation probability is a bug:

* packets of ``packet_size_mb`` arrive as a Poisson process of rate
  ``load / packet_size_mb`` per second (load in Mb/s);
* each packet's handshake messages (none / RTS, CTS / RTS, CTS, RTR) are lost with
  probability ``1 - p`` and resent after their TTL: a geometric number of tries,
  independent across messages and packets, adding ``(K - 1) TTL`` each;
* then the packet is served FIFO by the scheme's latency-rate server ``(r, T)``:
  a pure delay ``T`` plus a constant-rate queue of rate ``r``.

The FIFO queue is simulated without a loop over packets: with service time
``x = s / r`` the departure recursion ``d_n = max(a_n, d_{n-1}) + x`` has the closed
form ``d_n = (n + 1) x + max_{k <= n}(a_k - k x)``, a running maximum.

Each replication starts empty; the first ``warmup_fraction`` of its packets are
dropped. Packets of one replication are correlated, so the confidence interval is a
Clopper-Pearson interval on an *effective* sample size estimated from the spread of the
per-replication estimates (batch means), never larger than the packet count.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from scipy.stats import beta as beta_dist

from uamopt.physics.netcalc import SCHEMES, Scheme, schemes

if TYPE_CHECKING:
    from uamopt.scenario import Netcalc

# Elements per chunk of the (loads, replications, packets) arrays: ~64 MB of floats.
_CHUNK_ELEMS = 1 << 23


@dataclass(frozen=True)
class SimResult:
    """Empirical ``P{D > d}``: ``p``, ``lo``, ``hi`` of shape (L, nd); ``n`` packets per load."""

    loads: np.ndarray  # Mb/s
    delays: np.ndarray  # s
    p: np.ndarray
    lo: np.ndarray
    hi: np.ndarray
    n: int


def wilson_interval(k: np.ndarray, n: np.ndarray, z: float = 1.96) -> tuple[np.ndarray, np.ndarray]:
    """Wilson score interval of a binomial proportion ``k / n`` (arrays, same shape)."""
    k = np.asarray(k, dtype=float)
    n = np.asarray(n, dtype=float)
    ph = k / n
    den = 1 + z * z / n
    centre = (ph + z * z / (2 * n)) / den
    half = z * np.sqrt(ph * (1 - ph) / n + z * z / (4 * n * n)) / den
    # Exact ends at k = 0 and k = n (rounding would leave e.g. lo ~ 1e-21 at k = 0).
    lo = np.where(k <= 0, 0.0, np.clip(centre - half, 0.0, 1.0))
    hi = np.where(k >= n, 1.0, np.clip(centre + half, 0.0, 1.0))
    return np.minimum(lo, ph), np.maximum(hi, ph)


def clopper_pearson(k: np.ndarray, n: np.ndarray, level: float = 0.95) -> tuple[np.ndarray, np.ndarray]:
    """Exact (Clopper-Pearson) interval of ``k`` successes in ``n`` trials.

    Accepts non-integer ``k`` and ``n`` (an effective count and sample size), through
    the beta quantiles ``Beta(k, n - k + 1)`` and ``Beta(k + 1, n - k)``.
    """
    k = np.asarray(k, dtype=float)
    n = np.asarray(n, dtype=float)
    a = (1 - level) / 2
    with np.errstate(invalid="ignore"):
        lo = np.where(k <= 0, 0.0, beta_dist.ppf(a, np.maximum(k, 1e-300), n - k + 1))
        hi = np.where(k >= n, 1.0, beta_dist.ppf(1 - a, k + 1, np.maximum(n - k, 1e-300)))
    ph = k / n
    return np.minimum(np.nan_to_num(lo, nan=0.0), ph), np.maximum(np.nan_to_num(hi, nan=1.0), ph)


def simulate_delays(scheme: Scheme, loads_mbps: np.ndarray, packet_mb: float, p: float, *,
                    n_packets: int, n_reps: int, rng: np.random.Generator,
                    warmup_fraction: float = 0.1) -> np.ndarray:
    """End-to-end packet delays (s), shape (L, n_reps, n_packets) after the warm-up."""
    loads = np.atleast_1d(np.asarray(loads_mbps, dtype=float))
    lam = loads / packet_mb
    n_warm = int(round(warmup_fraction * n_packets / (1 - warmup_fraction)))
    n_tot = n_packets + n_warm
    x = packet_mb / scheme.server.rate
    shape = (loads.size, n_reps, n_tot)
    arr = np.cumsum(rng.exponential(1.0, shape), axis=-1) / lam[:, None, None]
    k = np.arange(n_tot)
    dep = (k + 1) * x + np.maximum.accumulate(arr - k * x, axis=-1)
    delay = dep - arr + scheme.server.latency
    for ttl in scheme.ttls_s:
        delay += (rng.geometric(p, shape) - 1) * ttl
    return delay[..., n_warm:]


def _exceed_counts(delay: np.ndarray, d: np.ndarray) -> np.ndarray:
    """#{packets with D > d_j} for each leading index: (..., N), (nd,) -> (..., nd)."""
    lead = delay.shape[:-1]
    flat = delay.reshape(-1, delay.shape[-1])
    idx = np.searchsorted(d, flat, side="left")  # number of grid delays strictly below D
    rows = flat.shape[0]
    bc = np.bincount((np.arange(rows)[:, None] * (d.size + 1) + idx).ravel(),
                     minlength=rows * (d.size + 1)).reshape(rows, d.size + 1)
    exceed = np.cumsum(bc[:, ::-1], axis=1)[:, ::-1][:, 1:]  # sum_{i > j} bc[i]
    return exceed.reshape(*lead, d.size)


def simulate_scheme(scheme: Scheme, nc: Netcalc, loads_mbps: np.ndarray, delays_s: np.ndarray,
                    *, n_packets: int = 20_000, n_reps: int = 8, rng: np.random.Generator,
                    level: float = 0.95) -> SimResult:
    """Empirical ``P{D > d}`` with a batch-means Clopper-Pearson interval, over loads.

    The interval is exact for ``p_hat * n_eff`` successes in ``n_eff`` trials, ``n_eff``
    the effective sample size from the replications' spread: a delay excursion makes
    many consecutive packets late, and it counts as about one event, not hundreds.
    """
    loads = np.atleast_1d(np.asarray(loads_mbps, dtype=float))
    d = np.asarray(delays_s, dtype=float)
    counts = np.empty((loads.size, n_reps, d.size))
    rows = max(1, _CHUNK_ELEMS // (n_reps * n_packets))
    for a in range(0, loads.size, rows):  # chunks of loads, not of packets
        dl = simulate_delays(scheme, loads[a:a + rows], nc.packet_size_mb,
                             nc.success_probability, n_packets=n_packets, n_reps=n_reps, rng=rng)
        counts[a:a + rows] = _exceed_counts(dl, d)
    per_rep = counts / n_packets
    ph = per_rep.mean(axis=1)
    n_all = float(n_reps * n_packets)
    var_mean = per_rep.var(axis=1, ddof=1) / n_reps if n_reps > 1 else np.zeros_like(ph)
    with np.errstate(divide="ignore", invalid="ignore"):
        n_eff = np.where(var_mean > 0, ph * (1 - ph) / var_mean, n_all)
    n_eff = np.clip(np.nan_to_num(n_eff, nan=n_all), n_reps, n_all)
    lo, hi = clopper_pearson(ph * n_eff, n_eff, level)
    return SimResult(loads, d, ph, lo, hi, int(n_all))


def simulate(nc: Netcalc, loads_mbps: np.ndarray | None = None,
             delays_s: np.ndarray | None = None, *, n_packets: int = 20_000, n_reps: int = 8,
             seed: int = 0, level: float = 0.95,
             done: Callable[[str], None] | None = None) -> dict[str, SimResult]:
    """Simulate all three schemes (one seeded ``numpy.random.Generator``).

    ``level`` is the confidence level of each interval; to check a bound at many
    (load, delay) points at once use a Bonferroni level ``1 - alpha / n_points``.
    ``done(scheme)`` is called after each scheme (a progress bar).
    """
    rng = np.random.default_rng(seed)
    loads = np.asarray(nc.loads_mbps if loads_mbps is None else loads_mbps, dtype=float)
    d = np.asarray(nc.delay_grid_s if delays_s is None else delays_s, dtype=float)
    sc = schemes(nc)
    out = {}
    for name in SCHEMES:
        out[name] = simulate_scheme(sc[name], nc, loads, d, n_packets=n_packets,
                                    n_reps=n_reps, rng=rng, level=level)
        if done is not None:
            done(name)
    return out
