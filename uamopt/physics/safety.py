"""Safety separations and same-layer adjacency (paper Sec. IV-B).

All functions are pure numpy and vectorised over aircraft (structure of arrays):
positions are ``[N, 2]`` arrays of ``(x_m, h_m)`` and velocities ``[N, 2]`` arrays of
``(vx, vy)`` in m/s.  Nothing here loops over aircraft in Python.

Horizontal separation (car-following derivation, paper eq. for ``d^H_safe``)::

    d_safe(v) = (B - b) / (2 B b) * v**2 + v * (t1 + t2)

``B`` [m/s^2] is the braking deceleration of the *preceding* aircraft, ``b`` [m/s^2] that
of the *follower*, ``t1`` [s] the perception delay and ``t2`` [s] the processing /
reaction delay; ``v`` [m/s] is the follower's speed.  The quadratic term is the
difference of stopping distances ``v^2/(2b) - v^2/(2B)``.  It is only a valid
no-collision criterion when ``B >= b``: then the leader is never faster than the
follower during the manoeuvre, the gap decreases monotonically and its minimum is at
the follower's stop.  For ``B < b`` the quadratic term is negative, the minimum gap
occurs mid-manoeuvre and the formula is not a safe separation, so it is rejected.

Vertical separation (paper eq. for ``d^V_safe``)::

    d_V = c_vert * ||v_i|| * cos(gamma_ij),
    cos(gamma_ij) = -(s_ij . v_ij) / (||s_ij|| ||v_ij||),  s_ij = s_i - s_j, v_ij = v_i - v_j

``cos(gamma) > 0`` means closing, ``< 0`` opening (the value is kept signed).

Defaults (docs/assumptions.md A15: the paper gives no values) are in :data:`DEFAULT_SAFETY`; see
``docs/safety-kinematics.md`` for the reasons.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = [
    "DEFAULT_SAFETY",
    "DEFAULT_HORIZONTAL",
    "horizontal_safe_distance",
    "safe_distance_coefficients",
    "safe_distance_at",
    "vertical_safe_distance",
    "closure_cosine",
    "layer_neighbours",
    "gaps",
    "conflicts",
    "layer_of_height",
    "effective_layers",
    "separation_requirements",
    "conflict_pairs",
    "pair_flags",
    "pair_codes",
]

#: Default separation parameters (docs/assumptions.md A15).  ``B``, ``b`` in m/s^2, ``t1``, ``t2`` in s,
#: ``c_vert`` in s.  Give d_safe = 40.1 / 72.2 / 112.3 m at 30 / 45 / 60 m/s.
DEFAULT_SAFETY: dict[str, float] = dict(
    B=4.0,  # leader emergency deceleration, ~0.41 g
    b=3.5,  # follower guaranteed deceleration, ~0.36 g
    t1=0.3,  # perception delay: detection of the leader's braking via the control plane
    t2=0.5,  # on-board processing + actuation delay
    c_vert=1.0,  # vertical look-ahead [s]: d_V = 1 s of the aircraft's own speed at head-on closure
)

#: The subset of :data:`DEFAULT_SAFETY` accepted by :func:`horizontal_safe_distance`.
DEFAULT_HORIZONTAL: dict[str, float] = {k: DEFAULT_SAFETY[k] for k in ("B", "b", "t1", "t2")}


def _finite_scalar(name: str, value: float) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name} must be a real number, got {value!r}") from exc
    if not np.isfinite(v):
        raise ValueError(f"{name} must be finite, got {v}")
    return v


def horizontal_safe_distance(
    speed_mps: ArrayLike, B: float, b: float, t1: float, t2: float
) -> NDArray[np.float64]:
    """Horizontal safe separation ``d^H_safe`` [m] for a follower at ``speed_mps``.

    Parameters
    ----------
    speed_mps : array_like
        Follower speed(s) [m/s], any shape, must be finite and ``>= 0``.
    B : float
        Braking deceleration of the preceding aircraft [m/s^2].
    b : float
        Braking deceleration of the follower [m/s^2]; requires ``B >= b > 0``.
    t1, t2 : float
        Perception delay and processing/reaction delay [s], both ``>= 0``.

    Returns
    -------
    ndarray
        ``(B-b)/(2Bb) v^2 + v (t1+t2)`` [m], same shape as ``speed_mps``; monotone
        non-decreasing in ``v``.

    Raises
    ------
    ValueError
        If ``b <= 0``, ``B < b`` (formula not a valid safe separation, see module doc),
        ``t1 < 0``, ``t2 < 0`` or a speed is negative / non-finite.
    """
    return safe_distance_at(speed_mps, *safe_distance_coefficients(B, b, t1, t2))


def safe_distance_coefficients(B: float, b: float, t1: float, t2: float) -> tuple[float, float]:
    """The coefficients ``((B - b) / (2 B b), t1 + t2)`` [s^2/m, s] of ``d^H_safe``, checked
    as :func:`horizontal_safe_distance` checks them (``ValueError`` the same)."""
    B = _finite_scalar("B", B)
    b = _finite_scalar("b", b)
    t1 = _finite_scalar("t1", t1)
    t2 = _finite_scalar("t2", t2)
    if b <= 0.0:
        raise ValueError(f"follower deceleration b must be > 0 m/s^2, got {b}")
    if B < b:
        raise ValueError(
            f"leader deceleration B={B} must be >= follower deceleration b={b}: "
            "for B < b the stopping-distance difference is negative and is not a safe separation"
        )
    if t1 < 0.0 or t2 < 0.0:
        raise ValueError(f"delays must be >= 0 s, got t1={t1}, t2={t2}")
    return (B - b) / (2.0 * B * b), t1 + t2


def safe_distance_at(speed_mps: ArrayLike, quad: float, lin: float) -> NDArray[np.float64]:
    """``d^H_safe = quad v^2 + lin v`` [m] with the coefficients of
    :func:`safe_distance_coefficients` (a caller holding them checked skips that check);
    the speeds must be finite and ``>= 0`` (``ValueError`` otherwise)."""
    v = np.asarray(speed_mps, dtype=float)
    if not np.isfinite(v).all():
        raise ValueError("speed_mps must be finite")
    if (v < 0.0).any():
        raise ValueError("speed_mps must be >= 0 (pass the speed, not a signed velocity)")
    return quad * v * v + v * lin


def closure_cosine(
    s_i: ArrayLike, v_i: ArrayLike, s_j: ArrayLike, v_j: ArrayLike
) -> NDArray[np.float64]:
    """``cos(gamma_ij) = -(s_ij . v_ij) / (||s_ij|| ||v_ij||)`` over the last axis.

    Inputs broadcast against each other, last axis of length 2 (positions [m],
    velocities [m/s]).  Conventions for the undefined cases:

    * ``v_ij == 0`` (no relative motion, no closure): ``cos(gamma) := 0``;
    * ``s_ij == 0`` with ``v_ij != 0`` (co-located): ``cos(gamma) := 1`` (worst case).

    Returns values in ``[-1, 1]``: ``1`` head-on closure, ``0`` no closure (parallel /
    perpendicular), negative when opening.
    """
    s_ij = np.asarray(s_i, dtype=float) - np.asarray(s_j, dtype=float)
    v_ij = np.asarray(v_i, dtype=float) - np.asarray(v_j, dtype=float)
    s_ij, v_ij = np.broadcast_arrays(s_ij, v_ij)
    if s_ij.shape[-1:] != (2,):
        raise ValueError(f"positions/velocities must have a last axis of length 2, got {s_ij.shape}")
    ns = np.linalg.norm(s_ij, axis=-1)
    nv = np.linalg.norm(v_ij, axis=-1)
    dot = np.einsum("...k,...k->...", s_ij, v_ij)
    denom = ns * nv
    with np.errstate(invalid="ignore", divide="ignore"):
        cos = np.where(denom > 0.0, -dot / np.where(denom > 0.0, denom, 1.0), 0.0)
    cos = np.where((ns == 0.0) & (nv > 0.0), 1.0, cos)
    return np.clip(cos, -1.0, 1.0)


def vertical_safe_distance(
    v_i: ArrayLike, s_i: ArrayLike, s_j: ArrayLike, v_j: ArrayLike, c_vert: float
) -> NDArray[np.float64]:
    """Vertical safe separation ``d^V_safe = c_vert ||v_i|| cos(gamma_ij)`` [m].

    Parameters
    ----------
    v_i, s_i : array_like, ``[..., 2]``
        Velocity [m/s] and position ``(x, h)`` [m] of aircraft ``i`` (the one whose
        separation is evaluated; its own speed scales the result).
    s_j, v_j : array_like, ``[..., 2]``
        Position [m] and velocity [m/s] of the other aircraft ``j``.  All four broadcast.
    c_vert : float
        Coefficient ``c^vert_safe`` [s], ``>= 0``.

    Returns
    -------
    ndarray, ``[...]``
        Signed separation [m]: positive when closing, ``0`` with no relative motion
        (``v_ij = 0``, convention ``cos(gamma) := 0``), negative when opening (callers
        wanting a distance requirement should use ``np.maximum(d, 0)``).  See
        :func:`closure_cosine` for the co-located case.
    """
    c_vert = _finite_scalar("c_vert", c_vert)
    if c_vert < 0.0:
        raise ValueError(f"c_vert must be >= 0 s, got {c_vert}")
    v_i_arr = np.asarray(v_i, dtype=float)
    cos = closure_cosine(s_i, v_i_arr, s_j, v_j)
    return c_vert * np.linalg.norm(v_i_arr, axis=-1) * cos


def _check_x_layer(x: ArrayLike, layer: ArrayLike) -> tuple[NDArray[np.float64], NDArray[np.int64]]:
    xa = np.asarray(x, dtype=float)
    la = np.asarray(layer)
    if xa.ndim != 1:
        raise ValueError(f"x must be 1-D [N], got shape {xa.shape}")
    if la.shape != xa.shape:
        raise ValueError(f"layer must have the same shape as x, got {la.shape} vs {xa.shape}")
    if not np.all(np.isfinite(xa)):
        raise ValueError("x must be finite")
    if la.size and not np.issubdtype(la.dtype, np.integer):
        if not np.all(np.equal(np.mod(la, 1), 0)):
            raise ValueError("layer must hold integer layer indices")
    return xa, la.astype(np.int64)


def layer_neighbours(
    x: ArrayLike, layer: ArrayLike
) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
    """Preceding (ahead) and following (behind) aircraft in the same layer.

    One stable ``lexsort`` on ``(layer, x, index)``: O(N log N), no all-pairs.

    Ordering within a layer is lexicographic in ``(x, index)``: aircraft ``j`` is ahead
    of ``i`` iff ``x_j > x_i`` or (``x_j == x_i`` and ``j > i``).  So among tied ``x`` the
    higher index counts as ahead (gap 0 between them).

    Parameters
    ----------
    x : array_like, ``[N]``
        Along-track positions [m] (flight direction is +x).
    layer : array_like of int, ``[N]``
        Layer index of each aircraft.

    Returns
    -------
    front, rear : ndarray of int, ``[N]``
        ``front[i]``: index of the nearest aircraft ahead in the same layer (``-1`` if
        none); ``rear[i]``: nearest behind (``-1`` if none).
    """
    return _neighbours(*_check_x_layer(x, layer))


def _neighbours(
    xa: NDArray[np.float64], la: NDArray[np.int64]
) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
    n = xa.size
    front = np.full(n, -1, dtype=np.int64)
    rear = np.full(n, -1, dtype=np.int64)
    if n < 2:
        return front, rear
    order = np.lexsort((xa, la))  # primary layer, then x; stable -> index breaks ties
    same = la[order[1:]] == la[order[:-1]]
    lo, hi = order[:-1][same], order[1:][same]
    front[lo] = hi
    rear[hi] = lo
    return front, rear


def gaps(x: ArrayLike, layer: ArrayLike) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Distances [m] to the preceding and following aircraft in the same layer.

    Returns ``(d_front, d_rear)``, each ``[N]``, ``inf`` where there is no such aircraft.
    Neighbours as in :func:`layer_neighbours` (ties give a gap of 0).
    """
    _, _, d_front, d_rear = _neighbours_and_gaps(*_check_x_layer(x, layer))
    return d_front, d_rear


