"""The command channel set: the one definition of what an operator command contains.

These are exactly the references of the paper's whole-body controller (METHOD.md, "ProMPs"): the centre of
mass ground projection, the waist height, both hand positions, per arm shoulder rotation / elbow flexion /
forearm rotation, neck flexion and rotation, torso flexion, rotation and abduction: N = 20 scalars.

**Robot frame** (every position channel): x forward, y to the robot's left, z up, origin on the floor midway
between the two feet (the soles' mid-point projected on the ground). Positions in metres, angles in radians.

Joint channels name the iCub joint they drive (``joint``), so the controller and the simulator address them by
name. ``lower``/``upper`` are *plausibility* bounds used to reject absurd values on the wire: for joint
channels they are the iCub joint limits widened by :data:`JOINT_MARGIN_RAD`; the controller then clamps to
the exact robot limits. Everything else (retargeting, predictor, datasets, controller) takes the order and
names from :data:`COMMAND_CHANNELS`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal, Mapping, Sequence

import numpy as np

from shared.errors import ValidationError

__all__ = [
    "Channel",
    "COMMAND_CHANNELS",
    "CHANNEL_NAMES",
    "CHANNEL_INDEX",
    "N_CHANNELS",
    "HAND_CHANNELS",
    "LEFT_HAND",
    "RIGHT_HAND",
    "COM_XY",
    "JOINT_MARGIN_RAD",
    "channel",
    "channel_indices",
    "lower_bounds",
    "upper_bounds",
    "validate_command_vector",
    "vector_from_mapping",
    "mapping_from_vector",
]

ChannelKind = Literal["com", "waist", "hand", "joint"]

#: margin added on both sides of the iCub joint limits before a joint value counts as absurd [rad]
JOINT_MARGIN_RAD = 0.35


@dataclass(frozen=True)
class Channel:
    """One scalar reference of the command.

    Attributes:
        name: unique channel name, e.g. ``"r_hand_x"``.
        unit: ``"m"`` or ``"rad"``.
        kind: ``"com"``, ``"waist"``, ``"hand"`` or ``"joint"``.
        lower: plausibility lower bound (values below are rejected) [unit].
        upper: plausibility upper bound [unit].
        description: what the value means, in the robot frame.
        joint: the iCub joint this channel drives (joint channels only).
        robot_lower: the exact robot joint limit (joint channels) [rad].
        robot_upper: the exact robot joint limit (joint channels) [rad].
    """

    name: str
    unit: Literal["m", "rad"]
    kind: ChannelKind
    lower: float
    upper: float
    description: str
    joint: str | None = None
    robot_lower: float | None = None
    robot_upper: float | None = None


def _joint(name: str, lo: float, hi: float, description: str) -> Channel:
    return Channel(
        name=name,
        unit="rad",
        kind="joint",
        lower=lo - JOINT_MARGIN_RAD,
        upper=hi + JOINT_MARGIN_RAD,
        description=description,
        joint=name,
        robot_lower=lo,
        robot_upper=hi,
    )


# iCub joint limits (icub-models 3.2.0, iCubGazeboV2_5 URDF) [rad]
COMMAND_CHANNELS: tuple[Channel, ...] = (
    Channel("com_x", "m", "com", -0.30, 0.30, "centre of mass ground projection, forward"),
    Channel("com_y", "m", "com", -0.30, 0.30, "centre of mass ground projection, left"),
    Channel("waist_z", "m", "waist", 0.20, 0.90, "waist (root_link) height above the floor"),
    Channel("l_hand_x", "m", "hand", -0.60, 0.90, "left hand position, forward"),
    Channel("l_hand_y", "m", "hand", -0.90, 0.90, "left hand position, left"),
    Channel("l_hand_z", "m", "hand", -0.10, 1.40, "left hand position, up"),
    Channel("r_hand_x", "m", "hand", -0.60, 0.90, "right hand position, forward"),
    Channel("r_hand_y", "m", "hand", -0.90, 0.90, "right hand position, left"),
    Channel("r_hand_z", "m", "hand", -0.10, 1.40, "right hand position, up"),
    _joint("l_shoulder_yaw", -0.6457718232379019, 1.3962634015954636, "left shoulder rotation"),
    _joint("l_elbow", 0.2617993877991494, 1.8500490071139892, "left elbow flexion"),
    _joint("l_wrist_prosup", -1.0471975511965976, 1.0471975511965976, "left forearm rotation"),
    _joint("r_shoulder_yaw", -0.6457718232379019, 1.3962634015954636, "right shoulder rotation"),
    _joint("r_elbow", 0.2617993877991494, 1.8500490071139892, "right elbow flexion"),
    _joint("r_wrist_prosup", -1.0471975511965976, 1.0471975511965976, "right forearm rotation"),
    _joint("neck_pitch", -0.6981317007977318, 0.3839724354387525, "neck flexion"),
    _joint("neck_yaw", -0.8726646259971648, 0.8726646259971648, "neck rotation"),
    _joint("torso_pitch", -0.3490658503988659, 1.2217304763960306, "torso flexion"),
    _joint("torso_yaw", -0.8726646259971648, 0.8726646259971648, "torso rotation"),
    _joint("torso_roll", -0.5235987755982988, 0.5235987755982988, "torso abduction"),
)

CHANNEL_NAMES: tuple[str, ...] = tuple(c.name for c in COMMAND_CHANNELS)
CHANNEL_INDEX: Mapping[str, int] = {name: i for i, name in enumerate(CHANNEL_NAMES)}
N_CHANNELS: int = len(COMMAND_CHANNELS)

LEFT_HAND: tuple[str, str, str] = ("l_hand_x", "l_hand_y", "l_hand_z")
RIGHT_HAND: tuple[str, str, str] = ("r_hand_x", "r_hand_y", "r_hand_z")
HAND_CHANNELS: tuple[str, ...] = LEFT_HAND + RIGHT_HAND
COM_XY: tuple[str, str] = ("com_x", "com_y")

_LOWER = np.array([c.lower for c in COMMAND_CHANNELS])
_UPPER = np.array([c.upper for c in COMMAND_CHANNELS])
_LOWER.setflags(write=False)
_UPPER.setflags(write=False)


def channel(name: str) -> Channel:
    """The channel called ``name``; raises ``KeyError`` listing the valid names."""
    try:
        return COMMAND_CHANNELS[CHANNEL_INDEX[name]]
    except KeyError:
        raise KeyError(f"unknown channel {name!r}; valid channels: {', '.join(CHANNEL_NAMES)}") from None


def channel_indices(names: Sequence[str]) -> np.ndarray:
    """Indices of ``names`` in :data:`COMMAND_CHANNELS` order, shape (len(names),)."""
    return np.array([CHANNEL_INDEX[channel(n).name] for n in names], dtype=int)


def lower_bounds() -> np.ndarray:
    """Plausibility lower bounds, shape (N_CHANNELS,), read-only."""
    return _LOWER


def upper_bounds() -> np.ndarray:
    """Plausibility upper bounds, shape (N_CHANNELS,), read-only."""
    return _UPPER


def validate_command_vector(values: np.ndarray) -> np.ndarray:
    """Check a command vector before it may be executed.

    Args:
        values: shape (N_CHANNELS,), in :data:`COMMAND_CHANNELS` order, SI units.

    Returns:
        ``values`` as a float64 array.

    Raises:
        ValidationError: wrong shape (reason ``"channels"``), NaN/inf (``"nan"``) or a value outside its
            plausibility bounds (``"range"``); the message names the channel.
    """
    v = np.asarray(values, dtype=np.float64)
    if v.shape != (N_CHANNELS,):
        raise ValidationError(
            f"command has shape {v.shape}, expected ({N_CHANNELS},) in the order of shared.channels.CHANNEL_NAMES",
            reason="channels",
        )
    if not np.all(np.isfinite(v)):
        bad = [CHANNEL_NAMES[i] for i in np.flatnonzero(~np.isfinite(v))]
        raise ValidationError(f"command has non-finite values in {bad}", reason="nan")
    out = (v < _LOWER) | (v > _UPPER)
    if np.any(out):
        i = int(np.flatnonzero(out)[0])
        c = COMMAND_CHANNELS[i]
        raise ValidationError(
            f"channel {c.name!r} = {v[i]!r} {c.unit} is outside its plausible range [{c.lower:.3f}, {c.upper:.3f}]",
            reason="range",
        )
    return v


def vector_from_mapping(values: Mapping[str, float]) -> np.ndarray:
    """Build a command vector (N_CHANNELS,) from a name -> value mapping holding exactly the channel set."""
    missing = [n for n in CHANNEL_NAMES if n not in values]
    extra = [n for n in values if n not in CHANNEL_INDEX]
    if missing or extra:
        raise ValidationError(f"wrong channel set: missing {missing}, unknown {extra}", reason="channels")
    return np.array([float(values[n]) for n in CHANNEL_NAMES], dtype=np.float64)


def mapping_from_vector(values: np.ndarray) -> dict[str, float]:
    """The inverse of :func:`vector_from_mapping`."""
    v = np.asarray(values, dtype=np.float64).reshape(-1)
    if v.shape != (N_CHANNELS,):
        raise ValidationError(f"expected {N_CHANNELS} values, got {v.shape[0]}", reason="channels")
    return {n: float(x) for n, x in zip(CHANNEL_NAMES, v)}
