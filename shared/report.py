"""``teleop report DIR``: the demo's figures and plots, regenerated from the session recordings alone.

``DIR`` is what ``teleop demo --out DIR`` wrote: ``runs/compensated/operator.mcap`` and
``runs/uncompensated/operator.mcap`` (the operator station's recordings, :mod:`shared.session_recorder`) and,
when present, ``processes.json`` (exit codes and the stations' final statistics). Everything the figures need is
in the operator's recording: the commands it sent, the robot's 100 Hz telemetry (executed reference and the
policy's info per tick, robot clock), the display events with the robot state of the frame on screen, the L it
announced, and the robot's clock estimate.

Writes ``DIR/report.json`` and ``DIR/plots/*.png``; the definitions of the figures are in
:mod:`shared.demo_metrics`.
"""

from __future__ import annotations

import argparse
import json
import sys
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from robot_station.experiments.session import SessionSegment
from shared.channels import CHANNEL_INDEX, CHANNEL_NAMES, LEFT_HAND, RIGHT_HAND
from shared.demo_metrics import (
    CommandStream,
    DisplayStream,
    ExecutedStream,
    display_errors_cm,
    reference_errors_cm,
    score_demo,
    summarise_demo,
)
from shared.errors import DecodeError, PrescientError
from shared.session_recorder import RecordedSession, read_session

__all__ = ["RunData", "load_run", "build_report", "write_plots", "TARGETS", "main"]

RUNS = ("compensated", "uncompensated")

#: the issue's targets at the paper's profile (1.5 s round trip)
TARGETS = {
    "compensation_after_max_cm": 1.0,
    "compensation_including_max_cm": 2.5,
    "sync_after_max_cm": 1.5,
    "ratio_min": 3.0,
    "display_error_p99_max_ms": 5.0,
}


@dataclass(frozen=True, eq=False)
class RunData:
    """One run as read from its operator recording.

    Attributes:
        name: "compensated" or "uncompensated".
        commands, executed, display: the streams scored by :mod:`shared.demo_metrics`.
        segments: the motions in session time.
        theta_true_ns: the injected offset (operator clock - robot clock) [ns].
        theta_est_ns: the robot's last converged estimate [ns] (``theta_true_ns`` if it never converged).
        clock_error_ms: converged estimate - theta_true over the run, shape (j,) [ms].
        playout_latency_ns: the L announced (None if never chosen).
        tau_f_s: the forward delays the policy measured, shape (k',) [s].
        meta: the recording's /session message.
        stats: the operator's final statistics (None if the recording was cut before them).
        complete: the recording ended cleanly.
    """

    name: str
    commands: CommandStream
    executed: ExecutedStream
    display: DisplayStream
    segments: tuple[SessionSegment, ...]
    theta_true_ns: int
    theta_est_ns: int
    clock_error_ms: np.ndarray
    playout_latency_ns: int | None
    tau_f_s: np.ndarray
    meta: dict[str, Any]
    stats: dict[str, Any] | None
    complete: bool


def _segments(meta: Mapping[str, Any]) -> tuple[SessionSegment, ...]:
    out = []
    for s in meta.get("segments", []):
        ms = s.get("motion_start_s", s["t_start_s"])
        me = s.get("motion_end_s", s["t_end_s"])
        out.append(SessionSegment(s["name"], s.get("task"), float(s["t_start_s"]), float(ms), float(me), float(s["t_end_s"])))
    return tuple(out)


