"""Studies: parameter sweeps over instances, grids, seeds and backends (local or Dask),
and the paper's evaluation built on them.

* :mod:`uamopt.study.spec`: the study file schema (``uamopt.study/1``) and its loader;
* :mod:`uamopt.study.cases`: case expansion and ids;
* :mod:`uamopt.study.kinds`: what a case of each kind computes;
* :mod:`uamopt.study.sweep`: execution and the persisted, resumable results folder;
* :mod:`uamopt.study.suite`: suite files (lists of instances);
* :mod:`uamopt.study.channel`: the straight-flight channel setting of Fig. 9;
* :mod:`uamopt.study.per_slot`: heuristics vs solvers per time slot along one flight;
* :mod:`uamopt.study.reproduce`: the paper's Sec. V, claim by claim.

The command is ``uamopt study FILE --out DIR`` (:func:`uamopt.cli.study.run_study`).
"""

from __future__ import annotations

from uamopt.study.cases import Case, expand
from uamopt.study.kinds import TIMING_COLUMNS, run_case
from uamopt.study.spec import STUDY_SCHEMA, Study, StudySpec, load_study
from uamopt.study.sweep import Outcome, run

__all__ = ["STUDY_SCHEMA", "TIMING_COLUMNS", "Case", "Outcome", "Study", "StudySpec", "expand",
           "load_study", "run", "run_case"]
