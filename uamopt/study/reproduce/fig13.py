"""Fig. 13: the sweep (kind ``simulate``) over fleet sizes x layer switching on/off,
written as a resumable study, its pooled IPR curves and its claims; on the paper's
geometry a second study over the other switching policies, for the policy table
(:mod:`uamopt.study.policy_table`)."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from uamopt._toml import dumps, value
from uamopt.io import atomic_write_text
from uamopt.params import d_safe_of
from uamopt.result import Status
from uamopt.scenario import Scenario
from uamopt.study.cases import expand
from uamopt.study.policy_table import (
    POLICIES,
    STUDY_TIME_LIMIT_S,
    policy_of,
    pool_runs,
    run_measures,
)
from uamopt.study.reproduce.config import PCT_TOL, TDUR_TOL_S, Claim, Profile, claim
from uamopt.study.spec import instance_mapping, load_study
from uamopt.study.sweep import load_done, run


def fig13_fleet(sc: Scenario, n: int, seed: int) -> tuple[list[dict[str, Any]], float]:
    """Aircraft list and airspace end [m] of the Fig. 13 instance with ``n`` per layer
    (see the module docstring). N = 5 keeps the scenario's generator spacing."""
    g = sc.aircraft.generator
    base_s = g.spacing_m if g is not None else 150.0
    base_j = g.jitter_m if g is not None else 15.0
    base_n = g.n_per_layer if g is not None else 5
    x0 = g.x0_m if g is not None else 50.0
    layers = g.layers if g is not None else (1, 2)
    rng = np.random.default_rng(seed)
    out, last = [], x0
    for layer in layers:
        v = sc.layers.speeds_mps[layer]
        ds = float(d_safe_of(np.array([v]), sc)[0])
        if n <= base_n:  # the scenario's own fleet (the paper's 5 per layer)
            s, j = base_s, base_j
        else:  # packed into the same length, but never below 1.1 d_safe
            s = max(base_s * base_n / n, 1.1 * ds)
            j = min(base_j, 0.25 * (s - ds))
        xs = x0 + s * np.arange(n) + rng.uniform(-j, j, n)
        last = max(last, float(xs[-1]))
        out += [{"x_m": round(float(x), 3), "layer": int(layer)} for x in xs]
    run_out = sc.airspace.x_max_m - (x0 + (base_n - 1) * base_s)  # the paper's 1350 m
    return out, max(sc.airspace.x_max_m, last + run_out)


#: Fig. 13 geometries: "paper" (N per layer uniformly in [0, 2000] m, starting in conflict
#: where they must: the paper's experiment), "packed" (our second reading, packed at no less
#: than 1.1 d_safe in a lengthened airspace: conflict-free starts, see the package docstring).
FIG13_GEOMETRIES = ("paper", "packed")
PAPER_RANGE_M = (0.0, 2000.0)  # the paper's placement range for Fig. 13


def fig13_aircraft(sc: Scenario, n: int, seed: int, geometry: str) -> tuple[dict[str, Any], float]:
    """``[aircraft]`` table and airspace end [m] of one Fig. 13 instance."""
    if geometry == "packed":
        ac, x_max = fig13_fleet(sc, n, seed)
        return {"list": ac}, x_max
    if geometry != "paper":
        raise ValueError(f"unknown Fig. 13 geometry {geometry!r}; known: {FIG13_GEOMETRIES}")
    g = sc.aircraft.generator
    layers = list(g.layers) if g is not None else [1, 2]
    base_last = (g.x0_m + (g.n_per_layer - 1) * g.spacing_m) if g is not None else 650.0
    run_out = sc.airspace.x_max_m - base_last  # the paper's 1350 m after the last aircraft
    return ({"allow_start_in_conflict": True,
             "generator": {"placement": "uniform", "range_m": list(PAPER_RANGE_M),
                           "n_per_layer": int(n), "layers": layers, "seed": int(seed)}},
            max(sc.airspace.x_max_m, PAPER_RANGE_M[1] + run_out))


#: The paper-geometry policies besides Alg. 3 and none (:data:`POLICIES`): a second study
#: on the same instances, grid ``layer_switching.policy`` (report.md's policy table). The
#: first study, grid ``layer_switching.enabled`` (paper-text / none), is the claims'.
EXTRA_POLICIES = tuple(p for p in POLICIES if p not in ("none", "paper-text"))
POLICY_STUDY = ("study-policies.toml", "results-policies")  # file and results folder


def _write_if_changed(path: Path, text: str) -> None:
    if not path.is_file() or path.read_text(encoding="utf-8") != text:
        atomic_write_text(path, text)


