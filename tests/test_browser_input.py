"""The browser input source: message checks, the mapping to robot commands, holding, control and timeouts."""

from __future__ import annotations

import json

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from operator_station.inputs.browser import BrowserInput, BrowserInputConfig
from operator_station.inputs.browser_messages import EStopMessage, InputMessage, parse_message
from operator_station.inputs.browser_pose import BrowserPoseMapper
from operator_station.retargeting import Retargeting
from shared.channels import CHANNEL_INDEX, validate_command_vector
from shared.errors import DecodeError

MAPPER = BrowserPoseMapper()


def _pointer(seq: int, l_hand=None, r_hand=None, dz: float = 0.0, pitch: float = 0.0) -> str:
    lh = MAPPER.rest_l_hand if l_hand is None else l_hand
    rh = MAPPER.rest_r_hand if r_hand is None else r_hand
    return json.dumps({"type": "input", "seq": seq, "source": "pointer", "l_hand": list(map(float, lh)),
                       "r_hand": list(map(float, rh)), "waist_dz_m": dz, "torso_pitch_rad": pitch})


def _hand(cmd: np.ndarray, side: str) -> np.ndarray:
    return np.array([cmd[CHANNEL_INDEX[f"{side}_hand_{a}"]] for a in "xyz"])


class _Clock:
    def __init__(self) -> None:
        self.t = 1_000_000_000

    def __call__(self) -> int:
        return self.t


def test_valid_messages_parse_to_frozen_samples() -> None:
    m = parse_message(_pointer(3, dz=-0.05, pitch=0.2))
    assert isinstance(m, InputMessage) and m.seq == 3 and m.source == "pointer"
    assert m.waist_dz_m == -0.05 and m.torso_pitch_rad == 0.2
    assert m.l_hand is not None and not m.l_hand.flags.writeable
    assert parse_message('{"type": "estop", "engage": true}') == EStopMessage(True)
    assert parse_message('{"type": "estop", "engage": false}') == EStopMessage(False)
    xr = {"type": "input", "seq": 1, "source": "xr", "head": np.eye(4).ravel().tolist(), "l_grip": None,
          "r_grip": np.eye(4).ravel().tolist()}
    m = parse_message(json.dumps(xr))
    assert isinstance(m, InputMessage) and m.l_grip is None and m.r_grip is not None


@pytest.mark.parametrize(
    "raw, reason",
    [
        (b'{"type": "estop", "engage": true}', "binary"),
        ("x" * 5000, "oversized"),
        ("{not json", "json"),
        ("[1, 2]", "schema"),
        ('{"type": "launch"}', "type"),
        ('{"type": "estop", "engage": 1}', "schema"),
        (_pointer(1).replace('"pointer"', '"mouse"'), "schema"),
        (_pointer(1)[:-1] + ', "extra": 1}', "schema"),
        (_pointer(1).replace('"waist_dz_m": 0.0', '"waist_dz_m": NaN'), "nan"),
        (_pointer(1).replace('"waist_dz_m": 0.0', '"waist_dz_m": 0.5'), "range"),
        (_pointer(1).replace('"torso_pitch_rad": 0.0', '"torso_pitch_rad": "0"'), "schema"),
        (_pointer(1, r_hand=[5.0, 0.0, 0.5]), "range"),
        (_pointer(-1), "schema"),
        (json.dumps({"type": "input", "seq": 1, "source": "xr", "head": (2 * np.eye(4)).ravel().tolist()}), "range"),
        (json.dumps({"type": "input", "seq": 1, "source": "xr", "head": [0.0] * 15}), "schema"),
    ],
)
def test_bad_messages_are_refused_with_their_reason(raw, reason) -> None:  # type: ignore[no-untyped-def]
    with pytest.raises(DecodeError) as e:
        parse_message(raw)
    assert e.value.reason == reason and str(e.value)


@settings(max_examples=150, deadline=None)
@given(st.one_of(st.text(max_size=300), st.binary(max_size=300),
                 st.recursive(st.none() | st.booleans() | st.floats() | st.integers() | st.text(max_size=8),
                              lambda c: st.lists(c, max_size=5) | st.dictionaries(st.text(max_size=8), c, max_size=5),
                              max_leaves=20).map(json.dumps)))  # fmt: skip
def test_no_message_raises_anything_but_a_decode_error(raw) -> None:  # type: ignore[no-untyped-def]
    try:
        m = parse_message(raw)
    except DecodeError:
        return
    if isinstance(m, InputMessage):  # whatever was accepted maps to a command the robot would accept
        validate_command_vector(MAPPER.command(m))


def test_reachable_pointer_targets_are_the_robots_hand_references() -> None:
    """Retargeting keeps a reachable robot-space target where it is (the inverse hand map, then R)."""
    rest = MAPPER.rest_command()
    assert np.allclose(_hand(rest, "l"), MAPPER.rest_l_hand, atol=1e-9)
    assert np.allclose(_hand(rest, "r"), MAPPER.rest_r_hand, atol=1e-9)
    target = MAPPER.rest_r_hand + np.array([0.06, 0.04, 0.05])
    cmd = MAPPER.pointer_command(MAPPER.rest_l_hand, target, 0.0, 0.0)
    assert np.allclose(_hand(cmd, "r"), target, atol=1e-9)
    validate_command_vector(cmd)


