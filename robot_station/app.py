"""The robot station's composition: the station, its link, presence, recorder and loop wired together.

:func:`run` is the plain function behind ``teleop robot`` (its CLI, :mod:`robot_station.cli`, only parses): it
opens the Zenoh session (secure or plain), builds the :class:`~robot_station.station.RobotStation`, the
:class:`~robot_station.command_link.RobotLink` and the session recorder, and runs the 100 Hz loop
(:func:`~robot_station.station.run_station`) with the hooks that publish telemetry, acknowledge e-stops in the
robot's announcement and follow the operator's presence. :func:`write_snapshots` renders the scene variants.
"""

from __future__ import annotations

import json
import logging
import sys
import threading
from pathlib import Path
from typing import TYPE_CHECKING, Any, Sequence

from robot_station.cameras import select_gl_backend

if TYPE_CHECKING:
    from robot_station.command_link import ReceivedCommand, RobotLink
    from robot_station.recorder import RobotRecorder
    from robot_station.station import RobotStation, TickResult
    from shared.foxglove_live import FoxgloveLiveConfig

__all__ = ["run", "write_snapshots", "SWITCH_INTERVAL_S"]

log = logging.getLogger("robot_station")

#: the interpreter's thread switch interval in the robot station [s]
SWITCH_INTERVAL_S = 0.0002


def write_snapshots(directory: str | Path, scenes: Sequence[str] | None = None,
                    head_size: tuple[int, int] = (320, 240), external_size: tuple[int, int] = (320, 240)) -> list[Path]:  # fmt: skip
    """Render both camera views of each scene variant (rest posture) to ``<dir>/<scene>_<camera>.png``.

    Returns:
        The written paths.
    """
    select_gl_backend()
    import cv2
    from tqdm import tqdm

    from robot_station.cameras import CameraConfig, render_once
    from robot_station.controller import WholeBodyController
    from robot_station.scene import SCENE_VARIANTS, load_scene_variant
    from robot_station.simulation import Simulation

    out_dir = Path(directory)
    out_dir.mkdir(parents=True, exist_ok=True)
    controller = WholeBodyController()
    written = []
    for name in tqdm(list(scenes or SCENE_VARIANTS), desc="snapshots", unit="scene"):
        variant = load_scene_variant(name)
        sim = Simulation(variant, q0=controller.joint_positions(), T_world_base0=controller.robot.get_T_world_fbase())
        for cam, size in (("head", head_size), ("external", external_size)):
            rgb = render_once(sim.model, sim.snapshot(), CameraConfig(cam, *size))
            path = out_dir / f"{variant.name}_{cam}.png"
            if not cv2.imwrite(str(path), rgb[:, :, ::-1]):
                raise OSError(f"could not write {path}")
            written.append(path)
    return written


class _RecordedLink:
    """The link as the loop's command source, recording what it hands over."""

    def __init__(self, link: "RobotLink", recorder: "RobotRecorder") -> None:
        self._link, self._recorder = link, recorder

    def poll(self) -> "list[ReceivedCommand]":
        cmds = self._link.poll()
        self._recorder.on_commands(cmds)
        return cmds

    def poll_estops(self) -> list:
        return self._link.poll_estops()


def _open_recorder(record_session: str | Path | None, foxglove_live: "FoxgloveLiveConfig | None",
                   meta: dict) -> "RobotRecorder | None":
    """The session's :class:`robot_station.recorder.RobotRecorder` to a file and/or a Foxglove live server
    (``foxglove_live``: :class:`shared.foxglove_live.FoxgloveLiveConfig`), or None for neither."""
    if record_session is None and foxglove_live is None:
        return None
    import platform

    from robot_station.recorder import RobotRecorder

    live = None
    if foxglove_live is not None:
        from shared.foxglove_live import FoxgloveLive

        live = FoxgloveLive(foxglove_live)
    meta = {**meta, "python": platform.python_version(), "argv": sys.argv[1:]}
    return RobotRecorder(None if record_session is None else str(record_session), meta, live=live)


def _open_session(transport: Any, robot_id: str, secure_dir: str | Path | None) -> tuple[Any, Any]:
    """(session context manager, command verifier or None): secure when ``secure_dir`` holds the robot's folder."""
    from shared.transport import open_session

    if secure_dir is None:
        return open_session(transport), None
    from shared.errors import ConfigError
    from shared.secure_transport import SecureDeployment, open_secure_session, secure_transport

    dep = SecureDeployment.load(secure_dir)
    if dep.robot_id != robot_id:
        raise ConfigError(f"the secure deployment in {secure_dir} is for robot id {dep.robot_id!r}, not {robot_id!r}: "
                          f"pass --robot-id {dep.robot_id} or create certificates with --robot-id {robot_id}")  # fmt: skip
    return open_secure_session(dep, secure_transport(dep, transport, side="robot")), dep.verifier()