def _neighbours_and_gaps(
    xa: NDArray[np.float64], la: NDArray[np.int64]
) -> tuple[NDArray[np.int64], NDArray[np.int64], NDArray[np.float64], NDArray[np.float64]]:
    """(front, rear, d_front, d_rear) of already validated ``x``, ``layer``."""
    front, rear = _neighbours(xa, la)
    d_front = np.where(front >= 0, xa[front] - xa, np.inf)
    d_rear = np.where(rear >= 0, xa - xa[rear], np.inf)
    return front, rear, d_front, d_rear


def conflicts(
    x: ArrayLike, layer: ArrayLike, d_safe: ArrayLike, inclusive: bool = False
) -> tuple[NDArray[np.bool_], NDArray[np.bool_]]:
    """Front / rear horizontal conflicts: adjacent same-layer distance below ``d_safe``.

    Parameters
    ----------
    x, layer : see :func:`layer_neighbours`.
    d_safe : float or array_like ``[N]``
        Required separation [m].  If per-aircraft, ``d_safe[k]`` is the requirement of
        aircraft ``k`` *as a follower* (computed from its own speed, as in the
        car-following derivation).  So the pair (follower ``f``, leader ``l``) is judged
        against ``d_safe[f]``, and ``front_conflict[f] == rear_conflict[l]``.
    inclusive : bool
        ``False`` (default, paper text "less than"): conflict iff ``gap < d_safe``.
        ``True`` (Alg. 3 writes ``<=``): conflict iff ``gap <= d_safe``.

    Returns
    -------
    front_conflict, rear_conflict : ndarray of bool, ``[N]``
        ``front_conflict[i]``: gap to the aircraft ahead violates ``d_safe[i]``;
        ``rear_conflict[i]``: gap to the aircraft behind (``j``) violates ``d_safe[j]``.
    """
    xa, la = _check_x_layer(x, layer)
    ds = np.broadcast_to(np.asarray(d_safe, dtype=float), xa.shape)
    if np.any(np.isnan(ds)):
        raise ValueError("d_safe must not be NaN")
    front, rear, d_front, d_rear = _neighbours_and_gaps(xa, la)
    ds_rear = np.where(rear >= 0, ds[rear], -np.inf)
    cmp = np.less_equal if inclusive else np.less
    return cmp(d_front, ds) & (front >= 0), cmp(d_rear, ds_rear) & (rear >= 0)


