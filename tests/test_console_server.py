"""The operator console's server on loopback, driven by a real WebSocket client: the page and the WebSocket need
the run's token, the WebSocket the console's own Origin; off loopback only HTTPS with the operator's client
certificate; input reaches the browser source and stops with the connection; bad messages are counted and the
connection (and the e-stop) keep working."""

from __future__ import annotations

import contextlib
import datetime as dt
import json
import ssl
import threading
import time
import urllib.error
import urllib.request
from pathlib import Path

import pytest
from cryptography import x509
from cryptography.hazmat.primitives import hashes, serialization
from cryptography.hazmat.primitives.asymmetric import ec
from cryptography.x509.oid import NameOID
from websockets.exceptions import InvalidStatus, WebSocketException
from websockets.sync.client import connect

from operator_station.console.security import ConsoleSecurity, ConsoleTLS, check_request
from operator_station.console.server import ConsoleServer
from operator_station.console.state import ConsoleState
from operator_station.inputs.browser import BrowserInput, BrowserInputConfig
from operator_station.inputs.browser_pose import BrowserPoseMapper
from shared.errors import ConfigError

_NO_PROXY = urllib.request.build_opener(urllib.request.ProxyHandler({}))


def _pointer(seq: int, dx: float = 0.0) -> str:
    m = BrowserPoseMapper()
    r = (m.rest_r_hand + [dx, 0.0, 0.0]).tolist()
    return json.dumps({"type": "input", "seq": seq, "source": "pointer", "l_hand": m.rest_l_hand.tolist(),
                       "r_hand": r, "waist_dz_m": 0.0, "torso_pitch_rad": 0.0})


@pytest.fixture
def console():  # type: ignore[no-untyped-def]
    source = BrowserInput(BrowserInputConfig(input_timeout_s=5.0))
    estops: list[bool] = []
    state = ConsoleState(source=source)
    with ConsoleServer(ConsoleSecurity(), status=state.status, on_estop=estops.append, source=source,
                       hello={"rest": {"l_hand": [0, 0, 0], "r_hand": [0, 0, 0]}}) as server:  # fmt: skip
        yield server, source, estops


def _ws(server: ConsoleServer, *, token: str | None = None, origin: str | None = "same"):  # type: ignore[no-untyped-def]
    tok = server.security.token if token is None else token
    org = f"http://127.0.0.1:{server.port}" if origin == "same" else origin
    return connect(f"ws://127.0.0.1:{server.port}/ws?token={tok}", origin=org, proxy=None, open_timeout=5)  # type: ignore[arg-type]


def _wait(pred, timeout_s: float = 5.0) -> bool:  # type: ignore[no-untyped-def]
    t_end = time.monotonic() + timeout_s
    while time.monotonic() < t_end:
        if pred():
            return True
        time.sleep(0.01)
    return False


def test_the_page_needs_the_runs_token(console) -> None:  # type: ignore[no-untyped-def]
    server, _, _ = console
    base = f"http://127.0.0.1:{server.port}/"
    for url in (base, base + "?token=", base + "?token=" + "x" * 43):
        with pytest.raises(urllib.error.HTTPError) as e:
            _NO_PROXY.open(url, timeout=5)
        assert e.value.code == 403
    resp = _NO_PROXY.open(server.url, timeout=5)
    page = resp.read().decode()
    assert "EMERGENCY" in page and "/ws?token=" in page
    assert resp.headers["X-Frame-Options"] == "DENY" and resp.headers["Referrer-Policy"] == "no-referrer"
    assert server.url.startswith("http://127.0.0.1:") and server.security.token in server.url
    assert server.counters["refused_token"] == 3


def test_the_websocket_needs_the_token_and_the_consoles_own_origin(console) -> None:  # type: ignore[no-untyped-def]
    server, source, _ = console
    for kwargs, reason in (({"token": "wrong" * 5}, "token"), ({"origin": "http://evil.example"}, "origin"),
                           ({"origin": f"http://127.0.0.1:{server.port + 1}"}, "origin"), ({"origin": None}, "origin")):  # fmt: skip
        with pytest.raises(InvalidStatus) as e:
            _ws(server, **kwargs)
        assert e.value.response.status_code == 403, kwargs
    assert server.counters["refused_token"] == 1 and server.counters["refused_origin"] == 3
    assert source.stats().get("connections", 0) == 0  # a refused page never reached the input
    with _ws(server, origin=f"http://localhost:{server.port}") as ws:
        hello = json.loads(ws.recv(timeout=5))
        assert hello["type"] == "hello" and hello["controls"] is True


