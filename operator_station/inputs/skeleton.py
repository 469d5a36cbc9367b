"""From a motion-capture skeleton (segment poses) to the human channels, and back for a simulated suit.

Both live skeleton inputs (the Xsens MVN stream, BVH files) give, per body segment, a position [m] and an
orientation (3x3 rotation) in a Z-up world with the floor at z = 0. :func:`human_channels_from_pose` turns one
such pose into a sample of :data:`operator_station.retargeting.HUMAN_CHANNELS` (then retargeted to the robot).
The segments are named as in MVN (:data:`SEGMENTS`, ids 1..23 in that order); a segment's origin is its
proximal joint (upper arm: shoulder joint, forearm: elbow, hand: wrist, upper leg: hip, foot: ankle).

The mapping (human frame as in :mod:`operator_station.human_body`: x forward, y left, z up, origin on the floor
between the feet):

* **frame**: y is the horizontal direction from the right hip to the left hip, z up, x = y x z; the origin is
  the midpoint of the two ankles projected on the floor. So the person may stand anywhere, facing anywhere.
* **pelvis** = midpoint of the hip joints; **hands** = the grip centre, the wrist continued along the forearm
  by the body's ``hand_grip_m`` (:class:`operator_station.human_body.HumanBody`).
* **torso pitch / roll / yaw** from positions: the trunk axis (hips' midpoint to shoulders' midpoint) and the
  shoulder line give the trunk rotation R, decomposed as :func:`operator_station.human_body.trunk_rotation`.
* **elbow** = angle between upper arm (shoulder to elbow) and forearm (elbow to wrist), 0 when straight.
* **shoulder yaw** = twist of the upper arm about its own axis relative to the T8 (upper trunk) segment;
  **wrist pronation/supination** = twist of the hand relative to the forearm about the forearm's axis
  (swing-twist decomposition). Positive = internal rotation / pronation on both sides (the right side's twist
  is mirrored). The segments' long axis in their own frame is ``distal_axes`` (MVN: -z, the arms hang down in
  its calibration pose where every segment frame is aligned with the world; a BVH file: the direction of the
  child joint's offset).
* **neck**: the head's orientation relative to T8, R = Rz(neck_yaw) Ry(-neck_pitch) (neck_pitch < 0 looks down).
* **centre of mass** from the body model's mass fractions (Winter 2009) on the measured pelvis, trunk and hands
  (:meth:`HumanBody.centre_of_mass`), as the synthetic operator computes it.

:func:`pose_from_human_channels` is the inverse used by the simulated MVN sender: it builds a pose whose mapping
gives back the channels exactly (to float precision): the forearm's length is chosen so that the elbow angle
and the hand position both hold.

Pure: arrays in, arrays out.
"""

from __future__ import annotations

from typing import Mapping

import numpy as np

from operator_station.human_body import HumanBody, trunk_rotation
from operator_station.retargeting import HUMAN_CHANNELS
from shared.errors import DecodeError

__all__ = ["SEGMENTS", "REQUIRED_SEGMENTS", "DISTAL_AXIS_MVN", "Pose", "human_channels_from_pose",
           "pose_from_human_channels", "twist_angle", "swing"]  # fmt: skip

#: MVN's 23 body segments, in segment-id order (id = index + 1)
SEGMENTS: tuple[str, ...] = (
    "pelvis", "l5", "l3", "t12", "t8", "neck", "head",
    "r_shoulder", "r_upper_arm", "r_forearm", "r_hand",
    "l_shoulder", "l_upper_arm", "l_forearm", "l_hand",
    "r_upper_leg", "r_lower_leg", "r_foot", "r_toe",
    "l_upper_leg", "l_lower_leg", "l_foot", "l_toe",
)  # fmt: skip

#: the segments the mapping reads
REQUIRED_SEGMENTS: tuple[str, ...] = (
    "t8", "head", "l_upper_arm", "l_forearm", "l_hand", "r_upper_arm", "r_forearm", "r_hand",
    "l_upper_leg", "r_upper_leg", "l_foot", "r_foot",
)  # fmt: skip

#: long axis of the arm segments in their own frame in MVN (arms hanging in the calibration pose)
DISTAL_AXIS_MVN = np.array([0.0, 0.0, -1.0])

#: (segment positions [m] (3,), segment rotations (3, 3)) by segment name
Pose = tuple[Mapping[str, np.ndarray], Mapping[str, np.ndarray]]