def layer_of_height(h: ArrayLike, layer_heights: ArrayLike) -> NDArray[np.int64]:
    """Index of the nearest layer for each height.

    Parameters
    ----------
    h : array_like
        Heights [m], any shape, finite.
    layer_heights : array_like, ``[L]``
        Layer altitudes [m], strictly increasing, ``L >= 1``.

    Returns
    -------
    ndarray of int, same shape as ``h``
        Index into ``layer_heights``.  A height exactly at the midpoint between two
        layers goes to the upper one (consistent with the paper's switch rule, which
        starts decelerating at ``h >= 3/2 H``, i.e. treats the midpoint as "arrived in the
        upper half").
    """
    hl = np.asarray(layer_heights, dtype=float)
    if hl.ndim != 1 or hl.size == 0:
        raise ValueError("layer_heights must be a non-empty 1-D array")
    if not np.all(np.isfinite(hl)) or np.any(np.diff(hl) <= 0.0):
        raise ValueError("layer_heights must be finite and strictly increasing")
    ha = np.asarray(h, dtype=float)
    if not np.all(np.isfinite(ha)):
        raise ValueError("h must be finite")
    mids = 0.5 * (hl[1:] + hl[:-1])
    return np.searchsorted(mids, ha, side="right").astype(np.int64)


