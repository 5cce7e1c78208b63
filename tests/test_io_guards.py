"""uamopt.io guards: the --out check, timings apart from results, solver chatter off stdout."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
from conftest import folder_lock_held

from uamopt.errors import InputError
from uamopt.io import check_out_dir, split_timings


def test_out_dir_accepts_new_and_existing_folders(tmp_path: Path) -> None:
    assert check_out_dir(tmp_path / "a" / "b") == tmp_path / "a" / "b"
    assert not (tmp_path / "a").exists()  # checked, not created
    assert check_out_dir(tmp_path) == tmp_path
    assert list(tmp_path.iterdir()) == []  # the write probe leaves nothing


@pytest.mark.parametrize("case", ["under-a-file", "is-a-file", "dangling", "long-name",
                                  "unwritable"])
def test_out_dir_refusals(tmp_path: Path, case: str) -> None:
    f = tmp_path / "file"
    f.write_text("keep")
    out = {"under-a-file": f / "sub" / "out", "is-a-file": f,
           "dangling": tmp_path / "link", "long-name": tmp_path / ("x" * 300),
           "unwritable": Path("/proc/uamopt-out")}[case]
    if case == "dangling":
        out.symlink_to(tmp_path / "missing")
    with pytest.raises(InputError) as exc:
        check_out_dir(out)
    assert "--out" in str(exc.value) and "\n" not in str(exc.value)
    assert f.read_text() == "keep"


def test_split_timings_moves_every_timing_and_keeps_the_rest() -> None:
    m = {"ipr": 0.5, "run": {"seed": 0, "wall_time_s": 1.2, "real_time_factor": 9.0,
                             "planner_solve_time_s": 0.1},
         "slots": [{"k": 0, "solve_time_s": 0.01}, {"k": 1, "solve_time_s": 0.02}]}
    res, tim = split_timings(m)
    assert res == {"ipr": 0.5, "run": {"seed": 0}, "slots": [{"k": 0}, {"k": 1}]}
    assert tim == {"run": {"wall_time_s": 1.2, "real_time_factor": 9.0,
                           "planner_solve_time_s": 0.1},
                   "slots": [{"solve_time_s": 0.01}, {"solve_time_s": 0.02}]}
    assert "time" not in json.dumps(res)


def test_stdout_to_stderr_catches_c_level_output(tmp_path: Path) -> None:
    code = ("import os, sys\nfrom uamopt.io import stdout_to_stderr\n"
            "with stdout_to_stderr():\n    print('py chatter')\n    os.write(1, b'fd chatter\\n')\n"
            "    import ctypes; ctypes.CDLL(None).printf(b'c chatter\\n')\n"
            "print('{\"ok\": 1}')\n")
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=60, env={**os.environ, "PYTHONUNBUFFERED": "1"})
    assert res.returncode == 0, res.stderr
    assert json.loads(res.stdout) == {"ok": 1}
    assert all(w in res.stderr for w in ("py chatter", "fd chatter", "c chatter"))


def test_temp_files_are_recognised(tmp_path: Path) -> None:
    from uamopt.io import TEMP_PREFIX, atomic_write, is_temp

    seen: list[Path] = []
    atomic_write(tmp_path / "study.json", lambda p: (seen.append(p), p.write_text("{}")))
    assert seen and seen[0].name.startswith(TEMP_PREFIX) and is_temp(seen[0])
    assert is_temp(tmp_path / ".study.json.ab12cd.json")  # an older version's name
    assert not is_temp(tmp_path / "study.json") and not is_temp(tmp_path / "cases")


def test_folder_lock_refuses_a_second_holder(tmp_path: Path) -> None:
    from uamopt.io import folder_lock

    with folder_lock_held(tmp_path) as proc:
        with pytest.raises(InputError, match=f"pid {proc.pid}"):
            with folder_lock(tmp_path):
                pass
    with folder_lock(tmp_path):  # a killed holder leaves no stale lock
        pass
