"""The whole-body controller: PlaCo inverse kinematics tracking exactly the paper's references.

Inputs are the 20 command channels of :mod:`shared.channels` in the robot frame (x forward, y left, z up, origin
on the floor midway between the feet): centre-of-mass ground projection (x, y), waist height, left and right hand
positions, per arm shoulder rotation / elbow flexion / forearm rotation, neck flexion and rotation, torso
flexion, rotation and abduction. Both feet are fixed; joint position and velocity limits are enforced; balance is a
static criterion: the centre of mass stays inside the support polygon (the convex hull of both soles) shrunk by a
margin.

Tasks, named with their priority and weight (PlaCo has two levels: ``hard`` constraints and ``soft`` weighted
tasks; every reference is soft, so an unreachable reference leaves an error instead of an infeasible problem):

=================  ========  =========================================================================
task               priority  what
=================  ========  =========================================================================
``l_foot``         hard      l_sole pose fixed where it was at start
``r_foot``         hard      r_sole pose fixed
``com_polygon``    hard      CoM xy inside the support polygon shrunk by ``com_margin_m``
``l_hand``         soft      l_hand position (weight ``hand_weight``)
``r_hand``         soft      r_hand position
``com_xy``         soft      CoM ground projection (``com_weight``)
``waist_z``        soft      root_link height (``waist_weight``)
``pelvis_orient``  soft      root_link upright, facing forward (``pelvis_orientation_weight``)
``posture``        soft      the 11 joint channels (``joint_weight``)
``rest``           soft      every other upper-body joint towards the rest posture (``rest_weight``)
``regularization`` soft      small velocity regularisation
=================  ========  =========================================================================

References are clamped before they reach the solver: joint channels to the exact robot limits, the CoM
reference into the shrunk support polygon, the waist height into ``waist_z_range_m``. Hand references are not
clamped (an unreachable hand target pulls the hand as close as the soft tasks allow). The solver integrates
joint velocities over ``dt_s`` and PlaCo bounds them by the URDF velocity limits scaled by ``velocity_scale``.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Mapping

import numpy as np

from robot_station.model import JOINT_NAMES, SOLE_HEIGHT_M, JointMap, kinematic_urdf_text
from shared.channels import CHANNEL_INDEX, COMMAND_CHANNELS, N_CHANNELS
from shared.errors import ConfigError, ControllerError, MissingDependencyError

__all__ = [
    "ControllerConfig",
    "ControllerOutput",
    "TaskError",
    "WholeBodyController",
    "DEFAULT_STANCE",
    "support_polygon",
]

#: bent-knee stance with the torso upright (STACK.md) and the arms in the operator's rest posture: the hands at
#: (0.137, +-0.164, 0.559) m, within 2.5 cm of where a retargeted operator at rest puts them (generated motions
#: start at (0.112, +-0.160, 0.546) m, shoulder yaw 0.105 rad, elbow 1.17 rad; ``shared.dataset.NOMINAL_COMMAND``),
#: the wrists turned out (pitch -0.25 rad) and up (yaw -0.3 rad) so that the fingers point forward, above the
#: table top (their lowest point 22 mm above it). At rest the robot touches no object of any scene variant or
#: Goals position, and its first commands (the operator's rest) move the hands by about 2 cm. (The earlier
#: stance held the hands forward at (0.246, +-0.149, 0.638) m, the fingers reaching x = 0.398 m: in the bottle
#: of 5 of the 17 Goals positions of seed 0 and in the demo's first bottle, which the 0.5 s resume blend to the
#: operator's rest then knocked over.) [rad]
DEFAULT_STANCE: Mapping[str, float] = {
    "l_hip_pitch": 0.25, "l_knee": -0.5, "l_ankle_pitch": -0.25,
    "r_hip_pitch": 0.25, "r_knee": -0.5, "r_ankle_pitch": -0.25,
    "l_shoulder_pitch": 0.17, "l_shoulder_roll": 0.30, "l_shoulder_yaw": 0.0, "l_elbow": 1.2,
    "l_wrist_pitch": -0.25, "l_wrist_yaw": -0.3,
    "r_shoulder_pitch": 0.17, "r_shoulder_roll": 0.30, "r_shoulder_yaw": 0.0, "r_elbow": 1.2,
    "r_wrist_pitch": -0.25, "r_wrist_yaw": -0.3,
    "neck_pitch": -0.25,
}  # fmt: skip

#: sole outlines in each sole frame (x forward, y left) [m]: (x_min, x_max, y_min, y_max). They are the URDF's
#: foot collision boxes (0.16 x 0.072 m, centred 26.5 mm forward and 5 mm outward of the sole frame).
SOLE_RECT_M: Mapping[str, tuple[float, float, float, float]] = {
    "l": (-0.0535, 0.1065, -0.031, 0.041),
    "r": (-0.0535, 0.1065, -0.041, 0.031),
}

_JOINT_CHANNELS = tuple(c for c in COMMAND_CHANNELS if c.kind == "joint")


def support_polygon(T_world_lsole: np.ndarray, T_world_rsole: np.ndarray) -> np.ndarray:
    """Convex hull of both sole rectangles projected on the ground, counter-clockwise.

    Args:
        T_world_lsole: (4, 4) pose of l_sole in the robot frame.
        T_world_rsole: (4, 4) pose of r_sole.

    Returns:
        Vertices, shape (k, 2) [m], counter-clockwise, no repeated first vertex.
    """
    pts = []
    for side, T in (("l", T_world_lsole), ("r", T_world_rsole)):
        x0, x1, y0, y1 = SOLE_RECT_M[side]
        corners = np.array([[x0, y0, 0, 1], [x1, y0, 0, 1], [x1, y1, 0, 1], [x0, y1, 0, 1]], dtype=float).T
        pts.append((T @ corners)[:2])
    return _convex_hull(np.hstack(pts).T)


def _convex_hull(pts: np.ndarray) -> np.ndarray:
    """Andrew's monotone chain; returns counter-clockwise vertices, shape (k, 2)."""
    p = sorted(map(tuple, np.round(pts, 12)))

    def cross(o, a, b):
        return (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])

    lower: list = []
    for q in p:
        while len(lower) >= 2 and cross(lower[-2], lower[-1], q) <= 0:
            lower.pop()
        lower.append(q)
    upper: list = []
    for q in reversed(p):
        while len(upper) >= 2 and cross(upper[-2], upper[-1], q) <= 0:
            upper.pop()
        upper.append(q)
    return np.array(lower[:-1] + upper[:-1], dtype=float)