class _LoopHooks:
    """What the loop calls besides the station: the clock context of a tick, the telemetry (with the e-stop's
    acknowledgement in the robot's announcement the moment it changes, and the operator's presence), the frames."""

    def __init__(self, station: "RobotStation", link: "RobotLink", presence: Any, recorder: "RobotRecorder | None",
                 base_info: dict[str, Any], telemetry: bool) -> None:  # fmt: skip
        from robot_station.station import telemetry_message, video_message

        self.station, self.link, self.presence, self.recorder = station, link, presence, recorder
        self.base_info, self.telemetry = base_info, telemetry
        self._telemetry_message, self._video_message = telemetry_message, video_message
        self.shown: dict[str, Any] = {"estop": "clear", "ack": ("", -1), "operator_t": -1}

    def context(self, now_ns: int) -> dict[str, Any]:
        c = self.link.clock_estimate()
        if self.recorder is not None:
            self.recorder.on_clock(now_ns, c.theta_ns, c.theta_std_ns, c.converged)
        return {"theta_ns": c.theta_ns, "theta_converged": c.converged, "playout_latency_ns": self.link.playout_latency_ns()}

    def publish_telemetry(self, res: "TickResult", k: int) -> None:
        # what the link refused and the station accepted, every tick (benches watch them for a flood's effect)
        res.info["link_rejected_total"] = self.link.rejected_total()
        res.info["commands_accepted"] = self.station.accepted
        res.info["command_seq"] = self.station.newest_run_seq
        lat = self.link.playout_latency_ns()
        res.info["playout_latency_ms"] = -1.0 if lat is None else lat * 1e-6
        if self.telemetry:
            self.link.publish_telemetry(self._telemetry_message(res, k))
        self._acknowledge_estop(res.info)
        oa = self.link.operator_announcement()
        if oa is not None and oa[1] != self.shown["operator_t"]:
            self.shown["operator_t"] = oa[1]
            self.presence.on_announcement(oa[0].status, oa[1])
        if k % 10 == 0:
            self.presence.poll()

    def _acknowledge_estop(self, info: dict[str, Any]) -> None:
        """The e-stop is acknowledged at once: an announcement with its state and the seq acted upon."""
        e = str(info.get("estop", "clear"))
        ack = (str(info.get("estop_ack_run", "")), int(info.get("estop_ack_seq", -1)))
        if e != self.shown["estop"] or ack != self.shown["ack"]:
            self.shown["estop"], self.shown["ack"] = e, ack
            self.link.publish_announcement(status="running" if e == "clear" else f"estop_{e}",
                                           info={**self.base_info, "estop_ack_run": ack[0], "estop_ack_seq": ack[1]})  # fmt: skip

    def publish_frame(self, frame: Any) -> None:
        self.link.publish_frame(self._video_message(frame))
        if self.recorder is not None:
            self.recorder.on_frame(frame)


def _start_clock_steps(clock: Any, clock_steps: Sequence[tuple[float, float]]) -> None:
    """Step the robot's clock by delta_s at_s seconds from now, for each (at_s, delta_s) (fault tests)."""

    def step_clock(delta_s: float) -> None:
        clock.step(int(round(delta_s * 1e9)))
        log.warning("robot clock stepped by %+.3f s", delta_s)

    for at_s, delta_s in clock_steps:
        t = threading.Timer(at_s, step_clock, args=(delta_s,))
        t.daemon = True
        t.start()


