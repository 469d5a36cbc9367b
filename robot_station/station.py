"""The robot station: received commands -> policy -> whole-body controller -> physics, at 100 Hz.

:class:`RobotStation` is one tick of the station without I/O or sleeping (time comes in as ``now_ns``), so
tests and the bench drive it directly. :func:`run_station` is the loop: absolute-deadline pacing on the
monotonic clock (:class:`shared.pacer.Pacer`), commands from a :class:`CommandSource` (the Zenoh
:class:`robot_station.command_link.RobotLink`, or a generator in the bench), cameras in their own thread,
telemetry every tick.

One tick:

1. every newly received command is checked again (:func:`shared.channels.validate_command_vector`: NaN/inf,
   wrong channel count, absurd values) and rejected with a counted reason; valid ones go to the watchdog and
   to the :class:`robot_station.policy.ReferencePolicy` (the plug point of the predictor);
2. the watchdog (:mod:`robot_station.watchdog`) decides whether commands are overdue; if so the deadman
   (:mod:`robot_station.deadman`) keeps executing the policy's output (the predicted motion) for at most 0.5 s,
   then the robot makes a category-2 stop (decelerates the reference to zero velocity, holds it, actuators
   powered) and resumes smoothly once fresh commands arrive. An operator emergency stop
   (:mod:`robot_station.estop`) takes precedence over all of this: a category-1 stop (the same controlled stop,
   then the simulated actuators are disabled) until an explicit reset;
3. the reference (policy output, or the held one) goes to the controller (PlaCo) and its joint solution to the
   physics (MuJoCo);
4. the state is published for the cameras (:class:`robot_station.cameras.CaptureState`) and as telemetry.

Modes (reported as ``mode`` in telemetry and frames): ``idle`` (no command yet: holding the initial posture),
``running``, ``continuing`` (commands overdue, the policy's output still executed), ``stopping``, ``stopped``,
``resuming``, ``estop`` (emergency stop decelerating), ``disabled`` (emergency stop complete, actuators off).
"""

from __future__ import annotations

import logging
import threading
from collections import Counter, deque
from dataclasses import dataclass, field
from typing import Any, Callable, Mapping, Protocol, Sequence

import numpy as np

from robot_station.cameras import DEFAULT_CAMERAS, CameraConfig, CaptureState, Frame
from robot_station.controller import ControllerConfig, ControllerOutput, WholeBodyController
from robot_station.deadman import Deadman, DeadmanConfig
from robot_station.estop import EStop, EStopInput
from robot_station.model import JOINT_NAMES
from shared.pacer import WINDOW, Pacer
from robot_station.policy import IncomingCommand, make_policy, source_label
from robot_station.scene import SceneVariant, load_scene_variant
from robot_station.session_plan import PlanFollower, SessionPlan
from robot_station.simulation import Simulation, SimulationConfig
from robot_station.watchdog import CommandWatchdog, ResumeBlend, StopRamp, WatchdogConfig
from shared.channels import CHANNEL_INDEX, LEFT_HAND, RIGHT_HAND, validate_command_vector
from shared.errors import ConfigError, ValidationError
from shared.sample_ring import SampleRing

__all__ = ["StationConfig", "TickResult", "RobotStation", "CommandSource", "run_station", "LoopReport"]

log = logging.getLogger(__name__)

_LH = np.array([CHANNEL_INDEX[n] for n in LEFT_HAND])
_RH = np.array([CHANNEL_INDEX[n] for n in RIGHT_HAND])