_HI = {n: i for i, n in enumerate(HUMAN_CHANNELS)}


def _unit(v: np.ndarray, what: str) -> np.ndarray:
    n = float(np.linalg.norm(v))
    if not n > 1e-9:
        raise DecodeError(f"skeleton: {what} has zero length (coincident joints); check the segment positions",
                          reason="degenerate")  # fmt: skip
    return v / n


def _axis_angle(axis: np.ndarray, angle: float) -> np.ndarray:
    """Rotation matrix of ``angle`` [rad] about the unit ``axis`` (Rodrigues)."""
    x, y, z = axis
    K = np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])
    return np.eye(3) + np.sin(angle) * K + (1.0 - np.cos(angle)) * (K @ K)


def swing(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """The smallest rotation taking unit vector ``a`` to unit vector ``b`` (about a x b)."""
    c = float(np.clip(np.dot(a, b), -1.0, 1.0))
    axis = np.cross(a, b)
    s = float(np.linalg.norm(axis))
    if s < 1e-12:
        if c > 0:
            return np.eye(3)
        perp = np.cross(a, [1.0, 0.0, 0.0] if abs(a[0]) < 0.9 else [0.0, 1.0, 0.0])
        return _axis_angle(perp / np.linalg.norm(perp), np.pi)
    return _axis_angle(axis / s, float(np.arctan2(s, c)))


def twist_angle(R: np.ndarray, axis: np.ndarray) -> float:
    """The twist of rotation ``R`` about unit ``axis`` in the swing-twist decomposition R = swing @ twist [rad].

    From the quaternion (w, v) of R: twist = 2 atan2(v . axis, w), wrapped to (-pi, pi].
    """
    w = 0.5 * np.sqrt(max(1.0 + R[0, 0] + R[1, 1] + R[2, 2], 0.0))
    v = np.array([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]])
    # v / (4w) is the quaternion's vector part; keep the 4w factor out so that w -> 0 stays defined
    ang = 2.0 * np.arctan2(float(np.dot(v, axis)) / 4.0, w * w) if w > 1e-9 else np.pi
    return float((ang + np.pi) % (2 * np.pi) - np.pi)


def _trunk_angles(R: np.ndarray) -> tuple[float, float, float]:
    """(pitch, yaw, roll) [rad] with ``trunk_rotation(pitch, yaw, roll) == R`` (R = Ry(p) Rx(-roll) Rz(-yaw))."""
    pitch = np.arctan2(R[0, 2], R[2, 2])
    roll = np.arctan2(R[1, 2], np.hypot(R[1, 0], R[1, 1]))
    yaw = -np.arctan2(R[1, 0], R[1, 1])
    return float(pitch), float(yaw), float(roll)


