"""Zenoh keys: namespaced by robot id, the forwarded space covers exactly the stations' traffic."""

from __future__ import annotations

import pytest
import zenoh

from shared.errors import ConfigError
from shared.keys import Keys

STATION_KEYS = ["command", "estop", "clock_ping", "clock_pong", "telemetry", "announce_operator", "announce_robot"]


def _matches(expr: str, key: str) -> bool:
    return zenoh.KeyExpr(expr).intersects(zenoh.KeyExpr(key))


@pytest.mark.parametrize("name", STATION_KEYS)
def test_station_traffic_is_inside_the_forwarded_space(name: str) -> None:
    k = Keys("icub")
    assert _matches(k.teleop_space, getattr(k, name))
    assert _matches(k.teleop_space, k.video("head"))
    assert _matches(k.video_all, k.video("external"))


def test_emulator_keys_and_liveliness_are_outside_it() -> None:
    k = Keys("icub")
    for key in (k.netem_stats, k.netem_control, k.liveliness_operator, k.liveliness_robot):
        assert not _matches(k.teleop_space, key)


def test_robots_do_not_share_keys() -> None:
    a, b = Keys("icub"), Keys("icub2")
    for name in STATION_KEYS:
        assert not _matches(a.teleop_space, getattr(b, name))
    assert not _matches(a.video_all, b.video("head"))


def test_all_keys_are_distinct() -> None:
    k = Keys("r1")
    keys = [getattr(k, n) for n in STATION_KEYS] + [k.video("head"), k.netem_stats, k.netem_control]
    assert len(set(keys)) == len(keys)


@pytest.mark.parametrize("bad", ["", "a/b", "*", "a b", "x" * 65, "**"])
def test_bad_ids_are_refused(bad: str) -> None:
    with pytest.raises(ConfigError):
        Keys(bad)
    with pytest.raises(ConfigError):
        Keys("icub").video(bad)
