"""The one loopback topology of the demo, the benches and the experiments: robot <- emulator <- operator.

The robot station listens on ``robot_ep``; the delay emulator connects to it (its robot side) and listens on
``operator_ep`` (its operator side); the operator station connects there. Every endpoint is on 127.0.0.1 with
a free TCP port, ``tls/`` when the deployment is secure. Each station is one process of a
:class:`lab.process_group.ProcessGroup`, started with :func:`start_station`, which waits for the line the
station prints once it runs (:data:`READY_LINES`).

Only the arguments that wire the topology are built here; each caller adds its own (policy, profile, stats
files) as plain ``teleop``/station flags.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal, Sequence

from lab.process_group import ManagedProcess, ProcessGroup
from shared.transport import free_tcp_port

__all__ = ["READY_LINES", "Loopback", "start_station"]

#: module run with ``python -m`` -> the line it prints once it runs
READY_LINES: dict[str, str] = {
    "robot_station": "running: scene",
    "netem": "netem: ready",
    "operator_station": "operator: running",
    "lab.operator_session": "operator: running",
}


@dataclass(frozen=True)
class Loopback:
    """The endpoints of one robot <- emulator <- operator chain on loopback.

    Attributes:
        robot_ep: where the robot station listens (``tcp/127.0.0.1:PORT`` or ``tls/...``).
        operator_ep: where the emulator's operator side listens; the operator station connects there.
    """

    robot_ep: str
    operator_ep: str

    @classmethod
    def allocate(cls, *, secure: bool = False) -> "Loopback":
        """Two free loopback ports; ``tls/`` endpoints when ``secure``."""
        scheme = "tls" if secure else "tcp"
        return cls(f"{scheme}/127.0.0.1:{free_tcp_port()}", f"{scheme}/127.0.0.1:{free_tcp_port()}")

    def robot_args(self) -> list[str]:
        """The robot station's wiring flags."""
        return ["--listen", self.robot_ep]

    def netem_args(self, profile: str, *, robot_side: Literal["connect", "listen"] = "connect") -> list[str]:
        """The emulator's wiring flags and delay profile (``robot_side="listen"``: a probe connects to the
        emulator's robot side instead of a robot station being connected to)."""
        return ["--operator-listen", self.operator_ep, f"--robot-{robot_side}", self.robot_ep, "--profile", profile]

    def operator_args(self) -> list[str]:
        """The operator station's wiring flags."""
        return ["--connect", self.operator_ep]


def start_station(group: ProcessGroup, name: str, module: str, args: Sequence[str], *, timeout_s: float,
                  ready: str | None = None) -> ManagedProcess:  # fmt: skip
    """Start ``python -m module args`` in ``group`` as ``name`` and wait up to ``timeout_s`` [s] for its ready
    line (``ready``, default :data:`READY_LINES` of ``module``).

    Raises:
        shared.errors.PrescientError: it exited or stayed silent; the message holds the end of its log.
    """
    proc = group.start(name, module, list(args))
    proc.wait_for_line(ready if ready is not None else READY_LINES[module], timeout_s, poll_s=0.1)
    return proc
