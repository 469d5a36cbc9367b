"""The iCub model: one URDF, two consumers (PlaCo/pinocchio and MuJoCo), joints mapped by name.

The robot is ``iCubGazeboV2_5`` from ``icub-models`` (32 revolute joints: legs 2x6, torso 3, neck 3, arms 2x7,
STL meshes). Pinocchio orders joints differently from the URDF (MuJoCo keeps the URDF order), so every
exchange between the two goes through :class:`JointMap`, built once by name.

Frames used across the robot station (STACK.md, "The iCub model"): feet ``l_sole``/``r_sole`` (x forward,
z up), hands ``l_hand``/``r_hand``, pelvis and floating base ``root_link``, ``chest``, ``head`` (x = robot
left, y = up, z = forward). The foot mesh bottom is :data:`SOLE_HEIGHT_M` below the sole frame, so with the feet
flat on the floor (z = 0) the sole frames are at z = SOLE_HEIGHT_M.
"""

from __future__ import annotations

import functools
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Mapping, Sequence

import numpy as np

from shared.errors import MissingDependencyError, ModelError

__all__ = [
    "ROBOT_NAME",
    "SOLE_HEIGHT_M",
    "JOINT_NAMES",
    "urdf_path",
    "package_root",
    "urdf_text",
    "kinematic_urdf_text",
    "mujoco_urdf_text",
    "urdf_joint_names",
    "JointMap",
]

#: the icub-models robot used everywhere (STL meshes; the DAE ones cannot be loaded by MuJoCo)
ROBOT_NAME = "iCubGazeboV2_5"

#: height of the sole frames above the bottom of the foot mesh, i.e. above the floor [m]
SOLE_HEIGHT_M = 0.0105

#: the 32 actuated joints in the canonical order of this project (telemetry, controller and simulation vectors)
JOINT_NAMES: tuple[str, ...] = (
    "torso_pitch", "torso_roll", "torso_yaw",
    "neck_pitch", "neck_roll", "neck_yaw",
    "l_shoulder_pitch", "l_shoulder_roll", "l_shoulder_yaw", "l_elbow", "l_wrist_prosup", "l_wrist_pitch",
    "l_wrist_yaw",
    "r_shoulder_pitch", "r_shoulder_roll", "r_shoulder_yaw", "r_elbow", "r_wrist_prosup", "r_wrist_pitch",
    "r_wrist_yaw",
    "l_hip_pitch", "l_hip_roll", "l_hip_yaw", "l_knee", "l_ankle_pitch", "l_ankle_roll",
    "r_hip_pitch", "r_hip_roll", "r_hip_yaw", "r_knee", "r_ankle_pitch", "r_ankle_roll",
)  # fmt: skip


def _icub_models():
    try:
        import icub_models
    except ImportError as e:  # pragma: no cover - declared in the robot extras
        raise MissingDependencyError("the iCub model needs `pip install icub-models`") from e
    return icub_models


def urdf_path(robot: str = ROBOT_NAME) -> Path:
    """Absolute path of the robot's ``model.urdf``."""
    icub_models = _icub_models()
    names = list(icub_models.get_robot_names())
    if robot not in names:
        raise ModelError(f"unknown icub-models robot {robot!r}; valid: {', '.join(sorted(names))}")
    return Path(icub_models.get_model_file(robot))


def package_root() -> Path:
    """The directory that ``package://iCub/`` stands for (``share/iCub``)."""
    return Path(_icub_models().get_models_path()).parent


@functools.lru_cache(maxsize=4)
def urdf_text(robot: str = ROBOT_NAME) -> str:
    """The URDF as shipped."""
    return urdf_path(robot).read_text()


def _strip(text: str, tag: str) -> str:
    return re.sub(rf"<{tag}\b[^>]*/>|<{tag}\b.*?</{tag}>", "", text, flags=re.S)


@functools.lru_cache(maxsize=4)
def kinematic_urdf_text(robot: str = ROBOT_NAME) -> str:
    """The URDF without visual, collision and gazebo blocks, for PlaCo.

    PlaCo loads it in about 20 ms without meshes (about 2 s and a ROS_PACKAGE_PATH with them).
    """
    text = urdf_text(robot)
    for tag in ("visual", "collision", "gazebo"):
        text = _strip(text, tag)
    return text


def mujoco_urdf_text(robot: str = ROBOT_NAME, mesh_reduction: float = 0.9) -> str:
    """The URDF prepared for MuJoCo: gazebo blocks removed, visual blocks removed (the collision blocks use
    the same meshes, and MuJoCo keeps one geom per collision block), and each ``package://iCub/...`` mesh
    replaced by the absolute path of its decimated cached copy (MuJoCo does not resolve ``package://``).

    Args:
        robot: icub-models robot name.
        mesh_reduction: fraction of mesh triangles removed (0 keeps the original meshes).
    """
    from robot_station.meshes import decimated_mesh_path

    text = _strip(_strip(urdf_text(robot), "gazebo"), "visual")
    root = package_root()

    def repl(m: re.Match[str]) -> str:
        src = root / m.group(1)
        if not src.exists():
            raise ModelError(f"mesh {src} referenced by the URDF does not exist; reinstall icub-models")
        path = decimated_mesh_path(src, mesh_reduction) if mesh_reduction > 0 else src
        return f'filename="{path}"'

    return re.sub(r'filename="package://iCub/([^"]+)"', repl, text)


@functools.lru_cache(maxsize=4)
def urdf_joint_names(robot: str = ROBOT_NAME) -> tuple[str, ...]:
    """Names of the revolute joints in the order they appear in the URDF."""
    return tuple(re.findall(r'<joint\s+name="([^"]+)"\s+type="(?:revolute|continuous)"', urdf_text(robot)))


@dataclass(frozen=True)
class JointMap:
    """Index maps between a source and a destination joint ordering, built once by name.

    Attributes:
        names: joint names in canonical order (:data:`JOINT_NAMES`), shape (n,).
        src_index: ``src_index[i]`` = position of ``names[i]`` in the source vector.
        dst_index: ``dst_index[i]`` = position of ``names[i]`` in the destination vector.
    """

    names: tuple[str, ...]
    src_index: np.ndarray
    dst_index: np.ndarray

    @classmethod
    def build(cls, names: Sequence[str], src: Mapping[str, int], dst: Mapping[str, int]) -> "JointMap":
        """Map ``names`` from a source name->index mapping to a destination one.

        Raises:
            ModelError: a name is missing on one side (the message lists the names that are there).
        """
        for side, m in (("source", src), ("destination", dst)):
            missing = [n for n in names if n not in m]
            if missing:
                raise ModelError(f"joints {missing} missing in the {side}; it has {sorted(m)}")
        s = np.array([src[n] for n in names], dtype=np.int64)
        d = np.array([dst[n] for n in names], dtype=np.int64)
        s.setflags(write=False)
        d.setflags(write=False)
        return cls(tuple(names), s, d)

    def transfer(self, src_vector: np.ndarray, dst_vector: np.ndarray) -> np.ndarray:
        """Copy the mapped joints of ``src_vector`` into ``dst_vector`` (in place) and return it."""
        dst_vector[self.dst_index] = np.asarray(src_vector)[self.src_index]
        return dst_vector
