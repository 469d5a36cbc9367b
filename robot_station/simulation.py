"""MuJoCo physics of the robot station: the base held on the controller's base, PD position actuators on the
32 joints, objects on the table simulated, and a simple two-handed grasp of the box.

Each control tick (``tick_s``, 10 ms) runs ``substeps`` physics steps of ``timestep_s`` (2 ms):

- the base: ``root_link`` is a mocap body moved to the controller's base pose (interpolated over the
  substeps). A mocap body is an infinitely stiff weld: the base follows PlaCo's base exactly, without the lag a
  soft weld shows (STACK.md);
- the joints: position actuators, force = kp (q_set - q) - kv q_dot, with the set-point interpolated linearly over
  the substeps from the previous reference to the new one;
- gravity compensation of every robot body (``gravcomp``) and a velocity feedforward
  ``(kv + damping) * q_dot_ref`` in ``qfrc_applied``, so a joint moving at the reference velocity has no
  velocity-induced lag (STACK.md: 0.22 mm median hand tracking with these settings);
- implicitfast integration (explicit Euler diverges with stiff position actuators).

Grasp (documented simplification): when both hands touch the box for ``grasp_contact_ticks`` consecutive ticks,
the box is welded to the left hand at its current relative pose; it is released when the hands move apart by more
than ``grasp_release_gap_m`` beyond their distance when it was attached.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from robot_station.model import JOINT_NAMES
from robot_station.scene import ROBOT_PREFIX, SceneVariant, build_scene_spec
from shared.errors import ConfigError, SimulationError

if TYPE_CHECKING:
    from robot_station.session_plan import SessionPlan

__all__ = ["SimulationConfig", "Simulation", "SimState"]


@dataclass(frozen=True)
class SimulationConfig:
    """Physics settings.

    Attributes:
        tick_s: control period [s]; one :meth:`Simulation.step` advances this much.
        timestep_s: physics step [s] (``tick_s`` must be a whole multiple).
        kp: position actuator stiffness [N m / rad].
        kv: position actuator damping [N m s / rad].
        velocity_feedforward: add ``(kv + damping) * q_dot_ref`` as a joint torque.
        mesh_reduction: fraction of mesh triangles removed (rendering speed).
        grasp: enable the two-handed box grasp.
        grasp_contact_ticks: consecutive ticks with both hands on the box before it is attached.
        grasp_release_gap_m: the box is released when the hands are this much farther apart than its width [m].
    """

    tick_s: float = 0.01
    timestep_s: float = 0.002
    kp: float = 2000.0
    kv: float = 22.0
    velocity_feedforward: bool = True
    mesh_reduction: float = 0.9
    grasp: bool = True
    grasp_contact_ticks: int = 3
    grasp_release_gap_m: float = 0.05

    def __post_init__(self) -> None:
        if not 1e-4 <= self.timestep_s <= 0.01:
            raise ConfigError(f"timestep_s must be in [1e-4, 0.01] s, got {self.timestep_s!r}")
        n = self.tick_s / self.timestep_s
        if abs(n - round(n)) > 1e-9 or round(n) < 1:
            raise ConfigError(f"tick_s ({self.tick_s}) must be a whole multiple of timestep_s ({self.timestep_s})")
        if not (self.kp > 0 and self.kv >= 0):
            raise ConfigError(f"kp must be > 0 and kv >= 0, got kp={self.kp!r}, kv={self.kv!r}")
        if not 0.0 <= self.mesh_reduction < 1.0:
            raise ConfigError(f"mesh_reduction must be in [0, 1), got {self.mesh_reduction!r}")
        if self.grasp_contact_ticks < 1 or self.grasp_release_gap_m <= 0:
            raise ConfigError("grasp_contact_ticks must be >= 1 and grasp_release_gap_m > 0")

    @property
    def substeps(self) -> int:
        return int(round(self.tick_s / self.timestep_s))


@dataclass(frozen=True)
class SimState:
    """A copy of what a renderer needs to reproduce one simulation instant.

    Attributes:
        qpos: (nq,) MuJoCo generalised positions.
        mocap_pos: (nmocap, 3), mocap_quat: (nmocap, 4).
    """

    qpos: np.ndarray
    mocap_pos: np.ndarray
    mocap_quat: np.ndarray


def _quat_from_matrix(R: np.ndarray) -> np.ndarray:
    import mujoco

    q = np.empty(4)
    mujoco.mju_mat2Quat(q, np.ascontiguousarray(R, dtype=float).reshape(9))
    return q


class Simulation:
    """The simulated iCub in a scene variant.

    Args:
        variant: the scene.
        config: physics settings.
        q0: initial joint positions, shape (32,), :data:`JOINT_NAMES` order [rad].
        T_world_base0: (4, 4) initial base pose.
    """

    def __init__(self, variant: SceneVariant, config: SimulationConfig | None = None, *,
                 q0: np.ndarray, T_world_base0: np.ndarray, plan: "SessionPlan | None" = None) -> None:  # fmt: skip
        import mujoco

        self._mj = mujoco
        self.config = cfg = config or SimulationConfig()
        self.variant = variant
        self.plan = plan
        if plan is not None:
            from robot_station.session_scene import build_session_scene_spec

            spec = build_session_scene_spec(plan, mesh_reduction=cfg.mesh_reduction)
        else:
            spec = build_scene_spec(variant, mesh_reduction=cfg.mesh_reduction)
        spec.option.timestep = cfg.timestep_s
        for name in JOINT_NAMES:
            a = spec.add_actuator(name=name, target=ROBOT_PREFIX + name, trntype=mujoco.mjtTrn.mjTRN_JOINT)
            a.set_to_position(kp=cfg.kp, kv=cfg.kv)
        self._has_box = spec.body("box") is not None
        if self._has_box and cfg.grasp:
            spec.add_equality(name="grasp", type=mujoco.mjtEq.mjEQ_WELD, objtype=mujoco.mjtObj.mjOBJ_BODY,
                              name1=ROBOT_PREFIX + "l_hand", name2="box", active=False)  # fmt: skip
        try:
            self.model = spec.compile()
        except Exception as e:
            raise SimulationError(f"the MuJoCo scene {variant.name!r} does not compile: {e}") from e
        self.spec = spec
        m = self.model
        self.data = mujoco.MjData(m)
        self.qpos_adr = np.array([m.jnt_qposadr[m.joint(ROBOT_PREFIX + n).id] for n in JOINT_NAMES])
        self.dof_adr = np.array([m.jnt_dofadr[m.joint(ROBOT_PREFIX + n).id] for n in JOINT_NAMES])
        self.act_id = np.array([m.actuator(n).id for n in JOINT_NAMES])
        self.lower = np.array([m.jnt_range[m.joint(ROBOT_PREFIX + n).id][0] for n in JOINT_NAMES])
        self.upper = np.array([m.jnt_range[m.joint(ROBOT_PREFIX + n).id][1] for n in JOINT_NAMES])
        # MuJoCo 4: dof_damping may hold more than one coefficient per dof; the linear one comes first
        damping = np.asarray(m.dof_damping)
        damping = damping.reshape(m.nv, -1)[:, 0] if damping.size != m.nv else damping
        self._ff_gain = cfg.kv + damping[self.dof_adr]
        root = m.body(ROBOT_PREFIX + "root_link")
        self.root_body = root.id
        self.mocap_id = int(m.body_mocapid[root.id])
        self.l_hand_body = m.body(ROBOT_PREFIX + "l_hand").id
        self.r_hand_body = m.body(ROBOT_PREFIX + "r_hand").id
        self.head_body = m.body(ROBOT_PREFIX + "head").id
        self._box_body = m.body("box").id if self._has_box else -1
        self._box_geom = m.geom("box").id if self._has_box else -1
        self._grasp_eq = m.equality("grasp").id if (self._has_box and cfg.grasp) else -1
        self._hand_bodies = {
            "l": self._subtree_bodies(m.body(ROBOT_PREFIX + "l_wrist_1").id),
            "r": self._subtree_bodies(m.body(ROBOT_PREFIX + "r_wrist_1").id),
        }
        self._robot_bodies = self._subtree_bodies(self.root_body)
        self._contact_ticks = 0
        self.grasped = False
        self.time_s = 0.0
        self.world = None
        if plan is not None:
            from robot_station.session_scene import SessionWorld

            self.world = SessionWorld(plan, m)
        self.reset(q0, T_world_base0)

    def _subtree_bodies(self, body: int) -> frozenset[int]:
        m = self.model
        out = {body}
        for b in range(m.nbody):
            p = b
            while p > 0:
                if p == body:
                    out.add(b)
                    break
                p = int(m.body_parentid[p])
        return frozenset(out)

    # -- state ---------------------------------------------------------------------------------------------
    def reset(self, q: np.ndarray, T_world_base: np.ndarray) -> None:
        """Put the robot at joint positions ``q`` (32,) and base pose ``T_world_base`` (4, 4), at rest."""
        mj, m, d = self._mj, self.model, self.data
        mj.mj_resetData(m, d)
        q = np.asarray(q, dtype=float)
        d.qpos[self.qpos_adr] = q
        d.ctrl[self.act_id] = q
        self._set_base(T_world_base)
        self._q_set = q.copy()
        self._T_base = np.array(T_world_base, dtype=float)
        mj.mj_forward(m, d)
        self.time_s = 0.0
        if self.world is not None:
            self.set_up_motion(0)

    def set_up_motion(self, k: int) -> None:
        """Put the furniture and objects where motion ``k`` of the session plan starts (during the rest before
        it): stands and table moved, objects at rest at their start poses, the grasp released; a placing motion's
        box welded between the hands where they are now (it starts held at the chest)."""
        if self.world is None:
            raise SimulationError("set_up_motion needs a simulation built with a session plan (--session-plan)")
        mj, m, d = self._mj, self.model, self.data
        if self._grasp_eq >= 0:
            d.eq_active[self._grasp_eq] = 0
        self.grasped, self._contact_ticks = False, 0
        start = self.world.start_pose(k, "box")
        lh, rh = self.hand_positions()
        self.world.apply(k, d, box_held_at_m=(lh + rh) / 2)
        mj.mj_forward(m, d)
        if start is not None and start.held and self._grasp_eq >= 0:
            self._attach()

    def object_pose(self, name: str) -> tuple[np.ndarray, float]:
        """Centre (3,) [m] of a scene body and the tilt of its z axis from the vertical [deg]."""
        b = self.model.body(name).id
        tilt = float(np.degrees(np.arccos(np.clip(self.data.xmat[b][8], -1.0, 1.0))))
        return self.data.xpos[b].copy(), tilt

    def _set_base(self, T: np.ndarray) -> None:
        self.data.mocap_pos[self.mocap_id] = T[:3, 3]
        self.data.mocap_quat[self.mocap_id] = _quat_from_matrix(T[:3, :3])

    def joint_positions(self) -> np.ndarray:
        """Measured joint positions (32,), JOINT_NAMES order [rad]."""
        return self.data.qpos[self.qpos_adr].copy()

    def joint_velocities(self) -> np.ndarray:
        """Measured joint velocities (32,) [rad/s]."""
        return self.data.qvel[self.dof_adr].copy()

    def hand_positions(self) -> tuple[np.ndarray, np.ndarray]:
        """Achieved (l_hand, r_hand) positions, (3,) each, robot frame [m]."""
        return self.data.xpos[self.l_hand_body].copy(), self.data.xpos[self.r_hand_body].copy()

    def com(self) -> np.ndarray:
        """The robot's centre of mass under physics, (3,) [m] (objects excluded)."""
        return self.data.subtree_com[self.root_body].copy()

    def object_position(self, name: str) -> np.ndarray:
        """Position of a scene body (``"box"``, ``"bottle"``), (3,) [m]."""
        return self.data.xpos[self.model.body(name).id].copy()

    def snapshot(self) -> SimState:
        """Copies of the arrays a renderer needs (safe to hand to another thread)."""
        return SimState(self.data.qpos.copy(), self.data.mocap_pos.copy(), self.data.mocap_quat.copy())

    # -- stepping ------------------------------------------------------------------------------------------
    def step(self, q_ref: np.ndarray, qd_ref: np.ndarray, T_world_base: np.ndarray) -> None:
        """Advance one control tick towards the controller's output.

        Args:
            q_ref: joint position references (32,), JOINT_NAMES order [rad].
            qd_ref: joint velocity references (32,) [rad/s] (feedforward).
            T_world_base: (4, 4) base pose at the end of the tick.

        Raises:
            SimulationError: the physics diverged (NaN/inf in the state; MuJoCo warnings).
        """
        mj, m, d, cfg = self._mj, self.model, self.data, self.config
        q_ref = np.clip(np.asarray(q_ref, dtype=float), self.lower, self.upper)
        n = cfg.substeps
        q_from, p_from = self._q_set, self._T_base[:3, 3]
        quat_from, quat_to = _quat_from_matrix(self._T_base[:3, :3]), _quat_from_matrix(T_world_base[:3, :3])
        if float(quat_from @ quat_to) < 0:
            quat_to = -quat_to
        if cfg.velocity_feedforward:
            d.qfrc_applied[self.dof_adr] = self._ff_gain * np.asarray(qd_ref, dtype=float)
        for k in range(1, n + 1):
            a = k / n
            d.ctrl[self.act_id] = q_from + a * (q_ref - q_from)
            d.mocap_pos[self.mocap_id] = p_from + a * (T_world_base[:3, 3] - p_from)
            qq = quat_from + a * (quat_to - quat_from)
            d.mocap_quat[self.mocap_id] = qq / np.linalg.norm(qq)
            mj.mj_step(m, d)
        if not np.all(np.isfinite(d.qpos)):
            raise SimulationError("the physics diverged (non-finite qpos); lower kp or the timestep")
        self._q_set = q_ref
        self._T_base = np.array(T_world_base, dtype=float)
        self.time_s += cfg.tick_s
        if self._grasp_eq >= 0:
            self._update_grasp()

    # -- grasp ---------------------------------------------------------------------------------------------
    def hands_touching_box(self) -> tuple[bool, bool]:
        """Whether each hand (wrist and hand bodies) is in contact with the box now."""
        d, m = self.data, self.model
        touch = {"l": False, "r": False}
        for i in range(d.ncon):
            c = d.contact[i]
            g1, g2 = int(c.geom1), int(c.geom2)
            if self._box_geom not in (g1, g2):
                continue
            other = int(m.geom_bodyid[g2 if g1 == self._box_geom else g1])
            for side in "lr":
                if other in self._hand_bodies[side]:
                    touch[side] = True
        return touch["l"], touch["r"]

    def robot_object_contacts(self) -> int:
        """Number of active contacts between a robot geom and a scene object (box, bottle)."""
        m, d = self.model, self.data
        n = 0
        for i in range(d.ncon):
            b1 = int(m.geom_bodyid[d.contact[i].geom1])
            b2 = int(m.geom_bodyid[d.contact[i].geom2])
            if (b1 in self._robot_bodies) != (b2 in self._robot_bodies):
                n += 1
        return n

    def _update_grasp(self) -> None:
        m, d = self.model, self.data
        if not self.grasped:
            l, r = self.hands_touching_box()
            self._contact_ticks = self._contact_ticks + 1 if (l and r) else 0
            if self._contact_ticks >= self.config.grasp_contact_ticks:
                self._attach()
        else:
            lh, rh = self.hand_positions()
            if np.linalg.norm(lh - rh) > self._grasp_hand_distance_m + self.config.grasp_release_gap_m:
                d.eq_active[self._grasp_eq] = 0
                self.grasped = False
                self._contact_ticks = 0

    def _attach(self) -> None:
        mj, m, d = self._mj, self.model, self.data
        p1, R1 = d.xpos[self.l_hand_body], d.xmat[self.l_hand_body].reshape(3, 3)
        p2, R2 = d.xpos[self._box_body], d.xmat[self._box_body].reshape(3, 3)
        # weld data: anchor (3, on body2), relpose position (3) and quaternion (4) of body2 in body1, torquescale
        rel_p = R1.T @ (p2 - p1)
        rel_q = _quat_from_matrix(R1.T @ R2)
        eq = m.eq_data[self._grasp_eq]
        eq[:3] = 0.0
        eq[3:6] = rel_p
        eq[6:10] = rel_q
        eq[10] = 1.0
        d.eq_active[self._grasp_eq] = 1
        lh, rh = self.hand_positions()
        self._grasp_hand_distance_m = float(np.linalg.norm(lh - rh))
        self.grasped = True