def load_run(name: str, rec: RecordedSession, *, reference_camera: str = "head") -> RunData:
    """Turn one operator recording into the scored streams.

    Raises:
        shared.errors.DecodeError: the recording lacks what the figures need (the message says what).
    """
    meta = rec.first("/session")
    start = rec.first("/source_start")
    if meta is None or start is None:
        raise DecodeError(f"the {name} recording has no /session or /source_start message", reason="incomplete")
    cmds = rec.topic("/command")
    if len(cmds) < 2:
        raise DecodeError(f"the {name} recording holds {len(cmds)} commands", reason="incomplete")
    t_cmd = np.array([c["t_operator_ns"] for c in cmds], dtype=np.int64)
    commands = CommandStream(t_cmd, np.array([c["values"] for c in cmds], dtype=np.float64), int(start["t0_operator_ns"]))
    tel = {m["t_robot_ns"]: m for m in rec.topic("/telemetry")}  # one per tick (dedupe)
    ticks = [tel[k] for k in sorted(tel)]
    if not ticks:
        raise DecodeError(f"the {name} recording holds no telemetry", reason="incomplete")
    infos = [dict(t.get("info", {})) for t in ticks]
    executed = ExecutedStream(
        np.array([t["t_robot_ns"] for t in ticks], dtype=np.int64),
        np.array([t["reference"] for t in ticks], dtype=np.float64),
        np.array([float(i.get("blend_weight", 0.0)) for i in infos]),
        infos,
    )
    ev = [d for d in rec.topic("/display") if d["camera"] == reference_camera and d.get("latency_ns") is not None]
    ev.sort(key=lambda d: d["t_display_ns"])
    display = DisplayStream(
        np.array([d["t_display_ns"] for d in ev], dtype=np.int64),
        np.array([d["state"]["l_hand"] for d in ev], dtype=np.float64).reshape(-1, 3),
        np.array([d["state"]["r_hand"] for d in ev], dtype=np.float64).reshape(-1, 3),
        np.array([d["kind"] == "freeze" for d in ev], dtype=bool),
    )
    theta_true = int(meta.get("theta_true_ns", round(float(meta.get("operator_clock_offset_s", 0.0)) * 1e9)))
    clocks = [c for c in rec.topic("/clock") if c.get("converged")]
    theta_est = int(clocks[-1]["theta_ns"]) if clocks else theta_true
    lat = [a["playout_latency_ns"] for a in rec.topic("/announce") if a.get("playout_latency_ns") is not None]
    stats_msgs = rec.topic("/stats")
    return RunData(
        name=name, commands=commands, executed=executed, display=display, segments=_segments(meta),
        theta_true_ns=theta_true, theta_est_ns=theta_est,
        clock_error_ms=np.array([(c["theta_ns"] - theta_true) * 1e-6 for c in clocks]),
        playout_latency_ns=int(lat[-1]) if lat else None,
        tau_f_s=np.array([float(i["tau_f_s"]) for i in infos if isinstance(i.get("tau_f_s"), (int, float))]),
        meta=meta, stats=stats_msgs[-1] if stats_msgs else None, complete=rec.complete,
    )  # fmt: skip


def _pct(x: np.ndarray, scale: float = 1.0) -> dict[str, float | int | None]:
    x = np.asarray(x, dtype=float)
    x = x[np.isfinite(x)] * scale
    if not x.size:
        return {"n": 0, "p50": None, "p95": None, "p99": None, "max": None, "mean": None}
    return {"n": int(x.size), "p50": float(np.median(x)), "p95": float(np.percentile(x, 95)),
            "p99": float(np.percentile(x, 99)), "max": float(x.max()), "mean": float(x.mean())}  # fmt: skip


_JB_KEYS = ("received", "shown", "late_dropped", "late_drop_pct", "lost", "duplicates", "overflow_dropped", "freezes",
            "freeze_events", "longest_freeze_ms", "playout_latency_ms", "display_error_ms_p50", "display_error_ms_p99",
            "display_error_ms_max", "display_events", "glass_to_glass_ms_p50", "glass_to_glass_ms_p99",
            "capture_to_arrival_ms_p50", "capture_to_arrival_ms_p99", "occupancy_max", "recorded_frames")  # fmt: skip