def run(station_config, transport, *, robot_id: str = "icub", duration_s: float | None = None,
        clock_offset_ns: int = 0, clock_drift_ppm: float = 0.0, stats_json: str | None = None,
        stop_event: threading.Event | None = None, realtime_priority: int | None = None,
        realtime_required: bool = True, secure_dir: str | Path | None = None, record_session: str | Path | None = None,
        meta: dict | None = None, clock_steps: Sequence[tuple[float, float]] = (), link_config=None,
        foxglove_live: "FoxgloveLiveConfig | None" = None) -> dict:  # fmt: skip
    """Run the robot station on Zenoh until ``duration_s`` passes, ``stop_event`` is set, or Ctrl-C/SIGTERM.

    Args:
        station_config: :class:`robot_station.station.StationConfig`.
        transport: :class:`shared.transport.TransportConfig`.
        robot_id: namespace of the keys.
        duration_s: run time [s] (None: until stopped).
        clock_offset_ns, clock_drift_ppm: artificial robot clock offset [ns] and drift [ppm] (tests of clock sync).
        stats_json: write the loop report here at the end.
        realtime_priority: SCHED_FIFO priority of the control loop (None: normal scheduling).
        realtime_required: fail when that priority is refused (True), or log it and go on without (False).
        secure_dir: the robot's folder of a secure deployment (``teleop certs``): TLS with mutual authentication,
            deny-by-default access control on the listening session, and only commands signed by a trusted
            operator key and never seen before are executed (docs/security.md). None: plain transport.
        record_session: record the session to this MCAP file (:mod:`robot_station.recorder`); None: no recording.
        meta: extra metadata of the recording (profile, seed, ...).
        clock_steps: (at_s, delta_s) pairs: step the robot's clock by delta_s seconds at_s seconds after the loop
            starts (what an NTP step on a real host looks like; fault tests).
        link_config: :class:`robot_station.command_link.RobotLinkConfig` (None: the defaults).
        foxglove_live: :class:`shared.foxglove_live.FoxgloveLiveConfig`: serve the session live to the Foxglove
            app (what the recording holds; with or without ``record_session``); None: no live server.

    Returns:
        The loop report (:meth:`robot_station.station.LoopReport.as_dict`) with the link's statistics.
    """
    select_gl_backend()
    from robot_station.command_link import RobotLink
    from robot_station.station import RobotStation, run_station
    from shared.clock import MonotonicClock
    from shared.keys import Keys
    from shared.presence import Presence

    station = RobotStation(station_config)
    # the control loop shares the interpreter lock with the link's callback threads: a thread that waits for it
    # forces a switch after this interval (Python's default 5 ms, even 1 ms, let a flood of callbacks delay a tick)
    sys.setswitchinterval(SWITCH_INTERVAL_S)
    clock = MonotonicClock(offset_ns=clock_offset_ns, drift_ppm=clock_drift_ppm)
    keys = Keys(robot_id)
    session_cm, verify = _open_session(transport, robot_id, secure_dir)
    with session_cm as session, RobotLink(session, keys, clock, config=link_config, verify=verify, verify_estop=verify) as link, \
            Presence(session, keys, "robot", clock.now_ns) as presence:  # fmt: skip
        base_info = {"scene": station.variant.name, "policy": station_config.policy}
        lib = dict(station_config.policy_options).get("library_path")
        recorder = _open_recorder(record_session, foxglove_live, {**base_info, "robot_id": robot_id,
                                                                  "library": str(lib or ""), **(meta or {})})  # fmt: skip
        if recorder is not None:
            # the link's running counters every second: a killed station still leaves its rejections on record
            recorder.watch_link(link.stats, clock.now_ns)
        hooks = _LoopHooks(station, link, presence, recorder, base_info, station_config.telemetry)
        link.publish_announcement(status="running", info=base_info)
        log.info("robot station %r running: scene %s, %d cameras", robot_id, station.variant.name, len(station_config.cameras))
        _start_clock_steps(clock, clock_steps)
        try:
            report = run_station(station, duration_s=duration_s, source=link if recorder is None else _RecordedLink(link, recorder),
                                 clock=clock.now_ns, publish_telemetry=hooks.publish_telemetry,
                                 publish_frame=hooks.publish_frame if station_config.cameras else None,
                                 context=hooks.context, stop_event=stop_event or threading.Event(),
                                 realtime_priority=realtime_priority, realtime_required=realtime_required,
                                 on_tick=recorder.on_tick if recorder is not None else None)  # fmt: skip
        except BaseException:
            if recorder is not None:  # what was recorded up to the failure gets its summary
                recorder.close()
            raise
        link.publish_announcement(status="stopped")
        out = _final_report(report, presence, link, verify, recorder, clock)
    if stats_json:
        Path(stats_json).write_text(json.dumps(out, indent=2, default=str) + "\n")
    return out


def _final_report(report: Any, presence: Any, link: "RobotLink", verify: Any, recorder: "RobotRecorder | None",
                  clock: Any) -> dict[str, Any]:  # fmt: skip
    """The loop report with the operator's presence, the link's statistics and the recording's summary."""
    out = report.as_dict()
    out["operator_presence"] = [{"t_robot_ns": t, "state": st} for t, st in presence.view.events]
    out["link"] = link.stats()
    if verify is not None:
        out["link"]["command_auth"] = verify.stats()
    if recorder is not None:
        recorder.on_stats(clock.now_ns(), out)
        recorder.close()
        out["recording_dropped"] = recorder.dropped
    return out