def effective_layers(layer: NDArray[np.int64], in_layer: NDArray[np.bool_]) -> NDArray[np.int64]:
    """Layer key for adjacency: aircraft not flying in a layer get a unique negative key,
    so they have no same-layer neighbours (and nobody has them as neighbour)."""
    n = layer.size
    return np.where(in_layer, layer, -1 - np.arange(n, dtype=np.int64))


# --------------------------------------------------------------------- 3-D detector
def separation_requirements(
    pos_f: ArrayLike, vel_f: ArrayLike, pos_l: ArrayLike, vel_l: ArrayLike,
    d_h_f: ArrayLike, c_vert: float, vertical_min_m: float,
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Horizontal and vertical requirement [m] of the pairs (follower ``f``, leader ``l``).

    * horizontal: ``d_h_f`` (the follower's car-following ``d^H_safe``, given);
    * vertical: ``max(vertical_min_m, d^V_safe)`` with ``d^V_safe = c_vert ||v_f|| cos
      gamma_fl`` (:func:`vertical_safe_distance`, the follower's speed, signed by closure).
      The floor keeps two aircraft at one height in conflict when they are opening
      (``cos gamma <= 0`` would make ``d^V_safe <= 0``) and is the vertical half-height of
      the protection zone when nothing closes (docs/assumptions.md, "3-D separation").
    """
    dv = vertical_safe_distance(vel_f, pos_f, pos_l, vel_l, c_vert)
    return np.asarray(d_h_f, dtype=float), np.maximum(float(vertical_min_m), dv)


def conflict_pairs(
    pos: ArrayLike, vel: ArrayLike, d_h: ArrayLike, *, c_vert: float, vertical_min_m: float,
    active: ArrayLike | None = None,
) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
    """Every pair of aircraft in 3-D loss of separation: ``(followers, leaders)``.

    A pair (follower ``f``, leader ``l``; ``l`` ahead: ``x_l > x_f``, or ``x_l == x_f``
    and ``l > f``) is in conflict iff

        ``x_l - x_f < d_h[f]``  and  ``|h_l - h_f| < max(vertical_min_m, c_vert ||v_f|| cos gamma_fl)``

    whatever their layers or switching states: an aircraft on a layer-switch manoeuvre is
    judged against the traffic of both layers (and everyone else) throughout. Not only
    adjacent aircraft: every pair inside the follower's protection zone counts.

    Neighbour search without all-pairs: heights are cut into bands as tall as the largest
    possible vertical requirement ``W``, so a conflicting pair lies in the same or an
    adjacent band; one sort on ``(band, x)`` and ``searchsorted`` windows
    ``[x_f, x_f + d_h[f])`` in the three bands give the candidates (a band that holds
    nobody is not searched; a window in the follower's own band that holds only itself
    yields nothing). Cost ``O(N log N + candidates)``.

    Parameters
    ----------
    pos, vel : ``[N, 2]`` positions ``(x, h)`` [m] and velocities [m/s].
    d_h : ``[N]`` horizontal requirement of each aircraft as a follower [m].
    c_vert : ``c^vert_safe`` [s]; vertical_min_m : floor of the vertical requirement [m] (> 0).
    active : ``[N]`` bool; inactive aircraft take no part (default: all active).

    Returns
    -------
    f, l : int arrays ``[P]``, sorted by ``(f, l)``.
    """
    p = np.asarray(pos, dtype=float)
    v = np.asarray(vel, dtype=float)
    n = p.shape[0]
    dh = np.broadcast_to(np.asarray(d_h, dtype=float), (n,))
    act = np.ones(n, bool) if active is None else np.asarray(active, dtype=bool)
    c_vert = _finite_scalar("c_vert", c_vert)
    vmin = _finite_scalar("vertical_min_m", vertical_min_m)
    if vmin <= 0.0:
        raise ValueError(f"vertical_min_m must be > 0 m, got {vmin}")
    empty = np.zeros(0, dtype=np.int64)
    idx = np.flatnonzero(act & (dh > 0.0))
    cand_all = np.flatnonzero(act)
    if idx.size == 0 or cand_all.size < 2:
        return empty, empty.copy()
    va = v if cand_all.size == n else v[cand_all]
    speed_max = float(np.sqrt(np.max(va[:, 0] * va[:, 0] + va[:, 1] * va[:, 1])))
    W = max(vmin, c_vert * speed_max) * (1.0 + 1e-9) + 1e-9  # band height >= any d_V
    x, h = p[:, 0], p[:, 1]
    band = np.floor(h / W).astype(np.int64)
    xa = x if cand_all.size == n else x[cand_all]
    ba = band if cand_all.size == n else band[cand_all]
    x0 = float(xa.min())
    span = float(xa.max()) - x0
    off = span + 2.0 * float(dh[idx].max()) + 1.0  # composite key: band * off + (x - x0)
    b0 = int(ba.min()) - 2
    bk = ba - b0
    key = bk * off + (xa - x0)
    order = np.argsort(key, kind="stable")
    ks, js, bk = key[order], cand_all[order], bk[order]
    tol = 1e-9 * (off * (int(bk[-1]) + 2))  # composite round-off (bk[-1]: the top band)
    # The followers' queries in the sorted order: each band's are non-decreasing, which
    # searchsorted walks with its previous answer as the lower bound. A query into an
    # empty band (level flight leaves the bands between the layers empty) is not made;
    # the query of the follower's own band is its key (the window starts at itself),
    # those of the bands below and above are shifted by one band (the tolerance covers
    # the round-off of the shift).
    fol = np.flatnonzero(dh[js] > 0.0)
    occupied = np.bincount(bk, minlength=int(bk[-1]) + 2) > 0
    who, qs = [fol], [ks[fol]]
    for o in (-1, 1):
        use = fol[occupied[bk[fol] + o]]
        who.append(use)
        qs.append(ks[use] + o * off)
    fq = js[np.concatenate(who)]
    q = np.concatenate(qs)
    lo = np.searchsorted(ks, q - tol, side="left")
    hi = np.searchsorted(ks, q + dh[fq] + tol, side="right")
    cnt = hi - lo
    cnt[:fol.size] -= 1  # the own band's window holds the follower itself: drop windows
    some = np.flatnonzero(cnt > 0)  # with nobody else (their lo..hi still hold it)
    if some.size == 0:
        return empty, empty.copy()
    fq, lo, cnt = fq[some], lo[some], hi[some] - lo[some]
    tot = int(cnt.sum())
    start = np.cumsum(cnt) - cnt  # the window of query r fills [start_r, start_r + cnt_r)
    fi = np.repeat(fq, cnt)
    lj = js[np.arange(tot) + np.repeat(lo - start, cnt)]
    dx = x[lj] - x[fi]
    ahead = (dx > 0.0) | ((dx == 0.0) & (lj > fi))
    keep = ahead & (dx < dh[fi])
    f, lead = fi[keep], lj[keep]
    _, dv = separation_requirements(p[f], v[f], p[lead], v[lead], dh[f], c_vert, vmin)
    keep = np.abs(h[lead] - h[f]) < dv
    f, lead = f[keep], lead[keep]
    order = np.lexsort((lead, f))
    return f[order].astype(np.int64), lead[order].astype(np.int64)


def pair_flags(n: int, f: ArrayLike, lead: ArrayLike) -> tuple[NDArray[np.bool_], NDArray[np.bool_]]:
    """Per-aircraft ``(front, rear)`` flags of conflict pairs: ``front[i]``: ``i`` is the
    follower of some conflicting pair (a conflict ahead), ``rear[i]``: the leader of one."""
    front = np.zeros(n, dtype=bool)
    rear = np.zeros(n, dtype=bool)
    front[np.asarray(f, dtype=np.int64)] = True
    rear[np.asarray(lead, dtype=np.int64)] = True
    return front, rear


def pair_codes(f, lead, n: int) -> NDArray[np.int64]:
    """Unordered pair codes ``min(f, l) * N + max(f, l)``, sorted and unique: a pair keeps
    its code (and its episode) when one aircraft overtakes the other."""
    f = np.asarray(f, dtype=np.int64)
    lead = np.asarray(lead, dtype=np.int64)
    return np.unique(np.minimum(f, lead) * n + np.maximum(f, lead))
