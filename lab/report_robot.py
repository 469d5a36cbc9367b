"""The robot's side of a session for ``teleop report``: its recording read back and its figures for report.json.

The robot station records on its own clock (:mod:`robot_station.recorder`): every command it accepted with
its arrival time and out-of-order flag, every control tick (executed reference, hands, joints, the policy's
info: blend weight, tau_f, tau_b_hat, horizon, fallback reason, target instant), its clock offset estimate
whenever it changes, every camera frame it rendered, and, when it ends cleanly, its final statistics (the
link's duplicates and rejections by reason). :func:`robot_section` turns that into the ``robot`` block of a
run in report.json, with the operator's recording of the same run when there is one (commands sent, frames
received and displayed). The definitions are in :mod:`lab.demo_metrics` (pure functions); what cannot be
computed is listed with the reason instead of being guessed.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Mapping, Sequence

import numpy as np

from shared.channels import CHANNEL_NAMES
from lab.demo_metrics import (
    ClockTrack,
    ReceivedStream,
    clock_errors_ms,
    command_accounting,
    fallback_summary,
    forward_delays_ms,
    frame_accounting,
    newest_held,
    theta_at,
)
from shared.errors import DecodeError
from shared.session_recorder import RecordedSession

__all__ = ["RobotRunData", "load_robot_run", "robot_section", "is_robot_recording", "info_array", "percentiles"]


@dataclass(frozen=True, eq=False)
class RobotRunData:
    """One run as read from the robot station's recording (robot clock throughout).

    Attributes:
        name: the run's name ("compensated", "uncompensated", or the recording's own).
        policy: the reference policy ("prescient" or "delayed").
        meta: the recording's ``/session`` message.
        theta_true_ns: the injected offset, operator clock - robot clock [ns] (None when the metadata lacks it).
        received: the commands accepted, in arrival order.
        clock: the offset estimate over time.
        t_robot_ns: tick times, shape (k,) [ns].
        reference: executed references, shape (k, N_CHANNELS) [m, rad].
        info: the policy's and station's info of every tick (``""`` where a value was None).
        frames: camera -> seqs of the frames rendered, shape (f,).
        stats: the final statistics (None when the recording was cut before them, e.g. by a kill).
        complete: the recording ended cleanly.
        link_running: the newest running link counters (``/link_stats``) and their time [ns, robot clock], or
            None when the station recorded none.
    """

    name: str
    policy: str
    meta: dict[str, Any]
    theta_true_ns: int | None
    received: ReceivedStream
    clock: ClockTrack
    t_robot_ns: np.ndarray
    reference: np.ndarray
    info: list[dict[str, Any]]
    frames: dict[str, np.ndarray]
    stats: dict[str, Any] | None
    complete: bool
    link_running: tuple[int, dict[str, Any]] | None = None


def is_robot_recording(rec: RecordedSession) -> bool:
    """The recording was written by the robot station (its ``/session`` says ``station: robot``)."""
    meta = rec.first("/session")
    return meta is not None and meta.get("station") == "robot"


def load_robot_run(name: str, rec: RecordedSession) -> RobotRunData:
    """Turn a robot station recording into arrays (also a recording cut by a kill).

    Raises:
        shared.errors.DecodeError: not a robot recording, or it holds no control tick.
    """
    meta = rec.first("/session")
    if meta is None or meta.get("station") != "robot":
        raise DecodeError(f"the {name} recording is not a robot station's (no /session with station 'robot')",
                          reason="wrong_station")  # fmt: skip
    tel = {m["t_robot_ns"]: m for m in rec.topic("/telemetry")}
    ticks = [tel[k] for k in sorted(tel)]
    if not ticks:
        raise DecodeError(f"the {name} robot recording holds no control tick", reason="incomplete")
    cmds = rec.topic("/command")
    n_ch = len(CHANNEL_NAMES)
    received = ReceivedStream(
        seq=np.array([c["seq"] for c in cmds], dtype=np.int64),
        t_operator_ns=np.array([c["t_operator_ns"] for c in cmds], dtype=np.int64),
        t_arrival_ns=np.array([c["t_arrival_ns"] for c in cmds], dtype=np.int64),
        out_of_order=np.array([bool(c.get("out_of_order", False)) for c in cmds], dtype=bool),
        values=np.array([c["values"] for c in cmds], dtype=np.float64).reshape(-1, n_ch),
    )
    clocks = [c for c in rec.topic("/clock") if isinstance(c.get("theta_ns"), int)]
    clocks.sort(key=lambda c: c["t_robot_ns"])
    clock = ClockTrack(
        t_robot_ns=np.array([c["t_robot_ns"] for c in clocks], dtype=np.int64),
        theta_ns=np.array([c["theta_ns"] for c in clocks], dtype=np.int64),
        converged=np.array([bool(c.get("converged")) for c in clocks], dtype=bool),
    )
    theta_true = meta.get("theta_true_ns")
    stats = rec.topic("/stats")
    running = rec.messages.get("/link_stats", [])
    return RobotRunData(
        name=name, policy=str(meta.get("policy", "")), meta=dict(meta),
        theta_true_ns=int(theta_true) if isinstance(theta_true, (int, float)) else None,
        received=received, clock=clock,
        t_robot_ns=np.array([t["t_robot_ns"] for t in ticks], dtype=np.int64),
        reference=np.array([t["reference"] for t in ticks], dtype=np.float64).reshape(-1, n_ch),
        info=[dict(t.get("info", {})) for t in ticks],
        frames={cam: np.array([f[2] for f in fs], dtype=np.int64) for cam, fs in rec.frame_index.items()},
        stats=stats[-1] if stats else None, complete=rec.complete,
        link_running=(int(running[-1][0]), dict(running[-1][1])) if running else None,
    )  # fmt: skip


def info_array(info: Sequence[Mapping[str, Any]], key: str) -> np.ndarray:
    """One numeric info field of every tick, NaN where absent or None (recorded as ``""``), shape (k,)."""
    return np.array([float(i[key]) if isinstance(i.get(key), (int, float)) else np.nan for i in info])


def percentiles(x: np.ndarray, scale: float = 1.0) -> dict[str, float | int | None]:
    """n, p50, p95, p99, max, mean of the finite values of ``x`` times ``scale``."""
    x = np.asarray(x, dtype=float)
    x = x[np.isfinite(x)] * scale
    if not x.size:
        return {"n": 0, "p50": None, "p95": None, "p99": None, "max": None, "mean": None}
    return {"n": int(x.size), "p50": float(np.median(x)), "p95": float(np.percentile(x, 95)),
            "p99": float(np.percentile(x, 99)), "max": float(x.max()), "mean": float(x.mean())}  # fmt: skip


def robot_section(robot: RobotRunData, *, sent_seq: np.ndarray | None = None,
                  sent_t_operator_ns: np.ndarray | None = None,
                  frames_received: Mapping[str, np.ndarray] | None = None,
                  frames_displayed: Mapping[str, np.ndarray] | None = None) -> tuple[dict[str, Any], dict[str, str]]:  # fmt: skip
    """The ``robot`` block of one run in report.json, and what could not be computed (key -> why).

    Args:
        robot: the robot's recording.
        sent_seq, sent_t_operator_ns: the operator's commands as sent (its recording), or None.
        frames_received, frames_displayed: camera -> seqs the operator received / showed, or None.
    """
    missing: dict[str, str] = {}
    link = (robot.stats or {}).get("link")
    counters_from = "final statistics" if link is not None else None
    if link is None and robot.link_running is not None:
        t_ns, link = robot.link_running
        counters_from = (f"running counters {(int(robot.t_robot_ns[-1]) - t_ns) * 1e-9:.2f} s before the last "
                         "tick recorded (no final statistics: the recording was cut)")  # fmt: skip
    if link is None:
        missing["robot.commands.duplicates"] = missing["robot.commands.rejected"] = (
            "the robot's final statistics are not in its recording (it was cut, e.g. the station was killed) "
            "and it holds no running link counters: duplicates and rejections are counted only there")  # fmt: skip
    measured_ms, true_ms = forward_delays_ms(robot.received, robot.clock, robot.theta_true_ns)
    # tau_f and the horizon while commands flow: once the operator stops (or the link drops) the age of the
    # newest command grows without bound while the station stops, which is not a delay of the link
    running = np.array([i.get("mode") == "running" for i in robot.info], dtype=bool)
    tau_f_tick_s = np.where(running, info_array(robot.info, "tau_f_s"), np.nan)
    out: dict[str, Any] = {
        "policy": robot.policy,
        "recording_complete": robot.complete,
        "ticks": int(robot.t_robot_ns.shape[0]),
        "forward_delay_ms": {
            "measured": percentiles(measured_ms),
            "true": percentiles(true_ms),
            "measured_minus_true": percentiles(measured_ms - true_ms),
        },
        "tau_f_ms": percentiles(tau_f_tick_s, 1e3),
    }
    if robot.theta_true_ns is None:
        missing["robot.forward_delay_ms.true"] = missing["robot.clock.error_ms"] = (
            "the robot's recording has no theta_true_ns in its metadata (teleop robot --meta): the true offset "
            "is unknown")  # fmt: skip
    if not np.isfinite(measured_ms).any():
        missing["robot.forward_delay_ms.measured"] = "the robot's clock estimate never converged while commands arrived"
    # clock: sampled on the ticks (records are written on change)
    th = theta_at(robot.clock, robot.t_robot_ns)
    conv = np.isfinite(th)
    clock: dict[str, Any] = {
        "records": int(robot.clock.t_robot_ns.shape[0]),
        "converged_tick_fraction": float(conv.mean()),
        "first_converged_after_s": float((robot.t_robot_ns[conv][0] - robot.t_robot_ns[0]) * 1e-9) if conv.any() else None,
        "theta_final_s": float(th[conv][-1] * 1e-9) if conv.any() else None,
    }
    if robot.theta_true_ns is not None:
        err = clock_errors_ms(robot.clock, robot.t_robot_ns, robot.theta_true_ns)
        clock.update(theta_true_s=robot.theta_true_ns * 1e-9, error_ms=percentiles(err),
                     abs_error_ms=percentiles(np.abs(err)),
                     error_final_ms=float(err[conv][-1]) if conv.any() else None)  # fmt: skip
    out["clock"] = clock
    if sent_seq is None:
        missing["robot.commands.lost"] = ("needs the operator's recording of the same run (the commands it sent); "
                                          "missing_seqs is the robot's own evidence")  # fmt: skip
    out["commands"] = command_accounting(robot.received, sent_seq=sent_seq, sent_t_operator_ns=sent_t_operator_ns,
                                         link_stats=link)  # fmt: skip
    out["commands"]["counters_from"] = counters_from
    # the tick's delayed command found again from the arrivals: the tau_f it implies is the policy's tau_f
    held = newest_held(robot.received, robot.t_robot_ns)
    ok = (held >= 0) & conv
    tau_f_arrivals_ms = np.full(held.shape, np.nan)
    tau_f_arrivals_ms[ok] = (robot.t_robot_ns[ok] + th[ok] - robot.received.t_operator_ns[held[ok]]) * 1e-6
    out["tau_f_ms"]["from_arrivals_minus_policy_p50_abs"] = percentiles(np.abs(tau_f_arrivals_ms - tau_f_tick_s * 1e3))["p50"]
    horizon_s = info_array(robot.info, "horizon_s")
    compensated = (info_array(robot.info, "compensated") == 1) & running
    tau_b = info_array(robot.info, "tau_b_hat_s")
    out["horizon_ms"] = percentiles(horizon_s[compensated], 1e3)
    out["horizon_ms"]["compensated_tick_fraction"] = float(compensated.mean())
    out["tau_b_hat_ms"] = sorted({round(float(x) * 1e3, 3) for x in tau_b[np.isfinite(tau_b)]})
    if not compensated.any():
        missing["robot.horizon_ms"] = (f"the {robot.policy or 'unknown'} policy never ran compensated (only the "
                                       "prescient policy does, once theta converged and L was announced)")  # fmt: skip
    fb = fallback_summary(robot.info)
    out["fallback"] = fb
    if fb["ticks"] == 0:
        missing["robot.fallback"] = f"the {robot.policy or 'unknown'} policy reports no fallback reason (only the prescient one does)"
    bw = info_array(robot.info, "blend_weight")
    out["blend_weight"] = {"ge_0_95_tick_fraction": float(np.mean(np.nan_to_num(bw) >= 0.95))}
    modes: dict[str, int] = {}
    for i in robot.info:
        m = str(i.get("mode", ""))
        modes[m] = modes.get(m, 0) + 1
    out["modes"] = modes
    frames = {}
    for cam, cap in sorted(robot.frames.items()):
        frames[cam] = frame_accounting(cap, None if frames_received is None else frames_received.get(cam),
                                       None if frames_displayed is None else frames_displayed.get(cam))  # fmt: skip
    if robot.stats is not None:
        for cam in frames:
            frames[cam]["superseded_before_sending_all_cameras"] = (link or {}).get("frames_superseded")
    out["frames"] = frames
    if frames_received is None:
        missing["robot.frames.received"] = "needs the operator's recording of the same run (the frames it received and showed)"
    if not robot.frames:
        missing["robot.frames"] = "the robot's recording holds no camera frame (cameras off, or cut before the first)"
    out["recording_dropped"] = None if robot.stats is None else robot.stats.get("recording_dropped")
    return out, missing