@dataclass(frozen=True)
class StationConfig:
    """Everything the robot station needs to run (validated when built).

    Attributes:
        scene: scene variant name or JSON file (see :mod:`robot_station.scene`).
        rate_hz: control rate [Hz] (the controller and physics tick must match it).
        policy: reference policy name (``"delayed"``; ``"prescient"`` with the predictor).
        policy_options: keyword options of the policy factory (e.g. ``library_path``).
        controller: whole-body controller settings.
        simulation: physics settings.
        watchdog: watchdog and stop settings.
        deadman: how long the policy's output is continued once the watchdog fires (at most 0.5 s).
        cameras: camera streams (empty: no rendering).
        camera_mode: ``"process"`` renders in a child process at a lower CPU priority (the control loop never
            waits for it); ``"thread"`` renders in a thread of the station process.
        render_nice: niceness added to the render process (``camera_mode="process"``): the higher, the more the
            kernel favours the control loop over rendering on a busy machine (0 to 19).
        telemetry: publish telemetry every tick.
        session_plan: the session's motions (:mod:`robot_station.session_plan`): the scene holds every motion's
            furniture and objects and is set up for each motion during the rest before it
            (:mod:`robot_station.session_scene`); None: the fixed scene of ``scene``.
    """

    scene: str = "bottle_table"
    rate_hz: float = 100.0
    policy: str = "delayed"
    policy_options: Mapping[str, Any] = field(default_factory=dict)
    controller: ControllerConfig = field(default_factory=ControllerConfig)
    simulation: SimulationConfig = field(default_factory=SimulationConfig)
    watchdog: WatchdogConfig = field(default_factory=WatchdogConfig)
    deadman: DeadmanConfig = field(default_factory=DeadmanConfig)
    cameras: tuple[CameraConfig, ...] = DEFAULT_CAMERAS
    camera_mode: str = "process"
    render_nice: int = 10
    telemetry: bool = True
    session_plan: SessionPlan | None = None

    def __post_init__(self) -> None:
        if self.camera_mode not in ("process", "thread"):
            raise ConfigError(f"camera_mode must be 'process' or 'thread', got {self.camera_mode!r}")
        if not 0 <= self.render_nice <= 19:
            raise ConfigError(f"render_nice must be in [0, 19], got {self.render_nice!r}")
        if not 10.0 <= self.rate_hz <= 1000.0:
            raise ConfigError(f"rate_hz must be in [10, 1000] Hz, got {self.rate_hz!r}")
        dt = 1.0 / self.rate_hz
        for what, v in (("controller.dt_s", self.controller.dt_s), ("simulation.tick_s", self.simulation.tick_s)):
            if abs(v - dt) > 1e-9:
                raise ConfigError(f"{what} = {v} s must equal 1 / rate_hz = {dt} s")

    @property
    def period_ns(self) -> int:
        return int(round(1e9 / self.rate_hz))


@dataclass(frozen=True, eq=False)
class TickResult:
    """What one tick did.

    Attributes:
        t_robot_ns: robot clock of the tick [ns].
        mode: station mode after the tick.
        reference: the reference executed (clamped by the controller), (20,).
        source: where it came from (``"delayed"``, ``"hold"``, ``"stop"``, ``"resume"``, ...).
        reference_seq: seq of the newest command it is based on (-1: none).
        control: the controller's output.
        q: measured joint positions after physics (32,) [rad], JOINT_NAMES order.
        l_hand, r_hand, com: achieved under physics (3,) each [m].
        rejected: commands rejected this tick.
        info: scalar facts for telemetry.
    """

    t_robot_ns: int
    mode: str
    reference: np.ndarray
    source: str
    reference_seq: int
    control: ControllerOutput
    q: np.ndarray
    l_hand: np.ndarray
    r_hand: np.ndarray
    com: np.ndarray
    rejected: int
    info: dict[str, float | int | str]


def _scalar_info(policy_info: Mapping[str, Any]) -> dict[str, float | int | str]:
    """Telemetry carries scalars only: bools as 0/1, None as "", numbers and strings as they are, others dropped."""
    info: dict[str, float | int | str] = {}
    for k, v in policy_info.items():
        if isinstance(v, (bool, np.bool_)):
            info[k] = int(v)
        elif isinstance(v, (int, float, str, np.integer, np.floating)):
            info[k] = v.item() if isinstance(v, np.generic) else v
        elif v is None:
            info[k] = ""
    return info


