"""Secure by default: which endpoints are loopback, and which plain sessions are refused without --insecure."""

from __future__ import annotations

import argparse
import json
import logging

import pytest

from shared.errors import ConfigError
from shared.listen_policy import (
    ZENOH_DEFAULT_LISTEN,
    endpoint_host,
    endpoints_for_mode,
    exposure_of_settings,
    is_loopback_endpoint,
    is_loopback_host,
    is_mutually_authenticated,
    non_loopback_endpoints,
)
from shared.transport import TransportConfig, add_transport_arguments, check_exposure, transport_from_args

LOOPBACK = [
    "tcp/127.0.0.1:7447",
    "tcp/127.0.0.1:0",
    "udp/127.0.0.1:7447",
    "tls/127.0.0.1:7447",
    "quic/127.0.0.1:7447",
    "ws/127.0.0.1:8080",
    "tcp/127.255.255.254:7447",  # all of 127.0.0.0/8
    "tcp/127.1.2.3:7447",
    "tcp/[::1]:7447",
    "tcp/[::ffff:127.0.0.1]:7447",  # IPv4-mapped loopback
    "tcp/[0:0:0:0:0:0:0:1]:7447",
    "tcp/localhost:7447",
    "tcp/LOCALHOST:7447",
    "tcp/127.0.0.1:7447?prio=6-7;rel=0",  # link metadata
    "tcp/127.0.0.1:7447#iface=lo",  # endpoint configuration
    "unixsock-stream//tmp/zenoh.sock",  # only this host can reach a Unix socket
]

NOT_LOOPBACK = [
    "tcp/0.0.0.0:7448",  # every IPv4 interface
    "tcp/[::]:7447",  # every interface
    "tcp/[::]:0",  # Zenoh's default for a peer
    "udp/0.0.0.0:7447",
    "tls/0.0.0.0:7447",
    "quic/[::]:7447",
    "ws/0.0.0.0:8080",
    "tcp/10.199.1.1:7448",
    "tcp/192.168.1.20:7448",
    "tcp/128.0.0.1:7447",  # just outside 127.0.0.0/8
    "tcp/126.255.255.255:7447",
    "tcp/[::2]:7447",
    "tcp/[fe80::1%eth0]:7447",
    "tcp/[::ffff:10.0.0.1]:7447",
    "udp/224.0.0.224:7447#iface=eth0",  # multicast
    "tcp/robot.lab:7448",  # a name other than localhost is not resolved: not loopback
    "tcp/localhost.example.com:7448",
    "tcp/127.0.0.1.example.com:7448",
    "tcp/:7447",  # no host
    "serial//dev/ttyUSB0#baudrate=115200",  # another machine at the other end
    "vsock/VMADDR_CID_ANY:17000",
    "carrier-pigeon/127.0.0.1:7447",  # unknown protocol: not known to be local
    "127.0.0.1:7447",  # no protocol: not understood
]


@pytest.mark.parametrize("endpoint", LOOPBACK)
def test_loopback_endpoints(endpoint):
    assert is_loopback_endpoint(endpoint)


@pytest.mark.parametrize("endpoint", NOT_LOOPBACK)
def test_endpoints_other_hosts_can_reach(endpoint):
    assert not is_loopback_endpoint(endpoint)


def test_non_loopback_endpoints_keeps_order_and_spelling():
    eps = ["tcp/127.0.0.1:1", "tcp/0.0.0.0:2", "tcp/[::1]:3", "tcp/[::]:4"]
    assert non_loopback_endpoints(eps) == ("tcp/0.0.0.0:2", "tcp/[::]:4")
    assert non_loopback_endpoints([]) == ()


def test_hosts():
    assert endpoint_host("tcp/[::1]:7447?a=b#iface=lo") == "::1"
    assert endpoint_host("tcp/10.0.0.1:7447") == "10.0.0.1"
    assert endpoint_host("unixsock-stream//tmp/s") is None
    assert is_loopback_host("localhost.")
    assert not is_loopback_host("0.0.0.0") and not is_loopback_host("::")
    with pytest.raises(ValueError, match="protocol/address:port"):
        endpoint_host("127.0.0.1:7447")


