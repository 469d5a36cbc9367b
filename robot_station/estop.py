"""Operator emergency stop: category 1, acknowledged, explicit reset (pure: times come in as arguments).

An emergency stop from the operator (:class:`shared.messages.EmergencyStop` with ``engage=True``) takes
precedence over everything else the robot does: commands, the policy, the deadman. It is a **category-1 stop**
(IEC 60204-1): a controlled stop (the same bounded-deceleration ramp as the category-2 stop,
:class:`robot_station.watchdog.StopRamp`), and once the robot stands still the (simulated) actuators are
disabled. It stays engaged until an explicit reset (``engage=False``); commands arriving meanwhile are not
executed. A reset is accepted only once the stop is complete (actuators disabled); a reset that arrives during
the deceleration is refused and counted, so an operator cannot cancel a stop halfway by accident. After a reset
the actuators are powered again, the robot holds its posture and resumes smoothly on fresh commands.

Every message handled is acknowledged by its operator run and sequence number: :attr:`EStop.ack_run` (the run's
public tag) and :attr:`EStop.ack_seq` name the newest e-stop message acted upon, and :attr:`EStop.state` the
state, which the robot sends back (announcement and telemetry) so the operator sees that *its* stop was
received and when it is complete. An engaging stop of any run stops the robot: stop always wins, whatever run
it comes from (a restarted operator's stop included). A reset is honoured only from the current operator run
(:attr:`EStop.resets_refused` otherwise), so a stale run can never release a stop.

States (:data:`ESTOP_STATES`): ``"clear"``, ``"stopping"`` (decelerating, actuators on), ``"disabled"``
(standing still, actuators off).
"""

from __future__ import annotations

from typing import NamedTuple

__all__ = ["EStop", "EStopInput", "ESTOP_STATES"]


class EStopInput(NamedTuple):
    """One e-stop message as the station's tick takes it (a plain ``(seq, engage)`` pair is one of a single run).

    Attributes:
        seq: its sequence number within its run.
        engage: True to stop, False to reset.
        run: public tag of its operator run.
        from_current_run: it came from the current run (a reset counts only then).
        t_arrival_ns: robot clock at arrival [ns] (None: unknown).
    """

    seq: int
    engage: bool
    run: str = ""
    from_current_run: bool = True
    t_arrival_ns: int | None = None

ESTOP_STATES = ("clear", "stopping", "disabled")


class EStop:
    """The emergency-stop state machine (see the module docstring)."""

    def __init__(self) -> None:
        self.state = "clear"
        self.ack_run = ""
        self.ack_seq = -1
        self.t_engaged_ns: int | None = None
        self.t_disabled_ns: int | None = None
        self.engaged_count = 0
        self.resets = 0
        self.resets_refused = 0
        self._newest: dict[str, int] = {}  # run tag -> newest seq handled

    @property
    def engaged(self) -> bool:
        """True while the e-stop holds the robot (stopping or disabled)."""
        return self.state != "clear"

    @property
    def actuators_enabled(self) -> bool:
        return self.state != "disabled"

    def on_message(self, seq: int, engage: bool, now_ns: int, *, run: str = "", from_current_run: bool = True) -> bool:
        """Handle one e-stop message of operator run ``run`` (its public tag) received at robot time ``now_ns``
        [ns]; returns True when it changed the state. Messages are acknowledged (``ack_run``, ``ack_seq``: the
        run and the newest seq of that run handled) whether or not they change it."""
        newest = max(self._newest.get(run, -1), int(seq))
        self._newest[run] = newest
        if len(self._newest) > 64:
            self._newest.pop(next(iter(self._newest)))
        self.ack_run, self.ack_seq = run, newest
        if engage:
            if self.state == "clear":
                self.state, self.t_engaged_ns, self.t_disabled_ns = "stopping", int(now_ns), None
                self.engaged_count += 1
                return True
            return False
        if not from_current_run:
            if self.state != "clear":
                self.resets_refused += 1
            return False
        if self.state == "disabled":
            self.state = "clear"
            self.resets += 1
            return True
        if self.state == "stopping":
            self.resets_refused += 1
        return False

    def on_standstill(self, now_ns: int) -> bool:
        """The controlled stop has reached zero velocity: disable the actuators. Returns True if it did."""
        if self.state == "stopping":
            self.state, self.t_disabled_ns = "disabled", int(now_ns)
            return True
        return False
