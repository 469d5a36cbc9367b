"""Presence through the emulator: each station's liveliness token, seen by the other station only through the
emulator's relay (the two station sessions never connect to each other), appears, is withdrawn when the
station's token goes, and is withdrawn when the emulator stops.

Real Zenoh sessions on loopback: robot <-> emulator (two sessions) <-> operator, with shared.presence.Presence
on both stations, as they run."""

from __future__ import annotations

import time
from typing import Callable

from netem.link import NetemLink
from shared.delay_profiles import load_profile
from shared.keys import Keys
from shared.presence import Presence
from shared.transport import TransportConfig, free_tcp_port, open_session


def _until(pred: Callable[[], bool], timeout_s: float = 10.0) -> bool:
    t_end = time.monotonic() + timeout_s
    while time.monotonic() < t_end:
        if pred():
            return True
        time.sleep(0.02)
    return pred()


def test_each_station_sees_the_other_through_the_emulator_and_loses_it_when_either_goes() -> None:
    keys = Keys("icub")
    ep_robot, ep_op = f"tcp/127.0.0.1:{free_tcp_port()}", f"tcp/127.0.0.1:{free_tcp_port()}"
    robot_s = open_session(TransportConfig(listen=(ep_robot,)))
    op_s = open_session(TransportConfig(listen=(ep_op,)))
    emu_robot = open_session(TransportConfig(connect=(ep_robot,)))
    emu_op = open_session(TransportConfig(connect=(ep_op,)))
    clock = time.monotonic_ns
    link = NetemLink(emu_op, emu_robot, keys, load_profile("paper"), stats_period_s=0)
    robot_p = Presence(robot_s, keys, "robot", clock)
    op_p = Presence(op_s, keys, "operator", clock)
    try:
        # tokens only (no announcements are sent here): each side's state comes from the relayed token
        assert _until(lambda: op_p.view.token == "alive"), op_p.view
        assert _until(lambda: robot_p.view.token == "alive"), robot_p.view
        assert link.stats()["presence"][0]["mirrored"] and link.stats()["presence"][1]["mirrored"]

        # the robot station goes (its token is withdrawn): the operator sees it gone, the relay withdrew
        robot_p.close()
        assert _until(lambda: op_p.view.token == "gone"), op_p.view
        assert op_p.poll() == "gone"
        assert link.stats()["presence"][0]["withdrawn"] == 1

        # the robot comes back (a restarted station declares its token again)
        robot_p = Presence(robot_s, keys, "robot", clock)
        assert _until(lambda: op_p.view.token == "alive"), op_p.view
        assert link.stats()["presence"][0]["appeared"] == 2

        # the emulator stops: both stations lose each other
        link.close()
        emu_op.close()
        emu_robot.close()
        assert _until(lambda: op_p.view.token == "gone"), op_p.view
        assert _until(lambda: robot_p.view.token == "gone"), robot_p.view
    finally:
        for p in (robot_p, op_p):
            p.close()
        link.close()
        for s in (emu_op, emu_robot, op_s, robot_s):
            try:
                s.close()
            except Exception:
                pass
