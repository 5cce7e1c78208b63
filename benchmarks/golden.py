"""Golden outputs: record what the ``uamopt`` command prints and writes, compare later.

A refactor must not change results. This script runs the commands below through the
installed ``uamopt`` entry point (the one next to this Python, else the one on PATH),
stores their outputs in DIR, and compares a later run against DIR bit for bit, after
removing only wall-clock fields (:data:`WALL_KEYS`, every ``*_time_s``, :data:`WALL_TEXT`)::

    python benchmarks/golden.py record /tmp/golden-base      # on the base commit
    python benchmarks/golden.py compare /tmp/golden-base     # on the changed tree

``--rev REV`` runs either mode on a snapshot of git revision REV instead of this tree
(``git archive`` into a temporary folder, its own venv with ``--system-site-packages``
and an editable install), so the tree can change while the commands run, and goldens
can be recorded at any commit::

    python benchmarks/golden.py record /tmp/golden-main --rev main
    python benchmarks/golden.py compare /tmp/golden-main --rev HEAD

``compare`` re-runs every recorded command (the recorded list, so a backend added
later does not change what is compared) into a fresh folder and exits 1 on the first
report of any difference (it lists all of them). Options: ``--only PATTERN`` runs the
jobs whose name contains PATTERN (e.g. ``solve``, ``simulate``, ``reproduce``);
``--jobs N`` runs N commands at once.

What is recorded:

* ``uamopt solve FILE --json`` and ``uamopt compare FILE --solvers <every backend that
  solves the family> --json`` for every file of ``problems/{p1,p2,p3,p4,cpf_qp}``;
* ``uamopt simulate`` on the paper scenario, policies gradient and qp x planners lattice
  and pso x seeds 0 and 7: stdout, ``trajectories.csv``, ``events.jsonl``,
  ``slots.jsonl``, ``metrics.json``;
* ``uamopt reproduce --quick``: ``claims.json`` (and the figure data it writes);
* ``uamopt delay-bounds`` and ``uamopt channel``: stdout and every CSV/JSON written.

Figures (PNG/GIF) and ``report.md`` (which prints timings) are compared by hash but
only reported as notes: renderings are not results.
"""

from __future__ import annotations

import argparse
import functools
import hashlib
import json
import math
import os
import re
import shutil
import subprocess
import sys
import tempfile
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parent.parent
FAMILIES_DIRS = ("p1", "p2", "p3", "p4", "cpf_qp")
# Fields that hold wall-clock measurements; everything else must match exactly.
WALL_KEYS = frozenset({
    "solve_time_s", "wall_time_s", "real_time_factor", "planner_solve_time_s", "timing_s",
    "wall_s", "flight_wall_s", "elapsed_s", "setup_time_s", "run_time_s", "time_s",
    "total_time_s", "solve_times_s", "build_time_s", "machine",
    # per-slot comparison: deadlines are met or not by the clock
    "deadline_met", "deadline_rate", "sgm_time_s", "p50_time_s", "p95_time_s", "max_time_s",
})
# ...and every key or column named *_time_s (solve, build, compile, setup, OSQP times)
WALL_SUFFIX = "_time_s"
# wall-clock numbers inside printed text: a run time printed last on its line, "(12 s)"
# (uamopt reproduce: "... claims hold with the paper loop (12 s)") or "(0.9 s wall)"
# (uamopt simulate), and "(N s wall)" anywhere
WALL_TEXT = (re.compile(r"\((?:\d+(?:\.\d+)?|nan) s(?: wall)?\)$", re.MULTILINE),
             re.compile(r"\(\d+(?:\.\d+)? s wall\)"))
RESULT_EXT = {".json", ".jsonl", ".csv", ".txt", ".toml"}
NOTE_EXT = {".png", ".gif", ".md", ".svg"}
# files that hold only wall-clock measurements (uamopt.io.split_timings writes them)
WALL_FILES = frozenset({"timings.json"})
# files that hold a process id (a study's lock), not a result
PROCESS_FILES = frozenset({".uamopt.lock"})
# an output folder's manifest.json lists the size and hash of every file in it: each
# result file is compared on its own (its timings and absolute paths stripped), so those
# two are derived, not results
MANIFEST_KEYS = frozenset({"bytes", "sha256"})


def _uamopt() -> list[str]:
    exe = Path(sys.executable).with_name("uamopt")
    if exe.exists():
        return [str(exe)]
    found = shutil.which("uamopt")
    if found is None:
        sys.exit("golden: no uamopt entry point found")
    return [found]