def test_input_drives_the_source_until_the_page_goes_and_bad_messages_change_nothing(console) -> None:  # type: ignore[no-untyped-def]
    server, source, estops = console
    with _ws(server) as ws, _ws(server) as watcher:
        assert json.loads(ws.recv(timeout=5))["controls"] is True
        assert json.loads(watcher.recv(timeout=5))["controls"] is False  # the second page only watches
        ws.send(_pointer(1, dx=0.05))
        assert _wait(lambda: source.sample(0) is not None)
        first = source.sample(0)
        for bad in ("nonsense", b"\x00\x01", _pointer(1), json.dumps({"type": "input", "seq": 2}), "x" * 5000,
                    _pointer(3).replace("0.0,", "NaN,", 1)):  # fmt: skip
            ws.send(bad)
        watcher.send(_pointer(50))  # not the controlling page
        watcher.send('{"type": "estop", "engage": true}')  # but any page may stop the robot
        assert _wait(lambda: estops == [True])
        ws.send('{"type": "estop", "engage": false}')
        assert _wait(lambda: estops == [True, False])
        assert source.sample(0) is first  # nothing refused replaced the held command
        c = source.stats()
        assert c["refused_json"] == 1 and c["refused_binary"] == 1 and c["refused_stale_seq"] == 1
        assert c["refused_schema"] == 1 and c["refused_oversized"] == 1 and c["refused_nan"] == 1
        assert c["refused_not_controller"] == 1
        status = None
        while status is None or status["type"] != "status" or status["input"]["held"] is None:  # they keep coming
            m = ws.recv(timeout=5)
            status = json.loads(m) if isinstance(m, str) else None
        assert status["controls"] is True and status["input"]["held"]["seq"] == 1
    assert _wait(lambda: source.sample(0) is None)  # the tab closed: nothing to send
    assert source.controller() is None


def test_oversized_frames_close_only_that_connection(console) -> None:  # type: ignore[no-untyped-def]
    server, source, _ = console
    with _ws(server) as ws:
        ws.recv(timeout=5)
        ws.send("x" * 70_000)
        assert _wait(lambda: server.counters["closed_oversized"] == 1)
    with _ws(server) as ws:  # the server still serves
        assert json.loads(ws.recv(timeout=5))["type"] == "hello"


def test_plain_http_is_refused_off_loopback_and_the_rules_are_pure() -> None:
    for host in ("0.0.0.0", "192.0.2.7", "::", "console.example"):
        with pytest.raises(ConfigError, match="loopback only"):
            ConsoleSecurity(host=host)
    ConsoleSecurity(host="localhost")
    ConsoleSecurity(host="::1")
    sec = ConsoleSecurity(token="t" * 32)
    origins = sec.origins(8080)
    assert origins == {"http://127.0.0.1:8080", "http://localhost:8080"}
    ok = {"Origin": "http://127.0.0.1:8080"}
    assert check_request("/ws?token=" + "t" * 32, ok, token=sec.token, origins=origins, websocket=True) is None
    assert check_request("/ws?token=" + "t" * 31, ok, token=sec.token, origins=origins, websocket=True) == "token"
    assert check_request("/ws?token=" + "t" * 32, {}, token=sec.token, origins=origins, websocket=True) == "origin"
    assert check_request("/?token=" + "t" * 32, {}, token=sec.token, origins=origins, websocket=False) is None


def _self_signed_server(tmp: Path) -> tuple[str, str]:
    key = ec.generate_private_key(ec.SECP256R1())
    now = dt.datetime.now(dt.timezone.utc)
    name = x509.Name([x509.NameAttribute(NameOID.COMMON_NAME, "console")])
    import ipaddress

    cert = (x509.CertificateBuilder().subject_name(name).issuer_name(name).public_key(key.public_key())
            .serial_number(x509.random_serial_number()).not_valid_before(now - dt.timedelta(hours=1))
            .not_valid_after(now + dt.timedelta(days=1))
            .add_extension(x509.SubjectAlternativeName([x509.IPAddress(ipaddress.ip_address("127.0.0.1"))]), critical=False)
            .sign(key, hashes.SHA256()))  # fmt: skip
    (tmp / "console-cert.pem").write_bytes(cert.public_bytes(serialization.Encoding.PEM))
    (tmp / "console-key.pem").write_bytes(key.private_bytes(serialization.Encoding.PEM, serialization.PrivateFormat.PKCS8,
                                                            serialization.NoEncryption()))  # fmt: skip
    return str(tmp / "console-cert.pem"), str(tmp / "console-key.pem")


