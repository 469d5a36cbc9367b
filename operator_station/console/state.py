"""What the operator console shows besides the view: the robot's state, the e-stop's progress, the input sent.

:class:`ConsoleState` gathers, from the station's threads, the robot's mode, e-stop state and presence (station
events), the newest telemetry (hand references and positions, when it arrived), the e-stop requests and their
acknowledgements, and builds the ``status`` message every page receives (:meth:`ConsoleState.status`). Times
are the injected monotonic clock's [ns]; positions metres in the robot frame (x forward, y left, z up).
"""

from __future__ import annotations

import threading
import time
from dataclasses import asdict
from typing import Any, Callable

from operator_station.inputs.browser import BrowserInput
from operator_station.view_compositor import OverlayInfo
from shared.channels import CHANNEL_INDEX, CHANNEL_NAMES
from shared.messages import Telemetry

__all__ = ["ConsoleState"]

_HANDS = {"l_hand_ref": ("l_hand_x", "l_hand_y", "l_hand_z"), "r_hand_ref": ("r_hand_x", "r_hand_y", "r_hand_z")}


class ConsoleState:
    """The console's picture of the session (module docstring).

    Args:
        overlay: returns the overlay figures now (round trip, L, task, blend weight, sync error), or None.
        source: the browser input source (its held sample and counters are shown), or None.
        now_ns: monotonic clock [ns].
    """

    def __init__(self, *, overlay: Callable[[], OverlayInfo | None] | None = None, source: BrowserInput | None = None,
                 now_ns: Callable[[], int] = time.monotonic_ns) -> None:  # fmt: skip
        self._overlay = overlay or (lambda: None)
        self._source = source
        self._now_ns = now_ns
        self._lock = threading.Lock()
        self._robot: dict[str, Any] = {"mode": None, "estop": None, "presence": None}
        self._telemetry: dict[str, Any] | None = None
        self._t_telemetry_ns: int | None = None
        self._estop: dict[str, Any] = {"requested": None, "pending": None, "last_ack": None}

    def on_event(self, kind: str, facts: dict[str, Any]) -> None:
        """A station event (``operator_station.station.run``'s ``on_event``)."""
        with self._lock:
            if kind == "robot":
                self._robot.update({k: facts.get(k) for k in ("mode", "estop", "presence")})
            elif kind == "estop_sent":
                self._estop["pending"] = {"engage": bool(facts["engage"]), "sent": int(facts["sent"])}
            elif kind == "estop_ack":
                self._estop["pending"] = None
                self._estop["last_ack"] = {"engage": bool(facts["engage"]), "ack_ms": float(facts["ack_ms"]),
                                           "robot_estop": facts.get("robot_estop")}  # fmt: skip

    def on_estop_request(self, engage: bool) -> None:
        """A page asked for the stop (True) or the reset (False)."""
        with self._lock:
            self._estop["requested"] = bool(engage)

    def on_telemetry(self, tel: Telemetry, t_arrival_ns: int) -> None:
        """Telemetry as drained by the station (arrival on the operator clock: not used, the age is monotonic)."""
        ref = tel.reference
        facts: dict[str, Any] = {name: [float(ref[CHANNEL_INDEX[c]]) for c in chans] for name, chans in _HANDS.items()}
        facts.update(l_hand=[float(v) for v in tel.l_hand], r_hand=[float(v) for v in tel.r_hand],
                     reference_source=tel.reference_source, seq=int(tel.seq),
                     mode=tel.info.get("mode"), estop=tel.info.get("estop"))  # fmt: skip
        with self._lock:
            self._telemetry, self._t_telemetry_ns = facts, self._now_ns()

    def status(self) -> dict[str, Any]:
        """The status message's content (JSON-able; NaN may remain, the server replaces it)."""
        ov = self._overlay()
        now = self._now_ns()
        with self._lock:
            robot = dict(self._robot)
            tel = None if self._telemetry is None else dict(self._telemetry)
            age = None if self._t_telemetry_ns is None else (now - self._t_telemetry_ns) * 1e-9
            estop = {k: (dict(v) if isinstance(v, dict) else v) for k, v in self._estop.items()}
        if tel is not None:  # telemetry is newer than the station's change events
            robot["mode"], robot["estop"] = tel.pop("mode") or robot["mode"], tel.pop("estop") or robot["estop"]
        robot["telemetry"], robot["telemetry_age_s"] = tel, age
        return {"robot": robot, "overlay": None if ov is None else asdict(ov), "estop": estop, "input": self._input(now)}

    def _input(self, now: int) -> dict[str, Any] | None:
        if self._source is None:
            return None
        held = self._source.held()
        out: dict[str, Any] = {"counters": self._source.stats(), "held": None,
                               "timeout_s": self._source.config.input_timeout_s}  # fmt: skip
        if held is not None:
            out["held"] = {"seq": held.seq, "source": held.source, "age_ms": (now - held.t_arrival_ns) * 1e-6,
                           "command": dict(zip(CHANNEL_NAMES, (float(v) for v in held.command)))}  # fmt: skip
        return out
