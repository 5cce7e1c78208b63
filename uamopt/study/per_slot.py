r"""Per-slot comparison along one simulation: heuristics against formal solvers.

Size: over 500 lines on purpose: the instances, the recorder that sees the flight and
the summary statistics are one measurement; split, their row formats would drift.

One flight (:class:`uamopt.sim.Simulator`) is flown with a *driver* (small-time-scale
policy ``gradient`` or ``qp``, large-time-scale planner ``pso`` / ``lattice`` / ``ipopt`` /
a profile / ``none``). Only the driver moves the aircraft, so every compared method sees
identical inputs at every slot, whatever it would have done itself.

Large time scale (every ``chi`` steps, kind ``"p4"``)
    After the planner's RIS assignment, every pair ``(carrier i, served k)`` gives one P4
    instance, built exactly as the planner builds it
    (:class:`~uamopt.formulations.p4.P4Model` at the current positions, ``horizon_s =
    chi dt_s``, ``x_max_m`` = airspace end; checked against the model the planner really
    solved). Each listed backend solves a *fresh* model of that instance (no cache
    shared between backends), through the path of ``uamopt solve``:
    ``profiles.resolve`` then :func:`uamopt.backends.solve` (judged at 1e-6).
    Objective and violation are the model's own ``evaluate``; ``capacity_mbps`` is
    ``model.report(x)["capacity_mbps"]`` (phases quantised to the scenario's resolution);
    ``solve_time_s`` is the wall clock of the backend call (for IPOPT it includes
    building the NLP, as in the planner, which builds a new model per slot); deadline
    ``chi dt_s``.

Small time scale (every step, kind ``"cpf"``)
    A :class:`~uamopt.formulations.cpf_qp.CpfQp` is built for the aircraft flying in a
    layer at that step, from the same inputs as the QP policy (neighbours, consensus,
    goals: ``CpfQpPolicy``'s batch, rows of the other aircraft dropped; the QP is
    block-diagonal, so dropping them changes nobody's block).

    * ``qp`` row: the QP solved by ``qp_solver`` (default the ``osqp-high`` profile,
      eps 1e-9 with polishing: a measurement, much tighter than the policy's in-flight
      1e-4, so its time overstates what the policy spends); objective =
      ``CpfQp.evaluate`` of the solution; time = the solve (warm started from the
      previous step, as in the policy).
    * ``gradient`` row: the paper's CPF action ``a_g`` at the same state, limited as the
      simulator applies it (``limit_acceleration``). It is **scored under the QP cost**
      by solving the same QP with the first-step accelerations fixed, ``a_0 = a_g``
      (rows ``aax``/``aay`` of step 0 set to equalities, the step-0 octagon rows
      dropped), the rest of the horizon ``a_1..a_{N-1}`` and all states being the QP's
      optimal continuation under the same dynamics and constraints. Since that is the
      QP restricted to one first move, ``score(a_g) - QP optimum >= 0`` is the price of
      the heuristic's first move. If ``a_g`` lies outside the QP's polyhedral
      acceleration set (box / octagon inside ``||a|| <= a_max``) the fixed point violates
      the QP's constraints by that excess: ``max_violation`` says by how much and the
      status is ``infeasible`` (the cost is then not comparable and the row is left
      out of the gaps). Time = the gradient policy's own computation (fields + action)
      for the fleet, not the scoring solve. Deadline ``dt_s``.

One row per slot and backend (:data:`COLUMNS`); :func:`summarize` and
:func:`performance_profile` turn the rows into the per-backend summary;
:mod:`uamopt.report.per_slot` writes them.
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections import defaultdict
from collections.abc import Callable, Iterable, Sequence
from typing import Any

import numpy as np

from uamopt._toml import dumps
from uamopt.errors import InputError
from uamopt.io import time_stamp
from uamopt.result import Status

__all__ = [
    "COLUMNS",
    "SUMMARY_COLUMNS",
    "SHIFT_FRACTION",
    "P4Instance",
    "accel_set_excess",
    "add_gaps",
    "fix_first_accelerations",
    "p4_instance_toml",
    "performance_profile",
    "resolve_backends",
    "run_per_slot_study",
    "scale_into_accel_set",
    "shifted_geometric_mean",
    "summarize",
]

#: columns of ``slots.csv`` (one row per slot x backend)
COLUMNS: tuple[str, ...] = (
    "kind", "slot", "step", "t_s", "carrier", "aircraft", "backend", "driver", "status",
    "success", "objective", "max_violation", "capacity_mbps", "solve_time_s", "deadline_s",
    "deadline_met", "best_objective", "gap_abs", "gap_rel",
    "ris_x_m", "ris_h_m", "ac_x_m", "ac_h_m", "horizon_s", "x_max_m", "accel_excess_mps2",
    "accel_fix_err_mps2",
)

#: columns of ``summary.csv`` (one row per kind x backend)
SUMMARY_COLUMNS: tuple[str, ...] = (
    "kind", "backend", "n_slots", "n_success", "success_rate", "deadline_s",
    "deadline_rate", "shift_s", "sgm_time_s", "p50_time_s", "p95_time_s", "max_time_s",
    "n_best", "gap_abs_mean", "gap_abs_max", "gap_rel_mean", "gap_rel_max",
    "mean_capacity_mbps",
)

SHIFT_FRACTION = 0.01  # shift of the geometric mean: 1 % of the slot's deadline
BEST_TOL = 1e-9  # |f - f_best| <= BEST_TOL (1 + |f_best|) counts as "at the best"
MATRIX_QP_BACKENDS = ("osqp",)  # backends that read CpfQp.qp() (P, q, A, l, u)


# --------------------------------------------------------------------- instances
@dataclasses.dataclass(frozen=True)
class P4Instance:
    """One P4 instance met along the flight: the exact inputs of the planner's model.

    ``ris_xy`` / ``ac_xy``: (x_m, h_m) now of the carrier and the served aircraft
    (``carrier = -2``: the stationary RIS); ``horizon_s`` [s]; ``x_max_m`` airspace end.
    """

    slot: int
    step: int
    t_s: float
    carrier: int
    served: int
    ris_xy: tuple[float, float]
    ac_xy: tuple[float, float]
    horizon_s: float
    x_max_m: float | None
    ris_layer: int
    ac_layer: int
    min_advance_m: float = 1e-3
    ris_vx_mps: float | None = None  # current speeds (None: the layer speeds)
    ac_vx_mps: float | None = None
    ris_goal_x_m: float | None = None  # the continuity tie-break point (None: none)
    ac_goal_x_m: float | None = None
    # the separation-admissible interval of each goal [m] (None: unbounded on that side)
    ris_sep_min_x_m: float | None = None
    ris_sep_max_x_m: float | None = None
    ac_sep_min_x_m: float | None = None
    ac_sep_max_x_m: float | None = None

    def model(self, scenario: Any) -> Any:
        """A fresh :class:`P4Model` of this instance (the planner's constructor call)."""
        from uamopt.formulations.p4 import P4Model

        cont = None
        if self.ris_goal_x_m is not None or self.ac_goal_x_m is not None:
            cont = tuple(math.nan if v is None else v
                         for v in (self.ris_goal_x_m, self.ac_goal_x_m))
        f, sep = self._sep_fields(), None
        if any(v is not None for v in f):  # [[lo_r, lo_a], [hi_r, hi_a]]
            sep = [[-math.inf if v is None else v for v in f[0::2]],
                   [math.inf if v is None else v for v in f[1::2]]]
        return P4Model(scenario, self.ris_xy, self.ac_xy, self.horizon_s,
                       min_advance_m=self.min_advance_m, x_max_m=self.x_max_m,
                       ris_layer=self.ris_layer, ac_layer=self.ac_layer,
                       ris_vel=self.ris_vx_mps, ac_vel=self.ac_vx_mps, continuation=cont,
                       separation=sep,
                       name=f"slot{self.slot}-pair{self.carrier}-{self.served}")

    def _sep_fields(self) -> tuple[float | None, ...]:
        return (self.ris_sep_min_x_m, self.ris_sep_max_x_m, self.ac_sep_min_x_m,
                self.ac_sep_max_x_m)  # (min, max) of the carrier, then of the aircraft

    def on_layers(self, scenario: Any) -> bool:
        """Heights exactly at the layers: then a problem file (which places both at
        their layer heights) reproduces the instance bit for bit."""
        h = scenario.layers.heights_m
        ris_ok = scenario.ris.mounting == "stationary" or self.ris_xy[1] == h[self.ris_layer]
        return bool(ris_ok and self.ac_xy[1] == h[self.ac_layer])

    def problem_table(self, scenario: Any) -> dict[str, Any]:
        """The ``[problem]`` table of a ``family = "p4"`` file for this instance."""
        p: dict[str, Any] = {"ac_x_m": float(self.ac_xy[0]), "horizon_s": float(self.horizon_s),
                             "min_advance_m": float(self.min_advance_m),
                             "ris_layer": int(self.ris_layer), "ac_layer": int(self.ac_layer)}
        if scenario.ris.mounting != "stationary":
            p["ris_x_m"] = float(self.ris_xy[0])
        if self.x_max_m is not None:
            p["x_max_m"] = float(self.x_max_m)
        for key in ("ris_vx_mps", "ac_vx_mps", "ris_goal_x_m", "ac_goal_x_m", "ris_sep_min_x_m",
                    "ris_sep_max_x_m", "ac_sep_min_x_m", "ac_sep_max_x_m"):
            if getattr(self, key) is not None:
                p[key] = float(getattr(self, key))
        if scenario.ris.mounting == "stationary":
            for key in ("ris_vx_mps", "ris_goal_x_m", "ris_sep_min_x_m", "ris_sep_max_x_m"):
                p.pop(key, None)
        return p


def p4_instance_toml(scenario: Any, inst: P4Instance, name: str | None = None) -> str:
    """A problem file (schema ``uamopt.problem/1``, ``family = "p4"``) of one instance:
    the scenario's non-default sections plus the ``[problem]`` table, so that
    ``uamopt solve FILE`` builds the same model (exactly, when :meth:`P4Instance.on_layers`)."""
    data = scenario.model_dump(by_alias=True, exclude_defaults=True, mode="json")
    for key in ("schema", "name", "family", "description", "problem", "aircraft"):
        data.pop(key, None)  # the aircraft do not enter P4; the header is rewritten
    head = {"schema": "uamopt.problem/1",
            "name": name or f"p4-slot{inst.slot}-pair{inst.carrier}-{inst.served}",
            "family": "p4",
            "description": f"P4 instance of slot {inst.slot} (t = {inst.t_s:g} s), "
                           f"carrier {inst.carrier}, served {inst.served}"}
    body = {**head, **data, "problem": inst.problem_table(scenario)}
    return dumps(body)


# ----------------------------------------------------------------- backends
def resolve_backends(specs: Sequence[str], family: str = "p4") -> list[tuple[str, Any, dict]]:
    """[(label, backend, settings)] for backend names / profile names / profile files;
    any unknown spec is an :class:`InputError` (one line, listing the known ones)."""
    from uamopt.backends import profiles

    clean = [s.strip() for s in specs if s.strip()]
    if not clean:
        raise InputError("no backend given", field="--backends")
    out, seen = [], set()
    for s in clean:
        try:
            backend, settings, label = profiles.resolve(s, family)
        except InputError as exc:
            raise InputError(f"{exc.detail} (backends for {family}: "
                             f"{', '.join(_family_backends(family))})", file=exc.file,
                             field=exc.field if exc.file else "--backends") from None
        if label in seen:
            raise InputError(f"backend {label!r} listed twice", field="--backends")
        seen.add(label)
        out.append((label, backend, settings))
    return out


def _family_backends(family: str) -> list[str]:
    from uamopt import backends

    return [n for n in backends.names() if family in backends.get(n).families]


def fix_first_accelerations(model: Any, accel: np.ndarray) -> None:
    """Fix the first-step accelerations of a :class:`CpfQp` (after ``update``) to
    ``accel`` ``[M, 2]`` [m/s^2]: rows ``aax``/``aay`` of step 0 become equalities and the
    step-0 octagon rows (``aap``/``aam``) are dropped, so the QP stays feasible for any
    ``accel`` that keeps ``0 <= v_x <= v_max``; :meth:`CpfQp.evaluate` still reports how
    far ``accel`` lies outside the QP's acceleration set."""
    _, _, A, lo, up = model.qp()
    shift = A @ model.z_ref  # l, u are in deviation coordinates: l = l_phys - A z_ref
    rows = model.row_index
    base = np.arange(model.m) * model.ncb  # step 0 of each aircraft's block
    a = np.asarray(accel, dtype=float).reshape(model.m, 2)
    lo, up = lo.copy(), up.copy()
    for j, name in enumerate(("aax", "aay")):
        r = base + rows[name]
        lo[r] = up[r] = a[:, j] - shift[r]
    for name in ("aap", "aam"):
        if name in rows:
            r = base + rows[name]
            lo[r], up[r] = -np.inf, np.inf
    model.l, model.u = lo, up


def accel_set_excess(model: Any, accel: np.ndarray) -> float:
    """How far [m/s^2] accelerations ``[M, 2]`` lie outside the CpfQp's polyhedral
    acceleration set (``box`` or ``octagon`` inside ``||a|| <= a_max``); 0 inside."""
    a = np.asarray(accel, dtype=float).reshape(-1, 2)
    par = model.par
    if a.size == 0:
        return 0.0
    if par.accel_set == "box":
        ex = np.abs(a).max(axis=1) - par.a_max / np.sqrt(2.0)
    else:
        c8 = par.a_max * np.cos(np.pi / 8.0)
        ex = np.maximum(np.abs(a).max(axis=1) - c8,
                        np.maximum(np.abs(a[:, 0] + a[:, 1]), np.abs(a[:, 0] - a[:, 1]))
                        - np.sqrt(2.0) * c8)
    return float(max(ex.max(), 0.0))


def scale_into_accel_set(model: Any, accel: np.ndarray) -> np.ndarray:
    """Accelerations ``[M, 2]`` scaled radially (per aircraft, direction kept) onto the
    CpfQp's polyhedral acceleration set when outside it; unchanged inside."""
    a = np.asarray(accel, dtype=float).reshape(-1, 2)
    par = model.par
    with np.errstate(divide="ignore"):
        if par.accel_set == "box":
            s = (par.a_max / np.sqrt(2.0)) / np.abs(a).max(axis=1)
        else:
            c8 = par.a_max * np.cos(np.pi / 8.0)
            s = np.minimum(c8 / np.abs(a).max(axis=1),
                           np.sqrt(2.0) * c8 / np.maximum(np.abs(a[:, 0] + a[:, 1]),
                                                          np.abs(a[:, 0] - a[:, 1])))
    return a * np.minimum(1.0, s)[:, None]


def _subset_batch(batch: Any, idx: np.ndarray) -> Any:
    return dataclasses.replace(batch, **{f.name: getattr(batch, f.name)[idx]
                                         for f in dataclasses.fields(batch)})


# ------------------------------------------------------------------ recorder
class _Recorder:
    """An observer of one Simulator (:mod:`uamopt.sim.simulator`): ``on_slot`` turns the
    P4 models the planner solved into instances and solves them with every backend
    (checked against the planner's model), ``on_step`` compares the CPF policies at the
    state the driver's policy just saw."""

    def __init__(self, sim: Any, p4_backends: list[tuple[str, Any, dict]],
                 qp_solver: tuple[str, Any, dict], driver_planner: str) -> None:
        from uamopt.control.cpf_gradient import CpfGradientPolicy
        from uamopt.control.cpf_qp_policy import CpfQpPolicy

        self.sim, self.sc = sim, sim.sc
        self.p4_backends = p4_backends
        self.qp_label, self.qp_backend, self.qp_settings = qp_solver
        self.driver_planner = driver_planner
        self.rows: list[dict[str, Any]] = []
        self.instances: list[P4Instance] = []
        # the QP policy's input construction (neighbours, consensus, goals), reused so
        # that the QP we score is the one the QP policy would solve
        self._batcher = CpfQpPolicy(self.sc, sim.state.n)
        self._grad = CpfGradientPolicy(self.sc)
        self._qp_models: dict[int, tuple[Any, Any]] = {}
        self.dt = self.sc.time.dt_s
        self.chi = self.sc.time.chi

    # ---------------------------------------------------------------- P4
    def on_slot(self, sim: Any, record: dict[str, Any], solved: list[tuple[int, int, Any]]
                ) -> None:
        from uamopt.control.planner import STATIONARY
        from uamopt.params import point_xy

        st, pl = sim.state, sim.planner
        t_s = float(record["t_s"])
        x_max = self.sc.airspace.x_max_m
        # the instances are the models the planner solved (pairs whose goals stand are
        # not re-planned), with their velocities and continuity points
        for i, k, m in solved:
            ris = (point_xy(self.sc.ris.stationary_position_m) if i == STATIONARY
                   else (float(st.pos[i, 0]), float(st.pos[i, 1])))
            cont = [float(c) if np.isfinite(c) else None for c in m.continuation]
            sep = [float(v) if np.isfinite(v) else None for v in m.separation.ravel()]
            inst = P4Instance(slot=st.step // self.chi, step=int(st.step), t_s=time_stamp(t_s),
                              carrier=i, served=k, ris_xy=ris,
                              ac_xy=(float(st.pos[k, 0]), float(st.pos[k, 1])),
                              horizon_s=float(pl.horizon_s), x_max_m=x_max,
                              ris_layer=int(pl.low), ac_layer=int(pl.high),
                              ris_vx_mps=None if i == STATIONARY else float(st.vel[i, 0]),
                              ac_vx_mps=float(st.vel[k, 0]),
                              ris_goal_x_m=None if i == STATIONARY else cont[0],
                              ac_goal_x_m=cont[1], ris_sep_min_x_m=sep[0], ac_sep_min_x_m=sep[1],
                              ris_sep_max_x_m=sep[2], ac_sep_max_x_m=sep[3])
            self.instances.append(inst)
            self._solve_p4(inst, {(float(m.x_now[0]), float(m.x_now[1])): m})

    def _solve_p4(self, inst: P4Instance, planner_models: dict) -> None:
        from uamopt import backends

        deadline = self.chi * self.dt  # a plan is due every slot
        for label, backend, settings in self.p4_backends:
            model = inst.model(self.sc)  # fresh per backend: no cache is shared
            ref = planner_models.get((float(model.x_now[0]), float(model.x_now[1])))
            if ref is not None and not (np.array_equal(ref.lower, model.lower)
                                        and np.array_equal(ref.upper, model.upper)
                                        and np.array_equal(ref.separation, model.separation)
                                        and ref.x_max_m == model.x_max_m
                                        and ref.horizon_s == model.horizon_s
                                        and np.array_equal(ref.nominal, model.nominal)):
                raise RuntimeError("per-slot P4 instance differs from the planner's model "
                                   "(uamopt/control/planner.py changed its P4 call?)")
            t0 = time.perf_counter()
            try:
                res = backends.solve(model, backend, settings)
                wall = time.perf_counter() - t0
                status, ok = res.status.value, bool(res.success)
                fun, viol = float(res.fun), float(res.max_violation)
                x = np.asarray(res.x, dtype=float).ravel()
                cap = (float(model.report(x)["capacity_mbps"]) if np.all(np.isfinite(x))
                       else math.nan)
            except Exception:  # noqa: BLE001 - one failing backend is a row, not a crash
                wall = time.perf_counter() - t0
                status, ok, fun, viol, cap = (Status.CRASHED.value, False,
                                              math.nan, math.nan, math.nan)
            self.rows.append(dict(
                kind="p4", slot=inst.slot, step=inst.step, t_s=inst.t_s, carrier=inst.carrier,
                aircraft=str(inst.served), backend=label,
                driver=label == self.driver_planner, status=status, success=ok,
                objective=fun, max_violation=viol, capacity_mbps=cap, solve_time_s=wall,
                deadline_s=deadline, deadline_met=bool(ok and wall <= deadline),
                ris_x_m=inst.ris_xy[0], ris_h_m=inst.ris_xy[1], ac_x_m=inst.ac_xy[0],
                ac_h_m=inst.ac_xy[1], horizon_s=inst.horizon_s, x_max_m=inst.x_max_m))

    # --------------------------------------------------------------- CPF
    def _models(self, m: int) -> tuple[Any, Any]:
        if m not in self._qp_models:
            from uamopt.formulations.cpf_qp import CpfQp

            # two models: the free QP and the fixed-first-move QP each keep their own
            # solver (set up once) and warm start from their own previous step
            self._qp_models[m] = (CpfQp(self.sc, m), CpfQp(self.sc, m))
        return self._qp_models[m]

    def on_step(self, sim: Any, fields: Any, accel: np.ndarray) -> None:
        self._compare_cpf(sim.state)

    def _compare_cpf(self, st: Any) -> None:
        from uamopt import backends
        from uamopt.control.cpf_gradient import evaluate_fields, limit_acceleration
        from uamopt.params import d_safe_of

        idx = np.flatnonzero(st.in_layer)
        if idx.size == 0:
            return
        sc, k, dt = self.sc, int(st.step), self.dt
        batch = _subset_batch(self._batcher.batch(st), idx)
        m_free, m_fix = self._models(idx.size)
        common = dict(kind="cpf", slot=k, step=k, t_s=time_stamp(k * dt), carrier=-1,
                      aircraft=";".join(map(str, idx.tolist())), driver=False,
                      capacity_mbps=math.nan, deadline_s=dt)

        # the QP action: the QP's own solution
        m_free.update(batch)
        t0 = time.perf_counter()
        res = backends.solve(m_free, self.qp_backend, self.qp_settings)
        tq = time.perf_counter() - t0
        fq, vq = m_free.evaluate(res.x)
        self.rows.append(dict(common, backend="qp", status=res.status.value,
                              success=bool(res.success), objective=fq, max_violation=vq,
                              solve_time_s=tq, deadline_met=bool(res.success and tq <= dt),
                              driver=self.sim.policy_name == "qp", accel_fix_err_mps2=0.0,
                              accel_excess_mps2=0.0))

        # the gradient action, computed as the simulator does, then limited as applied
        t0 = time.perf_counter()
        ds = d_safe_of(st.vel[:, 0], sc)
        f = evaluate_fields(st.pos, st.vel, st.layer, st.in_layer, st.goal, sc, ds)
        a = limit_acceleration(np.asarray(self._grad(st, f), dtype=float), st.vel, dt,
                               sc.dynamics.a_max_mps2, sc.dynamics.v_max_mps)
        tg = time.perf_counter() - t0
        excess = accel_set_excess(m_fix, a[idx])
        a_in = scale_into_accel_set(m_fix, a[idx])
        m_fix.update(batch)
        fix_first_accelerations(m_fix, a_in)
        resf = backends.solve(m_fix, self.qp_backend, self.qp_settings)
        fg, vg = m_fix.evaluate(resf.x)
        err = float(np.max(np.abs(m_fix.first_accelerations(resf.x) - a_in)))
        # the fixed QP is feasible by construction: the score is valid when the solve
        # succeeded and really flew the fixed move
        ok = bool(resf.success and err <= 1e-4)
        self.rows.append(dict(common, backend="gradient",
                              status=resf.status.value if ok or not resf.success
                              else Status.NUMERICAL_ERROR.value,
                              success=ok, objective=fg, max_violation=vg, solve_time_s=tg,
                              deadline_met=bool(ok and tg <= dt), accel_excess_mps2=excess,
                              driver=self.sim.policy_name == "gradient", accel_fix_err_mps2=err))


# ------------------------------------------------------------------- driver
def run_per_slot_study(
    scenario: Any,
    backends: Sequence[str],
    *,
    policy: str = "gradient",
    planner: str = "lattice",
    seed: int = 0,
    switching: bool = True,
    qp_solver: str = "osqp-high",
    duration_s: float | None = None,
    progress: Callable[[int, int], None] | None = None,
) -> tuple[list[dict[str, Any]], list[P4Instance]]:
    """Fly ``scenario`` with the driver (``policy``, ``planner``) and compare per slot.

    ``backends``: P4 backends / profiles to compare at every large slot; ``qp_solver``:
    the ``cpf_qp`` profile / backend that solves (and scores under) the CPF QP; it must
    solve ``model.qp()`` (:data:`MATRIX_QP_BACKENDS`);
    ``duration_s`` overrides ``scenario.time.duration_s`` [s]. Returns the rows
    (:data:`COLUMNS`, gaps filled) and the P4 instances met. Bad names are
    :class:`InputError` before anything runs.
    """
    from uamopt.backends import profiles
    from uamopt.sim.simulator import Simulator

    p4 = resolve_backends(backends, "p4")
    qb, qs, ql = profiles.resolve(qp_solver, "cpf_qp")
    if qb.name not in MATRIX_QP_BACKENDS:
        # the heuristic's move is fixed by rewriting rows of model.qp(); a backend that
        # states its own formulation (cvxpy) would not see it
        raise InputError(f"the CPF scoring needs a backend that solves model.qp() "
                         f"({', '.join(MATRIX_QP_BACKENDS)}), not {qb.name!r}",
                         field="qp_solver")
    if policy not in ("gradient", "qp"):
        raise InputError(f"unknown policy {policy!r}; known: gradient, qp", field="--policy")
    if planner == "none":
        pname, psettings = "none", None
    else:
        try:
            pb, psettings, _ = profiles.resolve(planner, "p4")
        except InputError as exc:
            raise InputError(exc.detail.replace("solver", "planner") + "; or none",
                             field="--planner") from None
        pname = pb.name
    sc = scenario
    if duration_s is not None:
        sc = sc.model_copy(update={"time": sc.time.model_copy(
            update={"duration_s": float(duration_s)})})
    sim = Simulator(sc, policy=policy, planner=pname, switching=switching, seed=seed,
                    planner_settings=psettings)
    rec = sim.observe(_Recorder(sim, p4, (ql, qb, qs), planner))
    sim.run(progress)
    add_gaps(rec.rows)
    for r in rec.rows:  # every row has every column (NaN: does not apply to the kind)
        for c in COLUMNS:
            r.setdefault(c, math.nan)
    return rec.rows, rec.instances


# ------------------------------------------------------------------ summary
def _instance_key(r: dict[str, Any]) -> tuple:
    return (r["kind"], r["slot"], r["carrier"], r["aircraft"])


def add_gaps(rows: list[dict[str, Any]]) -> None:
    """Fill ``best_objective``, ``gap_abs = f - f_best`` and ``gap_rel = (f - f_best) /
    max(|f|, |f_best|)`` (0 when both are 0) per instance, ``f_best`` the lowest
    objective among the backends that succeeded on it; unsuccessful rows get NaN."""
    best: dict[tuple, float] = {}
    for r in rows:
        if r["success"] and np.isfinite(r["objective"]):
            key = _instance_key(r)
            best[key] = min(best.get(key, math.inf), float(r["objective"]))
    for r in rows:
        b = best.get(_instance_key(r), math.nan)
        r["best_objective"] = b
        if r["success"] and np.isfinite(b) and np.isfinite(r["objective"]):
            g = float(r["objective"]) - b
            den = max(abs(float(r["objective"])), abs(b))
            r["gap_abs"], r["gap_rel"] = g, (g / den if den > 0 else 0.0)
        else:
            r["gap_abs"] = r["gap_rel"] = math.nan


def shifted_geometric_mean(times: Iterable[float], shift: float) -> float:
    """``exp(mean(log(t + s))) - s`` [s]: the geometric mean, shifted so that very small
    times do not dominate."""
    t = np.asarray(list(times), dtype=float)
    if t.size == 0:
        return math.nan
    return float(np.exp(np.mean(np.log(t + shift))) - shift)


def summarize(rows: Sequence[dict[str, Any]]) -> list[dict[str, Any]]:
    """One row per (kind, backend) (:data:`SUMMARY_COLUMNS`).

    * ``success_rate``: share of the kind's instances on which the backend succeeded;
      ``deadline_rate``: share that succeeded within the deadline.
    * ``sgm_time_s``: :func:`shifted_geometric_mean` with shift ``s = SHIFT_FRACTION *
      deadline`` (1 %: 5 ms for P4 at chi dt = 0.5 s, 1 ms for the CPF at dt = 0.1 s);
      a failure counts as ``max(t, deadline)`` (it used the whole budget for nothing).
    * ``p50`` / ``p95`` / ``max``: of the measured times (numpy's linear percentiles).
    * gaps over the successful rows with a best (``add_gaps``); ``n_best``: successful
      rows within ``BEST_TOL (1 + |f_best|)`` of the best.
    * ``mean_capacity_mbps``: mean capacity (quantised phases) over the successful P4
      rows (NaN for the CPF).
    """
    if rows and "gap_abs" not in rows[0]:
        rows = [dict(r) for r in rows]
        add_gaps(list(rows))
    groups: dict[tuple[str, str], list[dict[str, Any]]] = defaultdict(list)
    for r in rows:
        groups[(r["kind"], r["backend"])].append(r)
    out = []
    for (kind, label), rs in groups.items():
        deadline = float(rs[0]["deadline_s"])
        t = np.array([r["solve_time_s"] for r in rs], dtype=float)
        ok = np.array([bool(r["success"]) for r in rs])
        penal = np.where(ok, t, np.maximum(t, deadline))
        shift = SHIFT_FRACTION * deadline
        g_abs = np.array([r["gap_abs"] for r in rs if np.isfinite(r["gap_abs"])], dtype=float)
        g_rel = np.array([r["gap_rel"] for r in rs if np.isfinite(r["gap_rel"])], dtype=float)
        cap = np.array([r["capacity_mbps"] for r in rs
                        if r["success"] and np.isfinite(r["capacity_mbps"])], dtype=float)
        n_best = sum(1 for r in rs if np.isfinite(r["gap_abs"])
                     and r["gap_abs"] <= BEST_TOL * (1 + abs(r["best_objective"])))
        out.append(dict(
            kind=kind, backend=label, n_slots=len(rs), n_success=int(ok.sum()),
            success_rate=float(ok.mean()), deadline_s=deadline,
            deadline_rate=float(np.mean([bool(r["deadline_met"]) for r in rs])),
            shift_s=shift, sgm_time_s=shifted_geometric_mean(penal, shift),
            p50_time_s=float(np.percentile(t, 50)), p95_time_s=float(np.percentile(t, 95)),
            max_time_s=float(t.max()), n_best=int(n_best),
            gap_abs_mean=float(g_abs.mean()) if g_abs.size else math.nan,
            gap_abs_max=float(g_abs.max()) if g_abs.size else math.nan,
            gap_rel_mean=float(g_rel.mean()) if g_rel.size else math.nan,
            gap_rel_max=float(g_rel.max()) if g_rel.size else math.nan,
            mean_capacity_mbps=float(np.mean(cap)) if cap.size else math.nan,
        ))
    out.sort(key=lambda d: (d["kind"] != "p4", d["kind"], d["backend"]))
    return out


def performance_profile(rows: Sequence[dict[str, Any]], kind: str
                        ) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """Dolan-More profile of solve time: ``{backend: (tau, rho)}``.

    Per instance ``s`` and backend ``b``: ``r = t_sb / min_b' t_sb'`` over the backends
    that succeeded on ``s`` (a failure is ``r = inf``; times below 1 ns count as 1 ns).
    ``rho_b(tau)`` = share of instances with ``r <= tau``, a non-decreasing step function
    evaluated at ``tau`` = 1 and every finite ratio met (all backends share the grid);
    its last value is the backend's success rate.
    """
    rs = [r for r in rows if r["kind"] == kind]
    inst: dict[tuple, dict[str, float]] = defaultdict(dict)
    labels: list[str] = []
    for r in rs:
        if r["backend"] not in labels:
            labels.append(r["backend"])
        t = max(float(r["solve_time_s"]), 1e-9) if r["success"] else math.inf
        inst[_instance_key(r)][r["backend"]] = t
    ratios: dict[str, list[float]] = {b: [] for b in labels}
    for times in inst.values():
        best = min(times.values())
        for b in labels:
            t = times.get(b, math.inf)
            ratios[b].append(t / best if np.isfinite(best) and np.isfinite(t) else math.inf)
    finite = sorted({x for v in ratios.values() for x in v if np.isfinite(x)} | {1.0})
    tau = np.asarray(finite, dtype=float)
    out: dict[str, tuple[np.ndarray, np.ndarray]] = {}
    for b in labels:
        rb = np.sort(np.asarray(ratios[b], dtype=float))
        rho = np.searchsorted(rb, tau, side="right") / max(len(rb), 1)
        out[b] = (tau, rho)
    return out