def test_endpoint_values_as_zenoh_gives_them():
    assert endpoints_for_mode(["tcp/127.0.0.1:1"], "peer") == ("tcp/127.0.0.1:1",)
    per_mode = {"router": ["tcp/0.0.0.0:1"], "peer": ["tcp/127.0.0.1:2"]}
    assert endpoints_for_mode(per_mode, "router") == ("tcp/0.0.0.0:1",)
    assert endpoints_for_mode(per_mode, "peer") == ("tcp/127.0.0.1:2",)
    assert endpoints_for_mode(per_mode, "client") == ()  # a mode missing from the map gets none
    assert endpoints_for_mode(None, "peer") == ()
    assert endpoints_for_mode("tcp/127.0.0.1:1", "peer") is None  # not a list: unreadable
    assert endpoints_for_mode([1, 2], "peer") is None


def test_exposure_of_settings():
    assert not exposure_of_settings(mode="peer", listen=[], multicast=False, gossip=False).exposed
    assert not exposure_of_settings(mode="peer", listen=["tcp/127.0.0.1:7448"], multicast=False, gossip=False).exposed
    e = exposure_of_settings(mode="router", listen=["tcp/127.0.0.1:1", "tcp/0.0.0.0:7448"], multicast=False, gossip=False)
    assert e.exposed and e.endpoints == ("tcp/0.0.0.0:7448",)
    assert "tcp/0.0.0.0:7448" in e.describe()
    # nothing set: Zenoh's defaults (every interface) for a peer and a router, none for a client
    assert exposure_of_settings(mode="peer", listen=None, multicast=False, gossip=False).endpoints == ("tcp/[::]:0",)
    assert exposure_of_settings(mode="router", listen=None, multicast=False, gossip=False).endpoints == ("tcp/[::]:7447",)
    assert not exposure_of_settings(mode="client", listen=None, multicast=False, gossip=False).exposed
    assert ZENOH_DEFAULT_LISTEN["peer"] == ["tcp/[::]:0"]
    # a value that cannot be read counts as beyond loopback
    assert exposure_of_settings(mode="peer", listen="<not readable>", multicast=False, gossip=False).exposed
    # scouting: multicast always (on by Zenoh's default), gossip with a connect endpoint beyond loopback
    assert "multicast" in exposure_of_settings(mode="peer", listen=[], multicast=True, gossip=False).describe()
    assert exposure_of_settings(mode="peer", listen=[], multicast=None, gossip=False).exposed
    assert not exposure_of_settings(mode="peer", listen=[], connect=["tcp/127.0.0.1:1"], multicast=False, gossip=True).exposed
    g = exposure_of_settings(mode="peer", listen=[], connect=["tcp/10.0.0.1:1"], multicast=False, gossip=True)
    assert "gossip" in g.describe()


def test_a_mutually_authenticated_session_is_not_plain():
    tls = {"root_ca_certificate": "ca.pem", "enable_mtls": True, "listen_certificate": "cert.pem"}
    assert is_mutually_authenticated(["tls", "quic"], tls)
    assert not exposure_of_settings(mode="router", listen=["tls/0.0.0.0:7447"], multicast=False, gossip=False,
                                    protocols=["tls"], tls=tls).exposed  # fmt: skip
    # TLS without client certificates, plain links still accepted, or no CA: plain
    assert not is_mutually_authenticated(["tls"], {**tls, "enable_mtls": False})
    assert not is_mutually_authenticated(["tls", "tcp"], tls)
    assert not is_mutually_authenticated(None, tls)
    assert not is_mutually_authenticated(["tls"], {"enable_mtls": True})
    assert exposure_of_settings(mode="router", listen=["tls/0.0.0.0:7447"], multicast=False, gossip=False,
                                protocols=["tls"], tls={**tls, "enable_mtls": False}).exposed  # fmt: skip


def _listen_json(cfg: TransportConfig):
    return json.loads(cfg.to_zenoh().get_json("listen/endpoints"))


def test_sessions_listen_only_where_asked():
    # no --listen: no listening at all (Zenoh's default would be tcp/[::]:0 for a peer, every interface)
    assert _listen_json(TransportConfig(connect=("tcp/127.0.0.1:7447",))) == []
    assert _listen_json(TransportConfig(mode="router")) == []
    assert not TransportConfig(connect=("tcp/127.0.0.1:7447",)).exposure().exposed
    assert _listen_json(TransportConfig(listen=("tcp/127.0.0.1:7448",))) == ["tcp/127.0.0.1:7448"]