class RobotStation:
    """The station's tick logic (no I/O): see the module docstring.

    Args:
        config: station settings.
    """

    def __init__(self, config: StationConfig | None = None) -> None:
        self.config = cfg = config or StationConfig()
        if cfg.session_plan is None:
            self.variant = load_scene_variant(cfg.scene)
        else:
            names = ", ".join(m.task for m in cfg.session_plan.motions)
            self.variant = SceneVariant("session", f"session of {len(cfg.session_plan.motions)} motions: {names}")
        self.controller = WholeBodyController(cfg.controller)
        self.sim = Simulation(self.variant, cfg.simulation, q0=self.controller.joint_positions(),
                              T_world_base0=self.controller.robot.get_T_world_fbase().copy(),
                              plan=cfg.session_plan)  # fmt: skip
        self.plan_follower = PlanFollower(cfg.session_plan) if cfg.session_plan is not None else None
        #: motion set-ups done: (robot time [ns], motion index, session time executed [s])
        self.scene_resets: list[tuple[int, int, float]] = []
        self._newest_stamp_ns: int | None = None
        self.policy = make_policy(cfg.policy, **dict(cfg.policy_options))
        self.watchdog = CommandWatchdog(cfg.watchdog)
        self.deadman = Deadman(cfg.deadman)
        self.estop = EStop()
        #: engaging e-stops: run, seq, arrival (robot clock), start of the tick that output the stop reference and
        #: the time its reference had been executed (after physics) [ns]; the newest 64
        self.estop_events: deque[dict[str, Any]] = deque(maxlen=64)
        self._resume_before_continue: ResumeBlend | None = None
        self.mode = "idle"
        self.rejected: Counter[str] = Counter()
        self.accepted = 0
        self._dt_s = 1.0 / cfg.rate_hz
        self._hold = self.controller.current_reference()
        self._last_ref = self._hold.copy()
        self._last_ref_velocity = np.zeros_like(self._hold)
        self._ramp: StopRamp | None = None
        self._resume: ResumeBlend | None = None
        self._latest_capture: CaptureState | None = None
        self._capture_lock = threading.Lock()
        self._newest_seq = -1
        # a restarted operator counts from seq 0 again: its seqs are shifted past every earlier one, so that the
        # station and the policy see one increasing sequence (otherwise they would take its commands for stale)
        self._seq_offset = 0
        self._raw_newest_seq = -1
        self._run: str | None = None
        self.operator_restarts = 0
        self.stops = 0
        self.resumes = 0
        self.policy_rejected = 0

    @property
    def newest_run_seq(self) -> int:
        """The newest command seq accepted of the current operator run, in that run's numbering (-1: none)."""
        return self._raw_newest_seq

    # -- inputs ----------------------------------------------------------------------------------------------
    def _accept(self, commands: Sequence[IncomingCommand]) -> tuple[list[IncomingCommand], int]:
        valid, fresh = [], 0
        for c in commands:
            try:
                values = validate_command_vector(c.values)
            except ValidationError as e:
                self.rejected[e.reason] += 1
                continue
            self.accepted += 1
            self.watchdog.on_arrival(c.t_operator_ns, c.t_arrival_ns)
            if c.run != self._run and self._run is not None:
                # a new operator run (the link executes only the current run's commands) counts from 0 again
                self._seq_offset, self._raw_newest_seq = self._newest_seq + 1, -1
                self.operator_restarts += 1
                log.warning("operator restarted (run %s, seq %d): its commands continue the sequence at %d",
                            c.run or "?", c.seq, self._seq_offset + c.seq)  # fmt: skip
            self._run = c.run
            self._raw_newest_seq = max(self._raw_newest_seq, c.seq)
            seq = c.seq + self._seq_offset
            valid.append(IncomingCommand(seq, c.t_operator_ns, values, c.t_arrival_ns, c.run))
            if seq > self._newest_seq:
                self._newest_seq = seq
                fresh += 1
        return valid, fresh

    # -- one tick --------------------------------------------------------------------------------------------
    def tick(self, now_ns: int, commands: Sequence[IncomingCommand] = (), *, theta_ns: int | None = None,
             theta_converged: bool = False, playout_latency_ns: int | None = None,
             clock: Callable[[], int] | None = None, estops: Sequence[tuple] = ()) -> TickResult:  # fmt: skip
        """Run one control tick at robot time ``now_ns``.

        Args:
            now_ns: robot clock at the start of the tick [ns].
            commands: commands received since the previous tick (any order; validated here).
            theta_ns: clock offset estimate, operator clock - robot clock [ns], or None.
            theta_converged: whether theta may be used.
            playout_latency_ns: the operator's fixed playout latency L [ns], or None until announced.
            clock: robot clock read after physics to stamp the captured state (defaults to ``now_ns``).
            estops: emergency stop messages received since the previous tick, in arrival order, as
                :class:`robot_station.estop.EStopInput` (its leading fields as a plain tuple: ``(seq, engage)`` for a
                single-run source).
        """
        n_rej0 = sum(self.rejected.values())
        valid, fresh = self._accept(commands)
        overdue = self.watchdog.check(now_ns)
        stopped_now = self._on_estops(estops, now_ns)  # the emergency stop comes first, whatever the mode
        self._update_mode(now_ns, overdue, fresh)
        out = self.policy.step(now_ns, valid, theta_ns=theta_ns, theta_converged=theta_converged,
                               playout_latency_ns=playout_latency_ns)  # fmt: skip
        live = self._checked_output(out.values)
        info = _scalar_info(out.info)
        seq = self._newest_seq
        ref, source = self._reference(now_ns, live, out.info, info)
        if self.plan_follower is not None:
            self._follow_plan(now_ns, valid, out.info, info)
        control = self.controller.step(ref)
        executed = control.reference
        self._last_ref_velocity = (executed - self._last_ref) / self._dt_s
        self._last_ref = executed
        self.sim.step(control.q, control.qd if self.estop.actuators_enabled else np.zeros_like(control.qd),
                      control.T_world_base)  # fmt: skip
        l_hand, r_hand = self.sim.hand_positions()
        com = self.sim.com()
        t_state_ns = clock() if clock is not None else now_ns
        for run, seq_e, t_arrival in stopped_now:  # this tick's output is the stop reference
            self.estop_events.append({"run": run, "seq": seq_e, "t_arrival_ns": t_arrival, "t_tick_ns": now_ns,
                                      "t_output_ns": t_state_ns})  # fmt: skip
        with self._capture_lock:
            self._latest_capture = CaptureState(t_state_ns, self.sim.snapshot(), l_hand, r_hand, com,
                                                executed[_LH].copy(), executed[_RH].copy(), seq, self.mode)  # fmt: skip
        info.update(self._state_info(now_ns, control))
        return TickResult(now_ns, self.mode, executed, source, seq, control, self.sim.joint_positions(), l_hand,
                          r_hand, com, sum(self.rejected.values()) - n_rej0, info)  # fmt: skip

    def _on_estops(self, estops: Sequence[tuple], now_ns: int) -> list[tuple[str, int, int | None]]:
        """Emergency stops and resets received since the previous tick (category 1: a stop ramps the reference
        down, then disables the actuators; a reset powers them and holds until fresh commands); returns the
        engaging ones of this tick as (run, seq, arrival)."""
        stopped_now: list[tuple[str, int, int | None]] = []
        for e in estops:
            seq, engage, run, current, t_arrival = EStopInput(*e)
            if not self.estop.on_message(seq, engage, now_ns, run=run, from_current_run=current):
                continue
            if engage:
                stopped_now.append((run, seq, t_arrival))
                if self._ramp is None:
                    self._ramp = StopRamp(self._last_ref, self._last_ref_velocity, self.config.watchdog)
                self._resume = self._resume_before_continue = None
                self.mode = "estop"
                log.warning("emergency stop (seq %d): category-1 stop", seq)
            else:
                assert self._ramp is not None
                self._set_actuators(True)
                self.mode = "stopped"  # held, actuators powered; resumes on fresh commands
                self.deadman.rearm()
                log.warning("emergency stop reset (seq %d): actuators on, holding until fresh commands", seq)
        return stopped_now

    def _update_mode(self, now_ns: int, overdue: bool, fresh: int) -> None:
        """The link-loss state machine (no e-stop engaged): running -> continuing (the dead man's predicted
        continuation) -> stopping -> stopped, and back through resuming on fresh commands."""
        if self.estop.engaged:
            return
        if self.mode in ("running", "resuming", "continuing"):
            dm = self.deadman.update(now_ns, overdue)
            if dm == "continuing" and self.mode != "continuing":
                self._resume_before_continue = self._resume if self.mode == "resuming" else None
                self.mode = "continuing"
                log.warning("commands overdue by %.0f ms: continuing the policy's output for at most %.1f s",
                            self.watchdog.overdue_ms(now_ns), self.config.deadman.continue_s)  # fmt: skip
            elif dm == "live" and self.mode == "continuing":
                self._resume = self._resume_before_continue
                self.mode = "resuming" if self._resume is not None else "running"
                self._resume_before_continue = None
            elif dm == "stop":
                self._ramp = StopRamp(self._last_ref, self._last_ref_velocity, self.config.watchdog)
                self._resume = self._resume_before_continue = None
                self.mode = "stopping"
                self.stops += 1
                log.warning("commands overdue by %.0f ms: controlled stop", self.watchdog.overdue_ms(now_ns))
        elif self.mode in ("stopping", "stopped") and not overdue and fresh > 0:
            assert self._ramp is not None
            self._resume = ResumeBlend(self._ramp.reference, now_ns, self.config.watchdog.resume_s)
            self._ramp = None
            self.mode = "resuming"
            self.resumes += 1
            self.deadman.rearm()
            log.info("fresh commands: resuming")

    def _checked_output(self, values: np.ndarray | None) -> np.ndarray | None:
        """The policy's reference if it passes the command checks (else counted and dropped)."""
        if values is None:
            return None
        try:
            return validate_command_vector(values)
        except ValidationError as e:
            self.policy_rejected += 1
            self.rejected[f"policy_{e.reason}"] += 1
            return None

    def _reference(self, now_ns: int, live: np.ndarray | None, policy_info: Mapping[str, Any],
                   info: dict[str, float | int | str]) -> tuple[np.ndarray, str]:  # fmt: skip
        """The reference this tick executes and where it comes from, by mode (the stop ramp, the dead man's
        continuation, the resume blend, the policy's output, or the last reference held)."""
        if self.mode == "idle" and live is not None:
            self.mode = "resuming"  # blend from the initial posture to the first command
            self._resume = ResumeBlend(self._hold, now_ns, self.config.watchdog.resume_s)
        if self.mode in ("stopping", "stopped", "estop", "disabled"):
            assert self._ramp is not None
            ref = self._ramp.step(self._dt_s)
            if self._ramp.stopped and self.mode == "stopping":
                self.mode = "stopped"
            elif self._ramp.stopped and self.mode == "estop" and self.estop.on_standstill(now_ns):
                self._set_actuators(False)
                self.mode = "disabled"
                log.warning("emergency stop complete: actuators disabled until reset")
            return ref, "estop" if self.estop.engaged else "stop"
        if self.mode == "continuing" and live is not None:
            r = self._resume_before_continue
            return (r.apply(live, now_ns) if r is not None else live), "continue"
        if self.mode == "resuming" and live is not None:
            assert self._resume is not None
            ref = self._resume.apply(live, now_ns)
            info["resume_weight"] = self._resume.weight(now_ns)
            if self._resume.done(now_ns):
                self.mode, self._resume = "running", None
            return ref, "resume"
        if self.mode == "running" and live is not None:
            return live, source_label(self.policy.name, policy_info)
        return self._last_ref, "hold"

    def _state_info(self, now_ns: int, control: Any) -> dict[str, float | int | str]:
        """The tick's state for telemetry: mode, solver, watchdog, grasps, dead man, e-stop and its ack."""
        return {
            "mode": self.mode,
            "solve_ms": control.solve_ms,
            "overdue_ms": self.watchdog.overdue_ms(now_ns),
            "com_margin_mm": 1e3 * control.com_margin_m,
            "l_hand_ik_error_mm": control.error("l_hand").value,
            "r_hand_ik_error_mm": control.error("r_hand").value,
            "grasped": int(self.sim.grasped),
            "bottle_grasped": int(bool(self.sim.bottle_grasped_by)),
            "deadman": self.deadman.state,
            "estop": self.estop.state,
            "estop_ack_seq": self.estop.ack_seq,
            "estop_ack_run": self.estop.ack_run,
        }

    def _follow_plan(self, now_ns: int, valid: Sequence[IncomingCommand], policy_info: Mapping[str, Any],
                     info: dict[str, float | int | str]) -> None:  # fmt: skip
        """Set the scene up for the next motion of the session plan once the operator time executed passes its
        reset time, and report the motion, the session time executed and the objects' poses in ``info``."""
        f = self.plan_follower
        assert f is not None
        for c in valid:
            if c.run != f.run:
                self._newest_stamp_ns = None
            f.on_command(c.t_operator_ns, c.run)
            n = self._newest_stamp_ns
            self._newest_stamp_ns = c.t_operator_ns if n is None else max(n, c.t_operator_ns)
        # the operator time executed: the prediction's target when compensated, else the newest command's stamp
        target = policy_info.get("t_target_operator_ns") if policy_info.get("compensated") else None
        executed_ns = int(target) if isinstance(target, (int, float)) else self._newest_stamp_ns
        due = f.update(executed_ns)
        if due:
            self.sim.set_up_motion(due[-1])
            self.scene_resets.append((now_ns, due[-1], f.session_t_s))
            log.info("session plan: scene set up for motion %d (%s) at session time %.2f s", due[-1],
                     f.plan.motions[due[-1]].name, f.session_t_s)  # fmt: skip
        info["plan_motion"] = max(f.current, 0)
        info["session_t_s"] = f.session_t_s if np.isfinite(f.session_t_s) else -1.0
        for name in ("bottle", "box"):
            if self.sim.world is not None and self.sim.world.has(name):
                p, tilt = self.sim.object_pose(name)
                info.update({f"{name}_x_m": float(p[0]), f"{name}_y_m": float(p[1]), f"{name}_z_m": float(p[2]),
                             f"{name}_tilt_deg": tilt})  # fmt: skip

    def _set_actuators(self, enabled: bool) -> None:
        """Power the simulated actuators on or off (MuJoCo's actuation disable flag: no actuator force at all;
        gravity compensation and joint damping remain, so the arms settle slowly instead of falling)."""
        import mujoco

        bit = int(mujoco.mjtDisableBit.mjDSBL_ACTUATION)
        opt = self.sim.model.opt
        opt.disableflags = (opt.disableflags & ~bit) if enabled else (opt.disableflags | bit)

    def latest_capture(self) -> CaptureState | None:
        """The newest state for the cameras (thread-safe)."""
        with self._capture_lock:
            return self._latest_capture

    def counters(self) -> dict[str, Any]:
        return {
            "commands_accepted": self.accepted,
            "commands_rejected": dict(self.rejected),
            "watchdog_trips": self.watchdog.trips,
            "stops": self.stops,
            "resumes": self.resumes,
            "deadman_continuations": self.deadman.continuations,
            "operator_restarts": self.operator_restarts,
            "estops": self.estop.engaged_count,
            "estop_resets": self.estop.resets,
            "estop_resets_refused": self.estop.resets_refused,
            "estop_events": list(self.estop_events),
        }