def polygon_signed_distance(polygon: np.ndarray, point: np.ndarray) -> float:
    """Signed distance from ``point`` (2,) to the boundary of a convex CCW polygon (k, 2) [m]; > 0 inside."""
    d = np.inf
    k = polygon.shape[0]
    for i in range(k):
        a, b = polygon[i], polygon[(i + 1) % k]
        e = b - a
        n = np.array([-e[1], e[0]]) / np.linalg.norm(e)  # inward normal of a CCW polygon
        d = min(d, float(n @ (point - a)))
    return d


@dataclass(frozen=True)
class ControllerConfig:
    """Whole-body controller settings (validated when built).

    Attributes:
        dt_s: control period the solver integrates over [s].
        hand_weight: weight of the hand position tasks [1/m^2 scale].
        com_weight: weight of the CoM ground-projection task.
        waist_weight: weight of the waist height task.
        pelvis_orientation_weight: weight of the pelvis upright task.
        joint_weight: weight of the 11 joint-channel posture references.
        rest_weight: weight pulling the remaining upper-body joints to the rest posture.
        regularization: velocity regularisation weight.
        com_margin_m: margin kept between the CoM and the support polygon's edge [m].
        waist_z_range_m: the waist height reference is clamped into this range [m].
        velocity_scale: fraction of the URDF joint velocity limits the solver may use.
        max_hand_step_m: the hand targets given to the solver are at most this far from the current hands [m]
            (the error is still reported against the full reference). A far, unreachable target would
            otherwise make one linearised step huge and drive the arm into a poor configuration; with the
            step bounded, the hand approaches the closest reachable point like a gradient descent.
        stance: initial joint positions by name [rad] (unnamed joints start at 0, clamped to their limits).
    """

    dt_s: float = 0.01
    hand_weight: float = 100.0
    com_weight: float = 10.0
    waist_weight: float = 10.0
    pelvis_orientation_weight: float = 10.0
    joint_weight: float = 0.05
    rest_weight: float = 1e-2
    regularization: float = 1e-4
    com_margin_m: float = 0.02
    waist_z_range_m: tuple[float, float] = (0.45, 0.65)
    velocity_scale: float = 1.0
    max_hand_step_m: float = 0.03
    stance: Mapping[str, float] = field(default_factory=lambda: dict(DEFAULT_STANCE))

    def __post_init__(self) -> None:
        if not 1e-4 <= self.dt_s <= 0.1:
            raise ConfigError(f"dt_s must be in [1e-4, 0.1] s, got {self.dt_s!r}")
        for name in ("hand_weight", "com_weight", "waist_weight", "pelvis_orientation_weight", "joint_weight",
                     "rest_weight", "regularization"):  # fmt: skip
            v = getattr(self, name)
            if not (np.isfinite(v) and v >= 0):
                raise ConfigError(f"{name} must be a finite weight >= 0, got {v!r}")
        if not 0.0 <= self.com_margin_m <= 0.03:
            raise ConfigError(f"com_margin_m must be in [0, 0.03] m (the soles are 54 mm wide), got {self.com_margin_m!r}")
        lo, hi = self.waist_z_range_m
        if not 0.2 <= lo < hi <= 0.9:
            raise ConfigError(f"waist_z_range_m must satisfy 0.2 <= lo < hi <= 0.9 m, got {self.waist_z_range_m!r}")
        if not 0.001 <= self.max_hand_step_m <= 0.5:
            raise ConfigError(f"max_hand_step_m must be in [0.001, 0.5] m, got {self.max_hand_step_m!r}")
        if not 0.0 < self.velocity_scale <= 1.0:
            raise ConfigError(f"velocity_scale must be in (0, 1], got {self.velocity_scale!r}")
        unknown = [n for n in self.stance if n not in JOINT_NAMES]
        if unknown:
            raise ConfigError(f"stance names unknown joints {unknown}; valid: {', '.join(JOINT_NAMES)}")


