"""The documentation builds with warnings as errors, executing every docs example.

``python -m sphinx -W --keep-going -b html docs OUT``: myst-parser reads the Markdown
pages, autodoc the API reference, sphinx-gallery executes each script of
``docs/examples/`` (``reproduce_quick.py`` with the ``TINY`` profile). About 30 s on
2 cores. Skipped when the ``docs`` extra is not installed.
"""

from __future__ import annotations

import hashlib
import importlib.util
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

DOCS = Path(__file__).resolve().parents[1] / "docs"
NEEDED = ("sphinx", "myst_parser", "sphinx_gallery")
MISSING = [m for m in NEEDED if importlib.util.find_spec(m) is None]

# Error boxes that a build with -W still lets through, as they appear in the built HTML:
# docutils' system messages and unresolved references, Furo's red "table of contents"
# box (its CSS flags every ``.. contents::`` without the escape class), a gallery
# example's traceback.
ERROR_BOXES = {
    "docutils system message": re.compile(r'class="system-message'),
    "unresolved reference": re.compile(r'class="problematic'),
    "Furo table-of-contents error": re.compile(
        r'class="contents(?![^"]*this-will-duplicate-information-and-it-is-still-useful-here)'),
    "example traceback": re.compile(r"Traceback \(most recent call last\)"),
}


def error_boxes(html_dir: Path) -> list[str]:
    """``page: what`` for every error box in the built site."""
    found = []
    for page in sorted(html_dir.rglob("*.html")):
        text = page.read_text(encoding="utf-8")
        found += [f"{page.relative_to(html_dir)}: {what}" for what, pat in ERROR_BOXES.items()
                  if pat.search(text)]
    return found


def test_error_box_detector(tmp_path: Path) -> None:
    """The detector finds each kind of box (so a clean site means something)."""
    samples = {
        "a.html": '<div class="system-message"><p class="system-message-title">',
        "b.html": '<a class="problematic" href="#id1">`x`_</a>',
        "c.html": '<nav class="contents local" id="modules">',
        "d.html": "<pre>Traceback (most recent call last):</pre>",
        "ok.html": '<nav class="contents this-will-duplicate-information-and-it-is-still-useful-here">',
    }
    for name, text in samples.items():
        (tmp_path / name).write_text(text)
    assert [s.split(":")[0] for s in error_boxes(tmp_path)] == ["a.html", "b.html", "c.html",
                                                                   "d.html"]


@pytest.mark.skipif(bool(MISSING), reason=f"docs dependencies not installed ({', '.join(MISSING)}): "
                    "python -m pip install -e '.[docs]'")
def test_docs_build_without_warnings(tmp_path: Path) -> None:
    env = {**os.environ, "MPLBACKEND": "Agg", "UAMOPT_EXAMPLE_OUT": str(tmp_path / "examples")}
    proc = subprocess.run(
        [sys.executable, "-m", "sphinx", "-W", "--keep-going", "-b", "html",
         "-d", str(tmp_path / "doctrees"), str(DOCS), str(tmp_path / "html")],
        capture_output=True, text=True, env=env, timeout=900,
    )
    assert proc.returncode == 0, proc.stdout[-4000:] + proc.stderr[-8000:]
    html = tmp_path / "html"
    for page in ("index", "assumptions", "api", "auto_examples/index"):
        assert (html / f"{page}.html").is_file(), page
    examples = sorted(p.stem for p in (DOCS / "examples").glob("*.py"))
    assert {"solve_one_instance", "compare_solvers", "per_slot_study", "simulate_and_plot",
            "delay_bounds", "reproduce_quick"} <= set(examples)
    for name in examples:  # each example's page carries its executed output
        text = (html / "auto_examples" / f"{name}.html").read_text()
        assert "sphx-glr-script-out" in text, f"{name}: no executed output"
        assert "sphx-glr-single-img" in text or "sphx-glr-multi-img" in text, \
            f"{name}: draws no figure"
    assert error_boxes(html) == []
    # every gallery card has its own thumbnail: drawn by its example, none alike
    thumbs = {name: html / "_images" / f"sphx_glr_{name}_thumb.png" for name in examples}
    digests = {name: hashlib.sha256(p.read_bytes()).hexdigest() for name, p in thumbs.items()}
    assert len(set(digests.values())) == len(examples), digests
    # formulas are rendered as math (MathJax), not shown as code
    for page in ("channel", "netcalc", "safety-kinematics"):
        assert 'class="math' in (html / f"{page}.html").read_text(), f"{page}: no math"