class CommandSource(Protocol):
    """Where commands come from (the Zenoh link, or a generator)."""

    def poll(self) -> list: ...


@dataclass
class LoopReport:
    """Summary of a :func:`run_station` run (JSON-serialisable via :meth:`as_dict`)."""

    pacing: dict
    counters: dict
    solve_ms: SampleRing
    cameras: dict
    link: dict

    def as_dict(self) -> dict:
        return {
            **self.pacing,
            "controller_solve_ms_p50": float(np.median(self.solve_ms.values())) if len(self.solve_ms) else 0.0,
            "controller_solve_ms_p99": float(np.percentile(self.solve_ms.values(), 99)) if len(self.solve_ms) else 0.0,
            "counters": self.counters,
            "cameras": self.cameras,
            "link": self.link,
        }


def run_station(
    station: RobotStation,
    *,
    duration_s: float | None,
    source: CommandSource | None,
    clock: Callable[[], int],
    publish_telemetry: Callable[[TickResult, int], None] | None = None,
    publish_frame: Callable[[Frame], None] | None = None,
    context: Callable[[int], Mapping[str, Any]] | None = None,
    on_tick: Callable[[TickResult], None] | None = None,
    stop_event: threading.Event | None = None,
    progress: bool = False,
    realtime_priority: int | None = None,
    realtime_required: bool = True,
) -> LoopReport:
    """The 100 Hz loop (see the module docstring); returns its report. Ctrl-C stops it cleanly.

    Args:
        station: the tick logic.
        duration_s: run time [s], or None to run until ``stop_event`` is set or Ctrl-C.
        source: command source polled at every tick (None: no commands, the robot holds its posture).
        clock: the robot clock (``now_ns``) stamping ticks and states.
        publish_telemetry: called after every tick with (result, tick index).
        publish_frame: called from the camera thread with every frame (None: cameras off).
        context: timing keywords of :meth:`RobotStation.tick` (theta_ns, theta_converged, playout_latency_ns)
            for a tick at robot time t (default: none known).
        on_tick: called after every tick (bench measurements).
        stop_event: set it to stop the loop.
        progress: show a progress bar (tqdm) over ``duration_s``.
        realtime_priority: if given (1 to 99), run the loop's thread with SCHED_FIFO at this priority (Linux,
            needs root or CAP_SYS_NICE; not inherited by threads or processes started before it). Off by default.
        realtime_required: when the priority cannot be had, raise ConfigError (True) or log it and run with
            normal scheduling (False: the robot CLI's default, which asks for priority 50 when permitted).
    """
    cfg = station.config
    cams, feed = _cameras(station, publish_frame)
    pacer = Pacer(cfg.period_ns)
    n_ticks = None if duration_s is None else int(round(duration_s * cfg.rate_hz))
    solve_ms = SampleRing(WINDOW)
    stop_event = stop_event or threading.Event()
    bar = None
    if progress and n_ticks:
        from tqdm import tqdm

        bar = tqdm(total=n_ticks, unit="tick", desc="robot station", mininterval=1.0)
    try:
        # one tick before the cameras start, so they always have a state to render; the loop does not wait for
        # them (a loaded machine took 10 s to start the render process: 10 s without a tick, deaf to e-stops)
        station.tick(clock(), (), clock=clock)
        if cams is not None:
            if feed is not None:
                feed(station.latest_capture())
            cams.start(wait=False)
        if realtime_priority is not None:
            try:
                _set_realtime(realtime_priority)
            except ConfigError as e:
                if realtime_required:
                    raise
                log.warning("control loop runs with normal scheduling: %s", e)
        k = 0
        while not stop_event.is_set() and (n_ticks is None or k < n_ticks):
            pacer.wait()
            now = clock()
            incoming, estops = _received(source)
            res = station.tick(now, incoming, clock=clock, estops=estops, **(context(now) if context is not None else {}))
            if feed is not None:
                feed(station.latest_capture())
            solve_ms.append(res.control.solve_ms)
            if publish_telemetry is not None:
                publish_telemetry(res, k)
            if on_tick is not None:
                on_tick(res)
            pacer.done()
            k += 1
            if bar is not None:
                bar.update(1)
            if cams is not None:
                cams.check()
    except KeyboardInterrupt:
        log.info("interrupted: stopping the robot station")
    finally:
        if cams is not None:
            cams.stop()
        if bar is not None:
            bar.close()
    return LoopReport(pacer.stats.summary(), station.counters(), solve_ms, _camera_report(cams, cfg.cameras), {})


