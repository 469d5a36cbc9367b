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

Grasps (documented simplifications; the simulated hands have no finger control):

- the box, two-handed: when both hands touch the box for ``grasp_contact_ticks`` consecutive ticks, the box is
  held where it is: welded to its grip (a mocap body), which the hands carry, at the hands' midpoint plus the
  box's offset from it at the grasp, turned with the heading of the line between the hands (a box held between
  two palms does not tilt with one wrist; welded to the left hand it tilted up to 35 degrees). While held it
  touches the furniture and the bottle, not the robot. It is released when the hands move apart by more than
  ``grasp_release_gap_m`` beyond their distance when it was attached. A placing motion starts with the box
  attached between the hands (:meth:`Simulation.set_up_motion`);
- the bottle, one hand (the paper's bottle tasks use the right hand; either hand may grasp). The simulated
  fingers are rigid and stretched forward 15 cm: where a real hand's fingers close around the bottle, they
  would push it over on the way to the grasp (the bottle of the demo's first motion fell so, 0.4 s before the
  palm arrived). So the hands and wrists make no contact with the bottle (the forearms do), and the grasp is a
  proximity rule: when the hand's frame (its palm, where the task plans put the hand: the grasp point on the
  bottle's near side) stays within ``bottle_grasp_reach_m`` of the bottle's axis horizontally, between its
  bottom and top, for ``grasp_contact_ticks`` consecutive ticks, the bottle is welded to that hand at its current
  relative pose. It is released when, after being lifted at least ``bottle_lift_to_arm_m`` above where it was
  grasped, it touches a support again (the table, a stand, the box): a bottle put down is let go, and the hand
  that let go grasps again only after its palm has left the bottle's reach.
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
        grasp: enable the grasps (two-handed box, one-hand bottle).
        grasp_contact_ticks: consecutive ticks with both hands on the box before it is attached.
        grasp_release_gap_m: the box is released when the hands are this much farther apart than its width [m].
        bottle_grasp_reach_m: largest horizontal distance of the grasping hand's frame from the bottle's axis [m]
            (the task plans' grasp point is 3.2 cm from it, the bottle's radius 3 cm).
        bottle_lift_to_arm_m: a grasped bottle is let go on touching a support only once lifted this much [m].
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
    bottle_grasp_reach_m: float = 0.055
    bottle_lift_to_arm_m: float = 0.02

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
                              name1="box_grip", name2="box", active=False)  # fmt: skip
        self._has_bottle = spec.body("bottle") is not None
        if self._has_bottle and cfg.grasp:
            spec.add_equality(name="bottle_grasp", type=mujoco.mjtEq.mjEQ_WELD, objtype=mujoco.mjtObj.mjOBJ_BODY,
                              name1="bottle_grip", name2="bottle", active=False)  # fmt: skip
            for side in "lr":
                for link in ("wrist_1", "hand"):  # the open fingers close around the bottle: no contact with it
                    spec.add_exclude(bodyname1=ROBOT_PREFIX + f"{side}_{link}", bodyname2="bottle")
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
        self._box_grip = int(m.body_mocapid[m.body("box_grip").id]) if self._has_box else -1
        self._box_collision = (int(m.geom_contype[self._box_geom]), int(m.geom_conaffinity[self._box_geom])) if self._has_box else (0, 0)
        self._bottle = BottleGrasp(self, cfg) if (self._has_bottle and cfg.grasp) else None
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
            self._release_box()
        self._contact_ticks = 0
        if self._bottle is not None:
            self._bottle.release()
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
            if self._bottle is not None and self._bottle.side:
                self._bottle.carry()
            if self.grasped:
                self._carry_box()
            mj.mj_step(m, d)
        if not np.all(np.isfinite(d.qpos)):
            raise SimulationError("the physics diverged (non-finite qpos); lower kp or the timestep")
        self._q_set = q_ref
        self._T_base = np.array(T_world_base, dtype=float)
        self.time_s += cfg.tick_s
        if self._grasp_eq >= 0:
            self._update_grasp()
        if self._bottle is not None:
            self._bottle.update()

    # -- grasp ---------------------------------------------------------------------------------------------
    @property
    def bottle_grasped_by(self) -> str:
        """``"l"`` or ``"r"``: the hand holding the bottle, ``""`` when none does."""
        return self._bottle.side if self._bottle is not None else ""

    def hands_touching_box(self) -> tuple[bool, bool]:
        """Whether each hand (wrist and hand bodies) is in contact with the box now."""
        return self.hands_touching(self._box_geom)

    def hands_touching(self, geom: int) -> tuple[bool, bool]:
        """Whether each hand (wrist and hand bodies) is in contact with geom id ``geom`` now."""
        d, m = self.data, self.model
        touch = {"l": False, "r": False}
        for i in range(d.ncon):
            c = d.contact[i]
            g1, g2 = int(c.geom1), int(c.geom2)
            if geom not in (g1, g2):
                continue
            other = int(m.geom_bodyid[g2 if g1 == geom else g1])
            for side in "lr":
                if other in self._hand_bodies[side]:
                    touch[side] = True
        return touch["l"], touch["r"]

    def touches_support(self, geom: int) -> bool:
        """Whether geom id ``geom`` touches a non-robot geom other than itself (table, stand, floor, the box)."""
        d, m = self.data, self.model
        for i in range(d.ncon):
            g1, g2 = int(d.contact[i].geom1), int(d.contact[i].geom2)
            if geom in (g1, g2):
                other = g2 if g1 == geom else g1
                if int(m.geom_bodyid[other]) not in self._robot_bodies:
                    return True
        return False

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
                self._release_box()
                self._contact_ticks = 0

    @staticmethod
    def _yaw(lh: np.ndarray, rh: np.ndarray) -> float:
        """Heading of the line from the right hand to the left one, minus 90 degrees: the box's x axis [rad]."""
        v = lh - rh
        return float(np.arctan2(v[1], v[0]) - np.pi / 2)

    def _grip_pose(self) -> tuple[np.ndarray, np.ndarray]:
        """Where the held box's grip is now: the hands' midpoint plus the offset at the grasp turned by the hands'
        heading change, and the box's orientation at the grasp turned by it (about the vertical only)."""
        lh, rh = self.hand_positions()
        a = self._yaw(lh, rh) - self._grasp_yaw
        Rz = np.array([[np.cos(a), -np.sin(a), 0.0], [np.sin(a), np.cos(a), 0.0], [0.0, 0.0, 1.0]])
        return (lh + rh) / 2 + Rz @ self._grasp_offset, Rz @ self._grasp_R

    def _carry_box(self) -> None:
        p, R = self._grip_pose()
        self.data.mocap_pos[self._box_grip] = p
        self.data.mocap_quat[self._box_grip] = _quat_from_matrix(R)

    def _release_box(self) -> None:
        m, d = self.model, self.data
        d.eq_active[self._grasp_eq] = 0
        m.geom_contype[self._box_geom], m.geom_conaffinity[self._box_geom] = self._box_collision
        self.grasped = False

    def _attach(self) -> None:
        """Hold the box where it is: welded to its grip, carried by the hands (:meth:`_grip_pose`); while held it
        touches the furniture and the bottle but not the robot (the hands' contacts would fight the weld)."""
        m, d = self.model, self.data
        lh, rh = self.hand_positions()
        self._grasp_yaw = self._yaw(lh, rh)
        self._grasp_offset = d.xpos[self._box_body] - (lh + rh) / 2
        self._grasp_R = d.xmat[self._box_body].reshape(3, 3).copy()
        self._carry_box()
        eq = m.eq_data[self._grasp_eq]
        eq[:10] = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0)  # anchor, relative position and quaternion
        eq[10] = 1.0
        d.eq_active[self._grasp_eq] = 1
        # contype 4 touches no robot geom (robot conaffinity 0 or 1); conaffinity 1 keeps the static world and
        # the bottle (contype 1) touching it
        m.geom_contype[self._box_geom], m.geom_conaffinity[self._box_geom] = 4, 1
        self._grasp_hand_distance_m = float(np.linalg.norm(lh - rh))
        self.grasped = True


