"""The input registry reads ``--input KIND[:ARGS]``: each kind parses its own ARGS and takes only its options."""

from __future__ import annotations

import pytest

import operator_station.inputs.bvh_source  # noqa: F401  (registers "bvh")
import operator_station.inputs.mvn  # noqa: F401  (registers "mvn")
from operator_station.inputs.base import InputSource, make_source_from_spec, register_source
from operator_station.inputs.bvh_source import bvh_args
from operator_station.inputs.mvn import mvn_args
from shared.errors import ConfigError


class _Still(InputSource):
    def __init__(self, *, level: float = 0.0) -> None:
        self.level = level

    def sample(self, t_ns: int):  # noqa: ANN201
        return None

    @property
    def finished(self) -> bool:
        return True


register_source("test-still")(_Still)


def test_a_kind_takes_only_the_options_its_factory_has_and_refuses_args_it_has_no_rule_for() -> None:
    src = make_source_from_spec("test-still", level=2.0, task="BottleTable", rest_s=5.0)
    assert isinstance(src, _Still) and src.level == 2.0
    with pytest.raises(ConfigError, match="takes no arguments"):
        make_source_from_spec("test-still:7")
    with pytest.raises(ConfigError, match="unknown input source 'nope'"):
        make_source_from_spec("nope")


def test_mvn_and_bvh_parse_their_own_args() -> None:
    assert mvn_args("") == {"port": 9763, "host": "127.0.0.1"}
    assert mvn_args("9800") == {"port": 9800, "host": "127.0.0.1"}
    assert mvn_args("192.168.1.24:9763") == {"port": 9763, "host": "192.168.1.24"}
    with pytest.raises(ConfigError, match="integer"):
        mvn_args("nine")
    assert bvh_args("a.bvh") == {"path": "a.bvh", "mapping": None}
    assert bvh_args("a.bvh:map.json") == {"path": "a.bvh", "mapping": "map.json"}
    with pytest.raises(ConfigError, match="needs a file"):
        bvh_args("")
