"""Delay compensation bookkeeping on the robot (eq. 4 of the paper): which operator instant to execute now.

Clocks: ``theta_ns`` is the clock offset estimated by the robot, **operator clock = robot clock + theta**; it is
sent to the operator in every frame, so both sides convert times with the same number. ``playout_latency_ns``
``L`` is the operator's fixed playout latency: every frame is shown exactly ``L`` after its capture
(capture time converted to the operator clock with theta). It is announced to the robot and used as
tau_b_hat = L (METHOD.md, "Delays").

At robot time ``t`` (the tick's capture time) the robot executes its prediction for the **operator time**

    t_target = t + theta + L                       (the instant this tick's frame will be shown)

With the newest command held stamped ``t_cmd`` (operator clock), its age is

    tau_f = t + theta - t_cmd                      (forward delay of the newest command, measured at t)

and eq. 4's ``t_cmd + tau_f + tau_b_hat`` (counted on the received stream) is the same instant ``t_target``. The
horizon, how far beyond the newest received command the robot executes, is ``t_target - t_cmd = tau_f + L``:
the robot runs ahead of the operator's present by L and ahead of the received commands by the round trip.

Why an error in theta cancels in what the operator sees: with an estimate theta' = theta_true + e, the robot
executes the operator's motion at ``t + theta' + L`` and stamps the frame captured at ``t`` as operator time
``t + theta'``; the operator shows it at its clock ``t + theta' + L`` — exactly the instant whose motion the
frame shows (:func:`display_time_operator_ns`). ``e`` moves *when* (in true time) the frame is shown, not the
alignment between the frame and the operator's present.

Until theta has converged and L is announced, the robot runs **uncompensated**: it executes the newest command,
target = t_cmd, horizon = 0.
"""

from __future__ import annotations

from dataclasses import dataclass

__all__ = ["CompensationTiming", "compensation_timing", "display_time_operator_ns", "frame_stamp_operator_ns"]


@dataclass(frozen=True)
class CompensationTiming:
    """What one tick executes, in time.

    Attributes:
        compensated: False while theta is not converged or L not announced (then target = newest command).
        t_target_operator_ns: the operator instant whose command is executed now, operator clock [ns].
        tau_f_ns: age of the newest command held at the tick, t + theta - t_cmd [ns] (None without a command).
        tau_b_hat_ns: the backward delay used, L [ns] (None when not announced).
        horizon_ns: t_target - t_cmd, how far beyond the newest command the robot executes [ns] (0 uncompensated).
        reason: why the tick is uncompensated (``""`` when compensated): ``"clock"``, ``"latency"``, or both
            joined by ``"+"``.
    """

    compensated: bool
    t_target_operator_ns: int
    tau_f_ns: int | None
    tau_b_hat_ns: int | None
    horizon_ns: int
    reason: str

    @property
    def tau_f_s(self) -> float | None:
        return None if self.tau_f_ns is None else self.tau_f_ns * 1e-9

    @property
    def tau_b_hat_s(self) -> float | None:
        return None if self.tau_b_hat_ns is None else self.tau_b_hat_ns * 1e-9

    @property
    def horizon_s(self) -> float:
        return self.horizon_ns * 1e-9


def compensation_timing(
    now_ns: int,
    t_newest_command_ns: int,
    *,
    theta_ns: int | None,
    theta_converged: bool,
    playout_latency_ns: int | None,
) -> CompensationTiming:
    """The eq. 4 bookkeeping of one tick.

    Args:
        now_ns: the tick's time, robot clock [ns] (the capture time of the frame rendered this tick).
        t_newest_command_ns: timestamp of the newest command held (highest sequence), operator clock [ns].
        theta_ns: estimated offset, operator clock - robot clock [ns], or None when no estimate exists.
        theta_converged: whether the clock filter has converged (an unconverged theta is not used for the
            target, only for tau_f when available).
        playout_latency_ns: the operator's announced playout latency L = tau_b_hat [ns], or None.

    Returns:
        :class:`CompensationTiming`.
    """
    now = int(now_ns)
    t_cmd = int(t_newest_command_ns)
    tau_f = None if theta_ns is None else now + int(theta_ns) - t_cmd
    reasons = []
    if theta_ns is None or not theta_converged:
        reasons.append("clock")
    if playout_latency_ns is None or playout_latency_ns < 0:
        reasons.append("latency")
    if reasons:
        return CompensationTiming(
            compensated=False,
            t_target_operator_ns=t_cmd,
            tau_f_ns=tau_f,
            tau_b_hat_ns=None if playout_latency_ns is None else int(playout_latency_ns),
            horizon_ns=0,
            reason="+".join(reasons),
        )
    assert theta_ns is not None and playout_latency_ns is not None and tau_f is not None
    target = now + int(theta_ns) + int(playout_latency_ns)
    return CompensationTiming(
        compensated=True,
        t_target_operator_ns=target,
        tau_f_ns=tau_f,
        tau_b_hat_ns=int(playout_latency_ns),
        horizon_ns=target - t_cmd,
        reason="",
    )


def frame_stamp_operator_ns(t_capture_robot_ns: int, theta_ns: int) -> int:
    """The capture time of a frame converted to the operator clock with the robot's theta [ns]."""
    return int(t_capture_robot_ns) + int(theta_ns)


def display_time_operator_ns(t_capture_robot_ns: int, theta_ns: int, playout_latency_ns: int) -> int:
    """When the operator shows a frame captured at robot time ``t_capture_robot_ns``, operator clock [ns]:
    its stamp (converted with the same theta the robot used) plus the fixed playout latency L."""
    return frame_stamp_operator_ns(t_capture_robot_ns, theta_ns) + int(playout_latency_ns)
