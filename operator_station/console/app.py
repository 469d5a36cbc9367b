"""The operator console put together: its server, its status and the view, beside the station's video pipeline.

:func:`open_console` builds the :class:`~operator_station.console.state.ConsoleState` (what the page shows) and
the :class:`~operator_station.console.server.ConsoleServer` (page, WebSocket, security), feeds the server the
pipeline's composed view as JPEG, and routes the page's e-stop requests to the station's queue. The caller
passes :meth:`ConsoleState.on_event` and :meth:`ConsoleState.on_telemetry` to the station, and closes the server.
"""

from __future__ import annotations

import queue
from typing import Any, Callable

import cv2
import numpy as np

from operator_station.console.security import ConsoleSecurity
from operator_station.console.server import ConsoleServer
from operator_station.console.state import ConsoleState
from operator_station.inputs.base import InputSource
from operator_station.inputs.browser import BrowserInput
from operator_station.video_pipeline import OperatorVideoPipeline
from shared.messages import Telemetry

OnTelemetry = Callable[[Telemetry, int], None]
OnEvent = Callable[[str, dict[str, Any]], None]

__all__ = ["open_console", "attach_console", "workspace_hello"]


def workspace_hello(source: BrowserInput | None) -> dict[str, Any]:
    """What each page is told once: the ready pose's hand targets, the robot's shoulders and reach [m]."""
    if source is None:
        return {}
    m = source.mapper
    ls, rs = m.rt.robot_shoulders(m.rt.config.robot_waist_nominal_m, 0.0, 0.0, 0.0)
    return {"rest": {"l_hand": m.rest_l_hand.tolist(), "r_hand": m.rest_r_hand.tolist()},
            "shoulders": {"l": ls.tolist(), "r": rs.tolist()}, "reach_m": m.rt.config.reach_max_m}  # fmt: skip


def open_console(security: ConsoleSecurity, source: InputSource | None, pipeline: OperatorVideoPipeline,
                 estop_requests: "queue.SimpleQueue[bool]", *, jpeg_quality: int = 80) -> tuple[ConsoleServer, ConsoleState]:  # fmt: skip
    """Start the console for this station (module docstring); call before ``pipeline.start()``."""
    browser = source if isinstance(source, BrowserInput) else None
    state = ConsoleState(overlay=pipeline.overlay, source=browser)

    def on_estop(engage: bool) -> None:
        state.on_estop_request(engage)
        estop_requests.put(engage)

    server = ConsoleServer(security, status=state.status, on_estop=on_estop, source=browser,
                           hello=workspace_hello(browser))  # fmt: skip

    def on_view(img: np.ndarray) -> None:
        ok, buf = cv2.imencode(".jpg", img, [cv2.IMWRITE_JPEG_QUALITY, int(jpeg_quality)])
        if ok:
            server.publish_jpeg(buf.tobytes())

    pipeline.add_view_listener(on_view)
    pipeline.set_web_url(server.url)
    return server, state


def attach_console(security: ConsoleSecurity, source: InputSource, pipeline: OperatorVideoPipeline,
                   estop_requests: "queue.SimpleQueue[bool] | None", on_telemetry: OnTelemetry, *,
                   jpeg_quality: int = 80) -> tuple[ConsoleServer, OnEvent, OnTelemetry, "queue.SimpleQueue[bool]"]:  # fmt: skip
    """:func:`open_console` for :func:`operator_station.video_session.run_with_video`: returns the server, the
    station's ``on_event`` hook, ``on_telemetry`` extended to feed the console, and the e-stop queue (made when
    None was given)."""
    requests: "queue.SimpleQueue[bool]" = estop_requests if estop_requests is not None else queue.SimpleQueue()
    server, state = open_console(security, source, pipeline, requests, jpeg_quality=jpeg_quality)

    def telemetry(tel: Telemetry, t_arrival_ns: int) -> None:
        on_telemetry(tel, t_arrival_ns)
        state.on_telemetry(tel, t_arrival_ns)

    return server, state.on_event, telemetry, requests
