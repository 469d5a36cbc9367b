"""Retargeting R: human-space operator measurements -> robot-space command references (paper eq. 3).

The paper predicts the *retargeted* values (footnote 1), so everything downstream of this module (datasets,
predictor, controller) lives in robot space with exactly the channels of :data:`shared.channels.CHANNEL_NAMES`.

Mapping (both frames: x forward, y left, z up, origin on the floor between the feet):

* centre of mass ground projection: ``com_xy_robot = k_body * com_xy_human``, clipped to a box inside the
  robot's support polygon;
* waist height: ``waist_z = waist_nominal + k_body * (pelvis_z - hip_height)``, clipped to the robot's range;
  ``k_body = waist_nominal / hip_height`` (height ratio: the iCub is about 0.65 of a person here);
* hands: ``p_robot = S_robot(t) + k_arm * (p_human - S_human(t))`` with S the shoulder of that side, computed
  from each body's pelvis/waist and torso angles; ``k_arm = robot_arm_length / human_arm_length`` (limb ratio,
  about 0.45). Then clamped to what the iCub can reach: within ``reach_max_m`` of its shoulder, in front of
  the robot (``x >= hand_min_x_m``) and above ``hand_min_z_m``;
* arm, neck and torso angles: ``q_robot = q_human + offset``, clipped to the robot's joint limits
  (:attr:`shared.channels.Channel.robot_lower`/``robot_upper``) narrowed by ``joint_margin_rad``.

The iCub numbers (waist 0.606 m in the bent-knee stance hip 0.25 / knee -0.5 / ankle -0.25 rad, shoulders at
(0.012, +-0.120, 0.175) m from the torso pivot, shoulder-to-hand reach 0.305 m with the elbow at its 0.26 rad limit) were measured on the
iCubGazeboV2_5 model of icub-models 3.2.0 with pinocchio.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Mapping

import numpy as np

from operator_station.human_body import HumanBody, trunk_rotation
from shared.channels import CHANNEL_NAMES, COMMAND_CHANNELS
from shared.errors import ConfigError, DatasetError
from shared.trajectory import Trajectory

__all__ = ["HUMAN_CHANNELS", "HUMAN_JOINTS", "RetargetingConfig", "Retargeting"]

#: height of the iCub torso_roll axis above the torso_pitch axis (the waist) [m]
ROBOT_TORSO_ROLL_ABOVE_PITCH_M = 0.032
#: height of the torso_yaw joint above the torso_roll axis [m]
ROBOT_TORSO_YAW_ABOVE_ROLL_M = 0.050

#: joint channels shared by the human and the robot (same names, same sign conventions)
HUMAN_JOINTS: tuple[str, ...] = tuple(c.name for c in COMMAND_CHANNELS if c.kind == "joint")

#: channels of a human-space operator motion: pelvis, centre of mass and hands [m] then joints [rad]
HUMAN_CHANNELS: tuple[str, ...] = (
    "pelvis_x", "pelvis_y", "pelvis_z",
    "com_x", "com_y", "com_z",
    "l_hand_x", "l_hand_y", "l_hand_z",
    "r_hand_x", "r_hand_y", "r_hand_z",
) + HUMAN_JOINTS


@dataclass(frozen=True)
class RetargetingConfig:
    """Parameters of R. Lengths in metres, angles in radians.

    Attributes:
        human: the operator's body.
        robot_waist_nominal_m: iCub waist (root_link) height in its bent-knee stance.
        robot_waist_range_m: (low, high) waist heights the controller may be asked for.
        robot_shoulder_offset_m: left shoulder relative to the torso pivot (at waist height) with the torso
            straight; the right one mirrors y.
        robot_arm_length_m: iCub shoulder-to-hand distance with the elbow at its straightest.
        reach_max_m: hands are kept within this distance of the robot's shoulders.
        hand_min_x_m: hands stay at least this far in front of the robot origin.
        hand_min_z_m: hands stay at least this high above the floor.
        com_x_range_m, com_y_range_m: box inside the support polygon for the CoM ground projection.
        joint_offsets_rad: added to the human angle of that joint before clipping (name -> offset).
        joint_margin_rad: joint references stay this far inside the robot's limits.
    """

    human: HumanBody = field(default_factory=HumanBody)
    robot_waist_nominal_m: float = 0.606
    robot_waist_range_m: tuple[float, float] = (0.48, 0.625)
    robot_shoulder_offset_m: tuple[float, float, float] = (0.012, 0.120, 0.175)
    robot_arm_length_m: float = 0.305
    reach_max_m: float = 0.29
    hand_min_x_m: float = 0.0
    hand_min_z_m: float = 0.30
    com_x_range_m: tuple[float, float] = (-0.03, 0.05)
    com_y_range_m: tuple[float, float] = (-0.05, 0.05)
    joint_offsets_rad: Mapping[str, float] = field(default_factory=dict)
    joint_margin_rad: float = 0.02

    def __post_init__(self) -> None:
        lo, hi = self.robot_waist_range_m
        if not (0.2 <= lo < self.robot_waist_nominal_m <= hi <= 0.9):
            raise ConfigError(
                f"RetargetingConfig: need 0.2 <= waist range low < nominal <= high <= 0.9 m, got "
                f"range {self.robot_waist_range_m!r}, nominal {self.robot_waist_nominal_m!r}"
            )
        if not (0.1 <= self.robot_arm_length_m <= 1.0 and 0.05 <= self.reach_max_m <= self.robot_arm_length_m):
            raise ConfigError(
                f"RetargetingConfig: need 0.05 <= reach_max_m ({self.reach_max_m!r}) <= robot_arm_length_m "
                f"({self.robot_arm_length_m!r}) <= 1.0 m"
            )
        for name in self.joint_offsets_rad:
            if name not in HUMAN_JOINTS:
                raise ConfigError(f"RetargetingConfig.joint_offsets_rad: unknown joint {name!r}; valid: {HUMAN_JOINTS}")
        if not (0.0 <= self.joint_margin_rad < 0.2):
            raise ConfigError(f"RetargetingConfig.joint_margin_rad = {self.joint_margin_rad!r} outside [0, 0.2) rad")
        for rng, nm in ((self.com_x_range_m, "com_x_range_m"), (self.com_y_range_m, "com_y_range_m")):
            if not rng[0] < rng[1]:
                raise ConfigError(f"RetargetingConfig.{nm} = {rng!r} must be (low, high) with low < high")


def _joint_limit(limit_rad: float | None, joint: str) -> float:
    """A joint channel's robot limit [rad]; every joint channel of shared.channels has both."""
    if limit_rad is None:
        raise ConfigError(f"joint channel {joint!r} has no robot limit in shared.channels; give robot_lower/robot_upper")
    return limit_rad


