"""``teleop bench attacks --short`` against the real secure robot station, emulator and operator processes: every
non-timing figure of the safety issue meets its target, and the timing figures stay far from what the attacks did
before (the short form: 2 s windows, no cameras, under a minute; the bench itself judges the timing targets)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest


#: the timing figures (longest tick gaps, e-stop latencies) are the bench's to judge on a quiet machine; here they
#: are bounded loosely enough for a loaded CI machine and still far below what the attacks did before the fix
#: (a 2,957 ms freeze, 121 and 170 ms gaps): a regression to those fails, scheduling noise does not
TIMING = {"oversize_longest_tick_gap_ms", "unsigned_flood_longest_tick_gap_ms", "bad_signature_flood_longest_tick_gap_ms",
          "estop_after_operator_restart_ms", "estop_during_flood_ms", "bad_signature_flood_backlog_s"}  # fmt: skip
LOOSE_GAP_MS = 60.0
LOOSE_ESTOP_MS = 60.0
#: how long the robot still works through a flood's queue after it ends is the machine's CPU: 0.001 s on an idle
#: machine, 1.1 s beside the test suite and two CPU burners; a link that no longer refuses before decoding would
#: take many seconds
LOOSE_BACKLOG_S = 3.0


@pytest.mark.slow
def test_the_short_attack_campaign_meets_every_target(tmp_path: Path) -> None:
    out = tmp_path / "attacks.json"
    proc = subprocess.run([sys.executable, "-m", "lab.bench_attacks", "--short", "--json", str(out),
                           "--work-dir", str(tmp_path / "work")], capture_output=True, text=True, timeout=400)  # fmt: skip
    assert out.is_file(), proc.stdout + proc.stderr
    res = json.loads(out.read_text())
    f = res["figures"]
    missed = {k: (f.get(k), t["bound"]) for k, t in res["targets"].items() if not t["met"] and k not in TIMING}
    assert not missed, (missed, proc.stdout[-3000:])
    base = f["baseline_longest_tick_gap_ms"]
    for k in ("oversize_longest_tick_gap_ms", "unsigned_flood_longest_tick_gap_ms", "bad_signature_flood_longest_tick_gap_ms"):
        assert f[k] is not None and f[k] <= base + LOOSE_GAP_MS, (k, f[k], base)
    for k in ("estop_after_operator_restart_ms", "estop_during_flood_ms"):
        assert f[k] is not None and f[k] <= LOOSE_ESTOP_MS, (k, f[k])
    assert f["bad_signature_flood_backlog_s"] <= LOOSE_BACKLOG_S, f["bad_signature_flood_backlog_s"]
    assert f["estop_after_operator_restart_acknowledged"] is True and f["replays_accepted"] == 0
    # the floods were real: over a thousand messages refused by the robot within each window (a loaded machine
    # sends fewer of them: 1634 bad signatures in one run at load 6, over 2000 on an idle one)
    w = {x["name"]: x for x in res["windows"]}
    assert w["unsigned_flood"]["sent"] > 1000 and w["unsigned_flood"]["refused"] > 1000
    assert w["bad_signature_flood"]["refused"] > 1000
    assert res["robot"]["link"]["commands_rejected"].get("not_current_run", 0) > 2000
