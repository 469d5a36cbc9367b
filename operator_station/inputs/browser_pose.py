"""From a browser input sample to a robot command: the person's posture in human space, then retargeting R.

Every browser input becomes the human-space measurement vector of :data:`operator_station.retargeting.HUMAN_CHANNELS`
(what a motion-capture suit gives), which :class:`operator_station.retargeting.Retargeting` maps to the 20
robot channels, so clamping to the robot's reach and joint limits is the same as for every other source.

* **Pointer and gamepad** (targets dragged in a view of the *robot's* workspace): the person is taken as
  standing with the pelvis lowered by ``-waist_dz_m / k_body`` and the trunk pitched by ``torso_pitch_rad``; each
  hand is the human hand whose image is the dragged robot-space target in that posture
  (:meth:`Retargeting.human_hand_for`), as a person moves until the robot's hand is where they want it.
* **WebXR** (poses in the ``local-floor`` space: x right, y up, -z forward): positions map to the human frame
  by ``p_h = (-z, -x, y)``; the trunk pitch is the head's forward offset over the trunk-and-neck length, the pelvis
  height follows from the head height, neck pitch and yaw from the head's forward direction, hands from the
  grips (an untracked grip keeps the rest pose).

Arm angles (both paths): elbow flexion from the shoulder-hand distance (law of cosines, 0 = straight), upper-arm
rotation growing as the hand moves medially and forward, forearm rotation 0.
"""

from __future__ import annotations

import numpy as np

from operator_station.humans.tasks import REST_OFFSET_FROM_SHOULDER_M
from operator_station.inputs.browser_messages import InputMessage
from operator_station.retargeting import HUMAN_CHANNELS, HUMAN_JOINTS, Retargeting
from shared.channels import CHANNEL_NAMES

__all__ = ["XR_TO_HUMAN", "BrowserPoseMapper"]

