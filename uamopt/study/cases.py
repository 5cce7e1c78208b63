"""Cases of a study: one unit of work each, expanded from a :class:`~uamopt.study.spec.Study`.

Case ids are the hash of the case's inputs (instance contents, grid point, seed,
backend, settings, repeat index), so they are stable across runs and machines.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from uamopt.study.spec import Study, apply_overrides, canonical_json, instance_mapping, sha256_text


@dataclass(frozen=True)
class Case:
    """One unit of work. Self-contained (the scenario travels as a mapping), so a remote
    Dask worker needs uamopt installed but not the study's files."""

    case_id: str
    kind: str
    instance: str  # label as written in the study file
    grid: tuple[tuple[str, Any], ...]
    seed: int
    backend: str  # "" unless kind = "solve"
    repeat: int  # 0-based repeat index
    settings: dict[str, Any] = field(default_factory=dict)  # over the backend's defaults
    scenario: dict[str, Any] = field(default_factory=dict)  # instance mapping, grid applied


def case_id_of(kind: str, instance_label: str, instance_sha: str, grid: tuple[tuple[str, Any], ...],
               seed: int, backend: str, settings: dict[str, Any], repeat: int) -> str:
    """Stable id of a case: 16 hex digits of the hash of its inputs."""
    return sha256_text(canonical_json({
        "kind": kind, "instance": instance_label, "instance_sha256": instance_sha,
        "grid": [[k, v] for k, v in grid], "seed": seed, "backend": backend,
        "settings": settings, "repeat": repeat,
    }))[:16]


def expand(study: Study) -> list[Case]:
    """All cases, in a fixed order: instances x grid product x seeds x backends x repeats."""
    spec = study.spec
    backends = spec.backends or ("",)
    cases: list[Case] = []
    for inst in study.instances:
        base = instance_mapping(inst.scenario)
        for point in study.grid_points():
            for seed in spec.seeds:
                data = apply_overrides(base, point)
                if spec.kind == "channel" and "generator" in (data.get("aircraft") or {}):
                    data["aircraft"]["generator"]["seed"] = int(seed)
                for backend in backends:
                    settings = dict(spec.settings.get(backend, {}))
                    for r in range(spec.repeat):
                        cid = case_id_of(spec.kind, inst.label, inst.sha256, point, seed,
                                         backend, settings, r)
                        cases.append(Case(cid, spec.kind, inst.label, point, int(seed), backend,
                                          r, settings, data))
    return cases
