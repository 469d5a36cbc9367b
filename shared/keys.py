"""Every Zenoh key expression of the project, built in one place and namespaced by robot id.

Several robots and operators can share one Zenoh network: everything of one teleoperation pair lives under
``prescient/<robot_id>/``. The emulator forwards exactly :attr:`Keys.teleop_space` (both directions); what
it publishes itself (its statistics) lives outside it so it is never forwarded.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

from shared.errors import ConfigError

__all__ = ["Keys", "ROOT"]

ROOT = "prescient"
_ID = re.compile(r"^[A-Za-z0-9_\-]{1,64}$")


@dataclass(frozen=True)
class Keys:
    """Key expressions for one robot.

    Direction (who publishes): operator -> robot: command, estop, clock_pong, announce_operator;
    robot -> operator: video(camera), telemetry, clock_ping, announce_robot.
    """

    robot_id: str = "icub"

    def __post_init__(self) -> None:
        if not _ID.match(self.robot_id):
            raise ConfigError(
                f"robot id {self.robot_id!r} must be 1-64 characters among letters, digits, '_' and '-'"
            )

    @property
    def base(self) -> str:
        return f"{ROOT}/{self.robot_id}"

    @property
    def teleop_space(self) -> str:
        """Everything the two stations exchange (what the emulator forwards)."""
        return f"{self.base}/teleop/**"

    @property
    def command(self) -> str:
        return f"{self.base}/teleop/command"

    @property
    def estop(self) -> str:
        return f"{self.base}/teleop/estop"

    @property
    def clock_ping(self) -> str:
        return f"{self.base}/teleop/clock/ping"

    @property
    def clock_pong(self) -> str:
        return f"{self.base}/teleop/clock/pong"

    @property
    def telemetry(self) -> str:
        return f"{self.base}/teleop/telemetry"

    @property
    def video_all(self) -> str:
        return f"{self.base}/teleop/video/*"

    def video(self, camera: str) -> str:
        if not _ID.match(camera):
            raise ConfigError(f"camera name {camera!r} must be letters, digits, '_' or '-'")
        return f"{self.base}/teleop/video/{camera}"

    @property
    def announce_operator(self) -> str:
        return f"{self.base}/teleop/announce/operator"

    @property
    def announce_robot(self) -> str:
        return f"{self.base}/teleop/announce/robot"

    @property
    def liveliness_operator(self) -> str:
        return f"{self.base}/alive/operator"

    @property
    def liveliness_robot(self) -> str:
        return f"{self.base}/alive/robot"

    @property
    def netem_stats(self) -> str:
        """The emulator's statistics (not part of the forwarded space)."""
        return f"{self.base}/netem/stats"

    @property
    def netem_control(self) -> str:
        """Switch the emulator's profile while it runs (not forwarded)."""
        return f"{self.base}/netem/profile"
