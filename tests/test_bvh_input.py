"""BVH input: parser, forward kinematics with known answers, the MVN-export mapping, malformed files, playback."""

from __future__ import annotations

import json
import time

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from operator_station.cli import build_source
from operator_station.inputs.bvh import forward_kinematics, parse_bvh
from operator_station.inputs.bvh_source import BvhSource, bvh_human_samples, load_mapping
from operator_station.retargeting import HUMAN_CHANNELS
from shared.errors import ConfigError, DecodeError

HI = {n: i for i, n in enumerate(HUMAN_CHANNELS)}

CHAIN = """HIERARCHY
ROOT Hips
{
  OFFSET 0 0 0
  CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation
  JOINT Chest
  {
    OFFSET 0 20 0
    CHANNELS 3 Zrotation Xrotation Yrotation
    End Site
    {
      OFFSET 0 10 0
    }
  }
}
MOTION
Frames: 2
Frame Time: 0.01
1 2 3 0 0 0 0 0 0
0 100 0 0 0 0 90 0 0
"""

# Y up, facing +Z, centimetres, arms hanging (N-pose) at rest; MVN export joint names
BODY = """HIERARCHY
ROOT Hips
{
 OFFSET 0 0 0
 CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation
 JOINT Chest4
 {
  OFFSET 0 50 0
  CHANNELS 3 Zrotation Xrotation Yrotation
  JOINT Neck
  {
   OFFSET 0 10 0
   CHANNELS 3 Zrotation Xrotation Yrotation
   JOINT Head
   {
    OFFSET 0 10 0
    CHANNELS 3 Zrotation Xrotation Yrotation
    End Site
    {
     OFFSET 0 15 0
    }
   }
  }
  JOINT LeftShoulder
  {
   OFFSET 20 0 0
   CHANNELS 3 Zrotation Xrotation Yrotation
   JOINT LeftElbow
   {
    OFFSET 0 -30 0
    CHANNELS 3 Zrotation Xrotation Yrotation
    JOINT LeftWrist
    {
     OFFSET 0 -25 0
     CHANNELS 3 Zrotation Xrotation Yrotation
     End Site
     {
      OFFSET 0 -10 0
     }
    }
   }
  }
  JOINT RightShoulder
  {
   OFFSET -20 0 0
   CHANNELS 3 Zrotation Xrotation Yrotation
   JOINT RightElbow
   {
    OFFSET 0 -30 0
    CHANNELS 3 Zrotation Xrotation Yrotation
    JOINT RightWrist
    {
     OFFSET 0 -25 0
     CHANNELS 3 Zrotation Xrotation Yrotation
     End Site
     {
      OFFSET 0 -10 0
     }
    }
   }
  }
 }
 JOINT LeftHip
 {
  OFFSET 10 0 0
  CHANNELS 3 Zrotation Xrotation Yrotation
  JOINT LeftKnee
  {
   OFFSET 0 -45 0
   CHANNELS 3 Zrotation Xrotation Yrotation
   JOINT LeftAnkle
   {
    OFFSET 0 -45 0
    CHANNELS 3 Zrotation Xrotation Yrotation
    End Site
    {
     OFFSET 0 -8 0
    }
   }
  }
 }
 JOINT RightHip
 {
  OFFSET -10 0 0
  CHANNELS 3 Zrotation Xrotation Yrotation
  JOINT RightKnee
  {
   OFFSET 0 -45 0
   CHANNELS 3 Zrotation Xrotation Yrotation
   JOINT RightAnkle
   {
    OFFSET 0 -45 0
    CHANNELS 3 Zrotation Xrotation Yrotation
    End Site
    {
     OFFSET 0 -8 0
    }
   }
  }
 }
}
MOTION
"""
N_CH = 6 + 3 * 15


def _frame(**rot: tuple[float, float, float]) -> str:
    """One frame line: root at (0, 98, 0) cm, the given joints' (Z, X, Y) rotations [deg], others zero."""
    names = ["Chest4", "Neck", "Head", "LeftShoulder", "LeftElbow", "LeftWrist", "RightShoulder", "RightElbow",
             "RightWrist", "LeftHip", "LeftKnee", "LeftAnkle", "RightHip", "RightKnee", "RightAnkle"]  # fmt: skip
    root = rot.pop("root_pos", (0.0, 98.0, 0.0))
    vals = list(root) + list(rot.pop("Hips", (0.0, 0.0, 0.0)))
    for n in names:
        vals += list(rot.pop(n, (0.0, 0.0, 0.0)))
    assert not rot
    return " ".join(f"{v:g}" for v in vals[: N_CH])


