r"""P4: communication-oriented positions of a (RIS carrier, high-layer aircraft) pair.

Size: over 500 lines on purpose: the model, its batched hot path (every backend's
evaluations) and its feasible box (reach, separation cut) are one P4 that the backends
read together; split, the box and the objective's float twins would drift.

The paper's large-time-scale problem (Sec. IV-B 1a) for one slot of length
``horizon_s = q dt`` (q = chi):

.. math::

    \min_{x_r, x_a}\ \frac1L \sum_{l=1}^{L} (n_l \xi - U_l J)^2,\qquad
    J = \cos\varphi_{BS,i} - \cos\varphi_{i,k}
      = \frac{x_r - x_{BS}}{\|s_r - s_{BS}\|} - \frac{x_a - x_r}{\|s_r - s_a\|}

with ``U_l = (l-1) mod sqrt(L)`` and, for every element, ``n_l`` the free integer
nearest to ``U_l J / xi``: the objective is the mean squared distance of ``U_l J`` to
the lattice ``xi Z``. Because the rows of the panel repeat (docs/assumptions.md A5) the sum is
computed over the ``n = sqrt(L)`` columns: ``(1/n) sum_u dist(u J, xi Z)^2``. It is 0
exactly when ``J`` lies in ``xi Z`` (the ``u = 1`` term already forces that, and then
every ``u J`` is on the lattice): docs/assumptions.md A17, "sequence discrete spots". When the element
spacing is not lambda/2, ``J`` is scaled by ``kappa/pi = 2 d_s / lambda`` so that
``pi J`` stays the per-column phase step of the channel module (factor 1 by default).

Decision ``x = (x_r_next, x_a_next)`` [m], horizontal coordinates at ``t + horizon_s``;
heights are fixed at the layers (C2). With a stationary RIS only the aircraft moves:
``x_r`` is kept in the vector but fixed by its bounds (``lower[0] == upper[0]``).

Constraints (the feasible set is a box in ``(x_r, x_a)``):

* reach, ``planning.reach = "dynamics"`` (default): the horizontal positions the
  simulator's double integrator reaches at ``t + horizon_s`` from the *current*
  velocity (:func:`uamopt.physics.kinematics.reachable_interval`: ZOH steps of
  ``dt_s``, ``0 <= v_x <= v_max`` after every step, ``|a_x|`` within the CPF QP's
  acceleration set after the vertical acceleration that brings the aircraft onto its
  layer height by the due time, capped by the planning budget ``planning.accel_mps2``).
  Over 0.5 s at 5 m/s^2 that is +- 0.6 m around the coasting point: the paper's 35 m
  box is mostly unreachable.
* reach, ``planning.reach = "paper"``: C1 ``||s_next - s_now|| <= v_max horizon_s``:
  with the height fixed at the layer this is ``|dx| <= sqrt(R^2 - dh^2)`` (``dh`` =
  current height offset from the layer, 0 in level flight), forward of ``x_now``.
* ``full_lower`` / ``full_upper`` (either reach) keep the dynamics' reachable set of the
  whole acceleration set: what "every goal is reachable" is checked against.
* separation (``separation``, from the planner: docs/planning.md, "Goals respect
  separation"): the goal must keep each aircraft out of its same-layer neighbours'
  d_safe, an interval ``[lo, hi]`` per coordinate (or several in order of preference:
  each coordinate takes the first that meets the whole set's reach, and keeps it as
  ``separation``). The box is cut to it (:func:`separated_box`), so P4 stays a box
  problem that every backend solves; ``reach_lower`` / ``reach_upper`` keep the box
  before the cut.
* C3 (forward flight) ``x_next > x_now``: written ``x_next >= x_now + min_advance_m``
  (default 1 mm) so that the feasible set is closed and a solver can attain it. The box
  starts at ``x_now``, so the thin band ``[x_now, x_now + eps)`` is infeasible: this is
  an inequality constraint (``g``), judged by the model's own ``evaluate``.
* optional airspace end ``x_next <= x_max_m`` (problem key ``x_max_m``), an inequality;
  with ``x_max_m < x_now + eps`` forward flight is impossible and P4 is infeasible.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from uamopt.errors import InputError
from uamopt.formulations.problem import problem_table
from uamopt.io import mbps
from uamopt.libm import scalar_hypot
from uamopt.params import channel_params_from, interferer_from
from uamopt.physics import channel as ch
from uamopt.physics.kinematics import horizontal_accel_bound, reachable_interval

FAMILY = "p4"

DEFAULT_BACKEND = "lattice"  # what `uamopt solve` uses without --solver

#: problem-table keys of a p4 instance file: (kind, default)
PROBLEM_KEYS: dict[str, tuple[str, Any]] = {
    "ris_x_m": ("float", 400.0),  # RIS carrier now (airborne only)
    "ac_x_m": ("float", 400.0),  # high-layer aircraft now
    "horizon_s": ("float", None),  # None: planning.horizon_s (or chi * dt_s)
    "ris_vx_mps": ("float", None),  # current speeds; None: the layer speeds
    "ac_vx_mps": ("float", None),
    "ris_goal_x_m": ("float", None),  # continuity tie-break point; None: layer speed
    "ac_goal_x_m": ("float", None),
    "min_advance_m": ("float", 1e-3),  # eps of C3
    "x_max_m": ("float", None),  # None: no airspace end
    # the separation-admissible interval of each goal [m] (None: unbounded on that side)
    "ris_sep_min_x_m": ("float", None),
    "ris_sep_max_x_m": ("float", None),
    "ac_sep_min_x_m": ("float", None),
    "ac_sep_max_x_m": ("float", None),
    "ris_layer": ("int", 1),
    "ac_layer": ("int", 2),
}


class P4Model:
    """One P4 slot. Build with :meth:`from_positions` (simulator) or :func:`build` (file).

    Attributes: ``x0`` nominal start (each aircraft at its layer speed), ``lower`` /
    ``upper`` box bounds [m], ``x_now`` current horizontal positions [m], ``heights_m``
    (h_r, h_a) at the layers, ``moving`` which coordinates are decisions,
    ``xi`` resolution in units of pi, ``n_columns`` sqrt(L).
    """

    family = FAMILY

    def __init__(
        self,
        scenario: Any,
        ris_xy: Any,
        ac_xy: Any,
        horizon_s: float | None = None,
        *,
        min_advance_m: float = 1e-3,
        x_max_m: float | None = None,
        ris_layer: int = 1,
        ac_layer: int = 2,
        nominal_speeds_mps: tuple[float, float] | None = None,
        ris_vel: Any = None,
        ac_vel: Any = None,
        continuation: Any = None,
        separation: Any = None,
        name: str = "p4",
    ) -> None:
        self.name = name
        self.scenario = scenario
        heights = scenario.layers.heights_m
        speeds = scenario.layers.speeds_mps
        for key, n in (("ris_layer", ris_layer), ("ac_layer", ac_layer)):
            if not 0 < n < len(heights):
                raise InputError(f"no airborne layer {n} (layers 1..{len(heights) - 1})",
                                 field=f"problem.{key}")
        plan = scenario.planning
        slot = scenario.time.chi * scenario.time.dt_s
        if horizon_s is None:
            horizon_s = slot if plan.horizon_s is None else plan.horizon_s
        self.horizon_s = float(horizon_s)
        if not self.horizon_s > 0:
            raise InputError(f"must be positive, got {self.horizon_s}", field="problem.horizon_s")
        if not min_advance_m >= 0:
            raise InputError(f"must be >= 0, got {min_advance_m}", field="problem.min_advance_m")
        self.reach = plan.reach
        self.stationary = scenario.ris.mounting == "stationary"
        ac_now = np.asarray(ac_xy, dtype=float).reshape(2)
        if self.stationary:
            # The panel is on a building: its position is the scenario's, not a decision.
            ris_now = np.asarray(scenario.ris.stationary_position_m, dtype=float)
            h_r = float(ris_now[1])
        else:
            ris_now = np.asarray(ris_xy, dtype=float).reshape(2)
            h_r = float(heights[ris_layer])
        h_a = float(heights[ac_layer])
        if abs(h_a - h_r) < 1e-9:
            raise InputError("the RIS and the aircraft are at the same height; J is degenerate",
                             field="problem.ac_layer")
        self.heights_m = np.array([h_r, h_a])
        self.x_now = np.array([ris_now[0], ac_now[0]])
        self.moving = np.array([not self.stationary, True])
        self.min_advance_m = float(min_advance_m)
        self.x_max_m = None if x_max_m is None else float(x_max_m)
        v_nom = (np.array([speeds[ris_layer], speeds[ac_layer]], dtype=float)
                 if nominal_speeds_mps is None else np.asarray(nominal_speeds_mps, float))
        vel = np.array([[v_nom[0], 0.0], [v_nom[1], 0.0]])
        for i, given in enumerate((ris_vel, ac_vel)):  # vx, or (vx, vy) [m/s]
            if given is not None:
                g = np.asarray(given, dtype=float).ravel()
                vel[i] = (g[0], g[1] if g.size > 1 else 0.0)
        if self.stationary:
            vel[0] = 0.0
        self.velocity_mps = vel
        dh = np.array([h_r - ris_now[1], h_a - ac_now[1]])  # height offsets from the layers
        T, dyn = self.horizon_s, scenario.dynamics
        # the reachable set of the whole acceleration set: the vertical acceleration
        # that puts the aircraft on its layer at the due time (constant, from its
        # vertical speed) is spent first, the rest of the QP's set is horizontal (an
        # inner bound of the reachable set)
        a_v = 2.0 * (dh - vel[:, 1] * T) / (T * T)
        a_full = horizontal_accel_bound(dyn.a_max_mps2, scenario.cpf.qp_accel_set, a_v)
        dt = scenario.time.dt_s
        fixed = ~self.moving
        a_plan = a_full if plan.accel_mps2 is None else np.minimum(a_full, plan.accel_mps2)
        # the whole set's and the planning budget's reachable sets in one evaluation
        lo4, hi4 = reachable_interval(np.tile(self.x_now, 2), np.tile(vel[:, 0], 2), T, dt,
                                      np.concatenate([a_full, a_plan]), dyn.v_max_mps)
        flo, fhi = lo4[:2], hi4[:2]
        self.full_lower = np.where(fixed, self.x_now, flo)
        self.full_upper = np.where(fixed, self.x_now, fhi)
        if self.reach == "paper":
            # C1 with the height fixed at the layer: horizontal reach sqrt(R^2 - dh^2).
            reach = dyn.v_max_mps * T
            reach_x = np.sqrt(np.maximum(reach**2 - dh**2, 0.0))
            self.lower = self.x_now.copy()
            self.upper = np.where(self.moving, self.x_now + reach_x, self.x_now)
        else:
            lo, hi = lo4[2:], hi4[2:]
            self.lower, self.upper = np.where(fixed, self.x_now, lo), np.where(fixed, self.x_now, hi)
        self.reach_lower, self.reach_upper = self.lower.copy(), self.upper.copy()
        # [[lo_r, lo_a], [hi_r, hi_a]]: the separation-admissible goals (+-inf: unbounded);
        # given several, in order of preference, each coordinate takes the first that
        # meets the whole set's reach (else the last)
        self.separation = np.array([[-np.inf] * 2, [np.inf] * 2])
        if separation is not None:
            cand = np.asarray(separation, dtype=float).reshape(-1, 2, 2)
            meets = (np.maximum(self.full_lower, cand[:, 0])
                     <= np.minimum(self.full_upper, cand[:, 1]))
            pick = np.where(meets.any(axis=0), np.argmax(meets, axis=0), len(cand) - 1)
            chosen = cand[pick, :, np.arange(2)].T
            self.separation = np.where(self.moving, chosen, self.separation)
            self.lower, self.upper = separated_box(self.lower, self.upper, self.full_lower,
                                                   self.full_upper, *self.separation)
        # without a previous goal the tie-break point flies at the layer speed (clipped
        # into the box by x0 below)
        self.nominal = np.where(self.moving, self.x_now + v_nom * T, self.x_now)
        self.continuation = np.full(2, np.nan)
        if continuation is not None:
            self.continuation = np.asarray(continuation, dtype=float).reshape(2).copy()
            # the tie-break's point: where the previous goals' references put the pair
            c = np.asarray(continuation, dtype=float).reshape(2)
            self.nominal = np.where(self.moving & np.isfinite(c), c, self.nominal)
        self.x0 = np.clip(self.nominal, np.minimum(self.lower + self.moving * min_advance_m,
                                                   self.upper), self.upper)

        self.params = channel_params_from(scenario)
        self.interferer = interferer_from(scenario)
        self.bs = np.asarray(scenario.base_station.position_m, dtype=float)
        self.xi = float(scenario.ris.resolution_xi)
        self.resolution_rad = float(scenario.ris.resolution_rad)
        self.n_columns = self.params.n_columns
        self.j_scale = self.params.kappa / math.pi  # 1 for d_s = lambda/2
        self._u = np.arange(self.n_columns, dtype=float)
        # Constants of the hot path (objective_batch / evaluate_batch), once per model:
        # the column weights u / xi for u = 1..n-1 as a column (the u = 0 column adds an
        # exact 0), xi^2 / n, and the fixed height offsets of the two cosines.
        self._w_col = np.ascontiguousarray((self._u / self.xi)[1:, None])
        self._w2 = float(np.sum(self._w_col ** 2))  # sum_u (u/xi)^2 (lattice's piece minimiser)
        # c when the weights are exactly c u for an integer c (xi = 1/c, every resolution
        # pi / k): the lattice backend's sums over them are then exact integers
        step = float(self._w_col[0, 0]) if self.n_columns > 1 else math.nan
        self._w_step = (step if step == round(step)
                        and np.array_equal(self._w_col[:, 0], step * self._u[1:]) else None)
        self._f_scale = self.xi * self.xi / self.n_columns
        self._f_weights = np.full(self.n_columns - 1, self._f_scale)  # sum as one matvec
        self._xb, self._dh_bs = float(self.bs[0]), float(h_r - self.bs[1])
        self._dh_ra = float(h_a - h_r)
        self._link: tuple[Any, ...] | None = None  # see link_constants
        self._rows_cache: dict[int, tuple[Any, ...]] = {}  # see _row_constants
        # every constraint is a bound on one coordinate: combined lower / upper limits,
        # i.e. the feasible box (:meth:`feasible_box`)
        self._lo_all = np.maximum(self.lower, np.where(self.moving,
                                                       self.x_now + self.min_advance_m, -np.inf))
        xmax = np.inf if self.x_max_m is None else self.x_max_m
        self._hi_all = np.minimum(self.upper, np.where(self.moving, xmax, np.inf))
        self._box_floats = (*self._lo_all.tolist(), *self._hi_all.tolist())  # (lr, la, hr, ha)
        self._nlp: dict[str, Any] | None = None

    # ------------------------------------------------------------- constructors
    @classmethod
    def from_positions(cls, scenario: Any, ris_xy: Any, ac_xy: Any,
                       horizon_s: float | None = None, **kw: Any) -> P4Model:
        """P4 for a pair now at ``ris_xy`` and ``ac_xy`` ((x_m, h_m) each) over ``horizon_s``
        (default chi * dt_s). Keywords as the constructor."""
        return cls(scenario, ris_xy, ac_xy, horizon_s, **kw)

    # --------------------------------------------------------------- geometry
    def j_of(self, x_r: Any, x_a: Any) -> np.ndarray:
        """J (scaled by kappa/pi) for horizontal positions [m], broadcast."""
        d_bs = np.subtract(x_r, self._xb, dtype=float)
        d_ik = np.subtract(x_a, x_r, dtype=float)
        j = d_bs / np.hypot(d_bs, self._dh_bs)
        j -= d_ik / np.hypot(d_ik, self._dh_ra)
        if self.j_scale != 1.0:  # multiplying by 1 is exact: skip it
            j *= self.j_scale
        return j

    def j_point(self, x_r: float, x_a: float) -> float:
        """:meth:`j_of` of one point in float arithmetic (the same operations, so the
        same value; a NumPy call on one element costs ~50 float operations)."""
        d_bs, d_ik = x_r - self._xb, x_a - x_r
        # np.hypot's values, not math.hypot's: CPython's own hypot can differ from the C
        # library's (which NumPy uses) in the last bit
        j = d_bs / scalar_hypot(d_bs, self._dh_bs) - d_ik / scalar_hypot(d_ik, self._dh_ra)
        return j * self.j_scale if self.j_scale != 1.0 else j

    def xa_on_level(self, x_r: Any, target: float) -> Any:
        """x_a [m] with J(x_r, x_a) = target (closed form; NaN where none exists); a
        float for a float ``x_r`` (float arithmetic, the same operations), else an array.

        J is strictly decreasing in x_a: cos phi_ik = dx / hypot(dx, dh) must equal
        c = cos phi_BS - target / scale, so ``dx = |dh| c / sqrt(1 - c^2)``.
        """
        if isinstance(x_r, float):  # the constants as Python floats: the same values
            d = x_r - self._xb
            c1 = d / scalar_hypot(d, self._dh_bs) - target / self.j_scale
            if not abs(c1) < 1.0:
                return math.nan
            return x_r + abs(self._dh_ra) * c1 / math.sqrt(1.0 - c1 * c1)
        (h_r, h_a), (xb, hb) = self.heights_m, self.bs
        x_r = np.asarray(x_r, dtype=float)
        c = (x_r - xb) / np.hypot(x_r - xb, h_r - hb) - target / self.j_scale
        with np.errstate(invalid="ignore", divide="ignore"):
            dx = abs(h_a - h_r) * c / np.sqrt(1.0 - c * c)
        return np.where(np.abs(c) < 1.0, x_r + dx, np.nan)

    def positions(self, x: Any) -> tuple[np.ndarray, np.ndarray]:
        """Next positions (x_m, h_m) of the RIS and the aircraft for decision x."""
        x = np.asarray(x, dtype=float)
        return (np.array([x[0], self.heights_m[0]]), np.array([x[1], self.heights_m[1]]))

    # -------------------------------------------------------------- objective
    def objective_of_j(self, j: Any) -> np.ndarray:
        """(1/n) sum_u dist(u J, xi Z)^2, vectorised over J (any shape).

        Computed as (xi^2/n) sum_u (t_u - rint(t_u))^2 with t_u = u J / xi: the distance
        to the nearest lattice point (at an exact tie, t_u - k = +-1/2 either way, so the
        value is that of the CasADi expression's floor(. + 0.5)); u = 0 adds 0.
        """
        j = np.asarray(j, dtype=float)
        if j.ndim == 1:  # the hot path: columns first, the sum over u one matvec
            t = self._w_col * j
            t -= np.rint(t)
            return np.dot(self._f_weights, np.square(t, out=t))
        t = np.multiply.outer(self._w_col[:, 0], j)
        t -= np.rint(t)
        return np.einsum("i...,i...->...", t, t) * self._f_scale

    def objective_batch(self, X: Any) -> np.ndarray:
        """P4 objective for rows of X [m, 2] (no constraints)."""
        X = _rows(X)
        return self._objective_rows(X, self._row_constants(len(X)))

    def evaluate_batch(self, X: Any) -> tuple[np.ndarray, np.ndarray]:
        """(objective[m], max violation[m]) for rows of X [m, 2]."""
        X = _rows(X)
        c = self._row_constants(len(X))
        return self._objective_rows(X, c), self._violation_rows(X, c)

    # The batched hot path (a PSO calls it once per iteration on some 30 rows, where a
    # NumPy call costs its overhead and a broadcast several times a same-shape one).
    # The values are those of j_of / objective_of_j: the same operations on the same
    # numbers, only laid out to avoid broadcasting.
    def _row_constants(self, m: int) -> tuple[Any, ...]:
        """(lower, upper, height offsets) repeated to (m, 2), and the column weights
        u / xi repeated to (n - 1, m) (None for a large m); kept for a few sizes."""
        c = self._rows_cache.get(m)
        if c is None:
            def rep(a: Any, shape: tuple[int, int]) -> np.ndarray:
                r = np.ascontiguousarray(np.broadcast_to(a, shape), dtype=float)
                r.flags.writeable = False
                return r
            small = m <= 512  # a grid search's one huge batch is not worth keeping
            c = (rep(self._lo_all, (m, 2)), rep(self._hi_all, (m, 2)),
                 rep([self._dh_bs, self._dh_ra], (m, 2)),
                 rep(self._w_col, (len(self._w_col), m)) if small else None)
            if small:
                if len(self._rows_cache) >= 8:
                    self._rows_cache.clear()
                self._rows_cache[m] = c
        return c

    def _j_rows(self, X: np.ndarray, c: tuple[Any, ...]) -> np.ndarray:
        """:meth:`j_of` for rows of X."""
        D = np.empty_like(X)
        D[:, 0] = self._xb
        D[:, 1] = X[:, 0]
        np.subtract(X, D, out=D)  # (x_r - x_BS, x_a - x_r)
        np.divide(D, np.hypot(D, c[2]), out=D)  # (cos phi_BS, cos phi_ik)
        j = np.subtract(D[:, 0], D[:, 1])
        if self.j_scale != 1.0:
            j *= self.j_scale
        return j

    def _objective_rows(self, X: np.ndarray, c: tuple[Any, ...]) -> np.ndarray:
        """:meth:`objective_of_j` of :meth:`_j_rows` for rows of X."""
        j = self._j_rows(X, c)
        if c[3] is None:
            return self.objective_of_j(j)
        t = np.empty(c[3].shape)
        t[...] = j  # a row-wise copy, then a same-shape product: cheaper than broadcasting
        np.multiply(t, c[3], out=t)
        t -= np.rint(t)
        return np.dot(self._f_weights, np.square(t, out=t))

    @staticmethod
    def _violation_rows(X: np.ndarray, c: tuple[Any, ...]) -> np.ndarray:
        # box, C3 and airspace are all bounds per coordinate: one max over both sides
        v = np.subtract(c[0], X)
        np.maximum(v, np.subtract(X, c[1]), out=v)
        np.maximum(v, 0.0, out=v)
        return np.maximum(v[:, 0], v[:, 1])

    def evaluate(self, x: Any) -> tuple[float, float]:
        """(objective, max violation) at one point: :meth:`evaluate_batch`'s operations
        on one row, with the two coordinates in float arithmetic."""
        x = np.asarray(x, dtype=float).reshape(2)
        r, a = x.tolist()
        if not (math.isfinite(r) and math.isfinite(a)):
            f, v = self.evaluate_batch(x.reshape(1, 2))
            return float(f[0]), float(v[0])
        t = self._w_col * self.j_point(r, a)  # [n - 1, 1], as _objective_rows' one row
        t -= np.rint(t)
        fun = float(np.dot(self._f_weights, np.square(t, out=t))[0])

        def mx(p: float, q: float) -> float:  # np.maximum's choice (ties: the first)
            return p if p >= q else q
        lr, la, hr, ha = self._box_floats
        v0 = mx(mx(lr - r, r - hr), 0.0)
        v1 = mx(mx(la - a, a - ha), 0.0)
        return fun, mx(v0, v1)

    def link_constants(self) -> tuple[Any, ...]:
        """The link budget's scalars as Python floats, once per model (the capacity
        screen of :mod:`uamopt.backends.continuity` runs in float arithmetic):
        ``(h_r, h_a, x_BS, h_BS, beta, d_min, n, alpha_bs_ris, alpha_ris_ac,
        alpha_bs_direct, direct amplitude sqrt(beta) x factor, noise power [W], tx
        power [W], bandwidth / ln 2, interferer)``, the interferer None or ``(x_I,
        h_I, power [W])``."""
        if self._link is None:
            p, inter = self.params, self.interferer
            (h_r, h_a), (xb, hb) = (float(v) for v in self.heights_m), (float(v) for v in self.bs)
            beta = p.beta
            self._link = (h_r, h_a, xb, hb, beta, p.min_distance_m, p.n_columns,
                          p.alpha_bs_ris, p.alpha_ris_ac, p.alpha_bs_direct,
                          math.sqrt(beta) * p.direct_amplitude_factor, p.noise_power_w,
                          p.tx_power_w, p.bandwidth_hz / math.log(2.0),
                          None if inter is None else (*(float(v) for v in inter.position),
                                                      inter.power_w))
        return self._link

    # ---------------------------------------------------------------- capacity
    def capacity_batch(self, X: Any, scheme: str = "discrete") -> np.ndarray:
        """Capacity [bit/s] at the next positions for rows of X [m, 2], with the
        scenario's phase resolution (``discrete``: the paper's nearest rounding)."""
        X = np.asarray(X, dtype=float).reshape(-1, 2)
        ris = np.stack([X[:, 0], np.full(len(X), self.heights_m[0])], axis=-1)
        ac = np.stack([X[:, 1], np.full(len(X), self.heights_m[1])], axis=-1)
        res = self.resolution_rad if scheme in ("discrete", "optimal-discrete") else None
        return ch.data_rate(self.bs, ris, ac, self.params, scheme, res, self.interferer)

    def report(self, x: Any) -> dict[str, float]:
        """Quantities to print beside a solution: J, J/xi, capacities [Mb/s]."""
        x = np.asarray(x, dtype=float).reshape(1, 2)
        j = float(self.j_of(x[0, 0], x[0, 1]))
        return {
            "J": j,
            "J_over_xi": j / self.xi,
            "capacity_mbps": float(mbps(self.capacity_batch(x)[0])),
            "capacity_continuous_mbps": float(mbps(self.capacity_batch(x, "continuous")[0])),
            "deviation_m": float(np.linalg.norm(x[0] - self.nominal)),
        }

    # ------------------------------------------------------------------ NLP
    def casadi_nlp(self) -> dict[str, Any]:
        """The P4 NLP (CasADi SX), built once. The rounding ``floor(.+0.5)`` has zero
        derivative almost everywhere, so a gradient method sees the piecewise quadratic
        of the basin it starts in: IPOPT is a local solver here (lattice is exact)."""
        import casadi as ca  # only the ipopt backend builds the NLP

        if self._nlp is None:
            x = ca.SX.sym("x", 2)
            (h_r, h_a), (xb, hb) = self.heights_m, self.bs
            cos_bs = (x[0] - xb) / ca.sqrt((x[0] - xb) ** 2 + (h_r - hb) ** 2)
            cos_ik = (x[1] - x[0]) / ca.sqrt((x[1] - x[0]) ** 2 + (h_a - h_r) ** 2)
            j = self.j_scale * (cos_bs - cos_ik)
            u = ca.DM(self._u)
            y = u * j
            r = self.xi * ca.floor(y / self.xi + 0.5) - y
            f = ca.sumsqr(r) / self.n_columns
            idx = [i for i in range(2) if self.moving[i]]
            g = ca.vertcat(*[x[i] for i in idx])
            lbg = [self.x_now[i] + self.min_advance_m for i in idx]
            ubg = [np.inf if self.x_max_m is None else self.x_max_m for _ in idx]
            self._nlp = {"x": x, "f": f, "g": g, "lbx": self.lower.copy(),
                         "ubx": self.upper.copy(), "lbg": np.array(lbg), "ubg": np.array(ubg),
                         "x0": self.x0.copy()}
        return self._nlp

    # --------------------------------------------------------- feasible box
    def feasible_box(self) -> tuple[np.ndarray, np.ndarray]:
        """(lo, hi) [m] of the feasible set, which is a box: bounds, C3, airspace.
        Empty when lo > hi in some coordinate (P4 infeasible)."""
        return self._lo_all.copy(), self._hi_all.copy()


def separated_box(lower: Any, upper: Any, full_lower: Any, full_upper: Any, sep_lo: Any,
                  sep_hi: Any) -> tuple[np.ndarray, np.ndarray]:
    """P4's box ``[lower, upper]`` cut to the separation-admissible interval ``[sep_lo,
    sep_hi]`` (per coordinate, docs/planning.md "Goals respect separation").

    Where the interval meets the box: their intersection. Else, where it meets the
    whole acceleration set's reach ``[full_lower, full_upper]``: the interval's point
    nearest the box (the least acceleration beyond the planning budget that keeps
    separation), a box of one point. Else (no reachable goal is admissible): the point of
    the box closest to admissible, minimising the worse violation ``max(x - sep_hi,
    sep_lo - x)``: the midpoint of the two bounds (they cross: both neighbours too close)
    clipped to the box, or the box's end towards the interval. Not the whole set's: when
    nothing reachable restores separation by the due time, a goal at full acceleration
    does not either, and in a packed layer it throws every aircraft about."""
    lower, upper = np.asarray(lower, dtype=float), np.asarray(upper, dtype=float)
    sep_lo, sep_hi = np.asarray(sep_lo, dtype=float), np.asarray(sep_hi, dtype=float)
    lo, hi = np.maximum(lower, sep_lo), np.minimum(upper, sep_hi)
    f_lo, f_hi = np.maximum(full_lower, sep_lo), np.minimum(full_upper, sep_hi)
    nearest = np.where(f_hi < lower, f_hi, f_lo)
    with np.errstate(invalid="ignore"):  # inf - inf: both unbounded, never used
        mid = np.clip(0.5 * (sep_lo + sep_hi), lower, upper)
    point = np.where(f_lo <= f_hi, nearest, mid)
    ok = lo <= hi
    return np.where(ok, lo, point), np.where(ok, hi, point)


def _rows(X: Any) -> np.ndarray:
    """X as a float array of rows (m, 2); no copy when it already is one."""
    if type(X) is np.ndarray and X.ndim == 2 and X.shape[1] == 2 and X.dtype == np.float64:
        return X
    return np.asarray(X, dtype=float).reshape(-1, 2)


def build(scenario: Any) -> P4Model:
    """P4 model of a ``family = "p4"`` instance (``[problem]`` keys: :data:`PROBLEM_KEYS`)."""
    p = problem_table(scenario, PROBLEM_KEYS)
    if scenario.ris.mounting == "stationary" and "ris_x_m" in scenario.problem:
        raise InputError("a stationary RIS sits at ris.stationary_position_m; remove this key",
                         field="problem.ris_x_m")
    heights = scenario.layers.heights_m
    for key in ("ris_layer", "ac_layer"):
        if not 0 < p[key] < len(heights):
            raise InputError(f"no airborne layer {p[key]} (layers 1..{len(heights) - 1})",
                             field=f"problem.{key}")
    ris_xy = (p["ris_x_m"], heights[p["ris_layer"]])
    ac_xy = (p["ac_x_m"], heights[p["ac_layer"]])
    return P4Model(scenario, ris_xy, ac_xy, p["horizon_s"], min_advance_m=p["min_advance_m"],
                   x_max_m=p["x_max_m"], ris_layer=p["ris_layer"], ac_layer=p["ac_layer"],
                   ris_vel=p["ris_vx_mps"], ac_vel=p["ac_vx_mps"],
                   continuation=(np.nan if p["ris_goal_x_m"] is None else p["ris_goal_x_m"],
                                 np.nan if p["ac_goal_x_m"] is None else p["ac_goal_x_m"]),
                   separation=[[-np.inf if p[f"{w}_sep_min_x_m"] is None else p[f"{w}_sep_min_x_m"]
                                for w in ("ris", "ac")],
                               [np.inf if p[f"{w}_sep_max_x_m"] is None else p[f"{w}_sep_max_x_m"]
                                for w in ("ris", "ac")]],
                   name=scenario.name)
