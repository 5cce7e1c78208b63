"""The five layer-switching policies side by side: how a run selects one, what each run
measures, and the table over seeds (docs/simulator.md "Switching policies"; ``report.md``
of ``uamopt reproduce``). ``benchmarks/switching_study.py`` and the reproduce Fig. 13
study both build their tables here.

Per run (:func:`run_measures`, from the metrics of :func:`uamopt.sim.metrics.summary`,
nested or flattened as in a study record): t_dur(IPR=1), total conflict time, the
smallest 3-D separation (overall and during manoeuvres), switches started, assignment
fallbacks, and whether the events' conflict episodes differ from the metrics'
recomputation. Per (N, policy) over the seeds (:func:`pool_runs`): t_dur(IPR=1) max and
median, total conflict time mean, the smallest separations (min), switches (mean),
fallbacks (sum), runs whose episodes differ (must be 0).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Mapping, Sequence
from typing import Any, get_args

import numpy as np

from uamopt.scenario import LayerSwitching

__all__ = ["POLICIES", "STUDY_TIME_LIMIT_S", "policy_fields", "policy_of", "run_measures",
           "pool_runs", "policy_table"]

#: "none" is switching disabled; the others are the ``layer_switching.policy`` values
#: (the schema's, in its order).
POLICIES: tuple[str, ...] = ("none", *get_args(LayerSwitching.model_fields["policy"].annotation))

#: HiGHS time limit per assignment decision in a study [s] (the schema's largest). With
#: the interactive default (50 ms) a loaded machine makes decisions time out and fall back
#: to Alg. 3, so a table would measure the load, not the model; at 10 s the limit does not
#: bind (the fallbacks that remain are counted in the table).
STUDY_TIME_LIMIT_S = 10.0


def policy_fields(policy: str, time_limit_s: float | None = STUDY_TIME_LIMIT_S
                  ) -> dict[str, Any]:
    """``[layer_switching]`` fields that select ``policy`` (:data:`POLICIES`); with the
    assignment MILP's time limit unless ``time_limit_s`` is None."""
    if policy not in POLICIES:
        raise ValueError(f"unknown switching policy {policy!r}; known: {', '.join(POLICIES)}")
    out: dict[str, Any] = {"enabled": policy != "none",
                           "policy": "paper-text" if policy == "none" else policy}
    if time_limit_s is not None:
        out["assignment_time_limit_s"] = float(time_limit_s)
    return out


def policy_of(layer_switching: Mapping[str, Any]) -> str:
    """The :data:`POLICIES` name of a ``[layer_switching]`` mapping."""
    return str(layer_switching["policy"]) if layer_switching.get("enabled", True) else "none"


def _number(v: Any) -> float | None:
    """A metric that may be missing (None in metrics.json, NaN in a study record)."""
    return None if v is None or (isinstance(v, float) and math.isnan(v)) else float(v)


def run_measures(m: Mapping[str, Any]) -> dict[str, Any]:
    """The per-run measures of the table from one run's metrics."""
    return dict(t_dur_ipr1_s=float(m["t_dur_ipr1_s"]),
                total_conflict_s=float(m["total_conflict_s"]),
                n_conflicts=int(m["n_conflicts"]),
                min_sep_3d_m=_number(m["min_separation_3d_m"]),
                min_sep_3d_switching_m=_number(m["min_separation_3d_switching_m"]),
                n_switches=int(m["n_layer_switches_started"]),
                n_fallbacks=int(m["n_assignment_fallbacks"]),
                episode_differences=int(int(m["n_episode_mismatches"]) > 0))


def _min(vals: Iterable[float | None]) -> float | None:
    v = [x for x in vals if x is not None]
    return min(v) if v else None


def pool_runs(runs: Iterable[Mapping[str, Any]]) -> dict[str, Any]:
    """The table's values over the seeds of one (N, policy) (:func:`run_measures` rows)."""
    rs = list(runs)
    if not rs:
        raise ValueError("no runs to pool")
    td = [r["t_dur_ipr1_s"] for r in rs]
    return dict(n_runs=len(rs), t_dur_ipr1_max_s=float(max(td)),
                t_dur_ipr1_median_s=float(np.median(td)),
                total_conflict_mean_s=float(np.mean([r["total_conflict_s"] for r in rs])),
                min_sep_3d_m=_min(r["min_sep_3d_m"] for r in rs),
                min_sep_3d_switching_m=_min(r["min_sep_3d_switching_m"] for r in rs),
                switches_mean=float(np.mean([r["n_switches"] for r in rs])),
                fallbacks=int(sum(r["n_fallbacks"] for r in rs)),
                episode_difference_runs=int(sum(r["episode_differences"] for r in rs)))


def _m(v: float | None) -> str:
    return "–" if v is None else f"{v:.1f}"


def policy_table(pooled: Mapping[tuple[int, str], Mapping[str, Any]],
                 extra: Sequence[tuple[str, Callable[[tuple[int, str]], str]]] = ()
                 ) -> list[str]:
    """Markdown lines: one row per (N, policy) of ``pooled`` (:func:`pool_runs` values),
    N ascending, policies in :data:`POLICIES` order; ``extra`` columns (header, cell of a
    key) go before the last."""
    head = ["N/layer", "policy", "t_dur(IPR=1) max [s]", "median [s]",
            "total conflict time, mean [pair-s]", "min 3-D sep. [m]",
            "min 3-D sep. in manoeuvres [m]", "switches (mean)", "fallbacks",
            *(h for h, _ in extra), "event≠metric runs"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for key in sorted(pooled, key=lambda k: (k[0], POLICIES.index(k[1]))):
        p = pooled[key]
        cells = [str(key[0]), key[1], f"{p['t_dur_ipr1_max_s']:.1f}",
                 f"{p['t_dur_ipr1_median_s']:.1f}", f"{p['total_conflict_mean_s']:.1f}",
                 _m(p["min_sep_3d_m"]), _m(p["min_sep_3d_switching_m"]),
                 f"{p['switches_mean']:.1f}", str(p["fallbacks"]), *(f(key) for _, f in extra),
                 str(p["episode_difference_runs"])]
        lines.append("| " + " | ".join(cells) + " |")
    return lines
