"""The operator console in the browser: both camera views at the playout latency, the overlay figures and the
sync error, the robot's presence and e-stop state, the e-stop button with its reset, and the person's input
(pointer, keyboard, gamepad, WebXR) sent back over a WebSocket to the ``browser`` input source."""

from operator_station.console.security import ConsoleSecurity, ConsoleTLS
from operator_station.console.server import ConsoleServer
from operator_station.console.state import ConsoleState

__all__ = ["ConsoleSecurity", "ConsoleTLS", "ConsoleServer", "ConsoleState"]