def _targets(overall: Mapping[str, Any], display_p99_ms: float | None) -> dict[str, Any]:
    ce, se = overall["compensation_error_cm"], overall["sync_error_cm"]

    def ratio(fig: Mapping[str, Any]) -> float | None:
        c, u = fig["compensated"]["after_transition"], fig["uncompensated"]["after_transition"]
        return None if c is None or u is None or c <= 0 else float(u / c)

    def le(x: float | None, lim: float) -> bool:
        return x is not None and x <= lim

    r_ce, r_se = ratio(ce), ratio(se)
    t = TARGETS
    return {
        "compensation_after_le_1cm": le(ce["compensated"]["after_transition"], t["compensation_after_max_cm"]),
        "compensation_ratio_ge_3": r_ce is not None and r_ce >= t["ratio_min"],
        "compensation_including_le_2_5cm": le(ce["compensated"]["including_transition"], t["compensation_including_max_cm"]),
        "sync_after_le_1_5cm": le(se["compensated"]["after_transition"], t["sync_after_max_cm"]),
        "sync_ratio_ge_3": r_se is not None and r_se >= t["ratio_min"],
        "display_error_p99_lt_5ms": display_p99_ms is not None and display_p99_ms < t["display_error_p99_max_ms"],
        "compensation_ratio": r_ce,
        "sync_ratio": r_se,
    }


def build_report(comp: RunData, uncomp: RunData, processes: Mapping[str, Any] | None = None) -> dict[str, Any]:
    """report.json's content from the two runs (and the processes' exit codes and statistics when known)."""
    if comp.playout_latency_ns is None:
        raise DecodeError("the compensated run never announced a playout latency L: nothing was compensated",
                          reason="incomplete")  # fmt: skip
    scores = score_demo(
        comp.segments, (comp.commands, uncomp.commands), (comp.executed, uncomp.executed),
        (comp.display, uncomp.display), theta_true_ns=comp.theta_true_ns,
        theta_est_ns=(comp.theta_est_ns, uncomp.theta_est_ns), playout_latency_ns=comp.playout_latency_ns,
    )  # fmt: skip
    summary = summarise_demo(scores)
    runs: dict[str, Any] = {}
    for r in (comp, uncomp):
        v = (r.stats or {}).get("video", {})
        runs[r.name] = {
            "recording_complete": r.complete,
            "commands_sent": int(r.commands.t_operator_ns.shape[0]),
            "telemetry_ticks": int(r.executed.t_robot_ns.shape[0]),
            "display_events": int(r.display.t_display_ns.shape[0]),
            "playout_latency_ms": None if r.playout_latency_ns is None else r.playout_latency_ns / 1e6,
            "jitter_buffer": {k: v.get(k) for k in _JB_KEYS},
            "tau_f_ms": _pct(r.tau_f_s, 1e3),
            "clock": {
                "theta_true_s": r.theta_true_ns / 1e9,
                "theta_est_final_s": r.theta_est_ns / 1e9,
                "error_final_ms": (r.theta_est_ns - r.theta_true_ns) / 1e6,
                "error_ms": _pct(r.clock_error_ms),
                "abs_error_ms": _pct(np.abs(r.clock_error_ms)),
            },
            "fallback_reasons": _count([str(i.get("fallback_reason", "")) for i in r.executed.info if i.get("fallback_reason")]),
            "reference_sources": _count([str(i.get("mode", "")) for i in r.executed.info]),
            "operator_rejected": (r.stats or {}).get("rejected"),
        }
    p99 = runs["compensated"]["jitter_buffer"].get("display_error_ms_p99")
    report: dict[str, Any] = {
        "round_trip": "paper profile: forward Normal(750 ms, 100 ms), backward 750 ms constant",
        "theta_true_s": comp.theta_true_ns / 1e9,
        "playout_latency_ms": comp.playout_latency_ns / 1e6,
        "motions": [m for m in comp.meta.get("motions", [])],
        "definitions": {
            "compensation_error_cm": "hand references executed at robot time t vs the operator's actual hand command "
            "(linear between its 100 Hz samples) at operator time t + theta_true + L (compensated) or t + theta_true "
            "(uncompensated); mean of the two hands' distances, RMS over a motion, mean over motions",
            "sync_error_cm": "at each display event of the head camera played out at L (frame or freeze), the actual "
            "hand positions in the frame on screen vs the operator's hand command in force at that moment (operator "
            "clock only); same averaging; includes the controller's tracking error",
            "after_transition": "from the first tick where the blend weight reaches 0.95 (operator time; applied to "
            "the uncompensated run of the same motion too) to the motion's end; motions that never reach it are "
            "listed in never_reached_transition and count in including_transition only",
        },
        "compensation_error_cm": summary["overall"]["compensation_error_cm"],
        "sync_error_cm": summary["overall"]["sync_error_cm"],
        "never_reached_transition": summary["overall"]["never_reached_transition"],
        "fallback_fraction": summary["overall"]["fallback_fraction"],
        "per_task": summary["per_task"],
        "per_motion": [asdict(s) for s in scores],
        "targets": _targets(summary["overall"], p99),
        "runs": runs,
    }
    if processes is not None:
        report["processes"] = dict(processes)
    return report


