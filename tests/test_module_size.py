"""No module over ~500 lines without a reason written at its top (DESIGN: one job per module)."""

from __future__ import annotations

from pathlib import Path

PKG = Path(__file__).resolve().parents[1] / "uamopt"
LIMIT = 500


def test_long_modules_say_why() -> None:
    bad = []
    for p in sorted(PKG.rglob("*.py")):
        text = p.read_text(encoding="utf-8")
        if text.count("\n") > LIMIT and "Size: over 500 lines on purpose" not in text[:2000]:
            bad.append(f"{p.relative_to(PKG.parent)}: {text.count(chr(10))} lines")
    assert not bad, "modules over 500 lines with no reason at the top:\n" + "\n".join(bad)
