"""What one case of each study kind computes (``solve``, ``channel``, ``simulate``) and
the record it leaves. Runs in a worker process (local pool or Dask worker).
"""

from __future__ import annotations

import time
import traceback
from collections.abc import Callable
from typing import Any

from uamopt.io import mbps
from uamopt.result import Status
from uamopt.study.cases import Case

CASE_SCHEMA = "uamopt.study-case/1"
CRASHED = Status.CRASHED.value
# Columns that measure the machine, not the result: they differ between two runs.
TIMING_COLUMNS = ("solve_time_s", "wall_time_s")
RESULT_COLUMNS = ("status", "success", "fun", "max_violation", "solve_time_s", "wall_time_s",
                  "nit", "message")


def run_case(case: Case) -> dict[str, Any]:
    """Run one case and return its record (never raises: a failure is status 'crashed').

    Runs in a worker process (local pool or Dask worker); pure apart from the clock."""
    t0 = time.perf_counter()
    try:
        from uamopt import scenario as scenario_mod

        sc = scenario_mod.from_mapping(case.scenario, source=case.instance)
        runner = _RUNNERS[case.kind]
        out = runner(sc, case)
    except Exception as exc:  # a crash is a result to report, not a reason to stop the study
        last = traceback.format_exception_only(type(exc), exc)[-1].strip()
        out = {"status": CRASHED, "success": False, "message": last}
    out.setdefault("wall_time_s", time.perf_counter() - t0)
    return record(case, out)


def record(case: Case, out: dict[str, Any]) -> dict[str, Any]:
    rec: dict[str, Any] = {
        "schema": CASE_SCHEMA, "case_id": case.case_id, "kind": case.kind,
        "instance": case.instance, "grid": {k: v for k, v in case.grid}, "seed": case.seed,
        "backend": case.backend, "repeat": case.repeat, "settings": case.settings,
    }
    for col in RESULT_COLUMNS:
        rec[col] = out.get(col)
    rec["metrics"] = dict(out.get("metrics", {}))
    if "x" in out:
        rec["x"] = out["x"]
    return rec


def _solve(sc: Any, case: Case) -> dict[str, Any]:
    from uamopt import backends, formulations

    model = formulations.build(sc, source=case.instance)
    b = backends.get(case.backend, sc.family)
    settings = {**b.defaults, **case.settings}
    if "seed" in b.defaults:  # only backends that take a seed get one
        settings["seed"] = case.seed
    res = backends.solve(model, b, settings)  # judged by the model, not the backend
    d = res.to_dict()
    metrics = {k: v for k, v in res.extras.items()
               if isinstance(v, (int, float, bool)) and not k.endswith("_s")}
    return {**{k: d[k] for k in ("status", "success", "fun", "max_violation", "solve_time_s",
                                  "nit", "message")}, "x": d["x"], "metrics": metrics}


def _channel(sc: Any, case: Case) -> dict[str, Any]:
    """Cheap built-in kind: the instance's phase scheme along the straight Fig. 9 pass."""
    from uamopt.params import channel_params_from as channel_params
    from uamopt.params import interferer_from as interferer
    from uamopt.physics.channel import data_rate
    from uamopt.study.channel import straight_pair

    t0 = time.perf_counter()
    _, ris_xy, ac_xy = straight_pair(sc)
    scheme = sc.ris.phase_scheme
    res = sc.ris.resolution_rad if scheme in ("discrete", "optimal-discrete") else None
    rate = data_rate(None, ris_xy, ac_xy, channel_params(sc), scheme, res, interferer(sc))
    r = mbps(rate)
    return {"status": Status.EVALUATED.value, "success": True,
            "solve_time_s": time.perf_counter() - t0,
            "metrics": {"mean_rate_mbps": float(r.mean()), "min_rate_mbps": float(r.min()),
                        "max_rate_mbps": float(r.max())}}


def sim_metrics(log: Any, a_max: float | None = None) -> dict[str, float]:
    """Scalar, deterministic summaries of a SimLog: :func:`uamopt.sim.metrics.summary`
    flattened to dotted names (``ipr.1.5``, ``time_to_restore_s.max``, ...; None -> NaN)
    (with its ``mean_rate_mbps``) plus the smallest high-layer data rate ``min_rate_mbps``
    [Mb/s]. No timings: metric columns must be equal between two runs."""
    import numpy as np

    from uamopt.sim.metrics import summary

    rate = np.asarray(log.rate_bps, dtype=float)
    finite = rate[np.isfinite(rate)]
    out: dict[str, float] = {
        "min_rate_mbps": float(mbps(finite.min())) if finite.size else float("nan"),
    }
    out.update(_flatten(summary(log, a_max=a_max)))  # a_max: with the comfort metrics
    return out


def _flatten(d: dict[str, Any], prefix: str = "") -> dict[str, float]:
    flat: dict[str, float] = {}
    for k, v in d.items():
        name = f"{prefix}{k}"
        if isinstance(v, dict):
            flat.update(_flatten(v, f"{name}."))
        elif v is None:
            flat[name] = float("nan")
        elif isinstance(v, (bool, int, float)):
            flat[name] = float(v)
    return flat


def _simulate(sc: Any, case: Case) -> dict[str, Any]:
    from uamopt.sim import simulate

    kw: dict[str, Any] = {"seed": case.seed}
    if case.backend:  # for kind 'simulate', a backend is the P4 planner of the large slots
        kw["planner"] = case.backend
    t0 = time.perf_counter()
    log = simulate(sc, **kw)
    return {"status": Status.EVALUATED.value, "success": True,
            "solve_time_s": time.perf_counter() - t0, "metrics": sim_metrics(log, sc.dynamics.a_max_mps2)}


_RUNNERS: dict[str, Callable[[Any, Case], dict[str, Any]]] = {
    "solve": _solve, "channel": _channel, "simulate": _simulate,
}