def _cameras(station: RobotStation, publish_frame: Callable[[Frame], None] | None) -> tuple[Any, Any]:
    """The station's renderer (a process of its own, or a thread; None with cameras off) and what hands it each
    tick's state (the process reads a shared buffer; the thread reads the station itself: None)."""
    from robot_station.camera_process import CameraProcess
    from robot_station.cameras import CameraThread

    cfg = station.config
    if publish_frame is None or not cfg.cameras:
        return None, None
    if cfg.camera_mode == "process":
        m = station.sim.model
        proc = CameraProcess(station.variant, cfg.simulation.mesh_reduction, m.nq, m.nmocap, cfg.cameras,
                             publish_frame, nice=cfg.render_nice, plan=cfg.session_plan)  # fmt: skip
        return proc, proc.publish_state
    return CameraThread(station.sim.model, cfg.cameras, station.latest_capture, publish_frame), None


def _received(source: CommandSource | None) -> tuple[list[IncomingCommand], list[EStopInput]]:
    """What arrived since the previous tick: (commands, e-stops)."""
    if source is None:
        return [], []
    incoming = [IncomingCommand(c.seq, c.t_operator_ns, c.values, c.t_arrival_ns, getattr(c, "run", ""))
                for c in source.poll()]  # fmt: skip
    poll_estops = getattr(source, "poll_estops", None)
    return incoming, [_estop_input(m) for m in poll_estops()] if poll_estops is not None else []


