"""uamopt.study.policy_table: the five-policy table's per-run measures, pooling and rows,
checked against values worked out by hand."""

from __future__ import annotations

import math

import pytest

from uamopt.study import policy_table as PT


def _metrics(t: float, total: float, d3: float | None, d3_sw: float | None, sw: int, fb: int,
             mism: int) -> dict:
    return {"t_dur_ipr1_s": t, "total_conflict_s": total, "n_conflicts": 3,
            "min_separation_3d_m": d3, "min_separation_3d_switching_m": d3_sw,
            "n_layer_switches_started": sw, "n_assignment_fallbacks": fb,
            "n_episode_mismatches": mism}


def test_policy_fields_round_trip_and_unknown_policy() -> None:
    for p in PT.POLICIES:
        f = PT.policy_fields(p)
        assert PT.policy_of(f) == p
        assert f["assignment_time_limit_s"] == PT.STUDY_TIME_LIMIT_S
    assert PT.policy_fields("none", None) == {"enabled": False, "policy": "paper-text"}
    with pytest.raises(ValueError, match="unknown switching policy 'alg3'"):
        PT.policy_fields("alg3")


def test_run_measures_read_a_study_record_like_metrics_json() -> None:
    nested = _metrics(2.5, 7.0, 40.0, None, 2, 0, 0)
    flat = {**nested, "min_separation_3d_switching_m": math.nan}  # a study record's None
    assert PT.run_measures(nested) == PT.run_measures(flat)
    assert PT.run_measures(nested)["min_sep_3d_switching_m"] is None
    assert PT.run_measures(_metrics(1, 1, 1, 1, 1, 1, 4))["episode_differences"] == 1


def test_pool_runs_by_hand() -> None:
    runs = [PT.run_measures(m) for m in (
        _metrics(1.0, 10.0, 30.0, None, 0, 0, 0),
        _metrics(4.0, 20.0, 12.5, 20.0, 3, 1, 0),
        _metrics(2.0, 60.0, 50.0, 8.0, 6, 2, 1))]
    got = PT.pool_runs(runs)
    assert got == {"n_runs": 3, "t_dur_ipr1_max_s": 4.0, "t_dur_ipr1_median_s": 2.0,
                   "total_conflict_mean_s": 30.0, "min_sep_3d_m": 12.5,
                   "min_sep_3d_switching_m": 8.0, "switches_mean": 3.0, "fallbacks": 3,
                   "episode_difference_runs": 1}
    with pytest.raises(ValueError):
        PT.pool_runs([])


def test_policy_table_rows_in_order_with_extra_column() -> None:
    one = PT.pool_runs([PT.run_measures(_metrics(0.25, 1.04, 33.333, None, 0, 0, 0))])
    pooled = {(20, "assignment"): one, (5, "paper-text"): one, (5, "none"): one}
    lines = PT.policy_table(pooled, [("extra", lambda k: f"{k[0]}-{k[1]}")])
    assert lines[0].count("|") == len(lines[1].split("|")) - 1 == 12
    assert [ln.split(" | ")[:2] for ln in lines[2:]] == [["| 5", "none"], ["| 5", "paper-text"],
                                                         ["| 20", "assignment"]]
    assert lines[2] == "| 5 | none | 0.2 | 0.2 | 1.0 | 33.3 | – | 0.0 | 0 | 5-none | 0 |"