def _body(*frames: str) -> str:
    return BODY + f"Frames: {len(frames)}\nFrame Time: 0.01\n" + "\n".join(frames) + "\n"


def test_forward_kinematics_known_answer():
    m = parse_bvh(CHAIN)
    assert [j.name for j in m.joints] == ["Hips", "Chest"] and m.frame_time_s == 0.01
    pos, rot = forward_kinematics(m)
    np.testing.assert_allclose(pos[0], [[1, 2, 3], [1, 22, 3]])
    # frame 1: the chest turned 90 deg about Z: it stays 20 above the root, its end site points along -X
    np.testing.assert_allclose(pos[1], [[0, 100, 0], [0, 120, 0]], atol=1e-12)
    np.testing.assert_allclose(rot[1, 1] @ [0, 10, 0], [-10, 0, 0], atol=1e-12)


def test_mvn_export_mapping_known_answers():
    text = _body(
        _frame(),  # rest: upright, arms hanging
        _frame(LeftElbow=(0, -90, 0)),  # left forearm forward (rotation about the file's x = the person's left)
        _frame(root_pos=(100, 98, -50), Hips=(0, 0, 90)),  # the same person elsewhere, turned 90 deg
        _frame(LeftShoulder=(0, 0, 30)),  # left upper arm turned about the vertical by +30 deg: outwards
    )  # fmt: skip
    h = bvh_human_samples(parse_bvh(text), load_mapping())
    grip = 0.054 * 1.75
    # rest: hips 0.98 m above the floor (the ankles' end sites), shoulders 0.5 m above, hands at the wrist - grip
    np.testing.assert_allclose(h[0, [HI["pelvis_x"], HI["pelvis_y"], HI["pelvis_z"]]], [0, 0, 0.98], atol=1e-12)
    np.testing.assert_allclose(h[0, [HI["l_hand_x"], HI["l_hand_y"], HI["l_hand_z"]]], [0, 0.2, 0.93 - grip], atol=1e-12)
    np.testing.assert_allclose(h[0, [HI["r_hand_x"], HI["r_hand_y"], HI["r_hand_z"]]], [0, -0.2, 0.93 - grip], atol=1e-12)
    for j in ("torso_pitch", "torso_yaw", "torso_roll", "l_elbow", "r_elbow", "neck_pitch", "l_shoulder_yaw"):
        assert h[0, HI[j]] == pytest.approx(0.0, abs=1e-7), j
    assert h[1, HI["l_elbow"]] == pytest.approx(np.pi / 2)
    np.testing.assert_allclose(h[1, [HI["l_hand_x"], HI["l_hand_y"], HI["l_hand_z"]]], [0.25 + grip, 0.2, 1.18], atol=1e-12)
    np.testing.assert_allclose(h[2], h[0], atol=1e-12)
    assert h[3, HI["l_shoulder_yaw"]] == pytest.approx(-np.pi / 6)  # external rotation is negative


def test_a_tpose_rest_maps_like_the_arms_out():
    """MVN's own exports rest in a T-pose (arms along the file's x): rest then means arms out, elbows straight."""
    text = _body(_frame()).replace("OFFSET 0 -30 0", "OFFSET 30 0 0", 1).replace("OFFSET 0 -25 0", "OFFSET 25 0 0", 1)
    h = bvh_human_samples(parse_bvh(text), load_mapping())[0]
    assert h[HI["l_elbow"]] == pytest.approx(0.0, abs=1e-7)
    assert h[HI["l_hand_y"]] == pytest.approx(0.2 + 0.55 + 0.054 * 1.75)
    assert h[HI["l_shoulder_yaw"]] == pytest.approx(0.0, abs=1e-9)