def write_fig13_study(sc: Scenario, folder: Path, profile: Profile, seed: int,
                      geometry: str = "packed") -> Path:
    """Write the Fig. 13 study (instances and study file) into ``folder``; returns the
    study file. On the paper geometry also the policies study (:data:`POLICY_STUDY`,
    :data:`EXTRA_POLICIES`, the assignment MILP given
    :data:`~uamopt.study.policy_table.STUDY_TIME_LIMIT_S`). Deterministic bytes, so a
    re-run finds the same study identities."""
    inst_dir = folder / "instances"
    labels = []
    for n in profile.fig13_sizes:
        for s in range(seed, seed + profile.fig13_seeds):
            data = instance_mapping(sc)
            data["aircraft"], x_max = fig13_aircraft(sc, n, s, geometry)
            data["airspace"] = {**data["airspace"], "x_max_m": float(x_max)}
            data["time"] = {**data["time"], "duration_s": float(profile.fig13_flight_s)}
            # switching on is the paper's Alg. 3, whatever the scenario's policy: the claims
            # are about it (the other policies are the policies study's grid)
            data["layer_switching"] = {**data["layer_switching"], "policy": "paper-text"}
            data["name"] = f"fig13-n{n}-s{s}"
            data.pop("netcalc", None)  # not used by the simulator; keeps the files short
            label = f"instances/n{n:03d}-s{s}.toml"
            _write_if_changed(inst_dir / Path(label).name, dumps(data))
            labels.append(label)
    def study(name: str, what: str, grid: str) -> str:
        return (f'schema = "uamopt.study/1"\nname = "fig13-{geometry}{name}-{profile.name}"\n'
                f'description = "Fig. 13: IPR vs t_dur per fleet size, {what}"\n'
                f'kind = "simulate"\ninstances = {value(labels)}\nseeds = [{int(seed)}]\n'
                f'backends = [{json.dumps(profile.planner)}]\n\n[grid]\n{grid}')

    path = folder / "study.toml"
    _write_if_changed(path, study("", "with and without layer switching",
                                  '"layer_switching.enabled" = [true, false]\n'))
    if geometry == "paper":
        _write_if_changed(folder / POLICY_STUDY[0], study(
            "-policies", "the other layer-switching policies",
            f'"layer_switching.policy" = {value(list(EXTRA_POLICIES))}\n'
            f'"layer_switching.assignment_time_limit_s" = [{value(STUDY_TIME_LIMIT_S)}]\n'))
    return path


def _studies(folder: Path, geometry: str) -> list[tuple[Path, Path]]:
    """(study file, results folder) of each Fig. 13 study of ``geometry``."""
    out = [(folder / "study.toml", folder / "results")]
    if geometry == "paper":
        out.append((folder / POLICY_STUDY[0], folder / POLICY_STUDY[1]))
    return out


def run_fig13(sc: Scenario, folder: Path, profile: Profile, seed: int, *,
              workers: int | None, progress: bool, geometry: str = "packed"
              ) -> dict[tuple[int, str], dict[str, Any]]:
    """Run (or resume) the Fig. 13 studies on ``geometry`` (:data:`FIG13_GEOMETRIES`);
    returns pooled results per (N, policy) (:data:`~uamopt.study.policy_table.POLICIES`:
    "paper-text" and "none" on both geometries, every policy on the paper's):
    ``n_conflicts``, ``ipr`` {t_dur: IPR}, ``t_dur_ipr1_s``, ``t_dur_ipr1_per_seed_s``
    (t_dur with IPR = 1 per seed), ``switches`` (started, all seeds) and the policy
    table's values (:func:`~uamopt.study.policy_table.pool_runs`)."""
    write_fig13_study(sc, folder, profile, seed, geometry)
    pooled: dict[tuple[int, str], dict[str, Any]] = {}
    runs: dict[tuple[int, str], list[dict[str, Any]]] = {}
    for study_file, res_dir in _studies(folder, geometry):
        study = load_study(study_file)
        run(study, res_dir, workers=workers, progress=progress)
        recs = load_done(res_dir, expand(study))
        for case in expand(study):
            r = recs.get(case.case_id)
            if r is None or r.get("status") != Status.EVALUATED.value:
                raise RuntimeError(f"Fig. 13 case {case.case_id} ({case.instance}) did not "
                                   f"finish: {(r or {}).get('message')}")
            n = int(Path(case.instance).stem.split("-")[0][1:])
            key = (n, policy_of(case.scenario["layer_switching"]))
            m = r["metrics"]
            p = pooled.setdefault(key, {"n_conflicts": 0, "ipr_num": {},
                                        "t_dur_ipr1_per_seed_s": [], "switches": 0})
            nc = int(m["n_conflicts"])
            p["n_conflicts"] += nc
            p["t_dur_ipr1_per_seed_s"].append(float(m["t_dur_ipr1_s"]))
            p["switches"] += int(m.get("n_layer_switches_started", 0))
            runs.setdefault(key, []).append(run_measures(m))
            for k, v in m.items():
                if k.startswith("ipr.") and k.count(".") == 2:
                    td = k[4:]
                    p["ipr_num"][td] = p["ipr_num"].get(td, 0.0) + nc * float(v)
    for key, p in pooled.items():
        nc = p["n_conflicts"]
        p["ipr"] = {td: (v / nc if nc else 1.0) for td, v in sorted(p.pop("ipr_num").items(),
                                                                   key=lambda kv: float(kv[0]))}
        p["t_dur_ipr1_s"] = round(max(p["t_dur_ipr1_per_seed_s"]), 6)
        p.update(pool_runs(runs[key]))
    return pooled


