r"""Network-calculus delay bounds of the three transmission schemes (paper Sec. III-B).

Units everywhere: data in Mb, rates in Mb/s, time in s.

Deterministic curves
--------------------
* :class:`LatencyRate` ``beta(t) = r (t - T)^+``; :func:`concatenate` is the closed
  form of their min-plus convolution (minimum rate, sum of latencies).
* :class:`TokenBucket` ``alpha(t) = b + rho t``; :func:`token_bucket_delay` is the
  closed form ``T + b/r`` of its horizontal deviation from a latency-rate server.
* :func:`minplus_conv` is the numeric min-plus convolution of sampled curves on a
  common uniform grid, ``(f (x) g)[k] = min_{0<=j<=k} f[j] + g[k-j]``, done as one
  vectorised ``n x n`` minimum (chunked over leading dimensions), no Python loop over
  grid points. :func:`horizontal_deviation` is the numeric delay bound.

Stochastic model (the meaning of "load", docs/assumptions.md A10, A12)
----------------------------------------------------------------------
A load ``L`` (Mb/s) is offered as a Poisson process of fixed-size packets,
``lambda = L / packet_size_mb`` packets per second. Each packet of a scheme goes
through its handshake messages (none for the control plane; RTS, CTS for the direct
data plane; RTS, CTS, RTR for the dual-plane RIS path). Each message is lost with
probability ``1 - p`` and resent after its TTL, so it adds ``(K - 1) TTL`` with
``K ~ Geometric(p)``: ``P{(K-1) TTL > t} = (1-p)^(floor(t/TTL) + 1)`` (the exact
CCDF; the paper's ``ceil(t/TTL + 1)`` exponent agrees at multiples of the TTL and is
below the true CCDF in between). After the handshake the packet is served FIFO by a
latency-rate server ``(r, T)`` shared by all packets of the flow. The delay is

    D = D_1 + D_2 + (D_3) + D_s,     D_s = T + S,

``S`` the sojourn (wait + own transmission) at a constant-rate server ``r``. The CCDF
bound of ``D`` is the min-plus convolution of the stages' CCDF bounds (the union bound
``P{X+Y > t} <= P{X > t1} + P{Y > t - t1}``, valid whatever the dependence), with the
infimum over splits taken exactly on the lattice of ``split_step``. When every TTL is a
multiple of the lattice step this lattice infimum equals the continuous infimum: each
retry CCDF is constant on ``[k TTL, (k+1) TTL)`` and every other stage's bound is
non-increasing, so an optimal split puts each retry stage at a multiple of its TTL.

Stage bound of ``S`` (:func:`sojourn_ccdf_union`): for the tagged packet (Palm
probability, Poisson arrivals see time averages), ``S > x`` iff some ``u >= 0`` has
``s (1 + N(u)) > r (u + x)``, ``N(u) ~ Poisson(lambda u)`` the earlier arrivals in the
last ``u`` seconds. Bounding ``N`` on ``[u_j, u_{j+1})`` by ``N(u_{j+1})`` gives the union
bound ``sum_j P{N(u_{j+1}) > r (u_j + x)/s - 1}``, summed term by term (exact Poisson
tails) up to ``horizon`` and bounded beyond it by a Chernoff geometric tail. The
paper's single-interval expression is one term of this sum; on its own it bounds a
one-shot transfer, not the packet delay of a stationary queue.

:func:`sojourn_ccdf_mgf` is the standard MGF (Chernoff) bound of Fidler & Rizk (2015)
for Poisson packets through a constant-rate server: every term of the same union is
bounded by ``E[e^(theta A)] e^(-theta beta)``, the series summed in closed form and the
free parameter ``theta`` optimised on a grid. It is never below the union bound.

Service models (docs/assumptions.md A11)
----------------------------------------
``paper``: the equations as written, data at ``min{r_RTS, r_CTS, (r_RTR,) r_data...}``
and latency ``zeta * sum(l / r)`` over every stage including the control messages.
``corrected`` (default): the handshake is one-off latency, each control message adds
its full transmission time ``l_ctrl / r_ctrl`` to the delay while data flows at the
data channel's rate (the RIS path is the concatenation BS->RIS, RIS->aircraft of two
latency-rate servers, ``zeta s / r`` each); handshake traffic is not a per-bit load on
the data server.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Literal

import numpy as np

if TYPE_CHECKING:
    from uamopt.scenario import Netcalc

SCHEMES: tuple[str, ...] = ("ris", "direct", "control")
METHODS: tuple[str, ...] = ("union", "mgf", "martingale")
Method = Literal["union", "mgf", "martingale"]
LABELS: dict[str, str] = {
    "ris": "dual-plane RIS",
    "direct": "data plane (direct)",
    "control": "control plane (omni)",
}
# Elements per chunk of the (rows, n, n) min-plus tensor: keeps memory near 32 MB.
_CHUNK_ELEMS = 1 << 22


# ------------------------------------------------------------------ deterministic curves
@dataclass(frozen=True)
class LatencyRate:
    """Latency-rate service curve ``beta(t) = rate (t - latency)^+`` (Mb/s, s)."""

    rate: float
    latency: float

    def __call__(self, t: np.ndarray | float) -> np.ndarray:
        """Service guaranteed by time ``t`` (s), in Mb."""
        return self.rate * np.maximum(np.asarray(t, dtype=float) - self.latency, 0.0)

    def convolve(self, other: LatencyRate) -> LatencyRate:
        """Closed-form min-plus convolution: minimum rate, sum of latencies."""
        return LatencyRate(min(self.rate, other.rate), self.latency + other.latency)


def concatenate(*servers: LatencyRate) -> LatencyRate:
    """Service curve of latency-rate servers in tandem (closed form)."""
    if not servers:
        raise ValueError("servers: need at least one server")
    return functools.reduce(LatencyRate.convolve, servers)


@dataclass(frozen=True)
class TokenBucket:
    """Token-bucket arrival curve ``alpha(t) = burst + rate t`` (Mb, Mb/s).

    Evaluated with the right-limit convention ``alpha(0) = burst`` so that the sampled
    horizontal deviation attains its supremum (the burst arrives at 0+).
    """

    burst: float
    rate: float

    def __call__(self, t: np.ndarray | float) -> np.ndarray:
        """Arrival-curve bound on data arriving in any window of length ``t`` (s), Mb."""
        return self.burst + self.rate * np.asarray(t, dtype=float)


def token_bucket_delay(arrival: TokenBucket, server: LatencyRate) -> float:
    """Worst-case delay (s) of a token bucket through a latency-rate server: T + b/r."""
    if arrival.rate > server.rate:
        return math.inf
    return server.latency + arrival.burst / server.rate


def minplus_conv(f: np.ndarray, g: np.ndarray) -> np.ndarray:
    """Min-plus convolution of curves sampled on one uniform grid starting at 0.

    ``h[..., k] = min_{0<=j<=k} f[..., j] + g[..., k-j]`` along the last axis; leading
    axes broadcast. Exact on the grid (the infimum over grid splits), vectorised as an
    ``n x n`` masked minimum, chunked over the leading axes to bound memory.
    """
    f = np.asarray(f, dtype=float)
    g = np.asarray(g, dtype=float)
    n = f.shape[-1]
    if g.shape[-1] != n:
        raise ValueError("g: must have the same number of grid points as f")
    lead = np.broadcast_shapes(f.shape[:-1], g.shape[:-1])
    f2 = np.broadcast_to(f, (*lead, n)).reshape(-1, n)
    g2 = np.broadcast_to(g, (*lead, n)).reshape(-1, n)
    k = np.arange(n)
    diff = k[:, None] - k[None, :]  # diff[k, j] = k - j
    valid = diff >= 0
    idx = np.where(valid, diff, 0)
    out = np.empty_like(f2)
    rows = max(1, _CHUNK_ELEMS // (n * n))
    for a in range(0, f2.shape[0], rows):  # chunks of rows, never of grid points
        b = a + rows
        m = f2[a:b, None, :] + g2[a:b][:, idx]
        m = np.where(valid, m, np.inf)
        out[a:b] = m.min(axis=-1)
    return out.reshape(*lead, n)


def horizontal_deviation(alpha: np.ndarray, beta: np.ndarray, step: float) -> float:
    """Numeric delay bound ``sup_t inf{d >= 0: alpha(t) <= beta(t + d)}`` (s).

    ``alpha``, ``beta`` sampled on the same uniform grid (``step`` s) from 0; ``beta``
    must be non-decreasing and may extend beyond ``alpha`` (the supremum runs over
    ``alpha``'s points, so give ``beta`` room to catch up). Returns ``inf`` when it
    does not catch up within its grid.
    """
    alpha = np.asarray(alpha, dtype=float)
    beta = np.asarray(beta, dtype=float)
    m = np.searchsorted(beta, alpha - 1e-12 * np.maximum(1.0, np.abs(alpha)), side="left")
    if np.any(m >= beta.size):
        return math.inf
    lag = np.maximum(m - np.arange(alpha.size), 0)
    return float(lag.max() * step)


# ------------------------------------------------------------------- stochastic stages
def retry_ccdf(t: np.ndarray, p: float, ttl: float) -> np.ndarray:
    """Exact ``P{(K-1) TTL > t}``, ``K ~ Geometric(p)`` tries: ``(1-p)^(floor(t/TTL)+1)``.

    ``t`` in s (``t < 0`` gives 1). The relative tolerance keeps lattice points that
    are exact multiples of the TTL from being floored one step down by rounding.
    """
    t = np.asarray(t, dtype=float)
    k = np.floor(t / ttl * (1 + 1e-12) + 1e-12) + 1.0
    return np.where(t < 0, 1.0, (1.0 - p) ** np.maximum(k, 1.0))


def _log_chernoff_tail(x: np.ndarray, lam: np.ndarray, s: float, r: float, start: float,
                       du: float, n_theta: int = 96) -> np.ndarray:
    """log of ``min_theta sum_{i>=0} E e^{theta s(1+N(start+(i+1)du))} e^{-theta r(start+i du+x)}``.

    Shapes: ``x`` (nx,), ``lam`` (L,) -> (L, nx). Only ``theta`` with
    ``lam (e^{theta s} - 1) < theta r`` (a convergent series) are used; none exist when
    ``lam s >= r`` (overload) and the result is ``+inf``.
    """
    th = np.logspace(-4, 2, n_theta) / s  # theta in 1/Mb
    lam3 = lam[:, None, None]
    th3 = th[None, None, :]
    drift = lam3 * np.expm1(th3 * s) - th3 * r  # per second, < 0 for a convergent tail
    with np.errstate(over="ignore", invalid="ignore"):
        log_q = du * drift
        val = (th3 * s + lam3 * (start + du) * np.expm1(th3 * s)
               - th3 * r * (start + x[None, :, None]) - np.log(-np.expm1(log_q)))
    val = np.where(drift < 0, val, np.inf)
    return val.min(axis=-1)


def sojourn_ccdf_union(x: np.ndarray, loads_mbps: np.ndarray, packet_mb: float,
                       rate_mbps: float, *, horizon_s: float,
                       step_s: float | None = None) -> np.ndarray:
    """Union bound on ``P{S > x}``, S the FIFO sojourn of Poisson packets at rate ``r``.

    ``x`` (nx,) in s, ``loads_mbps`` (L,) -> (L, nx), clipped to [0, 1]. ``step_s`` is the
    spacing of the backlog-interval lattice ``u_j`` (default one packet time ``s / r``,
    i.e. the discretisation gives away at most one packet); terms beyond
    ``horizon_s`` are bounded by the Chernoff tail. Terms whose Chernoff bound (at the
    largest load) is below 1e-12 keep that bound instead of an exact tail, so the sum
    stays an upper bound and stays non-decreasing in the load.
    """
    from scipy.special import pdtrc  # here: importing the scenario module must not pay for it

    x = np.asarray(x, dtype=float)
    lam = np.asarray(loads_mbps, dtype=float) / packet_mb
    du = step_s if step_s is not None else packet_mb / rate_mbps
    n_terms = max(1, int(math.ceil(horizon_s / du)))
    u = du * np.arange(n_terms)
    out = np.ones((lam.size, x.size))
    # Overloaded flows (lambda s >= r) have no stationary delay: the bound is 1.
    live = np.flatnonzero(lam * packet_mb < rate_mbps)
    lam_max = lam[live].max() if live.size else 0.0
    # Poisson thresholds r (u_j + x)/s - 1, shape (1, nx, n_terms): they do not depend
    # on the load, and neither does the choice below, so both are made once.
    thr = np.floor(rate_mbps * (u[None, None, :] + x[None, :, None]) / packet_mb - 1.0)
    a_ = thr + 1.0
    # Chernoff: P{N >= a} <= exp(-mu) (e mu / a)^a for a > mu. Terms where it is
    # already below 1e-12 keep that value (an upper bound) instead of an exact
    # tail, which is where most of the cost would go.
    # The choice is made at the largest live load so it does not depend on the
    # load: both branches then grow with the load and so does the bound.
    mu_max = lam_max * (u + du)[None, None, :]
    with np.errstate(divide="ignore", invalid="ignore"):
        log_ch_max = a_ - mu_max + a_ * np.log(mu_max / a_)
    pos = thr >= 0
    small = pos & (a_ > mu_max) & (log_ch_max < -27.6)
    exact = pos & ~small
    rows = max(1, _CHUNK_ELEMS // (x.size * n_terms))
    for a in range(0, live.size, rows):  # chunks of loads
        sel = live[a:a + rows]
        mu = lam[sel, None, None] * (u + du)[None, None, :]  # mean earlier arrivals in u_{j+1}
        mu_b, thr_b, a_b, exact_b, small_b = np.broadcast_arrays(mu, thr, a_, exact, small)
        term = np.ones(mu_b.shape)
        term[exact_b] = pdtrc(thr_b[exact_b], mu_b[exact_b])
        mu_s, a_s = mu_b[small_b], a_b[small_b]
        with np.errstate(divide="ignore", invalid="ignore"):
            term[small_b] = np.exp(a_s - mu_s + a_s * np.log(mu_s / a_s))
        out[sel] = term.sum(axis=-1)
    tail = _log_chernoff_tail(x, lam, packet_mb, rate_mbps, n_terms * du, du)
    with np.errstate(over="ignore"):
        out = out + np.exp(np.minimum(tail, 700.0))
    return np.clip(out, 0.0, 1.0)


def sojourn_ccdf_mgf(x: np.ndarray, loads_mbps: np.ndarray, packet_mb: float,
                     rate_mbps: float, *, step_s: float | None = None) -> np.ndarray:
    """MGF (Chernoff) bound on ``P{S > x}`` (Fidler & Rizk 2015), (L, nx) in [0, 1].

    ``inf_theta e^{theta s} e^{lambda du (e^{theta s}-1)} e^{-theta r x} / (1 - q(theta))``
    with ``q = e^{du (lambda (e^{theta s}-1) - theta r)}``, the same union as
    :func:`sojourn_ccdf_union` with every term Chernoff-bounded.
    """
    x = np.asarray(x, dtype=float)
    lam = np.asarray(loads_mbps, dtype=float) / packet_mb
    du = step_s if step_s is not None else packet_mb / rate_mbps
    log_b = _log_chernoff_tail(x, lam, packet_mb, rate_mbps, 0.0, du)
    return np.clip(np.exp(np.minimum(log_b, 0.0)), 0.0, 1.0)


def lundberg_root(loads_mbps: np.ndarray, packet_mb: float, rate_mbps: float) -> np.ndarray:
    """Positive root ``theta*`` (1/Mb) of ``lambda (e^{theta s} - 1) = theta r``; 0 if overloaded.

    Vectorised bisection over loads (a fixed 80 halvings, no loop over grid points).
    """
    lam = np.asarray(loads_mbps, dtype=float) / packet_mb
    stable = lam * packet_mb < rate_mbps
    lo = np.zeros_like(lam)
    hi = np.full_like(lam, 1.0 / packet_mb)

    def h(th: np.ndarray) -> np.ndarray:
        return lam * np.expm1(th * packet_mb) - th * rate_mbps

    for _ in range(200):  # grow hi until h(hi) > 0 (geometric, few steps in practice)
        grow = stable & (h(hi) <= 0)
        if not grow.any():
            break
        hi = np.where(grow, 2 * hi, hi)
    for _ in range(80):
        mid = 0.5 * (lo + hi)
        neg = h(mid) <= 0
        lo = np.where(neg, mid, lo)
        hi = np.where(neg, hi, mid)
    return np.where(stable, lo, 0.0)  # lo: h(lo) <= 0, so the bound below stays valid


def sojourn_ccdf_martingale(x: np.ndarray, loads_mbps: np.ndarray, packet_mb: float,
                            rate_mbps: float) -> np.ndarray:
    """Kingman's (martingale) bound ``P{S > x} <= exp(-theta* (r x - s))``, (L, nx).

    For the stationary FIFO queue fed by Poisson packets, the waiting time satisfies
    ``P{W > w} <= exp(-theta* r w)`` (Kingman 1964; the martingale envelope of
    stochastic network calculus) and ``S = W + s / r``. Much tighter than the union
    over backlog intervals near saturation; 1 when overloaded.
    """
    x = np.asarray(x, dtype=float)
    th = lundberg_root(loads_mbps, packet_mb, rate_mbps)[:, None]
    val = np.exp(-th * np.maximum(rate_mbps * x[None, :] - packet_mb, 0.0))
    return np.where(x[None, :] < packet_mb / rate_mbps, 1.0, np.clip(val, 0.0, 1.0))


# ----------------------------------------------------------------------------- schemes
@dataclass(frozen=True)
class Scheme:
    """One transmission scheme: lossy handshake messages, then a latency-rate server."""

    name: str
    server: LatencyRate  # data service after the handshake (Mb/s, s)
    ttls_s: tuple[float, ...]  # TTL of each lossy handshake message (s)

    @property
    def label(self) -> str:
        return LABELS[self.name]


def schemes(nc: Netcalc) -> dict[str, Scheme]:
    """The three schemes of Sec. III-B under ``nc.service_model`` (see module doc)."""
    s, z = nc.packet_size_mb, nc.zeta
    rc, lc = nc.rate_control_mbps, nc.control_message_mb
    rd, r1, r2 = nc.rate_direct_mbps, nc.rate_bs_ris_mbps, nc.rate_ris_ac_mbps
    control = LatencyRate(nc.rate_omni_mbps, z * s / nc.rate_omni_mbps)
    if nc.service_model == "paper":
        direct = LatencyRate(min(rc, rc, rd), z * (lc / rc + lc / rc + s / rd))
        ris = LatencyRate(min(rc, rc, rc, r1, r2), z * (3 * lc / rc + s / r1 + s / r2))
    else:
        data = concatenate(LatencyRate(r1, z * s / r1), LatencyRate(r2, z * s / r2))
        direct = LatencyRate(rd, 2 * lc / rc + z * s / rd)
        ris = LatencyRate(data.rate, 3 * lc / rc + data.latency)
    return {
        "ris": Scheme("ris", ris, (nc.ttl_rts_s, nc.ttl_cts_s, nc.ttl_rtr_s)),
        "direct": Scheme("direct", direct, (nc.ttl_rts_s, nc.ttl_cts_s)),
        "control": Scheme("control", control, ()),
    }


def split_step(nc: Netcalc) -> float:
    """Lattice step (s) of the split infimum: ``nc.split_step_s`` or gcd of the TTLs.

    The gcd is taken at 1 us resolution and capped to [5 ms, 50 ms]: below 5 ms the
    ``n x n`` minimum gets large, above 50 ms the service stage is sampled too coarsely.
    Off the gcd the grid infimum is still a valid (slightly looser) bound.
    """
    if nc.split_step_s is not None:
        return float(nc.split_step_s)
    us = [max(1, round(t * 1e6)) for t in (nc.ttl_rts_s, nc.ttl_cts_s, nc.ttl_rtr_s)]
    g = math.gcd(*us) * 1e-6
    while g > 0.05 + 1e-12:  # halve into range, staying on the TTL lattice
        g /= 2
    return max(g, 0.005)


def lattice(nc: Netcalc) -> np.ndarray:
    """Uniform delay lattice 0, step, ..., covering ``max(delay_grid_s)`` (s)."""
    step = split_step(nc)
    n = int(math.ceil(nc.delay_grid_s[-1] / step - 1e-9)) + 1
    return step * np.arange(n)


def handshake_ccdf(t: np.ndarray, p: float, ttls: tuple[float, ...]) -> np.ndarray | None:
    """Min-plus convolution of the retry CCDFs on the lattice ``t``; None if no stage."""
    if not ttls:
        return None
    h = retry_ccdf(t, p, ttls[0])
    for ttl in ttls[1:]:
        h = minplus_conv(h, retry_ccdf(t, p, ttl))
    return np.minimum(h, 1.0)


def scheme_ccdf(scheme: Scheme, nc: Netcalc, loads_mbps: np.ndarray, t: np.ndarray,
                method: Method = "union") -> np.ndarray:
    """Bound on ``P{D > t}`` of one scheme, shape (L, nt), on the uniform lattice ``t``.

    ``method`` picks the bound of the server stage (``union``: the paper's Poisson
    tails, summed over backlog intervals; ``mgf``: Fidler & Rizk's Chernoff bound;
    ``martingale``: Kingman's bound); the handshake stages are always combined with it
    by the exact min-plus convolution over splits.

    The result is made non-increasing in ``t`` by a running minimum (valid because
    ``P{D > t} <= P{D > t'}`` for ``t' <= t``) and clipped to [0, 1].
    """
    loads = np.atleast_1d(np.asarray(loads_mbps, dtype=float))
    x = t - scheme.server.latency
    step = float(t[1] - t[0])
    s, r = nc.packet_size_mb, scheme.server.rate
    # Backlog-interval lattice: one packet time, but no finer than the split lattice
    # (finer only costs time; the slack is at most one lattice step of delay).
    du = max(s / r, step)
    if method == "union":
        stage = sojourn_ccdf_union(x, loads, s, r, horizon_s=nc.union_horizon_s, step_s=du)
    elif method == "mgf":
        stage = sojourn_ccdf_mgf(x, loads, s, r, step_s=du)
    elif method == "martingale":
        stage = sojourn_ccdf_martingale(x, loads, s, r)
    else:
        raise ValueError(f"method: unknown bound {method!r}")
    hs = handshake_ccdf(t, nc.success_probability, scheme.ttls_s)
    total = stage if hs is None else minplus_conv(hs[None, :], stage)
    return np.minimum.accumulate(np.clip(total, 0.0, 1.0), axis=-1)


@dataclass(frozen=True)
class Bounds:
    """CCDF bounds ``ccdf[name]`` (L, nt) on lattice ``t`` (s) for loads (Mb/s)."""

    t: np.ndarray
    loads: np.ndarray
    ccdf: dict[str, np.ndarray]

    def at(self, delays_s: np.ndarray | float) -> dict[str, np.ndarray]:
        """Bounds at arbitrary delays: the lattice point at or below each delay.

        Valid because the CCDF is non-increasing: ``P{D > d} <= P{D > t_k}`` for
        ``t_k <= d``.
        """
        d = np.atleast_1d(np.asarray(delays_s, dtype=float))
        step = self.t[1] - self.t[0]
        k = np.clip(np.floor(d / step + 1e-9).astype(int), 0, self.t.size - 1)
        return {n: c[:, k] for n, c in self.ccdf.items()}


def scheme_bounds(nc: Netcalc, loads_mbps: np.ndarray | None = None,
                  method: Method = "union") -> Bounds:
    """Bounds of all three schemes, vectorised over loads (default ``nc.loads_mbps``)."""
    loads = np.asarray(nc.loads_mbps if loads_mbps is None else loads_mbps, dtype=float)
    t = lattice(nc)
    return Bounds(t, loads, {name: scheme_ccdf(sc, nc, loads, t, method)
                             for name, sc in schemes(nc).items()})


def delay_for_probability(ccdf: np.ndarray, t: np.ndarray, eps: np.ndarray) -> np.ndarray:
    """Smallest lattice delay ``t`` with bound ``<= eps``: (L, nt), (ne,) -> (L, ne), inf if none.

    This is the "delay upper bound at failure probability eps" of Fig. 8(a)-(c).
    """
    eps = np.asarray(eps, dtype=float)
    ok = ccdf[:, None, :] <= eps[None, :, None]  # (L, ne, nt)
    first = ok.argmax(axis=-1)
    return np.where(ok.any(axis=-1), t[first], np.inf)