def _backends_for(family: str) -> list[str]:
    """Every backend that claims ``family`` (asked once, at record time)."""
    code = ("import json, sys; from uamopt import backends as b; "
            "print(json.dumps({n: list(b.get(n).families) for n in b.names()}))")
    out = subprocess.run([sys.executable, "-c", code], check=True, capture_output=True,
                         text=True).stdout
    fams = json.loads(out)
    return sorted(n for n, f in fams.items() if family in f)


def jobs_to_record() -> list[dict[str, Any]]:
    """The command list: name (a folder under DIR) and argv (after ``uamopt``)."""
    jobs: list[dict[str, Any]] = []
    by_family: dict[str, list[str]] = {}
    for d in FAMILIES_DIRS:
        for f in sorted((ROOT / "problems" / d).glob("*.toml")):
            rel = f.relative_to(ROOT).as_posix()
            tag = f"{d}-{f.stem}"
            jobs.append({"name": f"solve/{tag}", "argv": ["solve", rel, "--json"]})
            fam = d
            if fam not in by_family:
                by_family[fam] = _backends_for(fam)
            jobs.append({"name": f"compare/{tag}",
                         "argv": ["compare", rel, "--solvers", ",".join(by_family[fam]),
                                  "--json"]})
    for policy in ("gradient", "qp"):
        for planner in ("lattice", "pso"):
            for seed in (0, 7):
                name = f"simulate/{policy}-{planner}-s{seed}"
                jobs.append({"name": name, "out": True,
                             "argv": ["simulate", "--policy", policy, "--planner", planner,
                                      "--seed", str(seed), "--no-progress"]})
    jobs.append({"name": "slots/quick", "out": True, "argv": ["slots", "--quick"]})
    for f in sorted((ROOT / "problems" / "studies").glob("*.toml")):
        jobs.append({"name": f"study/{f.stem}", "out": True,
                     "argv": ["study", f.relative_to(ROOT).as_posix(), "--workers", "1",
                              "--no-progress"]})
    jobs.append({"name": "reproduce/quick", "out": True,
                 "argv": ["reproduce", "--quick", "--no-progress", "--workers", "2"]})
    jobs.append({"name": "delay-bounds/default", "out": True, "argv": ["delay-bounds"]})
    jobs.append({"name": "channel/default", "out": True, "argv": ["channel"]})
    return jobs


def run_job(job: dict[str, Any], dest: Path) -> None:
    """Run one job from the repository root; stdout, exit code and --out files into dest."""
    folder = dest / job["name"]
    if folder.exists():
        shutil.rmtree(folder)
    folder.mkdir(parents=True)
    argv = list(job["argv"])
    if job.get("out"):
        argv += ["--out", str(folder / "out")]
    env = {**os.environ, "MPLBACKEND": "Agg"}
    p = subprocess.run([*_uamopt(), *argv], cwd=ROOT, capture_output=True, text=True, env=env)
    (folder / "stdout.txt").write_text(_relative(p.stdout, folder))
    (folder / "rc.txt").write_text(f"{p.returncode}\n")
    if p.stderr.strip():
        (folder / "stderr.log").write_text(p.stderr)


def _relative(text: str, folder: Path) -> str:
    # Output paths name the folder they were written into; make them comparable.
    return text.replace(str(folder), "<DIR>")


def _is_wall(key: str) -> bool:
    return key in WALL_KEYS or key.endswith(WALL_SUFFIX)


def _strip(v: Any, drop: frozenset[str] = frozenset()) -> Any:
    if isinstance(v, dict):
        return {k: _strip(x, drop) for k, x in v.items() if not (_is_wall(k) or k in drop)}
    if isinstance(v, list):
        return [_strip(x, drop) for x in v]
    return v


def _canon(v: Any) -> str:
    # allow_nan keeps NaN/inf; repr of floats is exact, so equal strings mean equal bits.
    return json.dumps(_strip(v), sort_keys=True, allow_nan=True)


def _json_docs(text: str) -> list[Any] | None:
    """stdout as JSON (one document, or one per line), else None."""
    s = text.strip()
    if not s:
        return []
    try:
        return [json.loads(s)]
    except json.JSONDecodeError:
        pass
    try:
        return [json.loads(line) for line in s.splitlines() if line.strip()]
    except json.JSONDecodeError:
        return None


def _csv_rows(text: str) -> tuple[list[str], list[list[str]]]:
    lines = text.splitlines()
    return (lines[0].split(",") if lines else []), [ln.split(",") for ln in lines[1:]]