def test_plain_listen_beyond_loopback_is_refused_unless_insecure(caplog):
    for eps in (("tcp/0.0.0.0:7448",), ("tcp/[::]:7448",), ("udp/192.168.1.20:7448",), ("tcp/robot.lab:7448",)):
        with pytest.raises(ConfigError, match=r"--secure DIR.*teleop certs.*--insecure"):
            check_exposure(TransportConfig(mode="router", listen=eps))
    with caplog.at_level(logging.WARNING, logger="shared.transport"):
        exp = check_exposure(TransportConfig(mode="router", listen=("tcp/0.0.0.0:7448",), insecure=True))
    assert exp.exposed
    assert "INSECURE" in caplog.text and "tcp/0.0.0.0:7448" in caplog.text
    with pytest.raises(ConfigError, match="multicast"):
        check_exposure(TransportConfig(listen=("tcp/127.0.0.1:7448",), multicast_scouting=True))
    check_exposure(TransportConfig(listen=("tcp/127.0.0.1:7448", "tcp/[::1]:7449")))  # loopback: fine


def test_zenoh_file_listen_endpoints_are_checked(tmp_path):
    def cfg(text: str, **kw) -> TransportConfig:
        f = tmp_path / "z.json5"
        f.write_text(text)
        return TransportConfig(mode=kw.pop("mode", None), config_file=str(f), **kw)

    wide = cfg('{ mode: "router", listen: { endpoints: ["tcp/0.0.0.0:7448"] } }')
    assert wide.exposure().endpoints == ("tcp/0.0.0.0:7448",)
    with pytest.raises(ConfigError, match="--insecure"):
        check_exposure(wide)
    # per-mode maps: the session's mode decides
    per_mode = '{ listen: { endpoints: { router: ["tcp/[::]:7447"], peer: ["tcp/127.0.0.1:7448"] } } }'
    assert cfg(per_mode, mode="router").exposure().endpoints == ("tcp/[::]:7447",)
    assert not cfg(per_mode, mode="peer").exposure().exposed
    # a file that names no endpoints: none (not Zenoh's defaults)
    assert not cfg('{ mode: "router" }').exposure().exposed
    assert _listen_json(cfg('{ mode: "peer" }')) == []
    # --listen replaces the file's endpoints
    assert not cfg('{ listen: { endpoints: ["tcp/0.0.0.0:7448"] } }', listen=("tcp/127.0.0.1:7448",)).exposure().exposed
    # the repository's example files listen nowhere by themselves
    for name in ("peer", "client", "router"):
        assert not TransportConfig(mode=None, config_file=f"deploy/zenoh/{name}.json5",
                                   connect=("tcp/127.0.0.1:7447",)).exposure().exposed  # fmt: skip


def _parse(argv):
    p = argparse.ArgumentParser()
    add_transport_arguments(p)
    p.add_argument("--secure", default=None)
    return transport_from_args(p.parse_args(argv))


def test_command_line_refuses_early_and_insecure_allows():
    with pytest.raises(ConfigError, match="--insecure"):
        _parse(["--listen", "tcp/0.0.0.0:7448"])
    cfg = _parse(["--listen", "tcp/0.0.0.0:7448", "--insecure"])
    assert cfg.insecure and cfg.exposure().exposed
    assert not _parse(["--listen", "tcp/127.0.0.1:7448"]).insecure
    # with --secure the secure transport decides (mutual TLS may listen anywhere)
    assert _parse(["--listen", "tls/0.0.0.0:7448", "--secure", "secure/robot"]).listen == ("tls/0.0.0.0:7448",)


def test_the_secure_transport_may_listen_on_every_interface(tmp_path):
    pytest.importorskip("cryptography")
    from shared.certs import main as certs_main
    from shared.secure_transport import SecureDeployment, secure_transport

    assert certs_main(["--out", str(tmp_path / "secure"), "--host", "10.199.1.1"]) == 0
    dep = SecureDeployment.load(tmp_path / "secure" / "robot")
    base = TransportConfig(listen=("tls/0.0.0.0:7447",))
    with pytest.raises(ConfigError, match="--insecure"):
        check_exposure(base)  # the same endpoints, plain
    assert not secure_transport(dep, base, side="robot").exposure().exposed
