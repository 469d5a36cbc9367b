"""``teleop bench robot``: the robot station for 30 s with both cameras on, following a moving reference.

The reference is :mod:`robot_station.reference_motion` (minimum-jerk hand reaches at human speed, reachable by
construction) fed through the same path as received commands (policy -> controller -> physics), one command per
tick with zero network delay, in the ``table_only`` scene by default (objects in the hands' way would add contact
forces to the tracking error; ``contact_tick_fraction`` reports how often a hand touched an object). Figures (printed, and written as JSON with ``--json``):

- ``tick_ms_p50``, ``tick_ms_p99``: work time of a control tick [ms]; ``late_tick_fraction``: ticks whose work
  ended after the next deadline;
- ``controller_solve_ms_p50``: PlaCo solve + kinematics update [ms];
- per camera: ``frames_per_s``, ``render_ms_p50``, ``jpeg_bytes_mean``;
- ``hand_tracking_error_mm_p50`` / ``_p95`` / ``_max``: distance between the hand reference executed at a tick
  and the hand achieved under physics at the end of that tick, both hands, ticks in ``running`` mode only [mm];
- ``com_margin_mm_min``: smallest signed distance of the physics CoM ground projection to the support polygon's
  edge (> 0: inside) [mm];
- ``machine_floor``: the machine's floor measured before the station starts (:mod:`lab.machine_floor`;
  ``--floor-s``, ``--load N``).
"""

from __future__ import annotations

import argparse
import json
import sys
import time

import numpy as np

from lab.machine_floor import FloorRun, add_floor_arguments, floor_config_from_args, floor_lines
from robot_station.cameras import select_gl_backend
from shared.errors import ConfigError

__all__ = ["run_bench", "main"]


