"""Command-line options of the video path: units in the help, values into a validated configuration."""

from __future__ import annotations

import argparse

import pytest

from operator_station.video_options import add_video_arguments, video_config_from_args
from shared.errors import ConfigError


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="operator")
    add_video_arguments(p)
    return p


def test_help_states_units():
    text = _parser().format_help()
    for unit in ("[ms]", "[s]", "[Hz]", "[frames]"):
        assert unit in text


def test_defaults_measure_latency_and_options_map_to_config():
    cfg = video_config_from_args(_parser().parse_args([]))
    assert cfg.latency.fixed_latency_ns is None
    assert cfg.cameras == ("head", "external") and cfg.reference_camera == "head"
    cfg = video_config_from_args(_parser().parse_args(
        ["--playout-latency-ms", "780", "--cameras", "external", "--record", "v.mp4", "--live-view", "none",
         "--latency-rounding-ms", "5", "--latency-measure-s", "3", "--display-priority", "10"]))
    assert cfg.latency.fixed_latency_ns == 780_000_000
    assert cfg.latency.rounding_ns == 5_000_000 and cfg.latency.min_duration_ns == 3_000_000_000
    assert cfg.cameras == ("external",) and cfg.reference_camera == "external"
    assert cfg.record_path == "v.mp4" and cfg.live_view == "none"
    assert cfg.display_realtime_priority == 10


@pytest.mark.parametrize("argv", [["--cameras", ","], ["--latency-quantile", "2"], ["--video-buffer-frames", "0"],
                                  ["--record-fps", "0"], ["--latency-measure-s", "-1"],
                                  ["--display-priority", "0"]])
def test_bad_values_are_refused(argv):
    with pytest.raises(ConfigError):
        video_config_from_args(_parser().parse_args(argv))
