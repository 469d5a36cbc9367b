"""Deadman: what the robot does when commands stop arriving (pure: times come in as arguments).

When the robot station's watchdog (:class:`robot_station.watchdog.CommandWatchdog`, on the robot's own clock)
reports that commands have stopped, the robot does not stop at once: the policy's output -- the predicted
motion with the prescient policy, the last command with the delayed one -- is executed for at most
``continue_s`` (0.5 s, issue 7) more, because a short gap is often bridged by the prediction. If commands are
still missing then, the station makes a **category-2 stop** (IEC 60204-1: decelerate with bounded
deceleration, hold the posture, actuators powered; :class:`robot_station.watchdog.StopRamp`). If new commands
arrive during the continuation, nothing happens: the robot keeps running without a stop.

States (:attr:`Deadman.state`):

- ``"live"``: commands arrive (or none yet); execute the policy's output;
- ``"continuing"``: the watchdog fired at ``t_fired``; execute the policy's output while
  ``now - t_fired < continue_s``;
- ``"stop"``: the continuation ran out; the station stops and stays stopped until it resumes
  (:meth:`Deadman.rearm`, called when fresh commands start the smooth resume).

Time to safe stop after the last arrival is therefore ``period + timeout + continue_s`` plus the deceleration
time of the ramp (plus at most one control tick at each of the two decisions).
"""

from __future__ import annotations

from dataclasses import dataclass

from shared.errors import ConfigError

__all__ = ["DeadmanConfig", "Deadman", "DEADMAN_STATES"]

DEADMAN_STATES = ("live", "continuing", "stop")


@dataclass(frozen=True)
class DeadmanConfig:
    """Deadman settings.

    Attributes:
        continue_s: longest continuation of the policy's output once the watchdog has fired [s] (0: stop at once;
            at most 0.5 s as the issue requires).
    """

    continue_s: float = 0.5

    def __post_init__(self) -> None:
        if not 0.0 <= self.continue_s <= 0.5:
            raise ConfigError(f"continue_s must be in [0, 0.5] s, got {self.continue_s!r}")


class Deadman:
    """The continuation-then-stop decision (see the module docstring)."""

    def __init__(self, config: DeadmanConfig | None = None) -> None:
        self.config = config or DeadmanConfig()
        self.state = "live"
        self.t_fired_ns: int | None = None
        self.continuations = 0  # watchdog trips bridged without a stop
        self.stops = 0

    def update(self, now_ns: int, overdue: bool) -> str:
        """Advance at robot time ``now_ns`` [ns] with the watchdog's verdict; returns the new state.

        ``"stop"`` is returned on every call until :meth:`rearm`.
        """
        if self.state == "stop":
            return self.state
        if not overdue:
            if self.state == "continuing":
                self.continuations += 1
            self.state, self.t_fired_ns = "live", None
            return self.state
        if self.state == "live":
            self.state, self.t_fired_ns = "continuing", int(now_ns)
        assert self.t_fired_ns is not None
        if (int(now_ns) - self.t_fired_ns) * 1e-9 >= self.config.continue_s:
            self.state = "stop"
            self.stops += 1
        return self.state

    def continued_s(self, now_ns: int) -> float:
        """How long the current continuation has run [s] (0 when not continuing)."""
        return 0.0 if self.t_fired_ns is None or self.state != "continuing" else (int(now_ns) - self.t_fired_ns) * 1e-9

    def rearm(self) -> None:
        """Back to ``"live"`` after a stop (the station resumes on fresh commands)."""
        self.state, self.t_fired_ns = "live", None
