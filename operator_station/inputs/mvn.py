"""``--input mvn[:PORT]``: the Xsens MVN network stream (UDP) as a live operator input.

A receiver thread reads datagrams from a UDP socket (default port 9763, MVN's default; bound on
``127.0.0.1`` unless another address of this host is given, since the stream is an unauthenticated control
input: a warning says so),
stamps each with its arrival time, parses it (:func:`operator_station.inputs.mvn_datagram.parse_mvn_datagram`),
maps the 23 segments to the human channels (:func:`operator_station.inputs.skeleton.human_channels_from_pose`)
and offers the sample to :class:`operator_station.inputs.live.LiveSource`, which the station polls at 100 Hz.
A malformed datagram, or one whose pose cannot be mapped, is counted by reason, logged and dropped.
"""

from __future__ import annotations

import ipaddress
import logging
import socket
import threading
import time
from typing import Any, Callable

from operator_station.inputs.base import InputSource, register_source
from operator_station.inputs.live import LiveInputConfig, LiveSource
from operator_station.inputs.mvn_datagram import MAX_DATAGRAM_SIZE, parse_mvn_datagram
from operator_station.inputs.skeleton import human_channels_from_pose
from shared.errors import ConfigError, DecodeError

__all__ = ["MVN_DEFAULT_PORT", "MvnSource", "mvn_source"]

log = logging.getLogger(__name__)

#: MVN's default network-streamer port
MVN_DEFAULT_PORT = 9763


class MvnSource(LiveSource):
    """Receives MXTP02 datagrams on ``host:port`` (UDP) and holds the newest pose as a human sample.

    Args:
        port: UDP port (0: any free one, see :attr:`port`).
        host: address to bind (default loopback).
        config: staleness and retargeting.
        now_ns: clock stamping arrivals [ns].
    """

    def __init__(self, port: int = MVN_DEFAULT_PORT, *, host: str = "127.0.0.1", config: LiveInputConfig | None = None,
                 now_ns: Callable[[], int] = time.monotonic_ns) -> None:  # fmt: skip
        super().__init__(config, now_ns=now_ns, name="mvn")
        if not 0 <= int(port) <= 65535:
            raise ConfigError(f"--input mvn:PORT: port {port!r} must be in [0, 65535] (MVN's default is 9763)")
        self._sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            self._sock.bind((host, int(port)))
        except OSError as e:
            self._sock.close()
            raise ConfigError(f"cannot receive the MVN stream on udp {host}:{port}: {e} (is another program using the "
                              "port? choose another with --input mvn:PORT and set it in MVN's network streamer)") from e  # fmt: skip
        if not ipaddress.ip_address(self._sock.getsockname()[0]).is_loopback:
            log.warning("MVN input on udp %s:%s accepts unauthenticated datagrams from the network: anyone who can "
                        "reach this port moves the robot (use a dedicated network to the suit's computer)", host, port)  # fmt: skip
        self._sock.settimeout(0.1)  # the receiver checks for close() this often
        self.host, self.port = self._sock.getsockname()[:2]
        self._body = self.config.retargeting.human
        # receive from now on, not from the station's start: a datagram is stamped when it arrives, never
        # read late from the socket's buffer with a fresh stamp
        self.start(0)

    def _receive(self, stop: threading.Event) -> None:
        while not stop.is_set():
            try:
                data = self._sock.recv(MAX_DATAGRAM_SIZE + 1)
            except socket.timeout:
                continue
            except OSError:
                if stop.is_set():
                    return
                raise
            self.handle_datagram(data, self._now_ns())

    def handle_datagram(self, data: bytes, t_arrival_ns: int) -> bool:
        """Parse, map and offer one datagram that arrived at ``t_arrival_ns`` [ns]; False if dropped."""
        try:
            human = human_channels_from_pose(parse_mvn_datagram(data).pose(), self._body)
        except DecodeError as e:
            self.reject(e.reason, str(e))
            return False
        return self.offer(human, t_arrival_ns)

    def _release(self) -> None:
        self._sock.close()


def mvn_args(arg: str) -> dict[str, Any]:
    """``mvn[:[ADDRESS:]PORT]``: another ADDRESS of this host takes a suit's datagrams from the network."""
    host, _, port_s = arg.rpartition(":")
    try:
        port = int(port_s) if port_s else MVN_DEFAULT_PORT
    except ValueError:
        raise ConfigError(f"--input mvn:{arg}: the port must be an integer, e.g. mvn:9763 or mvn:ADDRESS:9763") from None
    return {"port": port, "host": host or "127.0.0.1"}


@register_source("mvn", args=mvn_args)
def mvn_source(*, port: int = MVN_DEFAULT_PORT, host: str = "127.0.0.1", stale_after_s: float = 0.25) -> InputSource:
    """The MVN stream on udp ``host:port``; input older than ``stale_after_s`` [s] stops the commands."""
    return MvnSource(port, host=host, config=LiveInputConfig(stale_after_s=stale_after_s))
