"""A person of configurable size: segment proportions, shoulder positions and centre of mass.

Proportions are fractions of the standing height H from Winter, *Biomechanics and Motor Control of Human
Movement* (4th ed., 2009), Fig. 4.1 (segment lengths) and Table 4.1 (segment masses). The model is the minimum
the operator model needs: a pelvis that moves up/down/back, a rigid trunk pitching/yawing/rolling about the
hip centre, two shoulders on top of it and arms reaching from the shoulders.

**Human frame** (same convention as the robot frame of :mod:`shared.channels`): x forward, y to the person's
left, z up, origin on the floor midway between the feet. Angles use the robot's sign conventions (iCub):
torso_pitch > 0 bends forward, torso_yaw > 0 turns to the right, torso_roll > 0 leans to the left,
neck_pitch < 0 looks down, neck_yaw > 0 looks left, shoulder_yaw > 0 rotates the upper arm inwards,
elbow = flexion (0 straight).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from shared.errors import ConfigError

__all__ = ["HumanBody", "trunk_rotation"]


#: an angle or an array of them [rad]
Angle = float | np.ndarray


def trunk_rotation(pitch_rad: Angle, yaw_rad: Angle, roll_rad: Angle) -> np.ndarray:
    """Rotation of the trunk in the body frame, shape (..., 3, 3).

    R = Ry(pitch) @ Rx(roll) @ Rz(-yaw), the order of the iCub torso chain (pitch, then roll, then yaw):
    pitch > 0 tips the trunk forward (+x), roll > 0 leans it to the left (+y), yaw > 0 turns it to the right
    (about -z), matching the iCub torso joints.
    """
    p = np.asarray(pitch_rad, dtype=np.float64)
    y = np.asarray(yaw_rad, dtype=np.float64)
    r = np.asarray(roll_rad, dtype=np.float64)
    shape = np.broadcast(p, y, r).shape
    if p.size == 1 and y.size == 1 and r.size == 1:
        # one rotation (the live inputs' case, 100 times a second): the same products without stacking arrays
        return _trunk_rotation_one(float(p.flat[0]), float(y.flat[0]), float(r.flat[0])).reshape(shape + (3, 3))
    p, y, r = (np.broadcast_to(a, shape) for a in (p, y, r))
    one, zero = np.ones(shape), np.zeros(shape)
    cy, sy = np.cos(-y), np.sin(-y)
    cr, sr = np.cos(r), np.sin(r)
    cp, sp = np.cos(p), np.sin(p)
    Rz = np.stack([np.stack([cy, -sy, zero], -1), np.stack([sy, cy, zero], -1), np.stack([zero, zero, one], -1)], -2)
    # roll about x, positive tilts the top toward +y
    Rx = np.stack([np.stack([one, zero, zero], -1), np.stack([zero, cr, -sr], -1), np.stack([zero, sr, cr], -1)], -2)
    Rx = np.swapaxes(Rx, -1, -2)
    # pitch about y, positive tilts the top toward +x
    Ry = np.stack([np.stack([cp, zero, sp], -1), np.stack([zero, one, zero], -1), np.stack([-sp, zero, cp], -1)], -2)
    return Ry @ Rx @ Rz


def _trunk_rotation_one(p: float, y: float, r: float) -> np.ndarray:
    """:func:`trunk_rotation` of one (pitch, yaw, roll) [rad], shape (3, 3)."""
    cy, sy, cr, sr, cp, sp = math.cos(-y), math.sin(-y), math.cos(r), math.sin(r), math.cos(p), math.sin(p)
    Rz = np.array([[cy, -sy, 0.0], [sy, cy, 0.0], [0.0, 0.0, 1.0]])
    Rx = np.array([[1.0, 0.0, 0.0], [0.0, cr, sr], [0.0, -sr, cr]])
    Ry = np.array([[cp, 0.0, sp], [0.0, 1.0, 0.0], [-sp, 0.0, cp]])
    return Ry @ Rx @ Rz


@dataclass(frozen=True)
class HumanBody:
    """Segment geometry of a person of height ``height_m``.

    Attributes:
        height_m: standing height H [m] (1.2 to 2.2).
        pelvis_back_per_pitch: how far the pelvis moves back per metre of forward trunk-top travel when bending
            (people shift the hips back to keep the centre of mass over the feet; about 0.35, see Winter 2009
            ch. 4 for the mass distribution it balances) [-].
    """

    height_m: float = 1.75
    pelvis_back_per_pitch: float = 0.35

    def __post_init__(self) -> None:
        if not (1.2 <= self.height_m <= 2.2):
            raise ConfigError(f"HumanBody.height_m = {self.height_m!r} m is outside [1.2, 2.2] m")
        if not (0.0 <= self.pelvis_back_per_pitch <= 1.0):
            raise ConfigError(f"HumanBody.pelvis_back_per_pitch = {self.pelvis_back_per_pitch!r} outside [0, 1]")

    # Winter (2009) Fig. 4.1, fractions of H
    @property
    def hip_height_m(self) -> float:
        """Standing height of the hip centre (greater trochanter, 0.530 H) [m]."""
        return 0.530 * self.height_m

    @property
    def trunk_length_m(self) -> float:
        """Hip centre to shoulder joint (0.818 H - 0.530 H) [m]."""
        return 0.288 * self.height_m

    @property
    def shoulder_half_width_m(self) -> float:
        """Half the shoulder width (0.259 H / 2) [m]."""
        return 0.1295 * self.height_m

    @property
    def upper_arm_m(self) -> float:
        """Shoulder to elbow (0.186 H) [m]."""
        return 0.186 * self.height_m

    @property
    def forearm_m(self) -> float:
        """Elbow to wrist (0.146 H) [m]."""
        return 0.146 * self.height_m

    @property
    def hand_grip_m(self) -> float:
        """Wrist to the grip centre (half the 0.108 H hand length) [m]."""
        return 0.054 * self.height_m

    @property
    def arm_length_m(self) -> float:
        """Shoulder to grip centre with the elbow straight [m]."""
        return self.upper_arm_m + self.forearm_m + self.hand_grip_m

    @property
    def neck_length_m(self) -> float:
        """Shoulder line to the eyes (0.936 H - 0.818 H) [m]."""
        return 0.118 * self.height_m

    def pelvis(self, drop_m: float | np.ndarray, torso_pitch_rad: Angle) -> np.ndarray:
        """Pelvis (hip centre) position, shape (..., 3) [m], for a knee-bend drop [m] and a trunk pitch [rad]."""
        drop = np.asarray(drop_m, dtype=np.float64)
        pitch = np.asarray(torso_pitch_rad, dtype=np.float64)
        x = -self.pelvis_back_per_pitch * self.trunk_length_m * np.sin(pitch)
        z = self.hip_height_m - drop
        return np.stack(np.broadcast_arrays(x, np.zeros_like(x), z), axis=-1)

    def shoulders(
        self, pelvis: np.ndarray, torso_pitch_rad: Angle, torso_yaw_rad: Angle, torso_roll_rad: Angle
    ) -> tuple[np.ndarray, np.ndarray]:
        """Left and right shoulder positions, each shape (..., 3) [m]."""
        R = trunk_rotation(torso_pitch_rad, torso_yaw_rad, torso_roll_rad)
        L, w = self.trunk_length_m, self.shoulder_half_width_m
        left = pelvis + R @ np.array([0.0, w, L])
        right = pelvis + R @ np.array([0.0, -w, L])
        return left, right

    def eyes(
        self, pelvis: np.ndarray, torso_pitch_rad: Angle, torso_yaw_rad: Angle, torso_roll_rad: Angle
    ) -> np.ndarray:
        """Mid-eye position (head on an upright neck above the trunk), shape (..., 3) [m]."""
        R = trunk_rotation(torso_pitch_rad, torso_yaw_rad, torso_roll_rad)
        return pelvis + R @ np.array([0.03 * self.height_m, 0.0, self.trunk_length_m + self.neck_length_m])

    def centre_of_mass(
        self,
        pelvis: np.ndarray,
        torso_pitch_rad: Angle,
        torso_yaw_rad: Angle,
        torso_roll_rad: Angle,
        l_hand: np.ndarray,
        r_hand: np.ndarray,
    ) -> np.ndarray:
        """Whole-body centre of mass, shape (..., 3) [m], from Winter's (2009, Table 4.1) mass fractions.

        Head, neck and trunk (0.578 of the mass, centre 0.6 of the way from the hips to the shoulders, a little
        forward for the head), each arm (0.050, centre half-way from the shoulder to the hand), legs (0.322,
        centre half-way between the feet and the hips).
        """
        R = trunk_rotation(torso_pitch_rad, torso_yaw_rad, torso_roll_rad)
        hat = pelvis + R @ np.array([0.01 * self.height_m, 0.0, 0.6 * self.trunk_length_m + 0.04 * self.height_m])
        ls, rs = self.shoulders(pelvis, torso_pitch_rad, torso_yaw_rad, torso_roll_rad)
        arms_l = 0.5 * (ls + l_hand)
        arms_r = 0.5 * (rs + r_hand)
        legs = 0.5 * pelvis
        return 0.578 * hat + 0.050 * arms_l + 0.050 * arms_r + 0.322 * legs
