"""TransportConfig: our safe defaults on top of a Zenoh file, and the mode rule of the command line."""

import argparse
import json

import pytest

from shared.errors import ConfigError
from shared.transport import TransportConfig, add_transport_arguments, transport_from_args


def _parse(argv, default_mode="peer"):
    p = argparse.ArgumentParser()
    add_transport_arguments(p, default_mode=default_mode)
    return transport_from_args(p.parse_args(argv))


def test_file_mode_is_kept_unless_the_command_line_names_one(tmp_path):
    f = tmp_path / "z.json5"
    f.write_text('{ mode: "router", scouting: { multicast: { enabled: true } } }')
    kept = _parse(["--zenoh-config", str(f)])
    assert kept.mode is None
    conf = kept.to_zenoh()
    assert json.loads(conf.get_json("mode")) == "router"
    # our safety overrides still apply on top of the file
    assert json.loads(conf.get_json("scouting/multicast/enabled")) is False
    assert json.loads(conf.get_json("transport/shared_memory/enabled")) is False
    over = _parse(["--zenoh-config", str(f), "--mode", "peer"])
    assert json.loads(over.to_zenoh().get_json("mode")) == "peer"


def test_without_a_file_the_default_mode_applies():
    assert _parse([]).mode == "peer"
    assert _parse([], default_mode="router").mode == "router"


def test_bad_settings_are_refused_with_the_fix():
    with pytest.raises(ConfigError, match="protocol/address:port"):
        TransportConfig(listen=("127.0.0.1:7447",))
    with pytest.raises(ConfigError, match="client mode needs"):
        TransportConfig(mode="client")
