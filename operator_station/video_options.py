"""Command-line options of the operator's video path (for the operator command to include).

``add_video_arguments(parser)`` adds the options, with units in their help; ``video_config_from_args(args)``
builds the validated :class:`~operator_station.video_pipeline.VideoPipelineConfig` from the parsed namespace.
"""

from __future__ import annotations

import argparse

from operator_station.playout_latency import PlayoutLatencyConfig
from operator_station.video_pipeline import VideoPipelineConfig
from shared.errors import ConfigError

__all__ = ["add_video_arguments", "video_config_from_args"]

_MS = 1_000_000


def add_video_arguments(parser: argparse.ArgumentParser, *, web_port: int = 8080) -> None:
    """Add the video options (group "video: jitter buffer and view") to ``parser``; ``web_port`` is the
    default port of the live page (0: a free one, whose URL the command prints)."""
    g = parser.add_argument_group(
        "video: jitter buffer and view",
        "Each frame is shown at its capture time (operator clock, via the robot's offset estimate) + a fixed "
        "playout latency L, which the robot uses as tau_b_hat.",
    )
    g.add_argument("--playout-latency-ms", type=float, default=None, metavar="MS",
                   help="impose L [ms]; default: chosen once the clock has converged, from the measured "
                   "capture-to-arrival delays (minimum + jitter margin + offset-uncertainty margin)")
    g.add_argument("--latency-quantile", type=float, default=0.995, metavar="Q",
                   help="delay quantile in (0, 1] that sets the jitter margin (default 0.995)")
    g.add_argument("--latency-jitter-scale", type=float, default=1.25, metavar="K",
                   help="factor >= 1 on (quantile - minimum delay) (default 1.25)")
    g.add_argument("--latency-measure-s", type=float, default=2.0, metavar="S",
                   help="converged frames to measure before choosing L [s] (default 2)")
    g.add_argument("--latency-rounding-ms", type=float, default=10.0, metavar="MS",
                   help="L is rounded up to a multiple of this [ms] (default 10)")
    g.add_argument("--video-buffer-frames", type=int, default=256, metavar="N",
                   help="bound of the jitter buffer per camera [frames] (default 256)")
    g.add_argument("--cameras", default="head,external",
                   help="camera streams, comma separated, left to right in the view (default head,external)")
    g.add_argument("--record", default=None, metavar="FILE.mp4",
                   help="record the operator's view (both cameras + overlay) to this MP4 file")
    g.add_argument("--record-fps", type=float, default=30.0, metavar="HZ", help="recording frame rate [Hz] (default 30)")
    g.add_argument("--live-view", choices=("auto", "web", "window", "none"), default="auto",
                   help="where to show the view live: a window if OpenCV has a GUI and a display is set, else a "
                   "local web page, the operator console in view mode (view, figures, e-stop; its URL with the run's "
                   "token is printed) (auto, default), or force one, or none")
    g.add_argument("--web-port", type=int, default=web_port, metavar="PORT",
                   help=f"port of the live page on 127.0.0.1 (default {web_port}; 0 picks a free one)")
    g.add_argument("--display-priority", type=int, default=None, metavar="N",
                   help="run the display thread with SCHED_FIFO priority N (1-99; needs root or CAP_SYS_NICE): "
                   "keeps the display-time error low on a loaded host (default off)")


def video_config_from_args(args: argparse.Namespace) -> VideoPipelineConfig:
    """The pipeline configuration from options added by :func:`add_video_arguments` (raises ConfigError)."""
    cameras = tuple(c.strip() for c in str(args.cameras).split(",") if c.strip())
    if not cameras:
        raise ConfigError("--cameras must name at least one camera, e.g. head,external")
    if args.latency_measure_s < 0:
        raise ConfigError(f"--latency-measure-s {args.latency_measure_s!r} must be >= 0 s")
    fixed = None if args.playout_latency_ms is None else int(round(args.playout_latency_ms * _MS))
    latency = PlayoutLatencyConfig(
        fixed_latency_ns=fixed,
        quantile=float(args.latency_quantile),
        jitter_scale=float(args.latency_jitter_scale),
        min_duration_ns=int(round(args.latency_measure_s * 1e9)),
        rounding_ns=max(1, int(round(args.latency_rounding_ms * _MS))),
    )
    return VideoPipelineConfig(
        cameras=cameras,
        reference_camera=cameras[0],
        latency=latency,
        max_frames=int(args.video_buffer_frames),
        record_path=args.record,
        record_fps=float(args.record_fps),
        live_view=str(args.live_view),
        web_port=int(args.web_port),
        display_realtime_priority=args.display_priority,
    )
