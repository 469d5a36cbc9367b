"""``teleop operator`` options of the console: on with --input browser or --console, HTTPS only with all three
files, plain HTTP refused off loopback before anything starts."""

from __future__ import annotations

import pytest

from operator_station.cli import _parser, console_from_args
from shared.errors import ConfigError


def _args(*argv: str):  # type: ignore[no-untyped-def]
    return _parser().parse_args(["--connect", "tcp/127.0.0.1:7447", *argv])


def test_the_console_is_on_with_browser_input_or_when_asked() -> None:
    assert console_from_args(_args()) is None
    c = console_from_args(_args("--input", "browser", "--console-port", "0"))
    assert c is not None and c.host == "127.0.0.1" and c.tls is None and len(c.token) >= 32
    assert console_from_args(_args("--console")) is not None
    assert console_from_args(_args("--input", "browser")).token != c.token  # a new token every run


def test_off_loopback_needs_https_and_https_needs_all_three_files(tmp_path) -> None:  # type: ignore[no-untyped-def]
    with pytest.raises(ConfigError, match="loopback only"):
        console_from_args(_args("--input", "browser", "--console-host", "0.0.0.0"))
    with pytest.raises(ConfigError, match="all three"):
        console_from_args(_args("--input", "browser", "--console-cert", "c.pem"))
    with pytest.raises(ConfigError, match="not a file"):
        console_from_args(_args("--input", "browser", "--console-cert", "c.pem", "--console-key", "k.pem",
                                "--console-client-ca", "ca.pem"))  # fmt: skip


def test_the_operator_refuses_plain_http_off_loopback_with_exit_code_2(capsys) -> None:  # type: ignore[no-untyped-def]
    from operator_station.cli import main

    assert main(["--connect", "tcp/127.0.0.1:9", "--input", "browser", "--console-host", "0.0.0.0"]) == 2
    assert "loopback only" in capsys.readouterr().err