def _compare_csv(a: str, b: str) -> str | None:
    ha, ra = _csv_rows(a)
    hb, rb = _csv_rows(b)
    if ha != hb:
        return f"header differs: {ha} vs {hb}"
    keep = [i for i, c in enumerate(ha) if not _is_wall(c)]
    if len(ra) != len(rb):
        return f"{len(ra)} rows vs {len(rb)}"
    for n, (x, y) in enumerate(zip(ra, rb)):
        if [x[i] for i in keep if i < len(x)] != [y[i] for i in keep if i < len(y)]:
            return f"row {n + 1} differs: {x} vs {y}"
    return None


def _normal(text: str, folder: Path, root: str) -> str:
    # absolute paths name the output folder and the source tree: make them comparable
    text = text.replace(str(folder), "<DIR>").replace(root, "<ROOT>")
    for pat in WALL_TEXT:
        text = pat.sub("<wall-clock>", text)
    return text


def compare_file(a: Path, b: Path, norm_a=lambda t: t, norm_b=lambda t: t) -> str | None:
    """None if equal after stripping wall-clock fields, else a one-line reason."""
    ta = norm_a(a.read_text(errors="replace"))
    tb = norm_b(b.read_text(errors="replace"))
    if a.suffix in (".json", ".jsonl") or a.name == "stdout.txt":
        da, db = _json_docs(ta), _json_docs(tb)
        if a.name == "manifest.json" and da is not None and db is not None:
            da = [_strip(d, MANIFEST_KEYS) for d in da]
            db = [_strip(d, MANIFEST_KEYS) for d in db]
        if da is not None and db is not None:
            if len(da) != len(db):
                return f"{len(da)} JSON documents vs {len(db)}"
            for n, (x, y) in enumerate(zip(da, db)):
                if _canon(x) != _canon(y):
                    return f"JSON document {n + 1} differs: {_first_diff(_strip(x), _strip(y))}"
            return None
    if a.suffix == ".csv":
        return _compare_csv(ta, tb)
    if ta != tb:
        return "text differs"
    return None


def _first_diff(x: Any, y: Any, path: str = "") -> str:
    if isinstance(x, dict) and isinstance(y, dict):
        for k in sorted(set(x) | set(y)):
            if k not in x or k not in y:
                return f"{path}.{k}: only in {'recorded' if k in x else 'new'}"
            if _canon(x[k]) != _canon(y[k]):
                return _first_diff(x[k], y[k], f"{path}.{k}")
    if isinstance(x, list) and isinstance(y, list):
        if len(x) != len(y):
            return f"{path}: length {len(x)} vs {len(y)}"
        for i, (p, q) in enumerate(zip(x, y)):
            if _canon(p) != _canon(q):
                return _first_diff(p, q, f"{path}[{i}]")
    if isinstance(x, float) and isinstance(y, float) and math.isfinite(x) and math.isfinite(y):
        return f"{path}: {x!r} vs {y!r} (diff {y - x:.3g})"
    return f"{path}: {str(x)[:120]} vs {str(y)[:120]}"


def _sha(p: Path) -> str:
    return hashlib.sha256(p.read_bytes()).hexdigest()


def compare_dirs(recorded: Path, new: Path, names: list[str], roots: tuple[str, str]
                 ) -> tuple[list[str], list[str]]:
    """(differences, notes) between the recorded and new outputs of ``names``;
    ``roots``: the source trees the two runs used."""
    diffs, notes = [], []
    for name in names:
        ra, rb = recorded / name, new / name
        na = functools.partial(_normal, folder=ra, root=roots[0])
        nb = functools.partial(_normal, folder=rb, root=roots[1])
        fa = {p.relative_to(ra) for p in ra.rglob("*") if p.is_file()}
        fb = {p.relative_to(rb) for p in rb.rglob("*") if p.is_file()} if rb.exists() else set()
        for rel in sorted(fa | fb):
            if rel.name == "stderr.log" or rel.name in WALL_FILES | PROCESS_FILES:
                continue
            tag = f"{name}/{rel}"
            if rel.suffix in NOTE_EXT:
                if rel not in fa or rel not in fb:
                    notes.append(f"{tag}: only in {'recorded' if rel in fa else 'new'}")
                elif _sha(ra / rel) != _sha(rb / rel):
                    notes.append(f"{tag}: bytes differ (figure/report, not compared)")
                continue
            if rel not in fa or rel not in fb:
                diffs.append(f"{tag}: only in {'recorded' if rel in fa else 'new'}")
                continue
            why = compare_file(ra / rel, rb / rel, na, nb)
            if why:
                diffs.append(f"{tag}: {why}")
    return diffs, notes


def _run_all(jobs: list[dict[str, Any]], dest: Path, n_jobs: int) -> None:
    def one(job: dict[str, Any]) -> None:
        run_job(job, dest)
        print(f"  done {job['name']}", flush=True)

    with ThreadPoolExecutor(max_workers=max(1, n_jobs)) as ex:
        list(ex.map(one, jobs))


