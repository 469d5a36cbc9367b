"""``teleop robot``: run the robot station on Zenoh, or write camera snapshots of the scene variants.

The station receives commands on ``prescient/<robot_id>/teleop/command``, executes them at 100 Hz, and publishes
video (``.../video/head``, ``.../video/external``) and telemetry. :func:`robot_station.app.run` is the plain
function behind the command (the station's composition); this CLI only parses.
"""

from __future__ import annotations

import argparse
import json
import logging
import signal
import sys
import threading
from robot_station.app import run, write_snapshots

__all__ = ["run", "write_snapshots", "main"]

log = logging.getLogger("robot_station")


def _size(text: str) -> tuple[int, int]:
    try:
        w, h = (int(x) for x in text.lower().split("x"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"size must look like 320x240 (pixels), got {text!r}") from None
    return w, h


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


#: the control loop's SCHED_FIFO priority when permitted and not asked otherwise (above the emulator's release
#: thread, 10, and Zenoh's threads, which keep normal scheduling)
AUTO_REALTIME_PRIORITY = 50


def _realtime_arg(text: str) -> tuple[int | None, bool]:
    """``--realtime-priority``: (priority, required): ``auto`` (50 if permitted), ``off``, or N (required)."""
    t = text.strip().lower()
    if t == "auto":
        return AUTO_REALTIME_PRIORITY, False
    if t in ("off", "0", "none"):
        return None, False
    try:
        n = int(t)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r}: give a priority 1-99, auto or off") from None
    if not 1 <= n <= 99:
        raise argparse.ArgumentTypeError(f"{text!r}: the priority must be in 1-99 (or auto, off)")
    return n, True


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
    p.add_argument("--realtime-priority", type=_realtime_arg, default=_realtime_arg("auto"), metavar="N|auto|off",
                   help="SCHED_FIFO priority of the control loop, 1-99 (needs root or CAP_SYS_NICE; refused: exit). "
                        "auto (default): priority 50 where permitted, else normal scheduling, said in the log; off: "
                        "normal scheduling")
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
                  stats_json=a.stats_json, stop_event=stop, realtime_priority=a.realtime_priority[0],
                  realtime_required=a.realtime_priority[1],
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
