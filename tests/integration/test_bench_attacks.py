"""``teleop bench attacks --short`` against the real secure robot station, emulator and operator processes: every
figure of the safety issue meets its target (the short form: 2 s windows, no cameras, under a minute)."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest


@pytest.mark.slow
def test_the_short_attack_campaign_meets_every_target(tmp_path: Path) -> None:
    out = tmp_path / "attacks.json"
    proc = subprocess.run([sys.executable, "-m", "lab.bench_attacks", "--short", "--json", str(out),
                           "--work-dir", str(tmp_path / "work")], capture_output=True, text=True, timeout=400)  # fmt: skip
    assert out.is_file(), proc.stdout + proc.stderr
    res = json.loads(out.read_text())
    missed = {k: (res["figures"].get(k), t["bound"]) for k, t in res["targets"].items() if not t["met"]}
    assert not missed, (missed, proc.stdout[-3000:])
    assert proc.returncode == 0
    f = res["figures"]
    assert f["estop_after_operator_restart_acknowledged"] is True and f["replays_accepted"] == 0
    # the floods were real: thousands of messages refused by the robot within their windows
    w = {x["name"]: x for x in res["windows"]}
    assert w["unsigned_flood"]["sent"] > 2000 and w["unsigned_flood"]["refused"] > 2000
    assert w["bad_signature_flood"]["refused"] > 2000
    assert res["robot"]["link"]["commands_rejected"].get("not_current_run", 0) > 2000