@dataclass(frozen=True)
class TaskError:
    """Error of one task after a solve.

    Attributes:
        name: task name (see the module table).
        value: error norm, in ``unit``.
        unit: ``"mm"`` for positions, ``"rad"`` for joints / orientation.
    """

    name: str
    value: float
    unit: str


@dataclass(frozen=True)
class ControllerOutput:
    """Result of one controller step.

    Attributes:
        q: joint positions, shape (32,), in :data:`robot_station.model.JOINT_NAMES` order [rad].
        qd: joint velocities over the step, shape (32,) [rad/s].
        T_world_base: (4, 4) pose of root_link in the robot frame.
        l_hand, r_hand: hand positions reached by the kinematic solution, shape (3,) [m].
        com: centre of mass, shape (3,) [m].
        com_margin_m: signed distance of the CoM projection to the support polygon edge, > 0 inside [m].
        reference: the clamped reference that was tracked, shape (20,).
        errors: per-task errors (mm or rad).
        solve_ms: wall time of solve + kinematics update [ms].
    """

    q: np.ndarray
    qd: np.ndarray
    T_world_base: np.ndarray
    l_hand: np.ndarray
    r_hand: np.ndarray
    com: np.ndarray
    com_margin_m: float
    reference: np.ndarray
    errors: tuple[TaskError, ...]
    solve_ms: float

    def error(self, name: str) -> TaskError:
        for e in self.errors:
            if e.name == name:
                return e
        raise KeyError(f"no task {name!r}; tasks: {[e.name for e in self.errors]}")