def _camera_report(cams: Any, cameras: Sequence[CameraConfig]) -> dict[str, dict[str, Any]]:
    """Per camera: frames, rate, render and encode medians, JPEG size, skipped periods, resolution."""
    report: dict[str, dict[str, Any]] = {}
    if cams is None:
        return report
    for c in cameras:
        r = cams.render_ms[c.name].values()
        report[c.name] = {
            "frames": cams.frames[c.name],
            "frames_per_s": cams.frames_per_s(c.name),
            "render_ms_p50": float(np.median(r)) if r.size else 0.0,
            "encode_ms_p50": float(np.median(cams.encode_ms[c.name].values())) if r.size else 0.0,
            "jpeg_bytes_mean": float(np.mean(cams.jpeg_bytes[c.name].values())) if r.size else 0.0,
            "skipped_periods": cams.skipped[c.name],
            "width": c.width,
            "height": c.height,
        }
    return report


def _estop_input(item: Any) -> EStopInput:
    """The tick's view of a :class:`robot_station.command_link.ReceivedEStop`, or of a (message, arrival) pair from
    a single-run source."""
    if isinstance(item, tuple):
        return EStopInput(item[0].seq, item[0].engage)
    return EStopInput(item.msg.seq, item.msg.engage, item.run, item.from_current_run, item.t_arrival_ns)


