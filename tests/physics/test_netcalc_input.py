"""Bad [netcalc] input: one line naming the file and the field."""

from __future__ import annotations

from pathlib import Path

import pytest

from uamopt import scenario
from uamopt.errors import InputError

HEAD = 'schema = "uamopt.problem/1"\nfamily = "netcalc"\n[netcalc]\n'

BAD = [
    ("negative-rate", "rate_direct_mbps = -40.0\n", "netcalc.rate_direct_mbps", "greater than 0"),
    ("zero-omni-rate", "rate_omni_mbps = 0.0\n", "netcalc.rate_omni_mbps", "greater than 0"),
    ("negative-size", "packet_size_mb = -1.0\n", "netcalc.packet_size_mb", "greater than 0"),
    ("negative-message", "control_message_mb = -3.0\n", "netcalc.control_message_mb", "greater than 0"),
    ("p-zero", "success_probability = 0.0\n", "netcalc.success_probability", "greater than 0"),
    ("p-above-one", "success_probability = 1.5\n", "netcalc.success_probability", "less than or equal to 1"),
    ("ttl-zero", "ttl_rts_s = 0.0\n", "netcalc.ttl_rts_s", "greater than 0"),
    ("ttl-negative", "ttl_rtr_s = -0.05\n", "netcalc.ttl_rtr_s", "greater than 0"),
    ("empty-loads", "loads_mbps = []\n", "netcalc.loads_mbps", "empty"),
    ("negative-load", "loads_mbps = [1.0, -2.0]\n", "netcalc.loads_mbps", "greater than 0"),
    ("old-and-new-name", "loads_mb = [1.0]\nloads_mbps = [2.0]\n", "netcalc.loads_mb",
     "old name of loads_mbps"),
    ("unknown-model", "service_model = 'fast'\n", "netcalc.service_model", "corrected"),
    ("target-off-grid", "delay_target_s = 9.0\n", "netcalc.delay_target_s", "beyond"),
]


@pytest.mark.parametrize("name,body,field,words", BAD, ids=[b[0] for b in BAD])
def test_bad_netcalc_input(tmp_path: Path, name: str, body: str, field: str, words: str) -> None:
    f = tmp_path / f"{name}.toml"
    f.write_text(HEAD + body)
    with pytest.raises(InputError) as info:
        scenario.load(f)
    msg = str(info.value)
    assert "\n" not in msg
    assert msg.startswith(f"{f}: {field}"), msg
    assert words in msg, msg


def test_problem_files_load() -> None:
    root = Path(__file__).resolve().parents[2] / "problems" / "netcalc"
    assert scenario.load(root / "paper.toml").netcalc == scenario.default().netcalc
    assert scenario.load(root / "paper-service-model.toml").netcalc.service_model == "paper"


def test_old_name_of_the_loads_is_read(tmp_path: Path) -> None:
    """``loads_mb`` (0.1) is read as ``loads_mbps``: an old file keeps working."""
    f = tmp_path / "old.toml"
    f.write_text(HEAD + "loads_mb = [5.0, 10.0]\n")
    assert scenario.load(f).netcalc.loads_mbps == (5.0, 10.0)