def fig13_table(pooled: dict[tuple[int, str], dict[str, Any]]) -> list[str]:
    """Markdown rows: t_dur(IPR=1), conflicts and switches per N, with (Alg. 3) / without
    switching."""
    lines = ["| N per layer | t_dur(IPR=1) with switching [s] | without [s] | conflicts with / "
             "without | switches started |", "|---|---|---|---|---|"]
    for n in sorted({n for n, _ in pooled}):
        w, wo = pooled[(n, "paper-text")], pooled[(n, "none")]
        lines.append(f"| {n} | {w['t_dur_ipr1_s']:.1f} | {wo['t_dur_ipr1_s']:.1f} | "
                     f"{w['n_conflicts']} / {wo['n_conflicts']} | {w['switches']} |")
    return lines


def fig13_claims(pooled: dict[tuple[int, str], dict[str, Any]]) -> list[Claim]:
    """The paper's Fig. 13 statements, judged with its Alg. 3 (``paper-text``) against no
    switching: ``(n, True)`` below is with Alg. 3, ``(n, False)`` without switching."""
    sizes = sorted({n for n, _ in pooled})
    by_sw = {(n, sw): pooled[(n, "paper-text" if sw else "none")]
             for n in sizes for sw in (True, False)}
    t = {k: v["t_dur_ipr1_s"] for k, v in by_sw.items()}
    n0 = min(sizes)
    out: list[Claim] = []
    desc = "; ".join(f"N={n}: {t[(n, True)]:.1f} s with / {t[(n, False)]:.1f} s without "
                     f"({by_sw[(n, True)]['n_conflicts']}/{by_sw[(n, False)]['n_conflicts']} "
                     "conflicts)" for n in sizes)
    out.append(claim(f"Fig. 13: t_dur(IPR=1) = 0.3 s with {n0} aircraft per layer (layer switching)",
                      0.3, t[(n0, True)], abs(t[(n0, True)] - 0.3) <= TDUR_TOL_S + 1e-9,
                      f"measured = longest conflict episode over the seeds [s], pooled curve; "
                      f"holds within {TDUR_TOL_S:g} s. {desc}"))
    red = {n: (100 * (1 - t[(n, True)] / t[(n, False)]) if t[(n, False)] > 0 else math.nan)
           for n in sizes}
    why66 = (f"measured = 100 (1 - t_dur(IPR=1) with / without switching) at N = {n0} [%] "
             f"(with {t[(n0, True)]:.1f} s, without {t[(n0, False)]:.1f} s"
             + ("; no conflict without switching, so no reduction is defined" if t[(n0, False)] == 0
                else "") + f"); holds within {PCT_TOL:g} points")
    ok66 = math.isfinite(red[n0]) and abs(red[n0] - 66.0) <= PCT_TOL
    out.append(claim(f"Fig. 13: with {n0} per layer, layer switching shortens t_dur(IPR=1) by 66 %",
                      66.0, red[n0], ok66, why66))
    out.append(claim("Abstract: the time of safe separation restoration is lessened by 66 %",
                      66.0, red[n0], ok66, why66 + " (the same measurement as Fig. 13's)"))
    if 20 in sizes:
        out.append(claim("Fig. 13: the airline is not saturated below 20 per layer "
                          "(t_dur(IPR=1) < 0.8 s at 20)", "< 0.8", t[(20, True)],
                          t[(20, True)] < 0.8, "measured = t_dur(IPR=1) at N = 20 with switching"
                                               " [s]; holds if < 0.8 s"))
    big = [n for n in sizes if n >= 30]
    if big:
        lo = min(t[(n, True)] for n in big)
        out.append(claim("Fig. 13: t_dur(IPR=1) >= 0.8 s above 30 aircraft per layer", 0.8, lo,
                          lo >= 0.8 - 1e-9,
                          f"measured = min over N in {big} of t_dur(IPR=1) with switching [s] "
                          "(the paper's panels (c), (d)); holds if >= 0.8 s"))
    diff = {n: t[(n, True)] - t[(n, False)] for n in sizes}
    w = max(diff, key=lambda n: diff[n])
    out.append(claim("Fig. 13: layer switching reduces t_dur(IPR=1) at every fleet size", "< 0",
                      diff[w], diff[w] < 0,
                      f"measured = max over N of (with - without switching) [s] (worst N = {w}); "
                      "holds if < 0"))
    return out