def test_https_requires_the_operators_client_certificate(tmp_path: Path) -> None:
    from shared.certs import CertsConfig, build_deployment, write_deployment

    write_deployment(build_deployment(CertsConfig(), now=dt.datetime.now(dt.timezone.utc)), tmp_path / "secure")
    cert, key = _self_signed_server(tmp_path)
    tls = ConsoleTLS(cert, key, str(tmp_path / "secure" / "ca" / "operator-ca.pem"))
    source = BrowserInput()
    with ConsoleServer(ConsoleSecurity(tls=tls), status=lambda: {}, on_estop=lambda e: None, source=source) as server:
        assert server.url.startswith("https://127.0.0.1:")

        def client(role: str | None) -> ssl.SSLContext:
            ctx = ssl.create_default_context(cafile=cert)
            if role is not None:
                ctx.load_cert_chain(tmp_path / "secure" / role / "cert.pem", tmp_path / "secure" / role / "key.pem")
            return ctx

        ws_url = f"wss://127.0.0.1:{server.port}/ws?token={server.security.token}"
        origin = f"https://127.0.0.1:{server.port}"
        with connect(ws_url, ssl=client("operator"), origin=origin, proxy=None, open_timeout=5) as ws:  # type: ignore[arg-type]
            assert json.loads(ws.recv(timeout=5))["controls"] is True
        for role in (None, "robot"):  # no client certificate, or one of another role: the handshake fails
            with pytest.raises((ssl.SSLError, OSError, EOFError, WebSocketException)):
                with connect(ws_url, ssl=client(role), origin=origin, proxy=None, open_timeout=5) as ws:  # type: ignore[arg-type]
                    ws.recv(timeout=5)
        https = urllib.request.build_opener(urllib.request.ProxyHandler({}), urllib.request.HTTPSHandler(context=client("operator")))
        assert b"EMERGENCY" in https.open(server.url, timeout=5).read()
        with pytest.raises(urllib.error.HTTPError):  # the token still applies over HTTPS
            https.open(f"https://127.0.0.1:{server.port}/", timeout=5)
    with pytest.raises(ConfigError, match="not a file"):
        ConsoleTLS(cert, key, str(tmp_path / "missing.pem"))
    # HTTPS may listen beyond loopback
    assert ConsoleSecurity(host="0.0.0.0", tls=tls).scheme == "https"


def test_pages_beyond_the_limit_are_closed_and_a_failed_upgrade_keeps_no_slot(console) -> None:  # type: ignore[no-untyped-def]
    server, _, _ = console
    plain = urllib.request.Request(f"http://127.0.0.1:{server.port}/ws?token={server.security.token}",
                                   headers={"Origin": f"http://127.0.0.1:{server.port}"})  # not an upgrade
    for _ in range(6):
        with pytest.raises(urllib.error.HTTPError):
            _NO_PROXY.open(plain, timeout=5)
    with contextlib.ExitStack() as stack:
        opened = [stack.enter_context(_ws(server)) for _ in range(4)]
        assert all(json.loads(ws.recv(timeout=5))["type"] == "hello" for ws in opened)
        with _ws(server) as extra:
            with pytest.raises(WebSocketException):
                while True:
                    extra.recv(timeout=5)
        assert server.counters["refused_busy"] == 1


def test_close_ends_open_pages(console) -> None:  # type: ignore[no-untyped-def]
    server, _, _ = console
    done = threading.Event()
    with _ws(server) as ws:
        ws.recv(timeout=5)

        def drain() -> None:
            try:
                while True:
                    ws.recv(timeout=10)
            except Exception:
                done.set()

        threading.Thread(target=drain, daemon=True).start()
        server.close()
        assert done.wait(10)
