"""The robot CLI's ``--realtime-priority``: auto (50 where permitted), off, or a required priority."""

from __future__ import annotations

import argparse

import pytest

from robot_station.cli import AUTO_REALTIME_PRIORITY, _realtime_arg


@pytest.mark.parametrize("text, expected", [("auto", (AUTO_REALTIME_PRIORITY, False)), ("AUTO", (50, False)),
                                            ("off", (None, False)), ("0", (None, False)), ("20", (20, True)),
                                            ("99", (99, True))])  # fmt: skip
def test_realtime_priority_values(text: str, expected: tuple[int | None, bool]) -> None:
    assert _realtime_arg(text) == expected


@pytest.mark.parametrize("text", ["100", "-3", "high", ""])
def test_realtime_priority_refuses_what_is_not_a_priority(text: str) -> None:
    with pytest.raises(argparse.ArgumentTypeError, match="1-99"):
        _realtime_arg(text)
