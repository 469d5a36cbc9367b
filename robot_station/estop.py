"""Operator emergency stop: category 1, acknowledged, explicit reset (pure: times come in as arguments).

An emergency stop from the operator (:class:`shared.messages.EmergencyStop` with ``engage=True``) takes
precedence over everything else the robot does: commands, the policy, the deadman. It is a **category-1 stop**
(IEC 60204-1): a controlled stop (the same bounded-deceleration ramp as the category-2 stop,
:class:`robot_station.watchdog.StopRamp`), and once the robot stands still the (simulated) actuators are
disabled. It stays engaged until an explicit reset (``engage=False``); commands arriving meanwhile are not
executed. A reset is accepted only once the stop is complete (actuators disabled); a reset that arrives during
the deceleration is refused and counted, so an operator cannot cancel a stop halfway by accident. After a reset
the actuators are powered again, the robot holds its posture and resumes smoothly on fresh commands.

Every message handled is acknowledged: :attr:`EStop.ack_seq` is the sequence number of the newest e-stop
message acted upon and :attr:`EStop.state` the state, which the robot sends back (announcement and telemetry)
so the operator sees that the stop was received and when it is complete.

States (:data:`ESTOP_STATES`): ``"clear"``, ``"stopping"`` (decelerating, actuators on), ``"disabled"``
(standing still, actuators off).
"""

from __future__ import annotations

__all__ = ["EStop", "ESTOP_STATES"]

ESTOP_STATES = ("clear", "stopping", "disabled")


class EStop:
    """The emergency-stop state machine (see the module docstring)."""

    def __init__(self) -> None:
        self.state = "clear"
        self.ack_seq = -1
        self.t_engaged_ns: int | None = None
        self.t_disabled_ns: int | None = None
        self.engaged_count = 0
        self.resets = 0
        self.resets_refused = 0
        self._last_seq: int | None = None

    @property
    def engaged(self) -> bool:
        """True while the e-stop holds the robot (stopping or disabled)."""
        return self.state != "clear"

    @property
    def actuators_enabled(self) -> bool:
        return self.state != "disabled"

    def on_message(self, seq: int, engage: bool, now_ns: int) -> bool:
        """Handle one e-stop message received at robot time ``now_ns`` [ns]; returns True when it changed the
        state. Messages are acknowledged (``ack_seq``) whether or not they change it."""
        self.ack_seq = max(self.ack_seq, int(seq))
        if engage:
            if self.state == "clear":
                self.state, self.t_engaged_ns, self.t_disabled_ns = "stopping", int(now_ns), None
                self.engaged_count += 1
                return True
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
