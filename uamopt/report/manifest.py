"""What a run wrote: ``manifest.json`` and a ``README.md`` beside every output set.

Every command that writes into ``--out DIR`` runs inside :func:`recording`. On success
it writes

* ``manifest.json``: the command, the uamopt version, every file the run wrote (path
  relative to ``DIR``, bytes, sha256) and the files it found in ``DIR`` but did not
  write (``stale``: left from an earlier run, or ``kept`` for a resumed study);
* ``README.md``: for each table the run wrote, its section of the data dictionary
  (``docs/outputs.md``, shipped in the package), so the folder explains itself.

A file counts as written when it is new or its modification time or size changed
during the run. Nothing is written when the run fails (bad input leaves no folder).
"""

from __future__ import annotations

import hashlib
import logging
import re
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path

from uamopt.io import atomic_write_json, atomic_write_text

MANIFEST = "manifest.json"
README = "README.md"
#: the data dictionary, shipped (a symlink to docs/outputs.md in the source tree)
DICTIONARY = Path(__file__).resolve().parents[1] / "data" / "outputs.md"
_TABLES = (".csv", ".json", ".jsonl")


@dataclass
class Record:
    """Filled by :func:`recording`: what the run wrote and what it found."""

    out: Path
    command: str
    written: list[str] = field(default_factory=list)
    untouched: list[str] = field(default_factory=list)


def _snapshot(out: Path) -> dict[str, tuple[int, int]]:
    if not out.is_dir():
        return {}
    return {p.relative_to(out).as_posix(): (p.stat().st_mtime_ns, p.stat().st_size)
            for p in out.rglob("*") if p.is_file()}


def _sha256(p: Path) -> str:
    h = hashlib.sha256()
    with p.open("rb") as fh:
        for chunk in iter(lambda: fh.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def sections(names: list[str], text: str | None = None) -> list[str]:
    """The data-dictionary sections (Markdown) that describe the files ``names``."""
    text = DICTIONARY.read_text(encoding="utf-8") if text is None else text
    parts = re.split(r"(?m)^(?=#{2,3} )", text)
    out = []
    for part in parts:
        head = part.splitlines()[0] if part else ""
        if not head.startswith("### "):
            continue
        for pat in re.findall(r"`([^`]+)`", head):
            rx = re.compile(".*".join(re.escape(s) for s in pat.split("*")) + r"\Z")
            if any(rx.match(n) or rx.match(n.rsplit("/", 1)[-1]) for n in names):
                out.append(part.strip() + "\n")
                break
    return out


@contextmanager
def recording(out_dir: Path, command: str, *, resumable: bool = False) -> Iterator[Record]:
    """Run a command's writers inside; then write the manifest and the README.

    ``resumable``: files found and not rewritten are the run's own earlier results
    (``kept``), not stale ones.
    """
    out = Path(out_dir)
    before = _snapshot(out)
    rec = Record(out, command)
    yield rec
    if not out.is_dir():
        return
    after = _snapshot(out)
    own = {MANIFEST, README}
    rec.written = sorted(n for n, st in after.items() if n not in own and before.get(n) != st)
    rec.untouched = sorted(n for n in after if n not in own and n not in rec.written)
    from uamopt._version import __version__

    atomic_write_json(out / MANIFEST, {
        "command": command,
        "uamopt_version": __version__,
        "files": [{"path": n, "bytes": (out / n).stat().st_size, "sha256": _sha256(out / n)}
                  for n in rec.written],
        ("kept" if resumable else "stale"): rec.untouched,
    })
    tables = [n for n in rec.written + (rec.untouched if resumable else [])
              if Path(n).suffix in _TABLES]
    text = DICTIONARY.read_text(encoding="utf-8")
    how = text.split("\n## ", 1)[0].split("\n", 1)[-1].strip()  # the "how to read" part
    body = [f"# Output of `{command}`\n",
            f"Written by uamopt {__version__}. `{MANIFEST}` lists every file of this run "
            "(size, sha256). The columns of each table, their units and codes, from the "
            "data dictionary (docs/outputs.md):\n", how + "\n"]
    atomic_write_text(out / README, "\n".join(body + sections(tables, text)))
    if rec.untouched and not resumable:
        shown = ", ".join(rec.untouched[:5]) + (" ..." if len(rec.untouched) > 5 else "")
        logging.getLogger("uamopt").warning(
            "%d file(s) in %s are from an earlier run (not written now; listed as stale "
            "in %s): %s", len(rec.untouched), out, MANIFEST, shown)