class WholeBodyController:
    """PlaCo kinematic whole-body controller for iCub with both feet fixed.

    The robot frame is set at construction: the feet are placed flat, parallel, facing +x, their sole frames
    at height :data:`SOLE_HEIGHT_M` and their mid-point above the origin.
    """

    def __init__(self, config: ControllerConfig | None = None) -> None:
        self.config = cfg = config or ControllerConfig()
        try:
            import placo
        except ImportError as e:  # pragma: no cover
            raise MissingDependencyError("the controller needs `pip install placo==0.10.2`") from e
        self._placo = placo
        try:
            self.robot = placo.RobotWrapper("", 0, kinematic_urdf_text())
        except Exception as e:  # placo raises RuntimeError on a malformed URDF
            raise ControllerError(f"PlaCo could not load the iCub URDF: {e}") from e
        r = self.robot
        placo_names = list(r.joint_names())
        q_offset = {n: r.get_joint_offset(n) for n in placo_names}
        canonical = {n: i for i, n in enumerate(JOINT_NAMES)}
        #: canonical (JOINT_NAMES) -> PlaCo configuration vector indices
        self.q_map = JointMap.build(JOINT_NAMES, q_offset, canonical)
        self._q_idx = np.array([q_offset[n] for n in JOINT_NAMES])
        self._v_idx = np.array([r.get_joint_v_offset(n) for n in JOINT_NAMES])
        self.lower = np.empty(len(JOINT_NAMES))
        self.upper = np.empty(len(JOINT_NAMES))
        for i, n in enumerate(JOINT_NAMES):
            lo, hi = r.get_joint_limits(n)
            self.lower[i], self.upper[i] = lo, hi
        for n in JOINT_NAMES:
            r.set_joint(n, float(np.clip(cfg.stance.get(n, 0.0), *r.get_joint_limits(n))))
        if cfg.velocity_scale < 1.0:
            for n in JOINT_NAMES:
                r.set_velocity_limit(n, float(r.model.velocityLimit[r.get_joint_v_offset(n)]) * cfg.velocity_scale)
        r.update_kinematics()
        # place the feet: l_sole flat and facing +x, then centre both soles on the origin
        T = np.eye(4)
        T[2, 3] = SOLE_HEIGHT_M
        r.set_T_world_frame("l_sole", T)
        r.update_kinematics()
        mid = 0.5 * (r.get_T_world_frame("l_sole")[:3, 3] + r.get_T_world_frame("r_sole")[:3, 3])
        T_fb = r.get_T_world_fbase()
        T_fb[:2, 3] -= mid[:2]
        r.set_T_world_fbase(T_fb)
        r.update_kinematics()

        self.T_world_lsole = r.get_T_world_frame("l_sole").copy()
        self.T_world_rsole = r.get_T_world_frame("r_sole").copy()
        self.polygon = support_polygon(self.T_world_lsole, self.T_world_rsole)
        self.rest_q = self.joint_positions()

        s = self.solver = placo.KinematicsSolver(r)
        s.dt = cfg.dt_s
        s.mask_fbase(False)
        s.enable_joint_limits(True)
        s.enable_velocity_limits(True)
        s.add_frame_task("l_sole", self.T_world_lsole).configure("l_foot", "hard", 1.0)
        s.add_frame_task("r_sole", self.T_world_rsole).configure("r_foot", "hard", 1.0)
        # PlaCo wants the polygon clockwise (a counter-clockwise one makes the QP infeasible)
        self._com_polygon = s.add_com_polygon_constraint([p for p in self.polygon[::-1]], cfg.com_margin_m)
        self._com_polygon.configure("com_polygon", "hard", 1.0)
        self._l_hand = s.add_position_task("l_hand", r.get_T_world_frame("l_hand")[:3, 3].copy())
        self._l_hand.configure("l_hand", "soft", cfg.hand_weight)
        self._r_hand = s.add_position_task("r_hand", r.get_T_world_frame("r_hand")[:3, 3].copy())
        self._r_hand.configure("r_hand", "soft", cfg.hand_weight)
        self._com = s.add_com_task(r.com_world().copy())
        self._com.mask.set_axises("xy")
        self._com.configure("com_xy", "soft", cfg.com_weight)
        self._waist = s.add_position_task("root_link", r.get_T_world_frame("root_link")[:3, 3].copy())
        self._waist.mask.set_axises("z")
        self._waist.configure("waist_z", "soft", cfg.waist_weight)
        self._pelvis = s.add_orientation_task("root_link", r.get_T_world_frame("root_link")[:3, :3].copy())
        self._pelvis.configure("pelvis_orient", "soft", cfg.pelvis_orientation_weight)
        self._posture = s.add_joints_task()
        self._posture.configure("posture", "soft", cfg.joint_weight)
        joint_channel_joints = {c.joint for c in _JOINT_CHANNELS}
        legs = [n for n in JOINT_NAMES if "hip" in n or "knee" in n or "ankle" in n]
        self._rest_names = [n for n in JOINT_NAMES if n not in joint_channel_joints and n not in legs]
        self._rest = s.add_joints_task()
        self._rest.set_joints({n: float(self.rest_q[JOINT_NAMES.index(n)]) for n in self._rest_names})
        self._rest.configure("rest", "soft", cfg.rest_weight)
        s.add_regularization_task(cfg.regularization)
        self._jc_idx = np.array([CHANNEL_INDEX[c.name] for c in _JOINT_CHANNELS])
        self._jc_lo = np.array([c.robot_lower for c in _JOINT_CHANNELS])
        self._jc_hi = np.array([c.robot_upper for c in _JOINT_CHANNELS])
        self._q_prev = self.joint_positions()
        self.set_reference(self.current_reference())

    # -- state ---------------------------------------------------------------------------------------------
    def joint_positions(self) -> np.ndarray:
        """Joint positions, shape (32,), :data:`JOINT_NAMES` order [rad]."""
        return np.array(self.robot.state.q[self._q_idx], dtype=float)

    def current_reference(self) -> np.ndarray:
        """The reference vector (20,) describing the robot's current kinematic state (used to hold posture)."""
        r = self.robot
        ref = np.empty(N_CHANNELS)
        com = r.com_world()
        ref[CHANNEL_INDEX["com_x"]], ref[CHANNEL_INDEX["com_y"]] = com[0], com[1]
        ref[CHANNEL_INDEX["waist_z"]] = r.get_T_world_frame("root_link")[2, 3]
        for side in "lr":
            p = r.get_T_world_frame(f"{side}_hand")[:3, 3]
            for k, ax in enumerate("xyz"):
                ref[CHANNEL_INDEX[f"{side}_hand_{ax}"]] = p[k]
        for c in _JOINT_CHANNELS:
            ref[CHANNEL_INDEX[c.name]] = r.get_joint(c.joint)
        return ref

    def clamp_reference(self, reference: np.ndarray) -> np.ndarray:
        """Clamp a reference (20,) into what the robot may execute (see module docstring)."""
        ref = np.array(reference, dtype=float, copy=True)
        ref[self._jc_idx] = np.clip(ref[self._jc_idx], self._jc_lo, self._jc_hi)
        lo, hi = self.config.waist_z_range_m
        ref[CHANNEL_INDEX["waist_z"]] = np.clip(ref[CHANNEL_INDEX["waist_z"]], lo, hi)
        ixy = [CHANNEL_INDEX["com_x"], CHANNEL_INDEX["com_y"]]
        ref[ixy] = project_into_polygon(self.polygon, ref[ixy], self.config.com_margin_m + 1e-3)
        return ref

    def set_reference(self, reference: np.ndarray) -> np.ndarray:
        """Set all task targets from a reference (20,) in CHANNEL_NAMES order; returns the clamped reference."""
        ref = self.clamp_reference(reference)
        ci = CHANNEL_INDEX
        for side, task in (("l", self._l_hand), ("r", self._r_hand)):
            target = np.array([ref[ci[f"{side}_hand_x"]], ref[ci[f"{side}_hand_y"]], ref[ci[f"{side}_hand_z"]]])
            here = self.robot.get_T_world_frame(f"{side}_hand")[:3, 3]
            step = target - here
            n = float(np.linalg.norm(step))
            if n > self.config.max_hand_step_m:
                target = here + step * (self.config.max_hand_step_m / n)
            task.target_world = target
        self._com.target_world = np.array([ref[ci["com_x"]], ref[ci["com_y"]], 0.0])
        self._waist.target_world = np.array([0.0, 0.0, ref[ci["waist_z"]]])
        self._posture.set_joints({c.joint: float(ref[ci[c.name]]) for c in _JOINT_CHANNELS})
        self._ref = ref
        return ref

    def step(self, reference: np.ndarray) -> ControllerOutput:
        """Track ``reference`` for one period: set targets, solve, integrate over ``dt_s``.

        Args:
            reference: shape (20,), CHANNEL_NAMES order, robot frame, SI units (already validated).

        Raises:
            ControllerError: the QP failed (should not happen: every reference is a soft task).
        """
        ref = self.set_reference(reference)
        t0 = time.perf_counter()
        try:
            self.solver.solve(True)
            self.robot.update_kinematics()
        except RuntimeError as e:
            raise ControllerError(f"PlaCo solve failed: {e}") from e
        solve_ms = (time.perf_counter() - t0) * 1e3
        q = self.joint_positions()
        qd = (q - self._q_prev) / self.config.dt_s
        self._q_prev = q
        r = self.robot
        l_hand = r.get_T_world_frame("l_hand")[:3, 3].copy()
        r_hand = r.get_T_world_frame("r_hand")[:3, 3].copy()
        com = np.array(r.com_world(), dtype=float)
        return ControllerOutput(
            q=q,
            qd=qd,
            T_world_base=r.get_T_world_fbase().copy(),
            l_hand=l_hand,
            r_hand=r_hand,
            com=com,
            com_margin_m=polygon_signed_distance(self.polygon, com[:2]),
            reference=ref,
            errors=self._errors(ref, l_hand, r_hand, com, q),
            solve_ms=solve_ms,
        )

    def _errors(self, ref, l_hand, r_hand, com, q) -> tuple[TaskError, ...]:
        ci = CHANNEL_INDEX
        r = self.robot
        out = [
            TaskError("l_hand", 1e3 * float(np.linalg.norm(l_hand - ref[[ci["l_hand_x"], ci["l_hand_y"], ci["l_hand_z"]]])), "mm"),
            TaskError("r_hand", 1e3 * float(np.linalg.norm(r_hand - ref[[ci["r_hand_x"], ci["r_hand_y"], ci["r_hand_z"]]])), "mm"),
            TaskError("com_xy", 1e3 * float(np.linalg.norm(com[:2] - ref[[ci["com_x"], ci["com_y"]]])), "mm"),
            TaskError("waist_z", 1e3 * abs(float(r.get_T_world_frame("root_link")[2, 3] - ref[ci["waist_z"]])), "mm"),
            TaskError("l_foot", 1e3 * float(np.linalg.norm(r.get_T_world_frame("l_sole")[:3, 3] - self.T_world_lsole[:3, 3])), "mm"),
            TaskError("r_foot", 1e3 * float(np.linalg.norm(r.get_T_world_frame("r_sole")[:3, 3] - self.T_world_rsole[:3, 3])), "mm"),
        ]  # fmt: skip
        for c in _JOINT_CHANNELS:
            out.append(TaskError(c.name, abs(float(q[JOINT_NAMES.index(c.joint)] - ref[ci[c.name]])), "rad"))
        return tuple(out)


def project_into_polygon(polygon: np.ndarray, point: np.ndarray, margin: float) -> np.ndarray:
    """The point of the convex CCW polygon (k, 2) shrunk by ``margin`` [m] closest to ``point`` (2,).

    Points already inside are returned unchanged. Uses the half-plane form and a few alternating projections
    (exact for a point outside one edge; accurate to well below a millimetre at the corners).
    """
    p = np.array(point, dtype=float)
    k = polygon.shape[0]
    normals, offsets = [], []
    for i in range(k):
        a, b = polygon[i], polygon[(i + 1) % k]
        e = b - a
        n = np.array([-e[1], e[0]]) / np.linalg.norm(e)
        normals.append(n)
        offsets.append(float(n @ a) + margin)
    for _ in range(50):
        moved = False
        for n, o in zip(normals, offsets):
            s = float(n @ p) - o
            if s < 0:
                p = p - s * n
                moved = True
        if not moved:
            break
    return p