def _count(xs: list[str]) -> dict[str, int]:
    out: dict[str, int] = {}
    for x in xs:
        out[x] = out.get(x, 0) + 1
    return out


def write_plots(comp: RunData, uncomp: RunData, out_dir: Path) -> list[Path]:
    """commanded vs executed vs shown per hand coordinate (one figure per run) and the hand errors over time."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out_dir.mkdir(parents=True, exist_ok=True)
    written = []
    L = comp.playout_latency_ns or 0
    for r in (comp, uncomp):
        fig, axes = plt.subplots(3, 2, figsize=(13, 8), sharex=True)
        s_cmd = r.commands.session_t_s
        s_exe = (r.executed.t_robot_ns + r.theta_true_ns - r.commands.t0_operator_ns) * 1e-9
        s_disp = (r.display.t_display_ns - r.commands.t0_operator_ns) * 1e-9
        for col, (hand, names, shown) in enumerate((("left", LEFT_HAND, r.display.l_hand), ("right", RIGHT_HAND, r.display.r_hand))):
            for row, n in enumerate(names):
                ax = axes[row, col]
                j = CHANNEL_INDEX[n]
                ax.plot(s_cmd, r.commands.values[:, j], "k-", lw=1.2, label="commanded (operator, now)")
                ax.plot(s_exe, r.executed.reference[:, j], "C1-", lw=1.0, label="executed reference (at robot time)")
                if shown.shape[0]:
                    ax.plot(s_disp, shown[:, row], "C0.", ms=2, label="shown (hand in the frame on screen)")
                for seg in r.segments:
                    ax.axvspan(seg.t_motion_start_s, seg.t_motion_end_s, color="0.92", zorder=0)
                ax.set_ylabel(f"{n} [m]")
                if row == 0:
                    ax.set_title(f"{hand} hand")
        for ax in axes[-1]:
            ax.set_xlabel("operator session time [s]")
        axes[0, 0].legend(loc="best", fontsize=8)
        fig.suptitle(f"{r.name} run: commanded vs executed vs shown (grey: the operator's motions)")
        fig.tight_layout()
        p = out_dir / f"commanded_executed_shown_{r.name}.png"
        fig.savefig(p, dpi=90)
        plt.close(fig)
        written.append(p)
    fig, (a1, a2) = plt.subplots(2, 1, figsize=(13, 7), sharex=True)
    for r, shift, c in ((comp, L, "C0"), (uncomp, 0, "C3")):
        s, e = reference_errors_cm(r.executed, r.commands, r.theta_true_ns + shift)
        a1.plot(s, e, c, lw=1.0, label=f"{r.name}")
        s, e = display_errors_cm(r.display, r.commands)
        a2.plot(s, e, c, lw=1.0, label=f"{r.name}")
    for ax in (a1, a2):
        for seg in comp.segments:
            ax.axvspan(seg.t_motion_start_s, seg.t_motion_end_s, color="0.92", zorder=0)
        ax.legend(loc="upper right", fontsize=8)
        ax.set_ylim(bottom=0)
    a1.set_ylabel("compensation error [cm]\n(reference vs command)")
    a2.set_ylabel("sync error [cm]\n(shown hands vs command)")
    a2.set_xlabel("operator session time [s]")
    fig.suptitle("hand error over time, mean of the two hands (grey: the operator's motions)")
    fig.tight_layout()
    p = out_dir / "hand_error.png"
    fig.savefig(p, dpi=90)
    plt.close(fig)
    written.append(p)
    return written


def regenerate(session_dir: str | Path) -> dict[str, Any]:
    """Read ``DIR/runs/*/operator.mcap`` (and ``DIR/processes.json``), write report.json and the plots."""
    d = Path(session_dir)
    runs = {name: load_run(name, read_session(d / "runs" / name / "operator.mcap", with_frames=False)) for name in RUNS}
    proc_path = d / "processes.json"
    processes = json.loads(proc_path.read_text()) if proc_path.exists() else None
    report = build_report(runs["compensated"], runs["uncompensated"], processes)
    report["plots"] = [str(p.relative_to(d)) for p in write_plots(runs["compensated"], runs["uncompensated"], d / "plots")]
    (d / "report.json").write_text(json.dumps(report, indent=2, default=_json_default) + "\n")
    return report


def _json_default(o: Any) -> Any:
    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    return str(o)


def summary_lines(report: Mapping[str, Any]) -> list[str]:
    """A short human summary of the figures (what the demo prints)."""
    def f(x: float | None) -> str:
        return "  n/a" if x is None else f"{x:5.2f}"

    lines = []
    for key, title in (("compensation_error_cm", "compensation error"), ("sync_error_cm", "sync error")):
        fig = report[key]
        lines.append(f"{title:<19} [cm]   after the transition   including it")
        for run in RUNS:
            lines.append(f"  {run:<24} {f(fig[run]['after_transition'])}               {f(fig[run]['including_transition'])}")
    jb = report["runs"]["compensated"]["jitter_buffer"]
    lines.append(f"L = {report['playout_latency_ms']:.0f} ms; display-time error p99 {f(jb.get('display_error_ms_p99'))} ms; "
                 f"late drops {jb.get('late_dropped')}, freezes {jb.get('freezes')}")  # fmt: skip
    cl = report["runs"]["compensated"]["clock"]
    lines.append(f"clock: theta_true {cl['theta_true_s']:+.3f} s, estimate error at the end {cl['error_final_ms']:+.1f} ms")
    if report.get("never_reached_transition"):
        lines.append(f"never reached blend weight 0.95: {', '.join(report['never_reached_transition'])}")
    fm = report.get("fast_mode_same_motions")
    if fm:
        c = fm["compensation_error_cm"]
        lines.append(f"one-process simulation, same motions: compensation error after/including the transition "
                     f"{f(c['compensated']['after_transition'])} / {f(c['compensated']['including_transition'])} cm "
                     f"compensated, {f(c['uncompensated']['after_transition'])} / "
                     f"{f(c['uncompensated']['including_transition'])} cm uncompensated")  # fmt: skip
    t = report["targets"]
    lines.append("targets: " + ", ".join(f"{k} {'ok' if v else 'MISSED'}" for k, v in t.items() if isinstance(v, bool)))
    return lines


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(
        prog="teleop report",
        description="Regenerate report.json (errors in cm, times in ms/s) and plots/*.png of a demo directory from "
        "its session recordings alone (runs/compensated/operator.mcap and runs/uncompensated/operator.mcap).",
    )
    p.add_argument("session", help="the directory teleop demo --out wrote")
    a = p.parse_args(argv)
    try:
        report = regenerate(a.session)
    except (PrescientError, OSError) as e:
        print(f"teleop report: {e}", file=sys.stderr)
        return 1
    print("\n".join(summary_lines(report)))
    print(f"wrote {Path(a.session) / 'report.json'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
