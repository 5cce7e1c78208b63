r"""BS -> airborne RIS -> high-layer aircraft channel (paper Sec. IV-A), pure numpy.

Size: over 500 lines on purpose: one paper section (geometry, array response, every
phase scheme, interference, link budget) that shares one batched geometry object.

Geometry and notation
---------------------
Geometry is 2-D; every position is an array ``[..., 2] = (x_m, h_m)`` and all
functions broadcast over arbitrary leading batch dimensions (aircraft x time).
Following the paper's text symbols (docs/assumptions.md A3): ``i`` is the low-layer aircraft
carrying the RIS, ``k`` the high-layer aircraft served by the base station (BS).

Panel (docs/assumptions.md A5)
------------------------------
The RIS has ``L`` elements on a ``sqrt(L) x sqrt(L)`` square panel. Element ``l``
(1-based) has column index ``U_l = (l-1) mod sqrt(L)``; the phase progression of the
paper's array vectors runs along the columns only, so all ``sqrt(L)`` rows of a
column see the same channel. Everything in this module is therefore computed in
*column form*: arrays of width ``n = sqrt(L)`` (64 for L = 4096) where column ``u``
stands for ``sqrt(L)`` identical elements (multiplicity ``sqrt(L)``).
:func:`expand_to_elements` converts a column-form array to the per-element
``[..., L]`` layout (element ``l`` <- column ``(l-1) mod sqrt(L)``).

Channel model (pure LoS, Rician factor dropped: docs/assumptions.md A6)
-----------------------------------------------------------------------
With ``kappa = 2 pi d_s / lambda`` (``d_s = lambda/2`` by default, so ``kappa = pi``):

* direct link  ``h_BS,k = sqrt(beta / d_BS,k^alpha_bs_direct) * 10^(-extra_loss_dB/20)``
  (real positive, ``h^LoS = 1``);
* BS -> RIS    ``h_BS,i[u] = sqrt(beta / d_BS,i^alpha_bs_ris) exp(-j kappa u cos phi_BS,i)``,
  ``cos phi_BS,i = (x_i - x_BS) / d_BS,i``;
* RIS -> k     ``h_i,k[u] = sqrt(beta / d_i,k^alpha_ris_ac) exp(-j kappa u cos phi_i,k)``,
  ``cos phi_i,k = (x_k - x_i) / d_i,k``;
* received amplitude ``h = h_BS,k + h_BS,i^H Theta h_i,k
  = h_BS,k + sum_l conj(h_BS,i[U_l]) e^{j theta_l} h_i,k[U_l]``.
  The per-element cascaded term of column ``u`` is
  ``a_u = sqrt(beta^2 / (d_BS,i^a1 d_i,k^a2)) exp(+j kappa u (cos phi_BS,i - cos phi_i,k))``
  (:func:`cascaded_terms`);
* SNR ``= |h|^2 P / sigma^2`` with ``sigma^2 = N0 + 10 log10(B)`` in dBm (docs/assumptions.md A2);
  capacity ``C = B log2(1 + SNR)`` in bit/s.

Distances below ``min_distance_m`` are clamped to it (no singularity when two points
coincide); the direction cosine of a clamped zero-length link is taken as 0.

Phase schemes
-------------
* ``continuous``: the paper's closed form (eq. theta*) generalised to any ``d_s``,
  ``theta*_u = -kappa u (cos phi_BS,i - cos phi_i,k)  (mod 2 pi)``; it makes every
  cascaded term real positive, i.e. co-phased with the real positive direct term, so by
  the triangle inequality it maximises ``|h|`` (:func:`optimal_phases`).
* ``discrete``: nearest-point rounding of ``theta*`` onto the level set (the paper's
  ``min (m xi pi - theta)^2``, docs/assumptions.md A9) (:func:`quantize_phases`).
* ``fixed``: ``Theta = I`` (all phases 0) (:func:`fixed_phases`).
* ``optimal-discrete``: the exactly optimal configuration over the discrete level set,
  by the angular sweep of :func:`max_abs_discrete_sum` (:func:`optimal_discrete_phases`).

Discrete level set: for a resolution ``Delta > 0`` (``Delta = xi pi`` in the paper) the
levels are ``m Delta`` for ``m = 0 .. M-1`` with ``M = ceil(2 pi / Delta)`` (tolerant to
round-off: ``2 pi / Delta`` within 1e-9 of an integer counts as that integer). When
``2 pi / Delta`` is an integer these are exactly ``{m Delta mod 2 pi}``; otherwise the
last gap (from ``(M-1) Delta`` back to ``2 pi``) is shorter than ``Delta``. Rounding is
circular (nearest level on the circle).

Interference (docs/assumptions.md A8; our model, the paper gives none)
----------------------------------------------------------------------
An interferer at ``p_I`` with power ``P_I`` reaches aircraft ``k`` (a) directly with
power gain ``beta / d_I,k^alpha_ris_ac`` (air-to-air exponent) and (b) via the RIS,
reflected *non-coherently* because the RIS is phased for the BS, not for the
interferer: power gain ``L * beta / d_I,i^alpha_ris_ac * beta / d_i,k^alpha_ris_ac``
(``L``, not ``L^2``: the expected power of a sum of ``L`` unit phasors with unrelated
phases). ``SINR = S / (sigma^2 + I)``. The RIS path makes the rate dip sharply when the
RIS aircraft passes the interferer, which is what the paper's Fig. 9(b) text describes.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Mapping
from dataclasses import dataclass
from fractions import Fraction
from typing import Literal

import numpy as np

__all__ = [
    "SPEED_OF_LIGHT",
    "SCHEMES",
    "ChannelParams",
    "Interferer",
    "LinkBudget",
    "distance",
    "direction_cosine",
    "array_response",
    "direct_channel",
    "bs_ris_channel",
    "ris_ac_channel",
    "cascaded_terms",
    "expand_to_elements",
    "ris_sum",
    "received_amplitude",
    "optimal_phases",
    "phase_levels",
    "quantize_phases",
    "fixed_phases",
    "max_abs_discrete_sum",
    "optimal_discrete_phases",
    "scheme_phases",
    "interference_power",
    "evaluate_link",
    "data_rate",
    "rate_timeseries",
]

SPEED_OF_LIGHT = 299_792_458.0  # m/s
Scheme = Literal["continuous", "discrete", "fixed", "optimal-discrete"]
SCHEMES: tuple[str, ...] = ("continuous", "discrete", "fixed", "optimal-discrete")
_TWO_PI = 2.0 * np.pi


def _db_to_lin(db: float) -> float:
    return 10.0 ** (db / 10.0)


@dataclass(frozen=True)
class ChannelParams:
    """Link-budget and panel parameters (see ``docs/channel.md`` for the choices).

    Units are in the name or the comment.

    Attributes:
        beta_db: reference channel gain at 1 m [dB] (table: -30 dB).
        alpha_bs_ris: path-loss exponent BS -> RIS aircraft i (table alpha_BS,i = 2).
        alpha_bs_direct: path-loss exponent BS -> high-layer k, direct (alpha_BS,k = 2.5).
        alpha_ris_ac: path-loss exponent RIS aircraft i -> k (alpha_i,k = 2.2); also used
            for the air-to-air interference links.
        tx_power_dbm: BS transmit power [dBm] (table says 300 dBm; docs/assumptions.md A1: 30 dBm).
        noise_psd_dbm_hz: noise power spectral density [dBm/Hz] (docs/assumptions.md A2).
        bandwidth_hz: bandwidth B [Hz] (not in the paper; 5 MHz).
        n_elements: L, number of RIS elements; must be a perfect square.
        wavelength_m: carrier wavelength [m] (default 28 GHz).
        spacing_m: element spacing d_s [m]; None means lambda/2 (the paper's value).
        bs_position: BS position (x_m, h_m).
        min_distance_m: distances are clamped below this [m].
        direct_link_extra_loss_db: extra attenuation of the direct BS -> k link [dB]
            (blockage knob for the docs/assumptions.md A4 sensitivity study; 0 = paper).
    """

    beta_db: float = -30.0
    alpha_bs_ris: float = 2.0
    alpha_bs_direct: float = 2.5
    alpha_ris_ac: float = 2.2
    tx_power_dbm: float = 30.0
    noise_psd_dbm_hz: float = -169.0
    bandwidth_hz: float = 5e6
    n_elements: int = 4096
    wavelength_m: float = SPEED_OF_LIGHT / 28e9
    spacing_m: float | None = None
    bs_position: tuple[float, float] = (0.0, 0.0)
    min_distance_m: float = 1.0
    direct_link_extra_loss_db: float = 0.0

    def __post_init__(self) -> None:
        n = self.n_elements
        if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 1:
            raise ValueError(f"n_elements must be a positive integer, got {n!r}")
        r = math.isqrt(int(n))
        if r * r != n:
            raise ValueError(
                f"n_elements must be a perfect square (sqrt(L) x sqrt(L) panel), got {n}"
            )
        for name in ("wavelength_m", "bandwidth_hz", "min_distance_m"):
            v = getattr(self, name)
            if not (np.isfinite(v) and v > 0):
                raise ValueError(f"{name} must be a positive finite number, got {v!r}")
        if self.spacing_m is not None and not (np.isfinite(self.spacing_m) and self.spacing_m > 0):
            raise ValueError(
                f"spacing_m must be positive (or None for lambda/2), got {self.spacing_m!r}"
            )
        for name in ("alpha_bs_ris", "alpha_bs_direct", "alpha_ris_ac"):
            v = getattr(self, name)
            if not (np.isfinite(v) and v >= 0):
                raise ValueError(f"{name} must be a non-negative finite number, got {v!r}")
        for name in ("beta_db", "tx_power_dbm", "noise_psd_dbm_hz", "direct_link_extra_loss_db"):
            v = getattr(self, name)
            if not np.isfinite(v):
                raise ValueError(f"{name} must be finite, got {v!r}")
        if len(self.bs_position) != 2:
            raise ValueError(f"bs_position must be (x_m, h_m), got {self.bs_position!r}")

    # -- derived quantities -------------------------------------------------------
    @property
    def n_columns(self) -> int:
        """sqrt(L): number of distinct columns (and rows) of the panel."""
        return math.isqrt(int(self.n_elements))

    @property
    def spacing(self) -> float:
        """Element spacing d_s [m] (lambda/2 when ``spacing_m`` is None)."""
        return self.wavelength_m / 2.0 if self.spacing_m is None else float(self.spacing_m)

    @property
    def kappa(self) -> float:
        """Phase progression per column per unit cosine, 2 pi d_s / lambda [rad]."""
        return _TWO_PI * self.spacing / self.wavelength_m

    @property
    def beta(self) -> float:
        """Reference channel gain, linear."""
        return _db_to_lin(self.beta_db)

    @property
    def tx_power_w(self) -> float:
        return _db_to_lin(self.tx_power_dbm) * 1e-3

    @property
    def noise_power_dbm(self) -> float:
        """sigma^2 = N0 [dBm/Hz] + 10 log10(B [Hz])  [dBm]."""
        return self.noise_psd_dbm_hz + 10.0 * math.log10(self.bandwidth_hz)

    @property
    def noise_power_w(self) -> float:
        return _db_to_lin(self.noise_power_dbm) * 1e-3

    @property
    def direct_amplitude_factor(self) -> float:
        """Amplitude factor 10^(-extra_loss_dB / 20) applied to the direct link."""
        return 10.0 ** (-self.direct_link_extra_loss_db / 20.0)


@dataclass(frozen=True)
class Interferer:
    """Interference source (table: 1 dBm at (800, 100))."""

    position: tuple[float, float] = (800.0, 100.0)
    power_dbm: float = 1.0

    @property
    def power_w(self) -> float:
        return _db_to_lin(self.power_dbm) * 1e-3


@dataclass(frozen=True)
class LinkBudget:
    """Per-sample link quantities (arrays of the broadcast batch shape)."""

    amplitude: np.ndarray  # complex received amplitude h (per sqrt(W) of tx amplitude)
    signal_w: np.ndarray  # |h|^2 P [W]
    interference_w: np.ndarray  # I [W] (0 without interferer)
    noise_w: float  # sigma^2 [W]
    sinr: np.ndarray  # S / (sigma^2 + I), linear
    rate_bps: np.ndarray  # B log2(1 + SINR) [bit/s]

    @property
    def snr(self) -> np.ndarray:
        """Interference-free S / sigma^2 (linear)."""
        return self.signal_w / self.noise_w


# ---------------------------------------------------------------------------------
# geometry
# ---------------------------------------------------------------------------------
def _pos(p, name: str) -> np.ndarray:
    a = np.asarray(p, dtype=float)
    if a.ndim == 0 or a.shape[-1] != 2:
        raise ValueError(f"{name} must have shape [..., 2] = (x_m, h_m), got {a.shape}")
    return a


def _bs(bs, params: ChannelParams) -> np.ndarray:
    return _pos(params.bs_position if bs is None else bs, "bs")


def distance(a, b, min_distance_m: float = 1.0) -> np.ndarray:
    """Euclidean distance [m] between positions ``a`` and ``b`` ([..., 2]), clamped below."""
    diff = _pos(b, "b") - _pos(a, "a")
    return np.maximum(np.hypot(diff[..., 0], diff[..., 1]), min_distance_m)


def direction_cosine(a, b) -> np.ndarray:
    """cos phi = (x_b - x_a) / ||b - a|| (0 when the points coincide)."""
    return _distance_and_cosine(a, b, 0.0)[1]


def _distance_and_cosine(a, b, min_distance_m: float) -> tuple[np.ndarray, np.ndarray]:
    """(:func:`distance`, :func:`direction_cosine`) of one link from one difference and
    one ``hypot``."""
    diff = _pos(b, "b") - _pos(a, "a")
    d = np.hypot(diff[..., 0], diff[..., 1])
    with np.errstate(invalid="ignore", divide="ignore"):
        c = np.where(d > 0, diff[..., 0] / np.where(d > 0, d, 1.0), 0.0)
    return np.maximum(d, min_distance_m), c


def array_response(cos_phi, n_columns: int, kappa: float = np.pi) -> np.ndarray:
    """Column array vector ``exp(-j kappa u cos_phi)``, u = 0..n_columns-1 -> [..., n]."""
    u = np.arange(n_columns)
    return np.exp(-1j * kappa * np.asarray(cos_phi, dtype=float)[..., None] * u)


def direct_channel(bs, ac_k, params: ChannelParams) -> np.ndarray:
    """Direct LoS amplitude h_BS,k (real, >= 0) [sqrt(W/W)], shape = broadcast batch."""
    d = distance(_bs(bs, params), ac_k, params.min_distance_m)
    return np.sqrt(params.beta / d**params.alpha_bs_direct) * params.direct_amplitude_factor


def bs_ris_channel(bs, ris, params: ChannelParams) -> np.ndarray:
    """h_BS,i in column form [..., sqrt(L)] (each entry shared by sqrt(L) rows)."""
    b = _bs(bs, params)
    d = distance(b, ris, params.min_distance_m)
    amp = np.sqrt(params.beta / d**params.alpha_bs_ris)
    return amp[..., None] * array_response(direction_cosine(b, ris), params.n_columns, params.kappa)


def ris_ac_channel(ris, ac_k, params: ChannelParams) -> np.ndarray:
    """h_i,k in column form [..., sqrt(L)]."""
    d = distance(ris, ac_k, params.min_distance_m)
    amp = np.sqrt(params.beta / d**params.alpha_ris_ac)
    return amp[..., None] * array_response(
        direction_cosine(ris, ac_k), params.n_columns, params.kappa
    )


def _progression(bs, ris, ac_k, params: ChannelParams) -> tuple[np.ndarray, np.ndarray]:
    """(|a|, psi): cascaded per-element magnitude and per-column phase step [rad]."""
    b = _bs(bs, params)
    d1, cos1 = _distance_and_cosine(b, ris, params.min_distance_m)
    d2, cos2 = _distance_and_cosine(ris, ac_k, params.min_distance_m)
    mag = params.beta / np.sqrt(d1**params.alpha_bs_ris * d2**params.alpha_ris_ac)
    psi = params.kappa * (cos1 - cos2)
    mag, psi = np.broadcast_arrays(mag, psi)
    return mag, psi


def cascaded_terms(bs, ris, ac_k, params: ChannelParams) -> np.ndarray:
    """Per-element cascaded terms conj(h_BS,i[u]) h_i,k[u] in column form [..., sqrt(L)].

    Column ``u`` represents sqrt(L) identical elements, so the RIS contribution with
    column phases ``theta`` is ``sqrt(L) * sum_u a_u exp(j theta_u)`` (:func:`ris_sum`).
    Memory: 16 * sqrt(L) bytes per geometry (1 KiB for L = 4096).
    """
    mag, psi = _progression(bs, ris, ac_k, params)
    return _cascaded(mag, psi, params.n_columns)


def _cascaded(mag: np.ndarray, psi: np.ndarray, n_columns: int) -> np.ndarray:
    """Column-form cascaded terms ``mag e^{j psi u}`` from :func:`_progression`'s output."""
    return mag[..., None] * np.exp(1j * psi[..., None] * np.arange(n_columns))


def expand_to_elements(x_cols, n_elements: int) -> np.ndarray:
    """Column form [..., sqrt(L)] -> per-element form [..., L] (element l <- column (l-1) mod sqrt(L))."""
    x = np.asarray(x_cols)
    n = math.isqrt(int(n_elements))
    if n * n != n_elements or x.shape[-1] != n:
        raise ValueError(
            f"need a [..., sqrt(L)] array with L a perfect square, got {x.shape}, L={n_elements}"
        )
    return np.tile(x, (1,) * (x.ndim - 1) + (n,))


def ris_sum(a_cols, theta, n_elements: int) -> np.ndarray:
    """RIS contribution h_BS,i^H Theta h_i,k.

    ``a_cols``: column-form cascaded terms [..., sqrt(L)]. ``theta``: either column-form
    phases [..., sqrt(L)] (all rows of a column share the phase; multiplicity sqrt(L))
    or per-element phases [..., L] (element l in column (l-1) mod sqrt(L)).
    """
    a = np.asarray(a_cols)
    th = np.asarray(theta, dtype=float)
    n = a.shape[-1]
    if th.shape[-1] == n:
        return n * np.sum(a * np.exp(1j * th), axis=-1)
    if th.shape[-1] == n_elements:
        return np.sum(expand_to_elements(a, n_elements) * np.exp(1j * th), axis=-1)
    raise ValueError(f"theta last axis must be sqrt(L)={n} or L={n_elements}, got {th.shape}")


def received_amplitude(bs, ris, ac_k, params: ChannelParams, theta) -> np.ndarray:
    """h = h_BS,k + h_BS,i^H Theta h_i,k for phases ``theta`` (column or element form)."""
    return direct_channel(bs, ac_k, params) + ris_sum(
        cascaded_terms(bs, ris, ac_k, params), theta, params.n_elements
    )


# ---------------------------------------------------------------------------------
# phase schemes
# ---------------------------------------------------------------------------------
def optimal_phases(bs, ris, ac_k, params: ChannelParams) -> np.ndarray:
    """Closed-form optimal continuous phases, column form [..., sqrt(L)] in [0, 2 pi).

    theta*_u = -2 pi d_s / lambda * u * (cos phi_BS,i - cos phi_i,k)  (paper eq. theta*,
    generalised from d_s = lambda/2); makes every cascaded term real positive.
    """
    _, psi = _progression(bs, ris, ac_k, params)
    return _optimal(psi, params.n_columns)


def _optimal(psi: np.ndarray, n_columns: int) -> np.ndarray:
    """theta*_u = -psi u (mod 2 pi), the continuous optimum for phase step ``psi``."""
    return np.mod(-psi[..., None] * np.arange(n_columns), _TWO_PI)


def _n_levels(resolution_rad: float) -> int:
    r = float(resolution_rad)
    if not (np.isfinite(r) and r > 0):
        raise ValueError(
            f"phase resolution must be a positive finite number of radians, got {resolution_rad!r}"
        )
    q = _TWO_PI / r
    m = round(q)
    return int(m) if abs(q - m) < 1e-9 * max(1.0, q) else math.ceil(q)


def phase_levels(resolution_rad: float) -> np.ndarray:
    """Discrete level set m * Delta, m = 0..ceil(2 pi / Delta) - 1 [rad]."""
    return np.arange(_n_levels(resolution_rad)) * float(resolution_rad)


def quantize_phases(theta, resolution_rad: float) -> np.ndarray:
    """Nearest-point (circular) rounding of ``theta`` [rad] onto :func:`phase_levels`.

    Returns values in [0, 2 pi). Ties go to the lower level.
    """
    delta = float(resolution_rad)
    m_levels = _n_levels(delta)
    x = np.mod(np.asarray(theta, dtype=float), _TWO_PI)
    lo = np.minimum(np.floor(x / delta), m_levels - 1)
    d_lo = x - lo * delta
    hi_is_wrap = lo + 1 >= m_levels
    hi_val = np.where(hi_is_wrap, 0.0, (lo + 1) * delta)
    d_hi = np.where(hi_is_wrap, _TWO_PI, (lo + 1) * delta) - x
    out = np.where(d_hi < d_lo, hi_val, lo * delta)
    return np.mod(out, _TWO_PI)


# ---------------------------------------------------------------------------------
# the rounded scheme without [..., sqrt(L)] complex temporaries (the simulator's hot path)
# ---------------------------------------------------------------------------------
_CHUNK_ELEMENTS = 16_384  # columns per block: the block's arrays stay in the L2 cache


def _rounding_eps(flat: np.ndarray, n_columns: int, delta: float, m_levels: int) -> float | None:
    """Half-width (in units of Delta) of the band around the quantiser's ties in which
    :func:`_rounded_blocks` defers to the quantiser; None: levels not uniform enough.

    It bounds the difference between ``t_u = -psi u / Delta`` and the quantiser's
    ``mod(-psi u, 2 pi) / Delta`` plus a whole number of turns (round-off, ~|t| 1e-16,
    and ``2 pi / Delta - M`` per turn), with a margin of 10^3.
    """
    turns = float(np.max(np.abs(flat), initial=0.0)) * max(n_columns - 1, 0) / _TWO_PI + 1.0
    eps = 1e3 * turns * (m_levels * 4.5e-16 + abs(_TWO_PI / delta - m_levels))
    return eps if eps < 1e-3 else None


@functools.lru_cache(maxsize=8)
def _half_fractions(n_columns: int) -> tuple[np.ndarray, np.ndarray]:
    """The distinct points ``(k + 1/2) / u`` in (0, 1) for the columns u = 1..n-1, sorted,
    each with its smallest u: where ``y u`` is a half-integer (read-only, cached)."""
    u = np.repeat(np.arange(1, max(n_columns, 1), dtype=float), np.arange(1, max(n_columns, 1)))
    k = np.arange(u.size) - np.repeat(np.cumsum(np.arange(max(n_columns - 1, 0))),
                                      np.arange(1, max(n_columns, 1)))
    f = (k + 0.5) / u
    order = np.lexsort((u, f))
    f, u = f[order], u[order]
    first = np.ones(f.size, dtype=bool)
    first[1:] = f[1:] != f[:-1]
    f, u = f[first], u[first]
    f.flags.writeable = u.flags.writeable = False
    return f, u


def _near_ties(y: np.ndarray, n_columns: int, tol: float) -> np.ndarray:
    """Rows whose ``y u`` (u = 1..n-1) comes within ``tol`` of a half-integer.

    With ``z = y - floor(y)`` that is ``|z - (k + 1/2)/u| <= tol / u`` for a point of
    :func:`_half_fractions`; the points are at least 1/(2 n)^2 apart, so only the two
    around ``z`` can be that close. O(rows log n) instead of a pass over the columns.
    """
    f, u = _half_fractions(n_columns)
    if f.size == 0:
        return np.zeros(y.size, dtype=bool)
    z = y - np.floor(y)
    j = np.searchsorted(f, z)
    near = np.zeros(y.size, dtype=bool)
    for jj in (np.maximum(j - 1, 0), np.minimum(j, f.size - 1)):
        near |= np.abs(z - f[jj]) * u[jj] <= tol + 1e-15 * u[jj]
    return near


def _rounded_blocks(flat: np.ndarray, n_columns: int, resolution_rad: float, off: int):
    """Yield ``(rows, r)`` over blocks of ``flat`` (phase steps psi, 1-D): ``r`` [rows, n]
    integers, ``r - off`` congruent mod M to the index of the level that
    ``quantize_phases(theta*(psi))`` gives every column, bit for bit (``off``: a
    multiple of M above ``max |psi| (n - 1) / Delta + 1``, so that ``r >= 0``).

    Why not the quantiser: it works on ``mod(-psi u, 2 pi)`` with five float passes and a
    float ``mod`` per column (60 ms for 5000 pairs at L = 4096). With uniform levels
    (``2 pi / Delta`` an integer, the paper's resolutions) the nearest level of
    ``theta*_u`` is ``round(t_u) mod M`` with ``t_u = -psi u / Delta``, here
    ``int(t_u + off + 1/2)`` (two passes and a conversion), except within
    :func:`_rounding_eps` of a half-integer (a tie or near-tie of the quantiser, where
    its round-off decides): rows with such a column (:func:`_near_ties`), and every row
    when the levels are not uniform, get the quantiser's own levels.
    """
    delta = float(resolution_rad)
    m_levels = _n_levels(delta)
    eps = _rounding_eps(flat, n_columns, delta, m_levels)
    y = flat * (-1.0 / delta)
    if eps is None:
        redo_all = np.ones(flat.size, dtype=bool)
    else:
        # plus the fast path's own round-off: t + off + 1/2 is rounded once more
        t_max = float(np.max(np.abs(y), initial=0.0)) * max(n_columns - 1, 0)
        redo_all = _near_ties(y, n_columns, eps + 1e-15 * (off + t_max + 1.0))
    u = np.arange(n_columns, dtype=float)
    shift = off + 0.5
    step = max(1, _CHUNK_ELEMENTS // max(n_columns, 1))
    buf = np.empty((min(step, flat.size), n_columns))  # one block's t, reused
    # 32-bit integers convert 3x faster than 64-bit ones where they hold every t + off
    t_top = off + float(np.max(np.abs(y), initial=0.0)) * max(n_columns - 1, 0) + 2.0
    idx_type = np.int32 if t_top < 2.0**31 - 1 else np.intp
    for s in range(0, flat.size, step):
        rows = slice(s, min(s + step, flat.size))
        t = np.multiply(y[rows][:, None], u, out=buf[: rows.stop - rows.start])
        t += shift
        r = t.astype(idx_type)  # = floor(t_u + 1/2) + off: t + off + 1/2 > 0
        redo = np.flatnonzero(redo_all[rows])
        if redo.size:
            th = quantize_phases(_optimal(flat[rows][redo], n_columns), delta)
            r[redo] = np.rint(th / delta).astype(np.intp) % m_levels + off
        yield rows, r


def _level_offset(flat: np.ndarray, n_columns: int, resolution_rad: float) -> int:
    """A turn count above ``max |psi| (n - 1) / Delta + 1``, rounded up to a power of two
    (so that :func:`_phasor_table` is mostly found in its cache)."""
    turns = int(float(np.max(np.abs(flat), initial=0.0)) * max(n_columns - 1, 0)
                / float(resolution_rad)) + 2
    return 1 << turns.bit_length()


def _rounded_phases(psi, n_columns: int, resolution_rad: float) -> np.ndarray:
    """``quantize_phases(theta*(psi), Delta)`` [..., n], bit for bit, by
    :func:`_rounded_blocks`."""
    psi = np.asarray(psi, dtype=float)
    flat = psi.reshape(-1)
    levels = phase_levels(resolution_rad)
    m_levels = levels.size
    off = -(-_level_offset(flat, n_columns, resolution_rad) // m_levels) * m_levels
    out = np.empty((flat.size, n_columns))
    for rows, r in _rounded_blocks(flat, n_columns, resolution_rad, off):
        out[rows] = levels[(r - off) % m_levels]
    return out.reshape(psi.shape + (n_columns,))


def _rounded_progression_sum(psi, n_columns: int, resolution_rad: float) -> np.ndarray:
    """``sum_u exp(j psi u) exp(j q_u)`` [batch], ``q`` the rounded theta* (the RIS sum
    of the ``discrete`` scheme per unit cascaded magnitude and column multiplicity).

    ``exp(j psi u)`` is not evaluated per column: with ``u = b a + c`` (``b`` about
    ``sqrt(n)``) it is ``exp(j b psi)^a exp(j psi)^c``, powers by running products of one
    ``exp`` each, so the sum is one batched ``[a, b] @ [b]`` product of the level
    phasors. Round-off: about ``2 b`` ulp per term against 0.5 ulp for one ``exp`` per
    column, i.e. below 1e-14 relative at n = 64 (checked against the column sum in the
    tests).
    """
    psi = np.asarray(psi, dtype=float)
    flat = psi.reshape(-1)
    n = n_columns
    nb = math.isqrt(max(n - 1, 0)) + 1
    na = -(-n // nb)
    _n_levels(float(resolution_rad))  # validates the resolution
    # the integers r of _rounded_blocks index a periodic copy of the level phasors
    table, off = _phasor_table(float(resolution_rad), _level_offset(flat, n, resolution_rad))
    pad = na * nb - n
    out = np.empty(flat.size, dtype=complex)
    for rows, r in _rounded_blocks(flat, n, resolution_rad, off):
        if pad:
            r = np.concatenate([r, np.full((r.shape[0], pad), table.size - 1)], axis=1)
        e = np.take(table, r).reshape(-1, na, nb)
        z = flat[rows]  # the powers block by block too: everything stays in cache
        fine = _powers(_unit(z), nb)[:, :, None]
        out[rows] = np.einsum("pa,pa->p", (e @ fine)[:, :, 0], _powers(_unit(nb * z), na))
    return out.reshape(psi.shape)


@functools.lru_cache(maxsize=64)
def _phasor_table(resolution_rad: float, turns: int) -> tuple[np.ndarray, int]:
    """``exp(j m Delta)`` for ``m = -off .. off + M - 1`` (periodic in M), a trailing 0
    (the padding column), and ``off``, a multiple of M above ``turns`` (read-only, cached:
    the table depends on the resolution and the batch's largest phase step only)."""
    m_levels = _n_levels(resolution_rad)
    reps = -(-turns // m_levels) + 1
    table = np.append(np.tile(np.exp(1j * phase_levels(resolution_rad)), 2 * reps + 1), 0.0)
    table.flags.writeable = False
    return table, reps * m_levels


def _unit(x: np.ndarray) -> np.ndarray:
    """``exp(j x)`` for real ``x`` from cos and sin (a quarter of complex ``exp``'s time)."""
    out = np.empty(x.shape, dtype=complex)
    out.real = np.cos(x)
    out.imag = np.sin(x)
    return out


def _powers(z: np.ndarray, k: int) -> np.ndarray:
    """``[1, z, z^2, ..., z^(k-1)]`` [P, k] by doubling (log2 k products of blocks, each
    on whole contiguous rows of the transposed layout)."""
    out = np.empty((k, z.size), dtype=complex)
    out[0] = 1.0
    zp, have = z, 1  # zp = z^have
    while have < k:
        m = min(have, k - have)
        np.multiply(out[:m], zp, out=out[have:have + m])
        have += m
        if have < k:
            zp = zp * zp if m == have // 2 else out[have - 1] * z
    return out.T

# ---------------------------------------------------------------------------------
# the rounded scheme's progression sum by a series (the simulator's per-step rates)
# ---------------------------------------------------------------------------------
#: Taylor terms and interval half-width (``rho``, the largest ``Delta |f - f_c| (n - 1)``)
#: of :func:`_rounded_sum_series`: the rest is below ``n rho^K / K!`` = 2.6e-16 n, under
#: the round-off of the column sum itself.
_SERIES_TERMS = 10
_SERIES_RHO = 0.125


@functools.lru_cache(maxsize=16)
def _rounded_sum_table(n_columns: int, resolution_rad: float, terms: int, rho_max: float):
    r"""Taylor coefficients of ``S(f) = sum_u exp(j Delta (round(f u) - f u))`` on the
    intervals of ``f`` in ``[0, 1/2]`` between its break points (where some ``f u`` is a
    half-integer, :func:`_half_fractions`), cut so that ``Delta |f - f_c| (n - 1) <=
    rho_max`` around each centre ``f_c``: there the rounded integers ``m_u`` are fixed and
    ``S(f) = sum_k C_k (j x)^k`` with ``x = -Delta (f - f_c)`` and
    ``C_k = sum_u u^k exp(j Delta (m_u - f_c u)) / k!`` (``|C_k (j x)^k| <= n rho^k / k!``).
    Returns (edges [I + 1], centres [I], Re C and Im C [K, I] for ``K = terms``, a lookup
    grid: the interval of each of G equal cells of ``[0, 1/2]`` at its left end, with G
    so fine that a cell holds at most one edge)."""
    n, delta = int(n_columns), float(resolution_rad)
    u = np.arange(n, dtype=float)
    half, _ = _half_fractions(n)
    edges = np.concatenate([[0.0], half[half < 0.5], [0.5]])
    h_max = float(rho_max) / (delta * max(n - 1, 1))
    w = np.diff(edges)
    pieces = np.maximum(1, np.ceil(w / (2.0 * h_max))).astype(np.int64)
    step = np.arange(pieces.sum()) - np.repeat(np.cumsum(pieces) - pieces, pieces)
    edges = np.append(np.repeat(edges[:-1], pieces) + np.repeat(w / pieces, pieces) * step, 0.5)
    centres = 0.5 * (edges[:-1] + edges[1:])
    base = np.exp(1j * delta * (np.rint(centres[:, None] * u) - centres[:, None] * u))
    k_max = int(terms)
    re = np.empty((k_max, centres.size))
    im = np.empty((k_max, centres.size))
    for k in range(k_max):
        c = (base * u ** k).sum(axis=1) / math.factorial(k)
        re[k], im[k] = c.real, c.imag
    cells = int(2.0 / float(np.min(np.diff(edges)))) + 1
    grid = np.searchsorted(edges, np.arange(cells) * (0.5 / cells), side="right") - 1
    for arr in (edges, centres, re, im, grid):
        arr.flags.writeable = False
    return edges, centres, re, im, grid


def _table_series(psi, n_columns: int, resolution_rad: float, terms: int, rho_max: float):
    """``(S, ok)``: the series of :func:`_rounded_sum_table` (``terms`` terms,
    intervals of half-width ``rho_max``) evaluated per row of ``psi`` (flattened), and
    ``ok`` (rows further than 1e-9 from an edge of the table, and finite). None when the
    levels are not uniform."""
    flat = np.asarray(psi, dtype=float).reshape(-1)
    n, delta = int(n_columns), float(resolution_rad)
    if _rounding_eps(flat, n, delta, _n_levels(delta)) is None:
        return None
    y = flat * (-1.0 / delta)
    f = y - np.rint(y)
    a = np.abs(f)
    edges, centres, c_re, c_im, grid = _rounded_sum_table(n, delta, terms, rho_max)
    # clip, not minimum: a non-finite row (not ok) must still index the grid
    cell = np.clip((a * (2.0 * grid.size)).astype(np.intp), 0, grid.size - 1)
    j = grid[cell]
    j += a >= edges[j + 1]  # the one edge a cell may hold
    j = np.minimum(j, centres.size - 1)
    ok = (np.minimum(a - edges[j], edges[j + 1] - a) > 1e-9) & np.isfinite(flat)
    # x = Delta* (f_c - |f*|) with f* = y* - p, y* = -psi / Delta* and Delta* = 2 pi / M
    # the real level step: psi + p Delta* in three parts (Cody-Waite), the first
    # product exact and the first sum exact (Sterbenz), so the reduced step is good
    # to an ulp; Delta f_c from the table is rounded once
    d_a, d_b, d_c = _level_step_parts(_n_levels(delta))
    p = np.rint(y)
    g = flat + p * d_a
    g += p * d_b
    g += p * d_c
    x = np.abs(g)
    np.subtract(delta * centres[j], x, out=x)
    re, im = c_re[-1][j], c_im[-1][j]
    for k in range(c_re.shape[0] - 2, -1, -1):  # Horner in j x (tables small: in cache)
        re, im = c_re[k][j] - x * im, c_im[k][j] + x * re
    im = np.where(f < 0.0, -im, im)
    return re + 1j * im, ok


@functools.lru_cache(maxsize=16)
def _level_step_parts(m_levels: int) -> tuple[float, float, float]:
    """``2 pi / M`` as ``d_a + d_b + d_c``: ``d_a`` with 40 significant bits (its product
    with a whole number of levels below 2^13 is exact), the rest of the double nearest
    and what is left, from 2 pi to about 1e-48 (exact rational arithmetic)."""
    two_pi = (Fraction(6.283185307179586) + Fraction(2.4492935982947064e-16)
              + Fraction(-5.989539619436679e-33))
    step = two_pi / int(m_levels)
    top = float(step)
    mant, ex = math.frexp(top)
    d_a = math.ldexp(round(math.ldexp(mant, 40)), ex - 40)
    d_b = float(Fraction(top) - Fraction(d_a))
    d_c = float(step - Fraction(d_a) - Fraction(d_b))
    return d_a, d_b, d_c


def _rounded_sum_series(psi, n_columns: int, resolution_rad: float) -> np.ndarray:
    """:func:`_rounded_progression_sum` by the series of :func:`_rounded_sum_table`
    (:data:`_SERIES_TERMS` terms on intervals of half-width :data:`_SERIES_RHO`): the
    same sum within about 1e-14 n (the truncation is below 3e-16 n; the rest is the
    round-off of either evaluation), about ten times faster at n = 64 (a table lookup and
    ten complex multiply-adds per row instead of n columns). Rows within 1e-9 of an edge
    of the table (every quantiser tie is one: there the quantiser's round-off decides
    the levels), and every row when the levels are not uniform, are the column sum's
    own values. Each row's value depends on that row alone (a subset gives the same
    values)."""
    psi = np.asarray(psi, dtype=float)
    got = _table_series(psi, n_columns, resolution_rad, _SERIES_TERMS, _SERIES_RHO)
    if got is None:
        return _rounded_progression_sum(psi, n_columns, resolution_rad)
    s, ok = got
    redo = np.flatnonzero(~ok)
    if redo.size:
        s[redo] = _rounded_progression_sum(psi.reshape(-1)[redo], n_columns, resolution_rad)
    return s.reshape(psi.shape)


def fixed_phases(shape_or_terms, params: ChannelParams) -> np.ndarray:
    """Theta = 0 in column form: zeros of shape batch + (sqrt(L),).

    ``shape_or_terms`` is a batch shape tuple or an array whose shape is the batch shape.
    """
    shape = (
        tuple(shape_or_terms)
        if isinstance(shape_or_terms, (tuple, list))
        else np.shape(shape_or_terms)
    )
    return np.zeros(tuple(shape) + (params.n_columns,))


def max_abs_discrete_sum(
    c, a, levels, weights=1.0, chunk_elements: int = 4_000_000
) -> tuple[np.ndarray, np.ndarray]:
    r"""Exact max over theta_l in ``levels`` of ``|c + sum_l w_l a_l exp(j theta_l)|``.

    Method: angular sweep of the common phase (the "divide-and-sort" idea of
    Ren, Shen, Zhang, Li, Chen, Luo, "Configuring Intelligent Reflecting Surface With
    Performance Guarantees: Optimal Beamforming", IEEE JSTSP 2022; see also Sanchez
    et al., "Optimal Low-Complexity Discrete Beamforming" for RIS). For a fixed direction
    mu, max_theta Re(e^{-j mu} S(theta)) decouples: each element takes the level nearest
    (circularly) to mu - arg a_l. Since ``|S| = max_mu Re(e^{-j mu} S)``, the optimum is one
    of the configurations met while mu sweeps [0, 2 pi). Element l switches level only at
    the n*K breakpoints mu = arg a_l + (midpoint between consecutive levels), so we sort
    them and update S incrementally (one cumulative sum): O(nK log(nK)) per geometry.
    The direct term ``c`` is a fixed-phase element (no breakpoints). Every evaluated
    state is a feasible configuration, so ties between breakpoints are harmless.
    The configuration returned is re-derived from mu* = arg S_best (each element nearest
    to mu* - arg a_l), which attains ``|S_best|`` exactly.

    Args:
        c: fixed complex term, batch shape (broadcast with a[..., 0]).
        a: complex element terms [..., n].
        levels: sorted 1-D array of allowed phases in [0, 2 pi) [rad].
        weights: non-negative real multiplicities, scalar or [..., n] (sqrt(L) in column form).
        chunk_elements: the sweep is done in batch blocks of about this many events to
            bound memory (a loop over blocks of geometries, not over samples).

    Returns:
        (theta [..., n] in ``levels``, value ``|S|`` [...]).
    """
    lv = np.asarray(levels, dtype=float)
    if lv.ndim != 1 or lv.size < 1 or np.any(np.diff(lv) <= 0) or lv[0] < 0 or lv[-1] >= _TWO_PI:
        raise ValueError("levels must be a strictly increasing 1-D array in [0, 2 pi)")
    a = np.asarray(a, dtype=complex)
    w = np.asarray(weights, dtype=float)
    if np.any(w < 0):
        raise ValueError("weights must be non-negative")
    aw = a * w
    c = np.asarray(c, dtype=complex)
    batch = np.broadcast_shapes(aw.shape[:-1], c.shape)
    n = aw.shape[-1]
    aw = np.broadcast_to(aw, batch + (n,)).reshape(-1, n)
    cf = np.broadcast_to(c, batch).reshape(-1)
    K = lv.size
    phasors = np.exp(1j * lv)
    theta_out = np.empty(aw.shape, dtype=float)
    val_out = np.empty(aw.shape[0], dtype=float)
    if K == 1:
        theta_out[:] = lv[0]
        val_out[:] = np.abs(cf + phasors[0] * aw.sum(axis=-1))
        return theta_out.reshape(batch + (n,)), val_out.reshape(batch)
    # circular midpoints: mid[m] between lv[m] and lv[m+1] (last one wraps to lv[0]+2pi)
    nxt = np.append(lv[1:], lv[0] + _TWO_PI)
    mid = 0.5 * (lv + nxt)  # element goes m -> m+1 when mu - arg a crosses mid[m]
    dphas = np.roll(phasors, -1) - phasors  # phasor change for transition m -> m+1
    phi = np.angle(aw)
    block = max(1, int(chunk_elements) // max(1, n * K))
    for s in range(0, aw.shape[0], block):
        sl = slice(s, s + block)
        ph = phi[sl]  # [b, n]
        ev = np.mod(ph[..., None] + mid, _TWO_PI)  # [b, n, K] breakpoint angles
        # level just below mu = 0 (= at 2 pi^-): entered by the last breakpoint in [0, 2 pi)
        m0 = (np.argmax(ev, axis=-1) + 1) % K  # [b, n]
        s0 = cf[sl] + np.sum(aw[sl] * phasors[m0], axis=-1)  # [b]
        delta = (aw[sl][..., None] * dphas).reshape(ev.shape[0], -1)  # [b, nK]
        order = np.argsort(ev.reshape(ev.shape[0], -1), axis=-1, kind="stable")
        states = s0[:, None] + np.cumsum(np.take_along_axis(delta, order, axis=-1), axis=-1)
        states = np.concatenate([s0[:, None], states], axis=-1)
        best = states[np.arange(states.shape[0]), np.argmax(np.abs(states), axis=-1)]
        # re-derive a configuration attaining |best|: nearest level to arg(best) - arg a_l
        mu = np.angle(best)
        th = _nearest_level(mu[:, None] - ph, lv)
        theta_out[sl] = th
        val_out[sl] = np.abs(cf[sl] + np.sum(aw[sl] * np.exp(1j * th), axis=-1))
    return theta_out.reshape(batch + (n,)), val_out.reshape(batch)


def _nearest_level(x, levels: np.ndarray) -> np.ndarray:
    """Circularly nearest element of sorted ``levels`` to angles ``x`` (vectorised)."""
    x = np.mod(x, _TWO_PI)
    ext = np.append(levels, levels[0] + _TWO_PI)
    idx = np.clip(np.searchsorted(ext, x), 1, ext.size - 1)
    lo, hi = ext[idx - 1], ext[idx]
    return np.mod(np.where(hi - x < x - lo, hi, lo), _TWO_PI)


def optimal_discrete_phases(
    bs, ris, ac_k, params: ChannelParams, resolution_rad: float
) -> np.ndarray:
    """Exactly optimal discrete column phases [..., sqrt(L)] (direct term included).

    Columns are swept with multiplicity sqrt(L): elements sharing a channel term get the
    same level at the optimum (they face the same nearest-level choice for every mu).
    """
    return _scheme_phases(
        _Geometry.of(bs, ris, ac_k, params), params, "optimal-discrete", resolution_rad
    )


def scheme_phases(
    bs, ris, ac_k, params: ChannelParams, scheme: str, resolution_rad: float | None = None
) -> np.ndarray:
    """Column phases [..., sqrt(L)] for a named scheme (see :data:`SCHEMES`)."""
    return _scheme_phases(_Geometry.of(bs, ris, ac_k, params), params, scheme, resolution_rad)


@dataclass(frozen=True)
class _Geometry:
    """What every scheme and the link budget need of one batch of geometries, computed once."""

    mag: np.ndarray  # per-element cascaded magnitude, batch shape
    psi: np.ndarray  # per-column phase step of the cascaded terms [rad], batch shape
    c: np.ndarray  # direct amplitude h_BS,k, batch shape
    n_columns: int

    @classmethod
    def of(cls, bs, ris, ac_k, params: ChannelParams) -> _Geometry:
        mag, psi = _progression(bs, ris, ac_k, params)
        return cls(mag, psi, direct_channel(bs, ac_k, params), params.n_columns)

    @functools.cached_property
    def a(self) -> np.ndarray:
        """Cascaded terms, column form [..., sqrt(L)]: only the schemes that need the
        columns (``fixed``, ``optimal-discrete``, phases given) build them."""
        return _cascaded(self.mag, self.psi, self.n_columns)


def _scheme_phases(
    g: _Geometry, params: ChannelParams, scheme: str, resolution_rad: float | None
) -> np.ndarray:
    if scheme == "continuous":
        return _optimal(g.psi, params.n_columns)
    if scheme == "fixed":
        return fixed_phases(np.broadcast_shapes(np.shape(g.mag), np.shape(g.c)), params)
    if scheme in ("discrete", "optimal-discrete"):
        if resolution_rad is None:
            raise ValueError(f"scheme {scheme!r} needs resolution_rad")
        if scheme == "discrete":
            return _rounded_phases(g.psi, params.n_columns, resolution_rad)
        theta, _ = max_abs_discrete_sum(
            g.c, g.a, phase_levels(resolution_rad), weights=params.n_columns
        )
        return theta
    raise ValueError(f"unknown scheme {scheme!r}; expected one of {SCHEMES}")


# ---------------------------------------------------------------------------------
# link budget
# ---------------------------------------------------------------------------------
def interference_power(
    ris, ac_k, params: ChannelParams, interferer: Interferer | None
) -> np.ndarray:
    """Interference power at k [W]: direct (beta/d_I,k^a) + non-coherent RIS (L beta^2/(d_I,i^a d_i,k^a))."""
    if interferer is None:
        return np.zeros(np.broadcast_shapes(np.shape(ris)[:-1], np.shape(ac_k)[:-1]))
    p_i = _pos(interferer.position, "interferer.position")
    a = params.alpha_ris_ac
    dmin = params.min_distance_m
    g_dir = params.beta / distance(p_i, ac_k, dmin) ** a
    g_ris = (
        params.n_elements
        * params.beta
        / distance(p_i, ris, dmin) ** a
        * params.beta
        / distance(ris, ac_k, dmin) ** a
    )
    return interferer.power_w * (g_dir + g_ris)


def evaluate_link(
    bs,
    ris,
    ac_k,
    params: ChannelParams,
    scheme: str = "continuous",
    resolution_rad: float | None = None,
    interference: Interferer | None = None,
    *,
    series_sum: bool = False,
) -> LinkBudget:
    """Full link budget for one phase scheme, broadcast over the batch.

    ``series_sum``: the ``discrete`` scheme's RIS sum by its series
    (:func:`_rounded_sum_series`, about ten times faster than the column sum, the same
    value within about 1e-14 relative; docs/channel.md); the simulator's per-step rates
    use it. Other schemes ignore it."""
    return _link_budget(
        _Geometry.of(bs, ris, ac_k, params),
        interference_power(ris, ac_k, params, interference),
        params,
        scheme,
        resolution_rad,
        series_sum,
    )


def _ris_amplitude(
    g: _Geometry, params: ChannelParams, scheme: str, resolution_rad: float | None,
    series_sum: bool = False,
) -> np.ndarray:
    """RIS contribution ``h_BS,i^H Theta h_i,k`` [batch] with the scheme's phases.

    ``continuous``: theta* makes every cascaded term real positive, so the sum is
    ``L |a|`` (no columns). ``discrete``: the rounded levels and the progression sum of
    :func:`_rounded_progression_sum` (no ``[..., sqrt(L)]`` phases), or its series
    (``series_sum``, :func:`_rounded_sum_series`). Others: :func:`ris_sum`.
    """
    n = params.n_columns
    if scheme == "continuous":
        return (params.n_elements * g.mag).astype(complex)
    if scheme == "discrete" and resolution_rad is not None:
        rounded_sum = _rounded_sum_series if series_sum else _rounded_progression_sum
        return (n * g.mag) * rounded_sum(g.psi, n, resolution_rad)
    return ris_sum(g.a, _scheme_phases(g, params, scheme, resolution_rad), params.n_elements)


def _link_budget(
    g: _Geometry,
    interf: np.ndarray,
    params: ChannelParams,
    scheme: str,
    resolution_rad: float | None,
    series_sum: bool = False,
) -> LinkBudget:
    h = g.c + _ris_amplitude(g, params, scheme, resolution_rad, series_sum)
    sig = np.abs(h) ** 2 * params.tx_power_w
    sig, interf = np.broadcast_arrays(sig, interf)
    sinr = sig / (params.noise_power_w + interf)
    rate = params.bandwidth_hz * np.log1p(sinr) / np.log(2.0)
    return LinkBudget(h, sig, interf, params.noise_power_w, sinr, rate)


def data_rate(bs, ris, ac_k, params: ChannelParams, scheme: str = "continuous",
              resolution_rad: float | None = None,
              interference: Interferer | None = None, *,
              series_sum: bool = False) -> np.ndarray:
    """Capacity B log2(1 + SINR) [bit/s] for arrays of positions ([..., 2]; bs may be None).
    ``series_sum``: as in :func:`evaluate_link`."""
    return evaluate_link(bs, ris, ac_k, params, scheme, resolution_rad, interference,
                         series_sum=series_sum).rate_bps


def rate_timeseries(
    ris_xy,
    ac_xy,
    params: ChannelParams,
    schemes: Mapping[str, tuple[str, float | None]],
    interference: Interferer | None = None,
    bs=None,
) -> dict[str, np.ndarray]:
    """Rates [bit/s] per named scheme for trajectories ris_xy [T, 2] (or a fixed [2]) and ac_xy [T, 2].

    ``schemes`` maps a label to ``(scheme, resolution_rad)``, e.g.
    ``{"pi/4": ("discrete", np.pi / 4), "continuous": ("continuous", None)}``.
    """
    g = _Geometry.of(bs, ris_xy, ac_xy, params)  # shared by every scheme
    interf = interference_power(ris_xy, ac_xy, params, interference)
    return {
        name: _link_budget(g, interf, params, sch, res).rate_bps
        for name, (sch, res) in schemes.items()
    }
