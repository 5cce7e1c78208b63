"""Heuristic vs solver per decision: Alg. 3 and the ``assignment`` MILP on identical states.

One reference flight with the ``assignment`` policy is recorded; every ``every_s`` seconds
the state *before* that step's switching decision is kept when it holds a 3-D conflict of
an aircraft flying in a layer. From each kept state:

* **predicted**: the MILP of :meth:`uamopt.control.layer_switch.LayerSwitcher.decide`
  (its predicted conflict time with the chosen switches, and with nobody switching, over
  its horizon; the switches it picks; its solve time);
* **realised**: three forks of the simulation from the identical state, each flown for
  the MILP's horizon with the same seed: ``assignment``, Alg. 3 (``paper-text``) and no
  switching. Each reports the conflict time [pair-s] of the pairs with a decision's
  candidate (the aircraft the MILP decided about, so predicted and realised count the same
  pairs), the fleet's total conflict time, the smallest 3-D separation and the switches.

The state is captured by an observer of the reference flight (``on_conflicts``, before
Alg. 3 decides); the forks start from it (``Simulator(start=...)``). Rows are plain dicts
(:data:`COLUMNS`).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from uamopt.progress import Bar, progress_bar
from uamopt.result import Status

__all__ = ["COLUMNS", "POLICIES", "compare_switching", "summarise"]

POLICIES = ("assignment", "paper-text", "none")

#: scipy ``milp``'s status -> :class:`Status` (1: the time limit, the only limit it is given)
MILP_STATUS = {0: Status.OPTIMAL, 1: Status.TIME_LIMIT, 2: Status.INFEASIBLE,
               3: Status.UNBOUNDED, 4: Status.ERROR}

COLUMNS = ("t_s", "step", "n_candidates", "milp_status", "milp_solve_time_s", "milp_n_switch",
           "predicted_conflict_s", "predicted_stay_s",
           *(f"{p}_{q}" for p in POLICIES for q in ("candidate_conflict_s", "total_conflict_s",
                                                    "min_sep_3d_m", "switches")))


def _with_policy(sc, policy: str, duration_s: float | None = None):
    from uamopt.study.policy_table import policy_fields
    from uamopt.study.spec import instance_mapping

    data = instance_mapping(sc)
    data["layer_switching"] = {**data.get("layer_switching", {}),
                               **policy_fields(policy, time_limit_s=None)}
    if duration_s is not None:
        data["time"] = {**data.get("time", {}), "duration_s": float(duration_s)}
    data.setdefault("aircraft", {})["allow_start_in_conflict"] = True  # forks start mid-flight
    from uamopt.scenario import from_mapping

    return from_mapping(data, source=f"<{sc.name} / {policy}>")


def _fork(sc, state, policy: str, horizon_s: float, seed: int, sim_policy: str,
          candidates: np.ndarray) -> dict[str, Any]:
    from uamopt.sim import Simulator, metrics

    sim = Simulator(_with_policy(sc, policy, horizon_s), planner="none", policy=sim_policy,
                    seed=seed, start=state)
    log = sim.run()
    m = metrics.summary(log)
    codes = metrics.trace_conflicts(log.pos, log.vel, log.active, log.d_safe,
                                    c_vert_s=log.c_vert_s, vertical_min_m=log.vertical_min_m)
    n = log.n_aircraft
    mine = np.zeros(n, bool)
    mine[candidates] = True
    cand_s = sum(log.dt_s for c in codes for code in c.tolist()
                 if mine[code // n] or mine[code % n])
    return dict(candidate_conflict_s=float(cand_s), total_conflict_s=m["total_conflict_s"],
                min_sep_3d_m=m["min_separation_3d_m"], switches=m["n_layer_switches_started"])


def compare_switching(sc, *, seed: int = 0, every_s: float = 2.0, duration_s: float | None = None,
                      sim_policy: str = "gradient", max_states: int | None = None,
                      progress: bool = False) -> list[dict[str, Any]]:
    """Rows (:data:`COLUMNS`) for the decision states of one reference flight of ``sc``
    (``progress``: a bar on stderr, the reference flight, then the forks)."""
    from uamopt.physics.safety import pair_flags
    from uamopt.sim import Simulator

    ref = _with_policy(sc, "assignment", duration_s)
    every = max(1, int(round(every_s / ref.time.dt_s)))
    kept: list[tuple[int, Any, Any]] = []

    class Capture:  # an observer: the state before Alg. 3 decides, every `every` steps
        @staticmethod
        def on_conflicts(sim: Any, pairs: Any, d_safe: np.ndarray) -> None:
            st = sim.state
            fc, rc = pair_flags(st.n, *pairs)
            if (st.step % every == 0 and np.any((fc | rc) & st.in_layer)
                    and (max_states is None or len(kept) < max_states)):
                kept.append((st.step, st.copy(),
                             (pairs[0].copy(), pairs[1].copy(), d_safe.copy())))

    sim = Simulator(ref, planner="none", policy=sim_policy, seed=seed, observers=[Capture()])
    with progress_bar("switching: reference flight", enabled=progress, eta=False) as bar:
        sim.run(bar.step)
        bar.update(0, total=len(kept) * len(POLICIES),
                   description="switching: forks from the decision states")
        return _rows(sc, sim, kept, seed, sim_policy, bar)


def _rows(sc, sim, kept, seed: int, sim_policy: str, bar: Bar) -> list[dict[str, Any]]:
    ref = sim.sc
    rows = []
    horizon = ref.layer_switching.assignment_horizon_s
    for step, state, (f, lead, ds) in kept:
        dec = sim.switcher.decide(state.copy(), (f, lead), ds)
        row: dict[str, Any] = dict(
            t_s=step * ref.time.dt_s, step=step, n_candidates=int(dec.candidates.size),
            milp_status=MILP_STATUS.get(dec.status, Status.ERROR).value,
            milp_solve_time_s=dec.solve_time_s,
            milp_n_switch=int(np.count_nonzero(dec.target >= 0)),
            predicted_conflict_s=dec.predicted_conflict_s, predicted_stay_s=dec.predicted_stay_s)
        for p in POLICIES:
            r = _fork(sc, state, p, horizon, seed + step, sim_policy, dec.candidates)
            row.update({f"{p}_{k}": v for k, v in r.items()})
            bar.advance()
        rows.append(row)
    return rows


def summarise(rows: list[dict[str, Any]]) -> dict[str, Any]:
    """Means over the decision states, and how often the MILP's choice beat Alg. 3."""
    if not rows:
        return dict(n_states=0)
    out: dict[str, Any] = dict(n_states=len(rows))
    for c in COLUMNS[2:]:
        if c == "milp_status":  # a status, not a number: counted instead
            out["milp_status_counts"] = {st: sum(r[c] == st for r in rows)
                                         for st in sorted({r[c] for r in rows})}
            continue
        v = [r[c] for r in rows if r[c] is not None and np.isfinite(r[c])]
        out[f"mean_{c}"] = float(np.mean(v)) if v else None
    a = np.array([r["assignment_candidate_conflict_s"] for r in rows])
    b = np.array([r["paper-text_candidate_conflict_s"] for r in rows])
    out["assignment_better_than_alg3"] = int(np.sum(a < b - 1e-9))
    out["assignment_worse_than_alg3"] = int(np.sum(a > b + 1e-9))
    return out