#: rotation taking WebXR local-floor coordinates (x right, y up, z back) to the human frame (x fwd, y left, z up)
XR_TO_HUMAN = np.array([[0.0, 0.0, -1.0], [-1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
_XR_TO_HUMAN = XR_TO_HUMAN.copy()
XR_TO_HUMAN.setflags(write=False)
_IDX = {n: i for i, n in enumerate(HUMAN_CHANNELS)}
_J = {n: i for i, n in enumerate(HUMAN_JOINTS)}
_C = {n: i for i, n in enumerate(CHANNEL_NAMES)}


class BrowserPoseMapper:
    """Maps :class:`InputMessage` samples to robot commands (module docstring).

    Args:
        retargeting: the map R (its ``config.human`` is the person's body).
    """

    def __init__(self, retargeting: Retargeting | None = None) -> None:
        self.rt = retargeting or Retargeting()
        self.body = self.rt.config.human
        ls, rs = self.rt.robot_shoulders(self.rt.config.robot_waist_nominal_m, 0.0, 0.0, 0.0)
        ox, oy, oz = REST_OFFSET_FROM_SHOULDER_M
        #: the ready pose's hand targets in the robot frame, left and right, each (3,) [m]
        self.rest_l_hand = ls + np.array([ox, oy, oz])
        self.rest_r_hand = rs + np.array([ox, -oy, oz])
        self._postures: dict[tuple[float, float], dict[str, np.ndarray]] = {}

    def rest_command(self) -> np.ndarray:
        """The command of a person standing in the ready pose, shape (20,) in CHANNEL_NAMES order."""
        return self.pointer_command(self.rest_l_hand, self.rest_r_hand, 0.0, 0.0)

    def command(self, msg: InputMessage) -> np.ndarray:
        """The robot command for one sample, shape (20,) in CHANNEL_NAMES order (m, rad)."""
        if msg.source == "xr":
            assert msg.head is not None
            return self.xr_command(msg.head, msg.l_grip, msg.r_grip)
        assert msg.l_hand is not None and msg.r_hand is not None
        return self.pointer_command_fast(msg.l_hand, msg.r_hand, msg.waist_dz_m, msg.torso_pitch_rad)

    def _posture(self, waist_dz_m: float, torso_pitch_rad: float) -> dict[str, np.ndarray]:
        """What depends on the posture only (cached: keys change it rarely, drags change only the hands)."""
        key = (float(waist_dz_m), float(torso_pitch_rad))
        hit = self._postures.get(key)
        if hit is not None:
            return hit
        b, rt, pitch = self.body, self.rt, key[1]
        pelvis = b.pelvis(-key[0] / rt.k_body, pitch)
        ls_h, rs_h = b.shoulders(pelvis, pitch, 0.0, 0.0)
        q = rt.robot_joints(np.array([pitch if j == "torso_pitch" else 0.0 for j in HUMAN_JOINTS]))
        waist = float(np.clip(rt.robot_waist(pelvis[2]), *rt.config.robot_waist_range_m))
        ls_r, rs_r = rt.robot_shoulders(waist, q[_J["torso_pitch"]], q[_J["torso_yaw"]], q[_J["torso_roll"]])
        zero = np.zeros(3)
        com0 = b.centre_of_mass(pelvis, pitch, 0.0, 0.0, zero, zero)
        # the centre of mass is affine in each hand (Winter's arm segments): its gain per metre of hand motion
        k_hand = float((b.centre_of_mass(pelvis, pitch, 0.0, 0.0, np.array([1.0, 0.0, 0.0]), zero) - com0)[0])
        base = self._retarget(pelvis, pitch, self.rest_l_hand, self.rest_r_hand, neck_pitch_rad=0.0, neck_yaw_rad=0.0)
        hit = {"pelvis": pelvis, "l_sh": ls_h, "r_sh": rs_h, "l_sr": ls_r, "r_sr": rs_r, "com0": com0,
               "k_hand": np.array(k_hand), "base": base, "pitch": np.array(pitch)}  # fmt: skip
        if len(self._postures) > 256:
            self._postures.clear()
        self._postures[key] = hit
        return hit

    def pointer_command_fast(self, l_hand: np.ndarray, r_hand: np.ndarray, waist_dz_m: float,
                             torso_pitch_rad: float) -> np.ndarray:  # fmt: skip
        """:meth:`pointer_command` without recomputing what depends on the posture only (the same map, a second
        implementation: tests check they agree). About 10 times cheaper, so that a sample's command is ready
        well within one 10 ms command period."""
        P = self._posture(waist_dz_m, torso_pitch_rad)
        rt, b = self.rt, self.body
        out = np.array(P["base"], dtype=np.float64, copy=True)
        q_h = np.array([float(P["pitch"]) if j == "torso_pitch" else 0.0 for j in HUMAN_JOINTS])
        hands_h = {}
        for side, target in (("l", np.asarray(l_hand, dtype=np.float64)), ("r", np.asarray(r_hand, dtype=np.float64))):
            s_h, s_r = P[f"{side}_sh"], P[f"{side}_sr"]
            hands_h[side] = s_h + (target - s_r) / rt.k_arm
            robot = rt.clamp_hand(s_r + rt.k_arm * (hands_h[side] - s_h), s_r)
            for axis, x in zip("xyz", robot):
                out[_C[f"{side}_hand_{axis}"]] = x
            q_h[_J[f"{side}_elbow"]] = _elbow_flexion(s_h, hands_h[side], b.upper_arm_m, b.forearm_m + b.hand_grip_m)
            q_h[_J[f"{side}_shoulder_yaw"]] = _upper_arm_rotation(s_h, hands_h[side], side, b.arm_length_m)
        q_r = rt.robot_joints(q_h)
        for j in ("l_elbow", "l_shoulder_yaw", "r_elbow", "r_shoulder_yaw"):
            out[_C[j]] = q_r[_J[j]]
        com = P["com0"] + float(P["k_hand"]) * (hands_h["l"] + hands_h["r"])
        out[_C["com_x"]] = np.clip(rt.k_body * com[0], *rt.config.com_x_range_m)
        out[_C["com_y"]] = np.clip(rt.k_body * com[1], *rt.config.com_y_range_m)
        out.setflags(write=False)
        return out

    def pointer_command(self, l_hand: np.ndarray, r_hand: np.ndarray, waist_dz_m: float, torso_pitch_rad: float) -> np.ndarray:
        """Robot-space hand targets (3,) [m], waist offset [m] and torso lean [rad] -> command (20,)."""
        pitch = float(torso_pitch_rad)
        # the robot's waist is k_body times the pelvis height change away from its nominal height (R, eq. 3)
        pelvis = self.body.pelvis(-float(waist_dz_m) / self.rt.k_body, pitch)
        lh = self.rt.human_hand_for(l_hand, "l", pelvis, pitch, 0.0, 0.0)
        rh = self.rt.human_hand_for(r_hand, "r", pelvis, pitch, 0.0, 0.0)
        return self._retarget(pelvis, pitch, lh, rh, neck_pitch_rad=0.0, neck_yaw_rad=0.0)

    def xr_command(self, head: np.ndarray, l_grip: np.ndarray | None, r_grip: np.ndarray | None) -> np.ndarray:
        """WebXR poses T_floor_device (4, 4) [m] -> command (20,); an untracked grip (None) keeps the rest pose."""
        b = self.body
        p_head = _XR_TO_HUMAN @ head[:3, 3]
        reach = b.trunk_length_m + b.neck_length_m
        pitch = float(np.arcsin(np.clip((p_head[0] - 0.03 * b.height_m) / reach, -0.3, 0.8)))
        pelvis_z = p_head[2] - reach * np.cos(pitch) - 0.03 * b.height_m * np.sin(pitch)
        pelvis = b.pelvis(max(b.hip_height_m - float(pelvis_z), 0.0), pitch)
        pelvis[1] = p_head[1]
        fwd = _XR_TO_HUMAN @ (-head[:3, 2])
        neck_yaw = float(np.arctan2(fwd[1], fwd[0]))
        neck_pitch = float(np.arctan2(fwd[2], np.hypot(fwd[0], fwd[1])))
        rest_l = self.rt.human_hand_for(self.rest_l_hand, "l", pelvis, pitch, 0.0, 0.0)
        rest_r = self.rt.human_hand_for(self.rest_r_hand, "r", pelvis, pitch, 0.0, 0.0)
        lh = rest_l if l_grip is None else _XR_TO_HUMAN @ l_grip[:3, 3]
        rh = rest_r if r_grip is None else _XR_TO_HUMAN @ r_grip[:3, 3]
        return self._retarget(pelvis, pitch, lh, rh, neck_pitch_rad=neck_pitch, neck_yaw_rad=neck_yaw)

    def _retarget(self, pelvis: np.ndarray, pitch: float, lh: np.ndarray, rh: np.ndarray, *,
                  neck_pitch_rad: float, neck_yaw_rad: float) -> np.ndarray:  # fmt: skip
        b = self.body
        ls, rs = b.shoulders(pelvis, pitch, 0.0, 0.0)
        com = b.centre_of_mass(pelvis, pitch, 0.0, 0.0, lh, rh)
        h = np.zeros(len(HUMAN_CHANNELS))
        for prefix, v in (("pelvis", pelvis), ("com", com), ("l_hand", lh), ("r_hand", rh)):
            for axis, x in zip("xyz", v):
                h[_IDX[f"{prefix}_{axis}"]] = x
        for side, s, hand in (("l", ls, lh), ("r", rs, rh)):
            h[_IDX[f"{side}_elbow"]] = _elbow_flexion(s, hand, b.upper_arm_m, b.forearm_m + b.hand_grip_m)
            h[_IDX[f"{side}_shoulder_yaw"]] = _upper_arm_rotation(s, hand, side, b.arm_length_m)
        h[_IDX["torso_pitch"]] = pitch
        h[_IDX["neck_pitch"]] = neck_pitch_rad
        h[_IDX["neck_yaw"]] = neck_yaw_rad
        out = self.rt.retarget_values(h[None, :])[0]
        assert out.shape == (len(CHANNEL_NAMES),)
        out.setflags(write=False)
        return out


def _elbow_flexion(shoulder: np.ndarray, hand: np.ndarray, upper_m: float, lower_m: float) -> float:
    """Elbow flexion [rad] (0 straight) from the shoulder-hand distance: pi minus the law-of-cosines angle."""
    d = float(np.clip(np.linalg.norm(hand - shoulder), abs(upper_m - lower_m) + 1e-3, upper_m + lower_m - 1e-4))
    interior = np.arccos(np.clip((upper_m**2 + lower_m**2 - d * d) / (2 * upper_m * lower_m), -1.0, 1.0))
    return float(np.pi - interior)


def _upper_arm_rotation(shoulder: np.ndarray, hand: np.ndarray, side: str, arm_m: float) -> float:
    """Upper-arm rotation [rad] (> 0 inwards), growing as the hand moves medially and forward."""
    medial = (shoulder[1] - hand[1]) if side == "l" else (hand[1] - shoulder[1])
    return float(0.15 + 1.1 * medial / arm_m + 0.3 * (hand[0] - shoulder[0]) / arm_m)