def _heading_frame(pos: Mapping[str, np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    """(rotation world <- human (3, 3), origin (3,) [m]) of the human frame (module docstring)."""
    hips = pos["l_upper_leg"] - pos["r_upper_leg"]
    y = _unit(np.array([hips[0], hips[1], 0.0]), "the hip line projected on the floor")
    z = np.array([0.0, 0.0, 1.0])
    H = np.column_stack([np.cross(y, z), y, z])
    feet = 0.5 * (pos["l_foot"] + pos["r_foot"])
    return H, np.array([feet[0], feet[1], 0.0])


def human_channels_from_pose(
    pose: Pose, body: HumanBody = HumanBody(), *, distal_axes: Mapping[str, np.ndarray] | None = None
) -> np.ndarray:
    """One human-space sample from one skeleton pose (mapping in the module docstring).

    Args:
        pose: positions (3,) [m] and rotations (3, 3) by segment name, world Z-up, floor at z = 0; at least
            :data:`REQUIRED_SEGMENTS`.
        body: the operator's body (grip offset, mass fractions).
        distal_axes: long axis of ``{l,r}_{upper_arm,forearm}`` in the segment's frame (default
            :data:`DISTAL_AXIS_MVN` for all).

    Returns:
        shape (len(HUMAN_CHANNELS),) in :data:`HUMAN_CHANNELS` order (m, rad).

    Raises:
        DecodeError: a required segment is missing or the pose is degenerate (coincident joints).
    """
    pos_w, rot_w = pose
    missing = [s for s in REQUIRED_SEGMENTS if s not in pos_w or s not in rot_w]
    if missing:
        raise DecodeError(f"skeleton: missing segments {', '.join(missing)} (needed: {', '.join(REQUIRED_SEGMENTS)})",
                          reason="segments")  # fmt: skip
    H, origin = _heading_frame(pos_w)
    p = {k: H.T @ (np.asarray(pos_w[k], dtype=np.float64) - origin) for k in REQUIRED_SEGMENTS}
    R = {k: H.T @ np.asarray(rot_w[k], dtype=np.float64) for k in REQUIRED_SEGMENTS}
    out = np.zeros(len(HUMAN_CHANNELS))
    pelvis = 0.5 * (p["l_upper_leg"] + p["r_upper_leg"])
    up = _unit(0.5 * (p["l_upper_arm"] + p["r_upper_arm"]) - pelvis, "the trunk (hips to shoulders)")
    across = p["l_upper_arm"] - p["r_upper_arm"]
    y_t = _unit(across - np.dot(across, up) * up, "the shoulder line")
    pitch, yaw, roll = _trunk_angles(np.column_stack([np.cross(y_t, up), y_t, up]))
    hands = {}
    for side, sign in (("l", 1.0), ("r", -1.0)):
        s, e, w = p[f"{side}_upper_arm"], p[f"{side}_forearm"], p[f"{side}_hand"]
        upper, fore = _unit(e - s, f"the {side} upper arm"), _unit(w - e, f"the {side} forearm")
        hands[side] = w + body.hand_grip_m * fore
        out[_HI[f"{side}_elbow"]] = np.arccos(np.clip(np.dot(upper, fore), -1.0, 1.0))
        ax_u = _axis(distal_axes, f"{side}_upper_arm")
        ax_f = _axis(distal_axes, f"{side}_forearm")
        out[_HI[f"{side}_shoulder_yaw"]] = sign * twist_angle(R["t8"].T @ R[f"{side}_upper_arm"], ax_u)
        out[_HI[f"{side}_wrist_prosup"]] = sign * twist_angle(R[f"{side}_forearm"].T @ R[f"{side}_hand"], ax_f)
        out[[_HI[f"{side}_hand_{a}"] for a in "xyz"]] = hands[side]
    Rn = R["t8"].T @ R["head"]
    out[_HI["neck_yaw"]] = np.arctan2(Rn[1, 0], Rn[0, 0])
    out[_HI["neck_pitch"]] = -np.arctan2(-Rn[2, 0], Rn[2, 2])
    out[_HI["torso_pitch"]], out[_HI["torso_yaw"]], out[_HI["torso_roll"]] = pitch, yaw, roll
    out[[_HI["pelvis_x"], _HI["pelvis_y"], _HI["pelvis_z"]]] = pelvis
    angles = (np.asarray(pitch), np.asarray(yaw), np.asarray(roll))
    com = body.centre_of_mass(pelvis, *angles, hands["l"], hands["r"])
    out[[_HI["com_x"], _HI["com_y"], _HI["com_z"]]] = com
    return out


def _axis(distal_axes: Mapping[str, np.ndarray] | None, segment: str) -> np.ndarray:
    if distal_axes is None or segment not in distal_axes:
        return DISTAL_AXIS_MVN
    return _unit(np.asarray(distal_axes[segment], dtype=np.float64), f"the distal axis of {segment}")


def _arm(S: np.ndarray, H: np.ndarray, elbow: float, R_t8: np.ndarray, body: HumanBody, side: str
         ) -> tuple[np.ndarray, np.ndarray]:  # fmt: skip
    """Elbow and wrist positions (3,) [m] for shoulder S, grip H and elbow angle ``elbow`` [rad] (exact)."""
    d_vec = H - S
    d = float(np.linalg.norm(d_vec))
    u = d_vec / d if d > 1e-9 else R_t8 @ np.array([0.0, 0.0, -1.0])
    d = max(d, 1e-6)
    a = min(body.upper_arm_m, 0.9 * d)
    c = -a * np.cos(elbow) + np.sqrt(max(d * d - (a * np.sin(elbow)) ** 2, 0.0))
    w0 = R_t8 @ np.array([-0.3, 0.0, -1.0])  # the elbow points down and back
    w = w0 - np.dot(w0, u) * u
    if np.linalg.norm(w) < 1e-6:
        w = R_t8 @ np.array([0.0, 1.0 if side == "l" else -1.0, 0.0])
        w = w - np.dot(w, u) * u
    w /= np.linalg.norm(w)
    cos_a = np.clip((a * a + d * d - c * c) / (2 * a * d), -1.0, 1.0)
    E = S + a * (cos_a * u + np.sqrt(1.0 - cos_a * cos_a) * w)
    W = H - body.hand_grip_m * (H - E) / np.linalg.norm(H - E)
    return E, W


def pose_from_human_channels(human: np.ndarray, body: HumanBody = HumanBody()) -> Pose:
    """A skeleton pose (all :data:`SEGMENTS`) whose mapping is ``human`` (the simulated suit; MVN conventions:
    segment frames aligned with the world when standing with the arms down, arms' long axis -z).

    Args:
        human: shape (len(HUMAN_CHANNELS),) in :data:`HUMAN_CHANNELS` order (m, rad); elbows in [0, pi).
    """
    h = np.asarray(human, dtype=np.float64)
    g = lambda n: float(h[_HI[n]])  # noqa: E731
    trunk = (np.asarray(g("torso_pitch")), np.asarray(g("torso_yaw")), np.asarray(g("torso_roll")))
    P = np.array([g("pelvis_x"), g("pelvis_y"), g("pelvis_z")])
    Rt = trunk_rotation(*trunk)
    L, hw = body.trunk_length_m, 0.5 * body.shoulder_half_width_m
    I3 = np.eye(3)
    pos: dict[str, np.ndarray] = {}
    rot: dict[str, np.ndarray] = {}
    for side, sy in (("l", 1.0), ("r", -1.0)):
        hip = P + np.array([0.0, sy * hw, 0.0])
        foot = np.array([0.0, sy * hw, 0.08])
        pos.update({f"{side}_upper_leg": hip, f"{side}_lower_leg": 0.5 * (hip + foot), f"{side}_foot": foot,
                    f"{side}_toe": foot + np.array([0.15, 0.0, -0.06])})  # fmt: skip
        rot.update({f"{side}_upper_leg": I3, f"{side}_lower_leg": I3, f"{side}_foot": I3, f"{side}_toe": I3})
    pos["pelvis"], rot["pelvis"] = P, I3
    for name, f in (("l5", 0.1), ("l3", 0.3), ("t12", 0.5), ("t8", 0.7), ("neck", 1.0)):
        pos[name], rot[name] = P + Rt @ np.array([0.0, 0.0, f * L]), Rt
    ny, npitch = g("neck_yaw"), g("neck_pitch")
    Rz = np.array([[np.cos(ny), -np.sin(ny), 0.0], [np.sin(ny), np.cos(ny), 0.0], [0.0, 0.0, 1.0]])
    Ry = np.array([[np.cos(-npitch), 0.0, np.sin(-npitch)], [0.0, 1.0, 0.0], [-np.sin(-npitch), 0.0, np.cos(-npitch)]])
    pos["head"], rot["head"] = P + Rt @ np.array([0.0, 0.0, L + 0.05 * body.height_m]), Rt @ Rz @ Ry
    shoulders = dict(zip("lr", body.shoulders(P, *trunk)))
    ax = DISTAL_AXIS_MVN
    for side, sign in (("l", 1.0), ("r", -1.0)):
        S = shoulders[side]
        Hg = np.array([g(f"{side}_hand_x"), g(f"{side}_hand_y"), g(f"{side}_hand_z")])
        E, W = _arm(S, Hg, g(f"{side}_elbow"), Rt, body, side)
        R_ua = Rt @ swing(ax, Rt.T @ ((E - S) / np.linalg.norm(E - S))) @ _axis_angle(ax, sign * g(f"{side}_shoulder_yaw"))
        R_fa = R_ua @ swing(ax, R_ua.T @ ((W - E) / np.linalg.norm(W - E)))
        R_hand = R_fa @ _axis_angle(ax, sign * g(f"{side}_wrist_prosup"))
        pos[f"{side}_shoulder"] = P + Rt @ np.array([0.0, 0.3 * sign * body.shoulder_half_width_m, 0.95 * L])
        rot[f"{side}_shoulder"] = Rt
        pos.update({f"{side}_upper_arm": S, f"{side}_forearm": E, f"{side}_hand": W})
        rot.update({f"{side}_upper_arm": R_ua, f"{side}_forearm": R_fa, f"{side}_hand": R_hand})
    return pos, rot
