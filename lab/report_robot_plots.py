"""The robot's side of a session in pictures (PNG, matplotlib Agg), for ``teleop report``.

Three figures per run recorded by the robot station:

* ``predicted_vs_actual_<run>.png`` (prescient policy only): for each motion, the right-hand reference the
  robot executed, drawn at the operator instant it was meant for (t + theta_true + L: the moment the frame
  captured at robot time t is shown), against the operator's actual right-hand command at that instant, with
  the delayed command (the newest the robot held at t, what an uncompensated robot executes) at the same
  instant for comparison. Where the blend weight is >= 0.95 the robot executed its prediction.
* ``forward_delay_<run>.png``: the one-way forward delay of every command as the robot measured it, the
  age of the newest command held per tick (the tau_f of eq. 4), and the error of the robot's clock offset
  estimate against theta_true.
* ``blend_fallback_<run>.png`` (prescient policy only): the blend weight and the fallback reason per tick.

Time axes are operator session time [s] (operator clock minus the operator time of the stream's first
sample), so they line up with the operator-side plots; robot times are converted with theta_true when the
metadata has it, else with the robot's final estimate (the axis label says which).
"""

from __future__ import annotations

from pathlib import Path
from typing import Sequence

import numpy as np

from lab.experiments.session import SessionSegment
from shared.channels import CHANNEL_INDEX, RIGHT_HAND
from lab.demo_metrics import CommandStream, clock_errors_ms, forward_delays_ms, newest_held, theta_at
from lab.report_robot import RobotRunData, info_array

__all__ = ["robot_time_base", "motion_spans", "write_robot_plots"]

#: colours kept the same in every figure
_ACTUAL, _EXECUTED, _DELAYED = "k", "C0", "C3"


def robot_time_base(robot: RobotRunData, t0_operator_ns: int | None) -> tuple[int, int, str]:
    """(theta used to convert robot times [ns], session origin on the operator clock [ns], axis label).

    ``t0_operator_ns`` is the operator's stream start (its recording); without it, the send time of the
    earliest command the robot received.
    """
    if robot.theta_true_ns is not None:
        theta, how = int(robot.theta_true_ns), "robot times + theta_true"
    else:
        th = theta_at(robot.clock, robot.t_robot_ns)
        th = th[np.isfinite(th)]
        theta, how = (int(th[-1]) if th.size else 0), "robot times + the robot's final offset estimate"
    if t0_operator_ns is None:
        t0 = int(robot.received.t_operator_ns.min()) if robot.received.t_operator_ns.size else int(robot.t_robot_ns[0] + theta)
        how += "; 0 = the earliest command received"
    else:
        t0 = int(t0_operator_ns)
    return theta, t0, f"operator session time [s] ({how})"


def motion_spans(robot: RobotRunData, theta_ns: int, t0_ns: int) -> list[SessionSegment]:
    """The motions as the robot's segmenter saw them (runs of ticks with ``in_motion``), in session time [s].

    Used when no operator recording gives the true segments.
    """
    moving = info_array(robot.info, "in_motion") == 1
    s = (robot.t_robot_ns + theta_ns - t0_ns) * 1e-9
    out = []
    edges = np.flatnonzero(np.diff(np.concatenate([[0], moving.astype(np.int8), [0]])))
    for k, (a, b) in enumerate(zip(edges[::2], edges[1::2])):
        task = next((str(i.get("task")) for i in robot.info[a:b] if i.get("task")), None)
        out.append(SessionSegment(f"motion {k + 1} (robot's segmentation)", task, float(s[a]), float(s[a]),
                                  float(s[b - 1]), float(s[b - 1])))  # fmt: skip
    return out


def _spans(mask: np.ndarray, x: np.ndarray) -> list[tuple[float, float]]:
    edges = np.flatnonzero(np.diff(np.concatenate([[0], mask.astype(np.int8), [0]])))
    return [(float(x[a]), float(x[b - 1])) for a, b in zip(edges[::2], edges[1::2])]


def _actual_commands(robot: RobotRunData, operator: CommandStream | None) -> tuple[np.ndarray, np.ndarray, str]:
    """(operator times [ns], values (n, N)) of the operator's actual commands, and where they come from."""
    if operator is not None:
        return np.asarray(operator.t_operator_ns), np.asarray(operator.values), "operator's command (as sent)"
    order = np.argsort(robot.received.t_operator_ns, kind="stable")
    t = robot.received.t_operator_ns[order]
    keep = np.concatenate([[True], np.diff(t) > 0])
    return t[keep], robot.received.values[order][keep], "operator's command (as received by the robot)"


