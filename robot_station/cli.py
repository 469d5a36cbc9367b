"""``teleop robot``: run the robot station on Zenoh, or write camera snapshots of the scene variants.

The station receives commands on ``prescient/<robot_id>/teleop/command``, executes them at 100 Hz (delayed mode
until the predictor exists), and publishes video (``.../video/head``, ``.../video/external``) and telemetry.
:func:`run` is the plain function behind the command; the CLI only parses.
"""

from __future__ import annotations

import argparse
import json
import logging
import signal
import sys
import threading
from pathlib import Path
from typing import TYPE_CHECKING, Sequence

from robot_station.cameras import select_gl_backend

if TYPE_CHECKING:
    from robot_station.command_link import ReceivedCommand, RobotLink
    from robot_station.recorder import RobotRecorder
    from shared.foxglove_live import FoxgloveLiveConfig

__all__ = ["run", "write_snapshots", "main"]

log = logging.getLogger("robot_station")

#: the interpreter's thread switch interval in the robot station [s]
SWITCH_INTERVAL_S = 0.0002


def _size(text: str) -> tuple[int, int]:
    try:
        w, h = (int(x) for x in text.lower().split("x"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"size must look like 320x240 (pixels), got {text!r}") from None
    return w, h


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


def run(station_config, transport, *, robot_id: str = "icub", duration_s: float | None = None,
        clock_offset_ns: int = 0, clock_drift_ppm: float = 0.0, stats_json: str | None = None,
        stop_event: threading.Event | None = None, realtime_priority: int | None = None,
        secure_dir: str | Path | None = None, record_session: str | Path | None = None,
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
    from robot_station.station import RobotStation, run_station, telemetry_message, video_message
    from shared.clock import MonotonicClock
    from shared.keys import Keys
    from shared.transport import open_session

    station = RobotStation(station_config)
    # the control loop shares the interpreter lock with the link's callback threads: a thread that waits for it
    # forces a switch after this interval (Python's default 5 ms, even 1 ms, let a flood of callbacks delay a tick)
    sys.setswitchinterval(SWITCH_INTERVAL_S)
    clock = MonotonicClock(offset_ns=clock_offset_ns, drift_ppm=clock_drift_ppm)
    keys = Keys(robot_id)
    stop_event = stop_event or threading.Event()
    verify = verify_estop = None
    if secure_dir is not None:
        from shared.secure_transport import SecureDeployment, open_secure_session, secure_transport

        dep = SecureDeployment.load(secure_dir)
        if dep.robot_id != robot_id:
            from shared.errors import ConfigError

            raise ConfigError(f"the secure deployment in {secure_dir} is for robot id {dep.robot_id!r}, not {robot_id!r}: "
                              f"pass --robot-id {dep.robot_id} or create certificates with --robot-id {robot_id}")  # fmt: skip
        transport = secure_transport(dep, transport, side="robot")
        verify = verify_estop = dep.verifier()
        session_cm = open_secure_session(dep, transport)
    else:
        session_cm = open_session(transport)
    from shared.presence import Presence

    with session_cm as session, RobotLink(session, keys, clock, config=link_config, verify=verify, verify_estop=verify_estop) as link, \
            Presence(session, keys, "robot", clock.now_ns) as presence:  # fmt: skip
        base_info = {"scene": station.variant.name, "policy": station_config.policy}
        lib = dict(station_config.policy_options).get("library_path")
        recorder = _open_recorder(record_session, foxglove_live, {**base_info, "robot_id": robot_id,
                                                                  "library": str(lib or ""), **(meta or {})})  # fmt: skip
        source = link if recorder is None else _RecordedLink(link, recorder)
        if recorder is not None:
            # the link's running counters every second: a killed station still leaves its rejections on record
            recorder.watch_link(link.stats, clock.now_ns)
        shown = {"estop": "clear", "ack": ("", -1), "operator_t": -1}

        def context(now_ns: int) -> dict:
            c = link.clock_estimate()
            if recorder is not None:
                recorder.on_clock(now_ns, c.theta_ns, c.theta_std_ns, c.converged)
            return {"theta_ns": c.theta_ns, "theta_converged": c.converged, "playout_latency_ns": link.playout_latency_ns()}

        def publish_telemetry(res, k: int) -> None:
            # what the link refused and the station accepted, every tick (benches watch them for a flood's effect)
            res.info["link_rejected_total"] = link.rejected_total()
            res.info["commands_accepted"] = station.accepted
            lat = link.playout_latency_ns()
            res.info["playout_latency_ms"] = -1.0 if lat is None else lat * 1e-6
            if station_config.telemetry:
                link.publish_telemetry(telemetry_message(res, k))
            # the e-stop is acknowledged at once (announcement with its state and the seq acted upon)
            e = str(res.info.get("estop", "clear"))
            ack = (str(res.info.get("estop_ack_run", "")), int(res.info.get("estop_ack_seq", -1)))
            if e != shown["estop"] or ack != shown["ack"]:
                shown["estop"], shown["ack"] = e, ack
                link.publish_announcement(status="running" if e == "clear" else f"estop_{e}",
                                          info={**base_info, "estop_ack_run": ack[0], "estop_ack_seq": ack[1]})  # fmt: skip
            oa = link.operator_announcement()
            if oa is not None and oa[1] != shown["operator_t"]:
                shown["operator_t"] = oa[1]
                presence.on_announcement(oa[0].status, oa[1])
            if k % 10 == 0:
                presence.poll()

        def publish_frame(frame) -> None:
            link.publish_frame(video_message(frame))
            if recorder is not None:
                recorder.on_frame(frame)

        link.publish_announcement(status="running", info=base_info)
        log.info("robot station %r running: scene %s, %d cameras", robot_id, station.variant.name, len(station_config.cameras))
        def step_clock(delta_s: float) -> None:
            clock.step(int(round(delta_s * 1e9)))
            log.warning("robot clock stepped by %+.3f s", delta_s)

        timers = [threading.Timer(at_s, step_clock, args=(delta_s,)) for at_s, delta_s in clock_steps]
        for t in timers:
            t.daemon = True
            t.start()
        try:
            report = run_station(station, duration_s=duration_s, source=source, clock=clock.now_ns,
                                 publish_telemetry=publish_telemetry,
                                 publish_frame=publish_frame if station_config.cameras else None,
                                 context=context, stop_event=stop_event, realtime_priority=realtime_priority,
                                 on_tick=recorder.on_tick if recorder is not None else None)  # fmt: skip
        except BaseException:
            if recorder is not None:  # what was recorded up to the failure gets its summary
                recorder.close()
            raise
        link.publish_announcement(status="stopped")
        out = report.as_dict()
        out["operator_presence"] = [{"t_robot_ns": t, "state": st} for t, st in presence.view.events]
        out["link"] = link.stats()
        if verify is not None:
            out["link"]["command_auth"] = verify.stats()
        if recorder is not None:
            recorder.on_stats(clock.now_ns(), out)
            recorder.close()
            out["recording_dropped"] = recorder.dropped
    if stats_json:
        Path(stats_json).write_text(json.dumps(out, indent=2, default=str) + "\n")
    return out


def _meta(text: str | None) -> dict | None:
    from shared.errors import ConfigError

    if text is None:
        return None
    try:
        m = json.loads(text)
    except json.JSONDecodeError as e:
        raise ConfigError(f"--meta must be a JSON object: {e}") from None
    if not isinstance(m, dict):
        raise ConfigError("--meta must be a JSON object")
    return m


def _session_plan(path: str | None):
    if path is None:
        return None
    from robot_station.session_plan import load_session_plan

    return load_session_plan(path)


def _clock_step(text: str) -> tuple[float, float]:
    from shared.errors import ConfigError

    try:
        at, delta = (float(x) for x in text.split(":"))
    except ValueError:
        raise ConfigError(f"--clock-step {text!r} must be AT_S:DELTA_S, e.g. 20:3") from None
    return at, delta


def main(argv: list[str] | None = None) -> int:
    from shared.foxglove_live import DEFAULT_ROBOT_PORT, add_foxglove_arguments, foxglove_config_from_args
    from shared.transport import add_transport_arguments, transport_from_args

    p = argparse.ArgumentParser(
        prog="teleop robot",
        description="Run the simulated iCub robot station: receive commands over Zenoh (robot frame: x forward, "
        "y left, z up, origin on the floor between the feet; metres and radians), execute them at 100 Hz with the "
        "PlaCo whole-body controller and MuJoCo physics, publish 30 Hz JPEG video of the head and external cameras "
        "and 100 Hz telemetry. With --snapshot, write PNG views of every scene variant instead and exit.",
    )
    p.add_argument("--robot-id", default="icub", help="robot id, the namespace of every Zenoh key (default icub)")
    p.add_argument("--scene", default="bottle_table",
                   help="scene variant name, a task's scene (e.g. PickBoxMid), a task's scene with its object at a "
                   "goal x,y,z in the robot frame [m] (e.g. BottleTable@0.25,-0.20,0.60: a trajectory's goal_m), "
                   "or a JSON file (default bottle_table)")
    p.add_argument("--session-plan", metavar="FILE", default=None,
                   help="JSON session plan (the motions, their tasks, goals and session times; written by teleop demo "
                   "and the experiments): one scene with every motion's furniture and objects, each set up during "
                   "the rest before its motion (overrides --scene)")
    p.add_argument("--duration-s", type=float, default=None, help="stop after this many seconds [s] (default: run until Ctrl-C)")
    p.add_argument("--rate-hz", type=float, default=100.0, help="control rate [Hz] (default 100)")
    p.add_argument("--watchdog-ms", type=float, default=200.0,
                   help="the watchdog fires when no new command has arrived for one command period plus this long "
                   "(robot clock) [ms] (default 200)")
    p.add_argument("--deadman-s", type=float, default=0.5,
                   help="after the watchdog fires, keep executing the policy's output (the prediction) this long, "
                   "then make a category-2 stop [s], 0 to 0.5 (default 0.5)")
    p.add_argument("--resume-s", type=float, default=0.5, help="blend time back to live commands after a stop [s] (default 0.5)")
    p.add_argument("--head-size", type=_size, default=(320, 240), help="head camera WxH [px], up to 640x480 (default 320x240)")
    p.add_argument("--external-size", type=_size, default=(320, 240), help="external camera WxH [px] (default 320x240)")
    p.add_argument("--fps", type=float, default=30.0, help="frame rate of each camera [Hz] (default 30)")
    p.add_argument("--jpeg-quality", type=int, default=80, help="JPEG quality 1-100 (default 80)")
    p.add_argument("--policy", default="delayed", choices=("delayed", "prescient"),
                   help="reference policy: delayed = execute each command as it arrives (default); prescient = "
                   "predict and run ahead by the round trip (needs --library)")
    p.add_argument("--library", metavar="PATH", help="trained task library for --policy prescient (teleop train)")
    p.add_argument("--camera-mode", choices=("process", "thread"), default="process",
                   help="render in a child process (default) or a thread of the station")
    p.add_argument("--render-nice", type=int, default=10,
                   help="niceness of the render process, 0-19 (default 10: the control loop comes first)")
    p.add_argument("--realtime-priority", type=int, default=None, metavar="N",
                   help="run the control loop with SCHED_FIFO priority N (1-99; needs root or CAP_SYS_NICE; default off)")
    p.add_argument("--no-cameras", action="store_true", help="do not render or publish video")
    p.add_argument("--no-telemetry", action="store_true", help="do not publish telemetry")
    p.add_argument("--clock-offset-ms", type=float, default=0.0, help="artificial robot clock offset [ms] (clock-sync tests)")
    p.add_argument("--clock-drift-ppm", type=float, default=0.0, help="artificial robot clock drift [ppm]")
    p.add_argument("--clock-step", action="append", default=[], metavar="AT_S:DELTA_S",
                   help="step the robot's clock by DELTA_S seconds AT_S seconds after start (repeatable; fault tests)")
    p.add_argument("--max-playout-latency-s", type=float, default=5.0, metavar="S",
                   help="largest operator playout latency L accepted [s] (the robot executes L ahead; an announcement "
                   "beyond it is refused and counted; default 5)")
    p.add_argument("--future-margin-s", type=float, default=2.0, metavar="S",
                   help="once the clock estimate has converged, refuse commands stamped more than this ahead of the "
                   "robot's estimate of the operator clock [s] (default 2)")
    p.add_argument("--stats-json", metavar="PATH", help="write the loop and link statistics here on exit")
    p.add_argument("--record-session", metavar="PATH", default=None,
                   help="record the session to this MCAP file: commands received with arrival times [ns, robot clock], "
                   "every tick (reference, joints, mode, blend weight), clock estimates, camera JPEGs; at most the "
                   "last second is lost if the process is killed")
    p.add_argument("--meta", default=None, metavar="JSON",
                   help="JSON object added to the recording's metadata (profile, seed, run name, ...)")
    add_foxglove_arguments(p, default_port=DEFAULT_ROBOT_PORT)
    p.add_argument("--snapshot", metavar="DIR", help="write <scene>_<camera>.png for each scene variant to DIR and exit")
    p.add_argument("--snapshot-scenes", default=None, help="comma-separated scenes for --snapshot, as for --scene (default: every variant)")
    p.add_argument("-v", "--verbose", action="store_true", help="log more")
    add_transport_arguments(p)
    p.add_argument("--secure", metavar="DIR", default=None,
                   help="secure mode with the robot folder written by `teleop certs` (TLS with mutual authentication, "
                   "access control, signed commands only); endpoints must then be tls/HOST:PORT (default: plain)")
    a = p.parse_args(argv)
    logging.basicConfig(level=logging.DEBUG if a.verbose else logging.INFO, format="%(asctime)s %(name)s %(levelname)s %(message)s")
    logging.getLogger("OpenGL").setLevel(logging.WARNING)

    from shared.errors import PrescientError

    try:
        if a.snapshot:
            from robot_station.scene import split_scene_list

            scenes = split_scene_list(a.snapshot_scenes) if a.snapshot_scenes else None
            for path in write_snapshots(a.snapshot, scenes, a.head_size, a.external_size):
                print(path)
            return 0
        from robot_station.cameras import CameraConfig
        from robot_station.command_link import RobotLinkConfig
        from robot_station.controller import ControllerConfig
        from robot_station.simulation import SimulationConfig
        from robot_station.station import StationConfig
        from robot_station.deadman import DeadmanConfig
        from robot_station.watchdog import WatchdogConfig

        dt = 1.0 / a.rate_hz
        cams = () if a.no_cameras else (
            CameraConfig("head", a.head_size[0], a.head_size[1], rate_hz=a.fps, jpeg_quality=a.jpeg_quality),
            CameraConfig("external", a.external_size[0], a.external_size[1], rate_hz=a.fps, jpeg_quality=a.jpeg_quality),
        )  # fmt: skip
        cfg = StationConfig(
            scene=a.scene, rate_hz=a.rate_hz, policy=a.policy,
            policy_options={"library_path": a.library} if a.policy == "prescient" else {}, controller=ControllerConfig(dt_s=dt), simulation=SimulationConfig(tick_s=dt),
            watchdog=WatchdogConfig(timeout_ms=a.watchdog_ms, resume_s=a.resume_s), cameras=cams,
            deadman=DeadmanConfig(continue_s=a.deadman_s),
            camera_mode=a.camera_mode, render_nice=a.render_nice, telemetry=not a.no_telemetry,
            session_plan=_session_plan(a.session_plan),
        )  # fmt: skip
        stop = threading.Event()
        # SIGINT too (not only Python's KeyboardInterrupt): a station started in the background of a script
        # inherits SIGINT ignored, and would then only stop on SIGTERM
        for sig in (signal.SIGINT, signal.SIGTERM):
            signal.signal(sig, lambda *_: stop.set())
        out = run(cfg, transport_from_args(a), robot_id=a.robot_id, duration_s=a.duration_s,
                  clock_offset_ns=int(a.clock_offset_ms * 1e6), clock_drift_ppm=a.clock_drift_ppm,
                  stats_json=a.stats_json, stop_event=stop, realtime_priority=a.realtime_priority,
                  secure_dir=a.secure, record_session=a.record_session, meta=_meta(a.meta),
                  clock_steps=[_clock_step(x) for x in a.clock_step],
                  link_config=RobotLinkConfig(max_playout_latency_s=a.max_playout_latency_s,
                                              future_margin_s=a.future_margin_s),
                  foxglove_live=foxglove_config_from_args(a, name=f"prescient robot {a.robot_id}"))  # fmt: skip
        link = out.get("link", {})
        log.info("stopped: %d ticks, %d late; commands received %s, refused by the link %s, by the station %s; "
                 "other messages refused %s", out["ticks"], out["late_ticks"], link.get("commands_received"),
                 link.get("commands_rejected"), out["counters"].get("commands_rejected"), link.get("other_rejected"))  # fmt: skip
        return 0
    except PrescientError as e:
        print(f"teleop robot: {e}", file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main())
