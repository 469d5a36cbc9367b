"""Secure transport settings: the example files in deploy/secure match what the commands build (trust files
included), and the what-to-check message names the problems it can see from this host."""

from __future__ import annotations

import datetime as dt
import json
import os
from pathlib import Path

import pytest
import zenoh

from shared.certs import CertsConfig, build_deployment, write_deployment
from shared.errors import ConfigError
from shared.secure_transport import SecureDeployment, connect_failure_help, secure_transport
from shared.transport import TransportConfig

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = {
    "robot-router.json5": ("robot", "robot"),
    "operator-client.json5": ("operator", "operator"),
    "emulator-operator-side.json5": ("emulator", "emulator_operator_side"),
    "emulator-robot-side.json5": ("emulator", "emulator_robot_side"),
    "zenohd-robot-host.json5": ("robot", "router"),
}


@pytest.fixture(scope="module")
def secure_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """``teleop certs --out secure`` with the default names, in a scratch working directory."""
    cwd = tmp_path_factory.mktemp("work")
    write_deployment(build_deployment(CertsConfig(), now=dt.datetime.now(dt.timezone.utc)), cwd / "secure")
    return cwd


@pytest.mark.parametrize("name", sorted(EXAMPLES))
def test_example_files_are_what_the_commands_build(name: str, secure_dir: Path) -> None:
    role, side = EXAMPLES[name]
    conf = zenoh.Config.from_file(str(ROOT / "deploy" / "secure" / name))  # Zenoh itself parses and checks it
    ex = {k: json.loads(conf.get_json(k)) for k in ("mode", "listen/endpoints", "connect/endpoints")}
    for k in ("listen/endpoints", "connect/endpoints"):  # not set in the file: Zenoh's per-mode defaults
        ex[k] = [] if isinstance(ex[k], dict) else ex[k]
    base = TransportConfig(listen=tuple(ex["listen/endpoints"]), connect=tuple(ex["connect/endpoints"]))
    built = secure_transport(SecureDeployment.load(secure_dir / "secure" / role), base, side=side)  # type: ignore[arg-type]
    assert ex["mode"] == built.mode
    want = {k: json.loads(v) for k, v in built.extra_json5}
    tls = json.loads(conf.get_json("transport/link/tls"))
    for key, path in want["transport/link/tls"].items():
        if isinstance(path, str):
            assert os.path.relpath(path, secure_dir) == tls[key], key
        else:
            assert tls[key] == path, key
    assert json.loads(conf.get_json("transport/link/protocols")) == want["transport/link/protocols"]
    acl = json.loads(conf.get_json("access_control"))
    if "access_control" in want:
        for k in ("enabled", "default_permission"):
            assert acl[k] == want["access_control"][k]
        for k in ("rules", "subjects", "policies"):
            strip = lambda items: [{a: b for a, b in x.items() if b is not None} for x in items]  # noqa: E731
            assert strip(acl[k]) == strip(want["access_control"][k]), k
    else:
        assert not acl.get("enabled")
    assert json.loads(conf.get_json("scouting/multicast/enabled")) is False
    assert json.loads(conf.get_json("transport/shared_memory/enabled")) is False


def test_help_names_an_address_missing_from_the_certificates(secure_dir: Path) -> None:
    dep = SecureDeployment.load(secure_dir / "secure" / "operator")
    cfg = secure_transport(dep, TransportConfig(connect=("tls/10.1.2.3:7447",)), side="operator")
    text = connect_failure_help(dep, cfg, RuntimeError("Unable to connect"))
    assert "['10.1.2.3'] are not among the names of the emulator's or the robot's certificate" in text
    assert "--emulator-host / --robot-host" in text and "--host" in text
    assert "a role this session accepts (emulator or robot)" in text  # a server of another role is refused
    assert dep.ca_fingerprint() in text and "'operator'" in text
    emu = SecureDeployment.load(secure_dir / "secure" / "emulator")
    text = connect_failure_help(emu, secure_transport(emu, TransportConfig(connect=("tls/10.1.2.3:7447",)),
                                                      side="emulator_robot_side"), RuntimeError("x"))  # fmt: skip
    assert "names of the robot's certificate" in text and "(robot)" in text and "--robot-host" in text
    ok = connect_failure_help(dep, secure_transport(dep, TransportConfig(connect=("tls/127.0.0.1:7447",)),
                                                    side="operator"), RuntimeError("x"))  # fmt: skip
    assert "not among" not in ok


def test_secure_mode_refuses_scouting_and_endpointless_configs(secure_dir: Path) -> None:
    dep = SecureDeployment.load(secure_dir / "secure" / "robot")
    with pytest.raises(ConfigError, match="scouting"):
        secure_transport(dep, TransportConfig(listen=("tls/127.0.0.1:1",), multicast_scouting=True), side="robot")
    with pytest.raises(ConfigError, match="static endpoints"):
        secure_transport(dep, TransportConfig(), side="robot")
    with pytest.raises(ConfigError, match="side"):
        secure_transport(dep, TransportConfig(listen=("tls/127.0.0.1:1",)), side="nobody")  # type: ignore[arg-type]


def test_example_files_trust_only_the_roles_each_session_expects(secure_dir: Path) -> None:
    """Each example file's root_ca_certificate is its session's trust file, holding the CAs of its peer roles."""
    from cryptography import x509

    from shared.certs import role_of_ca

    expected = {"robot-router.json5": {"operator", "emulator"}, "operator-client.json5": {"emulator", "robot"},
                "emulator-operator-side.json5": {"operator"}, "emulator-robot-side.json5": {"robot"},
                "zenohd-robot-host.json5": {"operator", "emulator", "robot"}}  # fmt: skip
    for name, roles in expected.items():
        conf = zenoh.Config.from_file(str(ROOT / "deploy" / "secure" / name))
        path = secure_dir / json.loads(conf.get_json("transport/link/tls"))["root_ca_certificate"]
        assert {role_of_ca(c) for c in x509.load_pem_x509_certificates(path.read_bytes())} == roles, name
