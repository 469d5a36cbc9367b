"""The console's status: station events, e-stop progress, the newest telemetry and the input being sent."""

from __future__ import annotations

import json

import numpy as np

from operator_station.console.state import ConsoleState
from operator_station.inputs.browser import BrowserInput
from operator_station.inputs.browser_pose import BrowserPoseMapper
from operator_station.view_compositor import OverlayInfo
from shared.channels import CHANNEL_INDEX, N_CHANNELS
from shared.messages import Telemetry


class _Clock:
    def __init__(self) -> None:
        self.t = 5_000_000_000

    def __call__(self) -> int:
        return self.t


def _telemetry(ref: np.ndarray, estop: str) -> Telemetry:
    return Telemetry(seq=7, t_robot_ns=1, joint_names=("a",), joint_positions=np.zeros(1), l_hand=np.array([0.1, 0.2, 0.5]),
                     r_hand=np.array([0.1, -0.2, 0.5]), com=np.zeros(3), reference=ref, reference_source="delayed",
                     info={"mode": "estop", "estop": estop})  # fmt: skip


def test_the_status_follows_the_session() -> None:
    clock = _Clock()
    src = BrowserInput(now_ns=clock)
    st = ConsoleState(overlay=lambda: OverlayInfo(round_trip_s=1.5, playout_latency_ms=750.0), source=src, now_ns=clock)
    s = st.status()
    assert s["robot"]["telemetry"] is None and s["estop"] == {"requested": None, "pending": None, "last_ack": None}
    assert s["overlay"]["round_trip_s"] == 1.5 and s["input"]["held"] is None
    st.on_event("robot", {"mode": "running", "estop": "clear", "presence": "running"})
    st.on_estop_request(True)
    st.on_event("estop_sent", {"engage": True, "seq": 0, "sent": 1})
    st.on_event("estop_sent", {"engage": True, "seq": 1, "sent": 2})
    s = st.status()
    assert s["robot"]["mode"] == "running" and s["estop"]["requested"] is True
    assert s["estop"]["pending"] == {"engage": True, "sent": 2}
    ref = np.zeros(N_CHANNELS)
    ref[CHANNEL_INDEX["r_hand_x"]] = 0.25
    st.on_telemetry(_telemetry(ref, "stopping"), 0)
    clock.t += 200_000_000
    st.on_event("estop_ack", {"engage": True, "ack_ms": 42.0, "robot_estop": "stopping"})
    s = st.status()
    assert s["estop"]["pending"] is None and s["estop"]["last_ack"] == {"engage": True, "ack_ms": 42.0, "robot_estop": "stopping"}
    assert s["robot"]["estop"] == "stopping" and s["robot"]["mode"] == "estop"  # telemetry is newer than events
    assert s["robot"]["telemetry"]["r_hand_ref"][0] == 0.25 and abs(s["robot"]["telemetry_age_s"] - 0.2) < 1e-9
    m = BrowserPoseMapper()
    src.connect(1)
    src.submit(1, json.dumps({"type": "input", "seq": 3, "source": "pointer", "l_hand": m.rest_l_hand.tolist(),
                              "r_hand": m.rest_r_hand.tolist(), "waist_dz_m": 0.0, "torso_pitch_rad": 0.0}))  # fmt: skip
    clock.t += 30_000_000
    held = st.status()["input"]["held"]
    assert held["seq"] == 3 and held["source"] == "pointer" and abs(held["age_ms"] - 30.0) < 1e-9
    assert abs(held["command"]["r_hand_x"] - m.rest_r_hand[0]) < 1e-9
    json.dumps(st.status())  # JSON-able
