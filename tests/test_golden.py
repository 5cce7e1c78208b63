"""benchmarks/golden.py's wall-clock filter: run times printed in text are not compared,
everything else on the same line is."""

from __future__ import annotations

import importlib.util
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _golden():
    spec = importlib.util.spec_from_file_location("golden", ROOT / "benchmarks" / "golden.py")
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


REPRODUCE = ("{{d}}/report.md: 6 of 6 claims hold with the consistent loop; "
             "{n} of 6 claims hold with the paper loop ({t} s)\n")
SIMULATE = ("flew 'paper' for 30 s: 10 aircraft, policy gradient, seed 0 ({t} s wall)\n"
            "conflicts 0 (longest {c} s), layer switches 0 of 0 started\n"
            "mean data rate 70.0 Mb/s: +0.7% over the same flight with --planner none, "
            "69.5 Mb/s, flown too for it ({t} s wall)\n")


def _compare(tmp_path: Path, a: str, b: str) -> str | None:
    """compare_file on two stdout.txt holding ``a`` and ``b`` ("{d}": their folder)."""
    g = _golden()
    base = Path(str(tmp_path / "run"))
    k = 0
    while base.with_name(f"run{k}").exists():
        k += 1
    base = base.with_name(f"run{k}")
    fa, fb = base / "a" / "stdout.txt", base / "b" / "stdout.txt"
    for f, text in ((fa, a), (fb, b)):
        f.parent.mkdir(parents=True)
        f.write_text(text.format(d=f.parent))
    return g.compare_file(fa, fb, lambda t: g._normal(t, fa.parent, "/ra"),
                          lambda t: g._normal(t, fb.parent, "/rb"))


def test_run_times_in_text_are_not_compared(tmp_path):
    assert _compare(tmp_path, REPRODUCE.format(n=5, t=123), REPRODUCE.format(n=5, t=98)) is None
    assert _compare(tmp_path, SIMULATE.format(t="0.9", c="0.0"),
                    SIMULATE.format(t="12.5", c="0.0")) is None


def test_results_next_to_run_times_are_compared(tmp_path):
    # the claims verdict and a duration that is a result (not a run time) still count
    assert _compare(tmp_path, REPRODUCE.format(n=5, t=123),
                    REPRODUCE.format(n=4, t=123)) == "text differs"
    assert _compare(tmp_path, SIMULATE.format(t="0.9", c="0.0"),
                    SIMULATE.format(t="0.9", c="1.5")) == "text differs"