class Retargeting:
    """The map R from human-space measurements to robot command references (and its inverse for hands)."""

    def __init__(self, config: RetargetingConfig | None = None) -> None:
        self.config = config or RetargetingConfig()
        c = self.config
        #: height ratio robot / human [-]
        self.k_body = c.robot_waist_nominal_m / c.human.hip_height_m
        #: limb ratio robot / human [-]
        self.k_arm = c.robot_arm_length_m / c.human.arm_length_m
        ch = {x.name: x for x in COMMAND_CHANNELS}
        self._joint_lo = np.array([_joint_limit(ch[j].robot_lower, j) + c.joint_margin_rad for j in HUMAN_JOINTS])
        self._joint_hi = np.array([_joint_limit(ch[j].robot_upper, j) - c.joint_margin_rad for j in HUMAN_JOINTS])
        self._joint_off = np.array([c.joint_offsets_rad.get(j, 0.0) for j in HUMAN_JOINTS])

    # ---- robot body -------------------------------------------------------------------------------------
    def robot_shoulders(
        self, waist_z_m: float | np.ndarray, torso_pitch_rad: float | np.ndarray, torso_yaw_rad: float | np.ndarray,
        torso_roll_rad: float | np.ndarray,
    ) -> tuple[np.ndarray, np.ndarray]:
        """iCub left and right shoulder positions, each (..., 3) [m].

        The torso chain of the URDF: torso_pitch at the waist (root_link, at (0, 0, waist_z)), torso_roll
        :data:`ROBOT_TORSO_ROLL_ABOVE_PITCH_M` above it, torso_yaw :data:`ROBOT_TORSO_YAW_ABOVE_ROLL_M` above
        that, then the shoulders at ``robot_shoulder_offset_m`` from the waist when the torso is straight.
        """
        p = np.asarray(torso_pitch_rad, dtype=np.float64)
        y = np.asarray(torso_yaw_rad, dtype=np.float64)
        r = np.asarray(torso_roll_rad, dtype=np.float64)
        zero = np.zeros(np.broadcast(p, y, r).shape)
        R_pitch = trunk_rotation(p, zero, zero)
        R_roll = trunk_rotation(zero, zero, r)
        R_yaw = trunk_rotation(zero, y, zero)
        w = np.asarray(waist_z_m, dtype=np.float64)
        pivot = np.stack(np.broadcast_arrays(np.zeros_like(w), np.zeros_like(w), w), axis=-1)
        ox, oy, oz = self.config.robot_shoulder_offset_m
        h1, h2 = ROBOT_TORSO_ROLL_ABOVE_PITCH_M, ROBOT_TORSO_YAW_ABOVE_ROLL_M
        out = []
        for sy in (oy, -oy):
            s_rel = np.array([ox, sy, oz - h1 - h2])
            v = np.array([0.0, 0.0, h2]) + (R_yaw @ s_rel)
            v = np.array([0.0, 0.0, h1]) + (R_roll @ v[..., None])[..., 0]
            out.append(pivot + (R_pitch @ v[..., None])[..., 0])
        return out[0], out[1]

    def robot_waist(self, pelvis_z_m: np.ndarray) -> np.ndarray:
        """Waist height reference [m] from the human pelvis height [m] (unclipped)."""
        c = self.config
        return c.robot_waist_nominal_m + self.k_body * (np.asarray(pelvis_z_m) - c.human.hip_height_m)

    def robot_joints(self, q_human_rad: np.ndarray) -> np.ndarray:
        """Joint references (..., len(HUMAN_JOINTS)) [rad], offset and clipped to the robot limits."""
        return np.clip(np.asarray(q_human_rad) + self._joint_off, self._joint_lo, self._joint_hi)

    def clamp_hand(self, hand: np.ndarray, shoulder: np.ndarray) -> np.ndarray:
        """Keep hand positions (..., 3) [m] reachable from ``shoulder`` (..., 3), in front and above the floor.

        Hands already in the feasible set {|p - shoulder| <= reach_max_m, x >= hand_min_x_m, z >= hand_min_z_m}
        are unchanged. Others are first clipped to the two half-spaces, then, if still out of reach, moved
        along the segment toward the anchor (the shoulder lifted into the half-spaces) to the sphere: both
        ends satisfy the half-spaces, so the result satisfies all three constraints whenever the anchor is
        within reach (always for the iCub, whose shoulders stay above and near x = 0).
        """
        c = self.config
        s = np.asarray(shoulder, dtype=np.float64)
        p = np.array(hand, dtype=np.float64, copy=True)
        p[..., 0] = np.maximum(p[..., 0], c.hand_min_x_m)
        p[..., 2] = np.maximum(p[..., 2], c.hand_min_z_m)
        q = np.array(np.broadcast_to(s, p.shape), dtype=np.float64, copy=True)
        q[..., 0] = np.maximum(q[..., 0], c.hand_min_x_m)
        q[..., 2] = np.maximum(q[..., 2], c.hand_min_z_m)
        r = c.reach_max_m
        d = p - q
        e = q - s
        dd = np.sum(d * d, axis=-1)
        ed = np.sum(e * d, axis=-1)
        ee = np.sum(e * e, axis=-1)
        disc = np.maximum(ed * ed - dd * (ee - r * r), 0.0)
        t = np.where(dd > 1e-18, (-ed + np.sqrt(disc)) / np.maximum(dd, 1e-18), 1.0)
        t = np.clip(t, 0.0, 1.0)
        out_of_reach = np.linalg.norm(p - s, axis=-1) > r
        t = np.where(out_of_reach, t, 1.0)
        return q + t[..., None] * d

    # ---- the map ------------------------------------------------------------------------------------------
    def retarget_values(self, human: np.ndarray) -> np.ndarray:
        """R on raw values.

        Args:
            human: shape (n, len(HUMAN_CHANNELS)) in :data:`HUMAN_CHANNELS` order (SI units, human frame).

        Returns:
            shape (n, 20) in :data:`shared.channels.CHANNEL_NAMES` order (robot frame).
        """
        h = np.asarray(human, dtype=np.float64)
        if h.ndim != 2 or h.shape[1] != len(HUMAN_CHANNELS):
            raise DatasetError(f"retargeting expects (n, {len(HUMAN_CHANNELS)}) human values, got {h.shape}")
        c = self.config
        hi = {n: i for i, n in enumerate(HUMAN_CHANNELS)}
        col = lambda n: h[:, hi[n]]  # noqa: E731
        q_h = h[:, [hi[j] for j in HUMAN_JOINTS]]
        q_r = self.robot_joints(q_h)
        jr = {j: q_r[:, i] for i, j in enumerate(HUMAN_JOINTS)}
        jh = {j: q_h[:, i] for i, j in enumerate(HUMAN_JOINTS)}
        waist = np.clip(self.robot_waist(col("pelvis_z")), *c.robot_waist_range_m)
        pelvis_h = h[:, [hi["pelvis_x"], hi["pelvis_y"], hi["pelvis_z"]]]
        ls_h, rs_h = c.human.shoulders(pelvis_h, jh["torso_pitch"], jh["torso_yaw"], jh["torso_roll"])
        ls_r, rs_r = self.robot_shoulders(waist, jr["torso_pitch"], jr["torso_yaw"], jr["torso_roll"])
        lh = h[:, [hi["l_hand_x"], hi["l_hand_y"], hi["l_hand_z"]]]
        rh = h[:, [hi["r_hand_x"], hi["r_hand_y"], hi["r_hand_z"]]]
        lh_r = self.clamp_hand(ls_r + self.k_arm * (lh - ls_h), ls_r)
        rh_r = self.clamp_hand(rs_r + self.k_arm * (rh - rs_h), rs_r)
        com_x = np.clip(self.k_body * col("com_x"), *c.com_x_range_m)
        com_y = np.clip(self.k_body * col("com_y"), *c.com_y_range_m)
        out = {
            "com_x": com_x, "com_y": com_y, "waist_z": waist,
            "l_hand_x": lh_r[:, 0], "l_hand_y": lh_r[:, 1], "l_hand_z": lh_r[:, 2],
            "r_hand_x": rh_r[:, 0], "r_hand_y": rh_r[:, 1], "r_hand_z": rh_r[:, 2],
        }
        out.update(jr)
        return np.stack([out[n] for n in CHANNEL_NAMES], axis=1)

    def retarget(self, human: Trajectory) -> Trajectory:
        """R on a human-space trajectory (channels by name, any order); returns a robot-space Trajectory."""
        values = self.retarget_values(human.select(HUMAN_CHANNELS))
        meta = dict(human.meta)
        meta["space"] = "robot"
        return Trajectory(human.t_s, values, CHANNEL_NAMES, task=human.task, name=human.name, meta=meta)

    def human_hand_for(
        self,
        robot_hand: np.ndarray,
        side: str,
        pelvis: np.ndarray,
        torso_pitch_rad: float,
        torso_yaw_rad: float,
        torso_roll_rad: float,
    ) -> np.ndarray:
        """Inverse of the hand map for one posture: the human hand position (3,) [m] whose image is
        ``robot_hand`` (3,) [m] when the person stands with this ``pelvis`` (3,) and torso angles [rad].

        This is what an operator does: they move their hand until the *robot's* hand reaches the object.
        """
        if side not in ("l", "r"):
            raise ConfigError(f"side must be 'l' or 'r', got {side!r}")
        c = self.config
        ls_h, rs_h = c.human.shoulders(np.asarray(pelvis, dtype=np.float64), torso_pitch_rad, torso_yaw_rad, torso_roll_rad)
        idx = {j: i for i, j in enumerate(HUMAN_JOINTS)}
        q_h = np.zeros(len(HUMAN_JOINTS))
        q_h[idx["torso_pitch"]], q_h[idx["torso_yaw"]], q_h[idx["torso_roll"]] = torso_pitch_rad, torso_yaw_rad, torso_roll_rad
        q = self.robot_joints(q_h)
        waist = float(np.clip(self.robot_waist(pelvis[2]), *c.robot_waist_range_m))
        ls_r, rs_r = self.robot_shoulders(waist, q[idx["torso_pitch"]], q[idx["torso_yaw"]], q[idx["torso_roll"]])
        s_h, s_r = (ls_h, ls_r) if side == "l" else (rs_h, rs_r)
        return s_h + (np.asarray(robot_hand, dtype=np.float64) - s_r) / self.k_arm