def _snapshot(rev: str) -> Path:
    """A source tree and venv of git revision ``rev``: (the tree's path)."""
    sha = subprocess.run(["git", "-C", str(ROOT), "rev-parse", "--verify", f"{rev}^{{commit}}"],
                         check=True, capture_output=True, text=True).stdout.strip()
    base = Path(tempfile.gettempdir()) / f"uamopt-golden-{sha[:12]}"
    tree, venv = base / "src", base / "venv"
    if not (venv / "bin" / "uamopt").exists():
        shutil.rmtree(base, ignore_errors=True)
        tree.mkdir(parents=True)
        archive = subprocess.run(["git", "-C", str(ROOT), "archive", sha], check=True,
                                 capture_output=True).stdout
        subprocess.run(["tar", "-x", "-C", str(tree)], input=archive, check=True)
        subprocess.run([sys.executable, "-m", "venv", "--system-site-packages", str(venv)],
                       check=True)
        subprocess.run([str(venv / "bin" / "python"), "-m", "pip", "install", "-q", "--no-deps",
                        "-e", str(tree)], check=True)
    # this script, not the snapshot's copy (which may be older or absent)
    (tree / "benchmarks").mkdir(exist_ok=True)
    shutil.copy2(Path(__file__), tree / "benchmarks" / "golden.py")
    return tree


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("mode", choices=("record", "compare"))
    ap.add_argument("dir", type=Path, help="Golden folder (record: created; compare: read).")
    ap.add_argument("--only", default=None, help="Only jobs whose name contains this.")
    ap.add_argument("--jobs", type=int, default=1, help="Commands run at once.")
    ap.add_argument("--new", type=Path, default=None,
                    help="compare: keep the new outputs here (default: a temporary folder).")
    ap.add_argument("--no-run", action="store_true",
                    help="compare: do not run; compare the outputs already in --new.")
    ap.add_argument("--rev", default=None,
                    help="Run on a snapshot of this git revision (e.g. main, HEAD).")
    args = ap.parse_args(argv)
    if args.rev is not None:
        tree = _snapshot(args.rev)
        rest = [a for a in (argv if argv is not None else sys.argv[1:])]
        i = rest.index("--rev")
        del rest[i:i + 2]
        rest = [str(Path(a).resolve()) if a == str(args.dir) else a for a in rest]
        if args.new is not None:
            rest = [str(Path(a).resolve()) if a == str(args.new) else a for a in rest]
        py = tree.parent / "venv" / "bin" / "python"
        return subprocess.run([str(py), str(tree / "benchmarks" / "golden.py"), *rest],
                              cwd=tree).returncode
    golden: Path = args.dir.resolve()
    if args.mode == "record":
        golden.mkdir(parents=True, exist_ok=True)
        manifest = golden / "manifest.json"
        jobs = json.loads(manifest.read_text())["jobs"] if manifest.exists() else []
        known = {j["name"] for j in jobs}  # a re-record keeps the recorded list, adds new jobs
        jobs += [j for j in jobs_to_record() if j["name"] not in known]
        manifest.write_text(json.dumps({"root": str(ROOT), "jobs": jobs}, indent=1) + "\n")
        sel = [j for j in jobs if args.only is None or args.only in j["name"]]
        _run_all(sel, golden, args.jobs)
        print(f"recorded {len(sel)} job(s) into {golden}")
        return 0
    man = json.loads((golden / "manifest.json").read_text())
    jobs = man["jobs"]
    sel = [j for j in jobs if args.only is None or args.only in j["name"]]
    new = (args.new.resolve() if args.new else Path(tempfile.mkdtemp(prefix="golden-new-")))
    if args.no_run:  # compare outputs of an earlier run (e.g. after changing WALL_KEYS)
        new_root = json.loads((new / "manifest.json").read_text())["root"]
    else:
        new.mkdir(parents=True, exist_ok=True)
        (new / "manifest.json").write_text(json.dumps({"root": str(ROOT), "jobs": sel}) + "\n")
        _run_all(sel, new, args.jobs)
        new_root = str(ROOT)
    diffs, notes = compare_dirs(golden, new, [j["name"] for j in sel],
                                (man.get("root", str(ROOT)), new_root))
    for n in notes:
        print(f"note: {n}")
    for d in diffs:
        print(f"DIFF: {d}")
    print(f"compared {len(sel)} job(s) against {golden} (new outputs in {new}): "
          f"{'IDENTICAL' if not diffs else f'{len(diffs)} difference(s)'}")
    return 0 if not diffs else 1


if __name__ == "__main__":
    sys.exit(main())