def test_waist_and_lean_reach_their_channels_and_far_targets_are_clamped_to_reach() -> None:
    rt = Retargeting()
    cmd = MAPPER.pointer_command(MAPPER.rest_l_hand, MAPPER.rest_r_hand, -0.05, 0.3)
    assert cmd[CHANNEL_INDEX["waist_z"]] == pytest.approx(rt.config.robot_waist_nominal_m - 0.05, abs=1e-9)
    assert cmd[CHANNEL_INDEX["torso_pitch"]] == pytest.approx(0.3, abs=1e-9)
    far = np.array([0.85, -0.8, 1.3])
    cmd = MAPPER.pointer_command(MAPPER.rest_l_hand, far, 0.0, 0.0)
    _, rs = rt.robot_shoulders(cmd[CHANNEL_INDEX["waist_z"]], 0.0, 0.0, 0.0)
    assert np.linalg.norm(_hand(cmd, "r") - rs) <= rt.config.reach_max_m + 1e-9


def _xr_pose(p_xr, yaw_rad: float = 0.0) -> list[float]:
    T = np.eye(4)
    c, s = np.cos(yaw_rad), np.sin(yaw_rad)
    T[:3, :3] = [[c, 0, s], [0, 1, 0], [-s, 0, c]]  # about the XR up axis (y): > 0 turns to the left
    T[:3, 3] = p_xr
    return T.T.ravel().tolist()  # column-major, as XRRigidTransform.matrix


def test_xr_grips_and_head_move_the_robot_the_way_the_person_moves() -> None:
    body = MAPPER.body
    eyes = body.eyes(body.pelvis(0.0, 0.0), 0.0, 0.0, 0.0)
    head = [-eyes[1], eyes[2], -eyes[0]]  # human (x fwd, y left, z up) -> XR (x right, y up, z back)

    def cmd(r_grip, head_yaw=0.0):
        m = parse_message(json.dumps({"type": "input", "seq": 1, "source": "xr", "head": _xr_pose(head, head_yaw),
                                      "l_grip": None, "r_grip": _xr_pose(r_grip)}))
        assert isinstance(m, InputMessage)
        return MAPPER.command(m)

    base = cmd([0.2, 1.0, -0.3])
    assert abs(base[CHANNEL_INDEX["torso_pitch"]]) < 0.02  # standing straight
    assert base[CHANNEL_INDEX["waist_z"]] == pytest.approx(Retargeting().config.robot_waist_nominal_m, abs=0.01)
    forward, left, up = cmd([0.2, 1.0, -0.4]), cmd([0.1, 1.0, -0.3]), cmd([0.2, 1.1, -0.3])
    assert _hand(forward, "r")[0] > _hand(base, "r")[0]
    assert _hand(left, "r")[1] > _hand(base, "r")[1]
    assert _hand(up, "r")[2] > _hand(base, "r")[2]
    assert cmd([0.2, 1.0, -0.3], head_yaw=0.3)[CHANNEL_INDEX["neck_yaw"]] == pytest.approx(0.3, abs=1e-6)
    # an untracked left grip keeps the left hand in the ready pose
    assert np.allclose(_hand(base, "l"), MAPPER.rest_l_hand, atol=1e-6)


def test_the_newest_input_is_held_until_it_times_out_or_the_page_disconnects() -> None:
    clock = _Clock()
    src = BrowserInput(BrowserInputConfig(input_timeout_s=0.2), now_ns=clock)
    assert src.sample(0) is None
    assert src.connect(1) is True and src.connect(2) is False  # one page controls, the other watches
    target = MAPPER.rest_r_hand + np.array([0.05, 0.0, 0.0])
    assert src.submit(1, _pointer(5, r_hand=target)) is not None
    held = src.sample(0)
    assert held is not None and np.allclose(_hand(held, "r"), target)
    assert src.last_sampled() is not None and src.last_sampled().seq == 5
    assert src.submit(1, _pointer(4)) is None  # older than the held one
    assert src.submit(2, _pointer(9)) is None  # not the controlling page
    assert src.submit(1, "garbage") is None
    clock.t += 150_000_000
    assert src.sample(0) is held  # held, not interpolated, while fresh
    clock.t += 100_000_000
    assert src.sample(0) is None and src.last_sampled() is None  # 250 ms without a message: nothing to send
    assert src.submit(1, _pointer(6)) is not None and src.sample(0) is not None
    src.disconnect(1)
    assert src.sample(0) is None  # the tab closed: commands stop at once
    assert src.connect(2) is True  # the other page may take over
    c = src.stats()
    assert c["refused_stale_seq"] == 1 and c["refused_not_controller"] == 1 and c["refused_json"] == 1
    assert c["accepted"] == 2 and c["input_timeouts"] == 1 and c["input_lost"] == 1
    assert not src.finished


def test_the_registry_builds_the_browser_source() -> None:
    from operator_station.inputs import make_source

    import operator_station.inputs.browser  # noqa: F401

    src = make_source("browser", input_timeout_s=0.3, rest_s=5.0)
    assert isinstance(src, BrowserInput) and src.config.input_timeout_s == 0.3


def test_the_fast_pointer_map_agrees_with_the_full_retargeting() -> None:
    """Second implementation as the oracle: the cached-posture map equals human posture + R on every sample,
    reachable or clamped targets, raised or lowered waist, any lean."""
    m = BrowserPoseMapper()
    rng = np.random.default_rng(7)
    for _ in range(200):
        lh = m.rest_l_hand + rng.uniform(-0.4, 0.4, 3)
        rh = m.rest_r_hand + rng.uniform(-0.4, 0.4, 3)
        dz, pitch = float(rng.uniform(-0.15, 0.05)), float(rng.choice([-0.3, 0.0, 0.25, 0.8]))
        full = m.pointer_command(lh, rh, dz, pitch)
        assert np.allclose(m.pointer_command_fast(lh, rh, dz, pitch), full, atol=1e-12, rtol=0)