def write_robot_plots(robot: RobotRunData, out_dir: Path, *, operator_commands: CommandStream | None = None,
                      segments: Sequence[SessionSegment] = (), playout_latency_ns: int | None = None) -> list[Path]:  # fmt: skip
    """Write the run's robot-side figures (module docstring) into ``out_dir``; returns the files written.

    Args:
        robot: the robot's recording of the run.
        out_dir: where the PNGs go (created).
        operator_commands: the operator's commands as sent (its recording), for the actual command and the
            session origin; None: the commands the robot received stand in for them.
        segments: the operator's motions in session time; empty: the robot's own segmentation.
        playout_latency_ns: L [ns] to place references at their intended instant; None: the tau_b_hat the
            robot used per tick.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out_dir.mkdir(parents=True, exist_ok=True)
    written: list[Path] = []
    theta, t0, xlabel = robot_time_base(robot, None if operator_commands is None else operator_commands.t0_operator_ns)
    segs = list(segments) or motion_spans(robot, theta, t0)
    s_tick = (robot.t_robot_ns + theta - t0) * 1e-9
    beta = np.nan_to_num(info_array(robot.info, "blend_weight"))
    prescient = any("fallback_reason" in i for i in robot.info)

    def shade(ax) -> None:
        for seg in segs:
            ax.axvspan(seg.t_motion_start_s, seg.t_motion_end_s, color="0.93", zorder=0)

    # 1. predicted vs actual
    if prescient and robot.received.seq.size:
        tau_b = info_array(robot.info, "tau_b_hat_s")
        lead_ns = np.full(s_tick.shape, float(playout_latency_ns)) if playout_latency_ns is not None else tau_b * 1e9
        s_meant = s_tick + lead_ns * 1e-9  # the operator instant each reference is meant for
        t_act, v_act, act_label = _actual_commands(robot, operator_commands)
        s_act = (t_act - t0) * 1e-9
        held = newest_held(robot.received, robot.t_robot_ns)
        delayed = np.where((held >= 0)[:, None], robot.received.values[np.clip(held, 0, None)], np.nan)
        rows = segs[:4]
        if rows:
            fig, axes = plt.subplots(len(rows), 3, figsize=(14, 2.9 * len(rows) + 1.4), squeeze=False)
            for r, seg in enumerate(rows):
                a, b = seg.t_motion_start_s - 1.0, seg.t_motion_end_s + 1.5
                w = (s_meant >= a) & (s_meant <= b) & np.isfinite(s_meant)
                wa = (s_act >= a) & (s_act <= b)
                for c, name in enumerate(RIGHT_HAND):
                    ax = axes[r, c]
                    j = CHANNEL_INDEX[name]
                    for x0, x1 in _spans(w & (beta >= 0.95), s_meant):
                        ax.axvspan(x0, x1, color="#d9f2d9", zorder=0)
                    ax.plot(s_act[wa], 100 * v_act[wa, j], _ACTUAL, lw=2.0, label=act_label)
                    ax.plot(s_meant[w], 100 * robot.reference[w, j], _EXECUTED, lw=1.4,
                            label="executed reference (predicted), at the instant it was meant for")
                    ax.plot(s_meant[w], 100 * delayed[w, j], _DELAYED, lw=1.2, ls="--",
                            label="delayed command (newest held), at the same instant")  # fmt: skip
                    ax.set_xlim(a, b)
                    ax.grid(alpha=0.3)
                    ax.set_ylabel(f"{name} [cm]")
                    if c == 0:
                        ax.set_title(f"{seg.name}" + (f" ({seg.task})" if seg.task else ""), loc="left", fontsize=10)
                    if r == len(rows) - 1:
                        ax.set_xlabel("operator session time [s]")
            h, lab = axes[0, 0].get_legend_handles_labels()
            h.append(plt.Rectangle((0, 0), 1, 1, color="#d9f2d9"))
            lab.append("blend weight >= 0.95 (the prediction is executed)")
            fig.legend(h, lab, loc="lower center", ncol=4, fontsize=8, frameon=False)
            lead = "L" if playout_latency_ns is not None else "tau_b_hat"
            fig.suptitle(f"{robot.name} run, right hand: predicted vs actual. Each reference executed at robot "
                         f"time t is drawn at t + theta_true + {lead}, when its frame is shown", fontsize=11)  # fmt: skip
            fig.tight_layout(rect=(0, 0.05, 1, 0.97))
            p = out_dir / f"predicted_vs_actual_{robot.name}.png"
            fig.savefig(p, dpi=90)
            plt.close(fig)
            written.append(p)

    # 2. forward delay over time, and the clock estimate's error
    measured, _ = forward_delays_ms(robot.received, robot.clock, robot.theta_true_ns)
    s_arr = (robot.received.t_arrival_ns + theta - t0) * 1e-9
    running = np.array([i.get("mode") == "running" for i in robot.info], dtype=bool)
    tau_f = np.where(running, info_array(robot.info, "tau_f_s") * 1e3, np.nan)
    fig, (a1, a2) = plt.subplots(2, 1, figsize=(13, 7), sharex=True, gridspec_kw={"height_ratios": [2, 1]})
    shade(a1)
    ok = np.isfinite(measured)
    a1.plot(s_arr[ok], measured[ok], ".", color="C0", ms=2, alpha=0.5,
            label="one-way delay of each command received (arrival - send, robot's offset estimate)")  # fmt: skip
    a1.plot(s_tick, tau_f, "-", color="C1", lw=0.7, alpha=0.9, label="tau_f per tick: age of the newest command held (the policy's)")
    if ok.any():
        p50, p95, p99 = np.percentile(measured[ok], [50, 95, 99])
        a1.axhline(p50, color="0.4", lw=0.8, ls=":")
        a1.text(0.005, 0.97, f"per command: p50 {p50:.0f} ms, p95 {p95:.0f} ms, p99 {p99:.0f} ms, n = {ok.sum()}",
                transform=a1.transAxes, va="top", fontsize=9, bbox={"facecolor": "white", "alpha": 0.8, "lw": 0})  # fmt: skip
    a1.set_ylabel("forward delay tau_f [ms]")
    a1.legend(loc="upper right", fontsize=8)
    a1.grid(alpha=0.3)
    if robot.theta_true_ns is not None:
        err = clock_errors_ms(robot.clock, robot.t_robot_ns, robot.theta_true_ns)
        a2.plot(s_tick, err, "C2-", lw=1.0)
        a2.axhline(0.0, color="0.4", lw=0.8)
        a2.set_ylabel("offset estimate\n- theta_true [ms]")
    else:
        a2.text(0.5, 0.5, "theta_true unknown (not in the recording's metadata): the estimate's error cannot be shown",
                transform=a2.transAxes, ha="center", va="center")  # fmt: skip
    a2.set_xlabel(xlabel)
    a2.grid(alpha=0.3)
    shade(a2)
    fig.suptitle(f"{robot.name} run: forward delay the robot measured, and its clock offset estimate "
                 "(grey: the operator's motions)", fontsize=11)  # fmt: skip
    fig.tight_layout()
    p = out_dir / f"forward_delay_{robot.name}.png"
    fig.savefig(p, dpi=90)
    plt.close(fig)
    written.append(p)

    # 3. blend weight and fallback reason over time
    if prescient:
        reasons = ["none" if i.get("fallback_reason", "") == "" else str(i["fallback_reason"]) for i in robot.info]
        # the station's own state where it overrides the policy (watchdog stop, e-stop, resuming...)
        modes = [f"station {i.get('mode')}" for i in robot.info]
        names = sorted(set(reasons), key=lambda r: (r == "none", r))
        mode_names = sorted({m for m in modes if m != "station running"})
        fig, (b1, b2) = plt.subplots(2, 1, figsize=(13, 6.5), sharex=True, gridspec_kw={"height_ratios": [1.2, 1]})
        shade(b1)
        b1.plot(s_tick, beta, "C0-", lw=1.2)
        b1.axhline(0.95, color="C2", lw=0.8, ls="--", label="0.95: the transition is over")
        b1.set_ylim(-0.05, 1.05)
        b1.set_ylabel("blend weight beta")
        b1.legend(loc="lower right", fontsize=8)
        b1.grid(alpha=0.3)
        arr, marr = np.array(reasons), np.array(modes)
        dt = float(np.median(np.diff(s_tick))) if s_tick.size > 1 else 0.01
        rows_ = [(m, marr == m, "0.45") for m in mode_names]
        rows_ += [(n, arr == n, "C2" if n == "none" else f"C{(k % 7) + 3}") for k, n in enumerate(names)]
        for k, (name, mask, colour) in enumerate(rows_):
            spans = _spans(mask, s_tick)
            b2.broken_barh([(x0, x1 - x0 + dt) for x0, x1 in spans], (k - 0.4, 0.8), color=colour)
            b2.text(1.002, k, f"{100 * np.count_nonzero(mask) / len(mask):.0f} %", transform=b2.get_yaxis_transform(),
                    va="center", fontsize=8)  # fmt: skip
        b2.set_yticks(range(len(rows_)))
        b2.set_yticklabels([("none (prediction usable)" if n == "none" else n) for n, _, _ in rows_])
        b2.set_ylim(-0.6, len(rows_) - 0.4)
        b2.set_xlabel(xlabel)
        b2.set_title("fallback reason per tick, and the station's state where it is not running (grey); share of "
                     "ticks on the right", fontsize=9, loc="left")  # fmt: skip
        b2.grid(alpha=0.3, axis="x")
        shade(b2)
        fig.suptitle(f"{robot.name} run: blend weight and fallback reason (grey: the operator's motions)", fontsize=11)
        fig.tight_layout()
        p = out_dir / f"blend_fallback_{robot.name}.png"
        fig.savefig(p, dpi=90)
        plt.close(fig)
        written.append(p)
    return written