class BottleGrasp:
    """The one-hand bottle grasp rule of the module docstring, on a :class:`Simulation` with a bottle.

    The grasped bottle is welded to its grip, a mocap body moved every physics step to the grasping hand's
    position plus the bottle's offset from it at the grasp (robot frame): the bottle follows the hand and stays
    as upright as when it was grasped (a person carries a bottle upright; a weld to the hand itself tilted it
    with the wrist by up to 25 degrees, and a bottle put down tilted and turning fell when let go).
    """

    def __init__(self, sim: Simulation, cfg: SimulationConfig) -> None:
        m = sim.model
        self.sim, self.cfg = sim, cfg
        self.body = m.body("bottle").id
        self.geom = m.geom("bottle").id
        self.grip = int(m.body_mocapid[m.body("bottle_grip").id])
        self.eq = m.equality("bottle_grasp").id
        self.hand = {"l": sim.l_hand_body, "r": sim.r_hand_body}
        self.side = ""
        self._ticks = {"l": 0, "r": 0}
        self._offset = np.zeros(3)
        self._z_grasp = 0.0
        self._armed = False
        self._away_first: set[str] = set()

    def release(self) -> None:
        self.sim.data.eq_active[self.eq] = 0
        if self.side:
            self._away_first.add(self.side)  # the hand that let go must leave before it grasps again
        self.side, self._ticks, self._armed = "", {"l": 0, "r": 0}, False

    def _in_palm(self, side: str) -> bool:
        from robot_station.scene import BOTTLE_HEIGHT_M

        d = self.sim.data
        h, b = d.xpos[self.hand[side]], d.xpos[self.body]
        return bool(np.hypot(h[0] - b[0], h[1] - b[1]) <= self.cfg.bottle_grasp_reach_m
                    and abs(h[2] - b[2]) <= BOTTLE_HEIGHT_M / 2)  # fmt: skip

    def carry(self) -> None:
        """Move the grip with the grasping hand (before each physics step)."""
        d = self.sim.data
        d.mocap_pos[self.grip] = d.xpos[self.hand[self.side]] + self._offset

    def _attach(self, side: str) -> None:
        m, d = self.sim.model, self.sim.data
        self._offset = d.xpos[self.body] - d.xpos[self.hand[side]]
        d.mocap_pos[self.grip] = d.xpos[self.body]
        d.mocap_quat[self.grip] = d.xquat[self.body]
        e = m.eq_data[self.eq]
        e[:10] = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0)  # anchor, relative position, relative quaternion
        e[10] = 1.0
        d.eq_active[self.eq] = 1
        self.side, self._z_grasp, self._armed = side, float(d.xpos[self.body][2]), False

    def update(self) -> None:
        """One tick: attach, arm (lifted) or let go."""
        d = self.sim.data
        if self.side:
            z = float(d.xpos[self.body][2])
            self._armed = self._armed or z >= self._z_grasp + self.cfg.bottle_lift_to_arm_m
            if self._armed and self.sim.touches_support(self.geom):
                self.release()
            return
        for side in "rl":
            near = self._in_palm(side)
            if not near:
                self._away_first.discard(side)
            self._ticks[side] = self._ticks[side] + 1 if (near and side not in self._away_first) else 0
            if self._ticks[side] >= self.cfg.grasp_contact_ticks:
                self._attach(side)
                return