def _size(text: str) -> tuple[int, int]:
    try:
        w, h = (int(x) for x in text.lower().split("x"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"size must look like 320x240 (pixels), got {text!r}") from None
    return w, h


def run_bench(*, duration_s: float = 30.0, scene: str = "table_only", seed: int = 0,
              head_size: tuple[int, int] = (320, 240), external_size: tuple[int, int] = (320, 240),
              fps: float = 30.0, cameras: bool = True, camera_mode: str = "process", render_nice: int = 10,
              realtime_priority: int | None = None, progress: bool = True) -> dict:  # fmt: skip
    """Run the bench and return its figures (see the module docstring)."""
    select_gl_backend()
    from robot_station.cameras import CameraConfig
    from robot_station.controller import polygon_signed_distance
    from robot_station.policy import IncomingCommand
    from robot_station.reference_motion import generate_reference
    from robot_station.station import RobotStation, StationConfig, run_station

    cams = (
        (CameraConfig("head", *head_size, rate_hz=fps), CameraConfig("external", *external_size, rate_hz=fps))
        if cameras
        else ()
    )
    cfg = StationConfig(scene=scene, cameras=cams, camera_mode=camera_mode, render_nice=render_nice)
    station = RobotStation(cfg)
    warmup_s = 1.0  # initial blend from the rest posture (watchdog.resume_s) plus margin
    refs = generate_reference(np.random.default_rng(seed), duration_s + warmup_s + 1.0, 1.0 / cfg.rate_hz)
    clock = time.monotonic_ns

    class Generated:
        """One command per tick, stamped now (no network delay)."""

        def __init__(self) -> None:
            self.k = 0

        def poll(self) -> list[IncomingCommand]:
            now = clock()
            c = IncomingCommand(self.k, now, refs[min(self.k, len(refs) - 1)], now)
            self.k += 1
            return [c]

    contact_ticks = [0]
    errors_mm: list[float] = []
    margins_mm: list[float] = []
    modes: dict[str, int] = {}

    def on_tick(res) -> None:
        modes[res.mode] = modes.get(res.mode, 0) + 1
        if station.sim.robot_object_contacts() > 0:
            contact_ticks[0] += 1
        margins_mm.append(1e3 * polygon_signed_distance(station.controller.polygon, res.com[:2]))
        if res.mode == "running":
            errors_mm.append(1e3 * float(np.linalg.norm(res.l_hand - res.reference[3:6])))
            errors_mm.append(1e3 * float(np.linalg.norm(res.r_hand - res.reference[6:9])))

    frames_sink = (lambda frame: None) if cameras else None
    report = run_station(station, duration_s=duration_s + warmup_s, source=Generated(), clock=clock,
                         publish_frame=frames_sink, on_tick=on_tick, progress=progress,
                         realtime_priority=realtime_priority)  # fmt: skip
    out = report.as_dict()
    e = np.asarray(errors_mm) if errors_mm else np.full(1, np.nan)
    figures = {
        "duration_s": duration_s + warmup_s,
        "scene": scene,
        "camera_mode": camera_mode if cameras else "off",
        "render_nice": render_nice,
        "realtime_priority": realtime_priority,
        "tick_ms_p50": out["tick_ms_p50"],
        "tick_ms_p99": out["tick_ms_p99"],
        "late_tick_fraction": out["late_tick_fraction"],
        "controller_solve_ms_p50": out["controller_solve_ms_p50"],
        "hand_tracking_error_mm_p50": float(np.percentile(e, 50)),
        "hand_tracking_error_mm_p95": float(np.percentile(e, 95)),
        "hand_tracking_error_mm_max": float(np.max(e)),
        "com_margin_mm_min": float(np.min(margins_mm)),
        "contact_tick_fraction": contact_ticks[0] / max(1, len(margins_mm)),
        "cameras": {
            name: {k: c[k] for k in ("frames_per_s", "render_ms_p50", "encode_ms_p50", "jpeg_bytes_mean", "frames",
                                     "skipped_periods", "width", "height")}
            for name, c in out["cameras"].items()
        },  # fmt: skip
        "pacing": {k: out[k] for k in ("ticks", "late_ticks", "skipped_deadlines", "tick_ms_max",
                                       "start_lateness_ms_p50", "start_lateness_ms_p99")},  # fmt: skip
        "modes": modes,
        "counters": out["counters"],
        "note": "timings measured on a shared machine; read them as orders of magnitude",
    }
    for name, c in figures["cameras"].items():
        figures[f"frames_per_s_{name}"] = c["frames_per_s"]
        figures[f"render_ms_p50_{name}"] = c["render_ms_p50"]
        figures[f"jpeg_bytes_mean_{name}"] = c["jpeg_bytes_mean"]
    return figures


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(
        prog="teleop bench robot",
        description="Run the simulated robot station with both cameras following a moving hand reference and "
        "print its figures: tick time [ms], late tick fraction, controller solve time [ms], frames per second per "
        "camera [Hz], render time [ms], JPEG size [bytes], hand tracking error under physics [mm], minimum CoM "
        "margin to the support polygon [mm].",
    )
    p.add_argument("--json", metavar="PATH", help="write the figures to this JSON file")
    p.add_argument("--duration-s", type=float, default=30.0, help="measured run time [s] (default 30; 1 s of "
                   "start-up blend is added)")  # fmt: skip
    p.add_argument("--scene", default="table_only", help="scene variant name or JSON file (default table_only: "
                   "nothing in the hands' way, so contacts do not disturb the tracking figures)")
    p.add_argument("--seed", type=int, default=0, help="seed of the generated reaches")
    p.add_argument("--head-size", type=_size, default=(320, 240), help="head camera WxH [px] (default 320x240)")
    p.add_argument("--external-size", type=_size, default=(320, 240), help="external camera WxH [px] (default 320x240)")
    p.add_argument("--fps", type=float, default=30.0, help="frame rate of each camera [Hz] (default 30)")
    p.add_argument("--no-cameras", action="store_true", help="run without rendering")
    p.add_argument("--camera-mode", choices=("process", "thread"), default="process",
                   help="render in a child process (default) or a thread of the station")
    p.add_argument("--render-nice", type=int, default=10, help="niceness of the render process, 0-19 (default 10)")
    p.add_argument("--realtime-priority", type=int, default=None, metavar="N",
                   help="run the control loop with SCHED_FIFO priority N (1-99; needs root or CAP_SYS_NICE; default off)")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    add_floor_arguments(p)
    a = p.parse_args(argv)
    try:
        floor_cfg = floor_config_from_args(a)
    except ConfigError as e:
        print(f"teleop bench robot: {e}", file=sys.stderr)
        return 2
    with FloorRun(floor_cfg) as floor:
        figures = run_bench(duration_s=a.duration_s, scene=a.scene, seed=a.seed, head_size=a.head_size,
                            external_size=a.external_size, fps=a.fps, cameras=not a.no_cameras,
                            camera_mode=a.camera_mode, render_nice=a.render_nice,
                            realtime_priority=a.realtime_priority,
                            progress=not a.no_progress)  # fmt: skip
    figures.update(machine_floor=floor.figures, load_processes=floor_cfg.load_processes)
    text = json.dumps(figures, indent=2)
    print("\n".join(floor_lines(floor.figures)))
    print(text)
    if a.json:
        with open(a.json, "w") as f:
            f.write(text + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