def _set_realtime(priority: int) -> None:
    """SCHED_FIFO for the calling thread (children reset to normal scheduling)."""
    import os

    if not 1 <= priority <= 99:
        raise ConfigError(f"realtime priority must be in [1, 99], got {priority!r}")
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO | getattr(os, "SCHED_RESET_ON_FORK", 0), os.sched_param(priority))
    except (AttributeError, PermissionError, OSError) as e:
        raise ConfigError(
            f"cannot switch the control loop to SCHED_FIFO priority {priority}: {e}; run as root or grant "
            "CAP_SYS_NICE (setcap cap_sys_nice+ep on the python binary), or leave the real-time priority off"
        ) from e
    log.info("control loop runs with SCHED_FIFO priority %d", priority)


def telemetry_message(res: TickResult, seq: int):
    """The :class:`shared.messages.Telemetry` of one tick."""
    from shared.messages import Telemetry

    # the wire accepts at most 64 finite scalars: non-finite values are dropped, the station's own facts (added
    # last to res.info) are kept first
    info: dict[str, float | int | str] = {}
    for k, v in reversed(list(res.info.items())):
        if isinstance(v, (float, np.floating)):
            if not np.isfinite(v):
                continue
            v = float(v)
        if len(info) < 64:
            info[k] = v
    return Telemetry(
        seq=seq,
        t_robot_ns=res.t_robot_ns,
        joint_names=JOINT_NAMES,
        joint_positions=res.q,
        l_hand=res.l_hand,
        r_hand=res.r_hand,
        com=res.com,
        reference=res.reference,
        reference_source=res.source,
        info=info,
    )


def video_message(frame: Frame):
    """The :class:`shared.messages.VideoFrame` of one rendered frame."""
    from shared.messages import RobotState, VideoFrame

    s = frame.state
    state = RobotState(t_robot_ns=s.t_robot_ns, l_hand=s.l_hand, r_hand=s.r_hand, com=s.com, l_hand_ref=s.l_hand_ref,
                       r_hand_ref=s.r_hand_ref, reference_seq=s.reference_seq, mode=s.mode)  # fmt: skip
    return VideoFrame(seq=frame.seq, camera=frame.camera, t_capture_ns=frame.t_capture_ns, width=frame.width,
                      height=frame.height, jpeg=frame.jpeg, state=state)  # fmt: skip