@pytest.mark.parametrize("edit, words", [
    (lambda t: t.replace("HIERARCHY", "HIERARCHIE"), "line 1: expected 'HIERARCHY'"),
    (lambda t: t.replace("OFFSET 0 20 0", "OFFSET 0 twenty 0"), "line 8: expected an OFFSET value, found .twenty."),
    (lambda t: t.replace("CHANNELS 3 Zrotation", "CHANNELS 3 Wrotation"), "expected a channel name"),
    (lambda t: t.replace("Frames: 2", "Frames: 3"), "'Frames: 3' but 2 frame lines follow"),
    (lambda t: t.replace("Frame Time: 0.01", "Frame Time: 0"), "frame time"),
    (lambda t: t.replace("0 100 0 0 0 0 90 0 0", "0 100 0 0 0 0 90 0"), "8 values, the hierarchy has 9 channels"),
    (lambda t: t.replace("0 100 0 0 0 0 90 0 0", "0 100 0 0 0 0 nan 0 0"), "NaN"),
    (lambda t: t.replace("    }\n  }\n}", "    }\n  }\n"), "expected 'MOTION'|expected JOINT"),
    (lambda t: t[:40], "expected"),
])  # fmt: skip
def test_malformed_files_name_the_line_and_problem(edit, words):
    with pytest.raises(DecodeError, match=words):
        parse_bvh(edit(CHAIN), source="x.bvh")


def test_mapping_errors_name_the_problem(tmp_path):
    with pytest.raises(DecodeError, match="no joint 'Chest4'; its joints: Hips, Chest"):
        bvh_human_samples(parse_bvh(CHAIN), load_mapping())
    bad = tmp_path / "m.json"
    bad.write_text("{ not json")
    with pytest.raises(ConfigError, match="line 1: invalid JSON"):
        load_mapping(bad)
    raw = json.loads(load_mapping.__globals__["DEFAULT_MAPPING"].read_text())
    del raw["segments"]["head"]
    bad.write_text(json.dumps(raw))
    with pytest.raises(ConfigError, match="lacks head"):
        load_mapping(bad)
    raw["segments"]["head"] = "Head"
    raw["up_axis"] = "+z"
    raw["forward_axis"] = "-z"
    bad.write_text(json.dumps(raw))
    with pytest.raises(ConfigError, match="different axes"):
        load_mapping(bad)


def test_bvh_source_plays_frames_in_real_time_and_finishes(tmp_path):
    f = tmp_path / "walk.bvh"
    f.write_text(_body(*[_frame(LeftElbow=(0, -9.0 * k, 0)) for k in range(11)]))
    src = build_source(f"bvh:{f}")
    assert isinstance(src, BvhSource) and src.loop and src.duration_s == pytest.approx(0.11)
    src.close()
    src = BvhSource(f)  # no loop
    t0 = time.monotonic()
    src.start(0)
    seen = []
    while not src.finished and time.monotonic() - t0 < 5:
        v = src.sample(0)
        if v is not None:
            seen.append(src.last_use().seq)
        time.sleep(0.002)
    assert src.finished and src.frames_played == 11 and time.monotonic() - t0 >= 0.1
    # the last frame is still held (until stale), so the station uses it before it stops
    assert src.sample(0) is not None and src.last_use().seq == 10
    assert seen[0] == 0 and seen == sorted(seen)
    src.close()


def test_bad_bvh_file_is_refused_before_the_station_starts(tmp_path):
    f = tmp_path / "bad.bvh"
    f.write_text(CHAIN.replace("Frame Time: 0.01", "Frame Time: -1"))
    with pytest.raises(DecodeError, match=r"bad.bvh: line \d+: expected a frame time"):
        build_source(f"bvh:{f}")
    with pytest.raises(ConfigError, match="cannot read the BVH file"):
        build_source(f"bvh:{tmp_path / 'missing.bvh'}")


@settings(max_examples=200, deadline=None)
@given(st.data())
def test_fuzzed_files_raise_only_decode_errors(data):
    """Tokens of a valid file dropped, duplicated or replaced: a parsed motion whose mapping gives finite
    samples, or a DecodeError; nothing else."""
    lines = [ln.split() for ln in _body(_frame(), _frame(LeftElbow=(0, -45, 0))).splitlines()]
    for _ in range(data.draw(st.integers(1, 4))):
        ln = lines[data.draw(st.integers(0, len(lines) - 1))]
        if not ln:
            continue
        i = data.draw(st.integers(0, len(ln) - 1))
        op = data.draw(st.sampled_from(["drop", "dup", "replace"]))
        if op == "drop":
            del ln[i]
        elif op == "dup":
            ln.insert(i, ln[i])
        else:
            ln[i] = data.draw(st.sampled_from(["{", "}", "JOINT", "End", "1e308", "-0", "nan", "x", "3", "OFFSET", "720"]))
    text = "\n".join(" ".join(ln) for ln in lines)
    try:
        h = bvh_human_samples(parse_bvh(text), load_mapping())
    except DecodeError:
        return
    assert np.all(np.isfinite(h))
