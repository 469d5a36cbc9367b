"""``teleop certs`` and the deployment folders: certificates checked with ``cryptography``'s own verification
(chain from the role's CA to the root, names, usages, validity), the trust file of every session against the
certificates of every role, keys against certificates, the signing key across folders, and the local preflight
of :class:`shared.secure_transport.SecureDeployment` on broken and outdated folders."""

from __future__ import annotations

import datetime as dt
import hashlib
import ipaddress
import json
import shutil
import stat
from pathlib import Path

import pytest
from cryptography import x509
from cryptography.hazmat.primitives import serialization
from cryptography.x509 import verification
from cryptography.x509.oid import ExtendedKeyUsageOID, NameOID

from shared.certs import DEPLOYMENT_VERSION, SESSIONS, CertsConfig, Session, main, role_of_ca
from shared.command_auth import SigningKey
from shared.errors import ConfigError
from shared.secure_transport import SecureDeployment, access_control_block, secure_transport
from shared.keys import Keys
from shared.transport import TransportConfig

NOW = dt.datetime(2026, 6, 1, 12, 0, tzinfo=dt.timezone.utc)


@pytest.fixture(scope="module")
def out(tmp_path_factory: pytest.TempPathFactory) -> Path:
    d = tmp_path_factory.mktemp("certs") / "dep"
    assert main(["--out", str(d), "--robot-id", "icub7", "--host", "10.0.0.2", "--host", "robot.lan",
                 "--emulator-host", "10.0.0.3", "--extra", "observer"]) == 0  # fmt: skip
    return d


def _cert(p: Path) -> x509.Certificate:
    return x509.load_pem_x509_certificate(p.read_bytes())


def _certs(p: Path) -> list[x509.Certificate]:
    return x509.load_pem_x509_certificates(p.read_bytes())


def _ip(host: str) -> verification.Subject:
    return verification.IPAddress(ipaddress.ip_address(host))


@pytest.mark.parametrize("role, cn, cert_role", [("robot", "robot", "robot"), ("operator", "operator", "operator"),
                                                 ("emulator", "emulator", "emulator"), ("observer", "observer", "extra")])  # fmt: skip
def test_each_hop_certificate_is_issued_by_its_roles_ca_with_its_own_names_and_usage(
    out: Path, role: str, cn: str, cert_role: str
) -> None:
    root = _cert(out / "ca" / "ca.pem")
    chain = _certs(out / role / "cert.pem")
    assert len(chain) == 2  # the hop's certificate, then its role's intermediate (sent in the handshake)
    cert, role_ca = chain
    assert role_ca == _cert(out / "ca" / f"{cert_role}-ca.pem") and role_of_ca(role_ca) == cert_role
    role_ca.verify_directly_issued_by(root)  # raises if the signature or issuer is wrong
    cert.verify_directly_issued_by(role_ca)
    assert (out / role / "ca.pem").read_bytes() == (out / "ca" / "ca.pem").read_bytes()
    assert root.extensions.get_extension_for_class(x509.BasicConstraints).value.path_length == 1
    bc = role_ca.extensions.get_extension_for_class(x509.BasicConstraints).value
    assert bc.ca and bc.path_length == 0
    assert not cert.extensions.get_extension_for_class(x509.BasicConstraints).value.ca
    assert cert.subject.get_attributes_for_oid(NameOID.COMMON_NAME)[0].value == cn
    san = cert.extensions.get_extension_for_class(x509.SubjectAlternativeName).value
    ips = {str(a) for a in san.get_values_for_type(x509.IPAddress)}
    dns = set(san.get_values_for_type(x509.DNSName))
    eku = set(cert.extensions.get_extension_for_class(x509.ExtendedKeyUsage).value)
    own = {"robot": ({"10.0.0.2"}, {"robot.lan", cn}), "emulator": ({"10.0.0.2", "10.0.0.3"}, {"robot.lan", cn})}
    assert (ips, dns) == own.get(role, (set(), {cn}))  # only its own names; a client is reached at none
    server = role in ("robot", "emulator")
    assert eku == ({ExtendedKeyUsageOID.SERVER_AUTH, ExtendedKeyUsageOID.CLIENT_AUTH} if server
                   else {ExtendedKeyUsageOID.CLIENT_AUTH})  # fmt: skip
    # full path validation up to the root, as a TLS peer would do it
    now = dt.datetime.now(dt.timezone.utc)
    policy = verification.PolicyBuilder().store(verification.Store([root])).time(now)
    policy.build_client_verifier().verify(cert, [role_ca])
    if server:
        policy.build_server_verifier(_ip("10.0.0.2")).verify(cert, [role_ca])
    else:
        with pytest.raises(verification.VerificationError):
            policy.build_server_verifier(verification.DNSName(cn)).verify(cert, [role_ca])  # no serverAuth
    assert cert.not_valid_before_utc <= now <= cert.not_valid_after_utc
    key = serialization.load_pem_private_key((out / role / "key.pem").read_bytes(), password=None)
    spki = serialization.PublicFormat.SubjectPublicKeyInfo
    assert key.public_key().public_bytes(serialization.Encoding.PEM, spki) == cert.public_key().public_bytes(
        serialization.Encoding.PEM, spki
    )
    assert stat.S_IMODE((out / role / "key.pem").stat().st_mode) == 0o600
    m = json.loads((out / role / "deployment.json").read_text())
    assert m["role"] == role and m["common_name"] == cn and m["robot_id"] == "icub7"
    assert m["version"] == DEPLOYMENT_VERSION and m["certificate_role"] == cert_role


@pytest.mark.parametrize("session", SESSIONS, ids=lambda s: f"{s.side}-{s.direction}")
def test_each_sessions_trust_file_holds_only_the_cas_of_the_roles_it_expects(out: Path, session: Session) -> None:
    trusted = _certs(out / session.folder / session.trust_file)
    root = _cert(out / "ca" / "ca.pem")
    assert root not in trusted
    assert sorted(role_of_ca(c) or "" for c in trusted) == sorted(session.peers)
    for c in trusted:
        assert c == _cert(out / "ca" / f"{role_of_ca(c)}-ca.pem")
    m = json.loads((out / session.folder / "deployment.json").read_text())
    assert {"side": session.side, "direction": session.direction, "peer_roles": list(session.peers),
            "trust_file": session.trust_file} in m["sessions"]  # fmt: skip
    # what Zenoh (rustls) will do with it: a peer's certificate chains to an anchor only if its role is expected
    now = dt.datetime.now(dt.timezone.utc)
    policy = verification.PolicyBuilder().store(verification.Store(trusted)).time(now)
    for folder in ("robot", "operator", "emulator", "observer"):
        cert, role_ca = _certs(out / folder / "cert.pem")
        expected = role_of_ca(role_ca) in session.peers
        try:
            if session.direction == "connect":  # the peer serves
                policy.build_server_verifier(_ip("10.0.0.2")).verify(cert, [role_ca])
            else:
                policy.build_client_verifier().verify(cert, [role_ca])
            accepted = True
        except verification.VerificationError:
            accepted = False
        assert accepted == expected, (folder, session)


def test_the_operator_accepts_no_spare_or_operator_certificate_as_its_server(out: Path) -> None:
    """The attack of the review: a relay with the spare's (or the operator's) certificate where the operator
    expects the emulator. Refused for two reasons each: their role's CA is not in the operator's trust file,
    and they have no server use."""
    trust = {role_of_ca(c) for c in _certs(out / "operator" / "trust-connect.pem")}
    assert trust == {"emulator", "robot"}
    for folder in ("observer", "operator"):
        cert, _ = _certs(out / folder / "cert.pem")
        assert ExtendedKeyUsageOID.SERVER_AUTH not in cert.extensions.get_extension_for_class(x509.ExtendedKeyUsage).value


def test_private_keys_are_owner_only_and_the_ca_keys_stay_out_of_the_role_folders(out: Path) -> None:
    ca_keys = [out / "ca" / f"{r}-ca-key.pem" for r in ("robot", "operator", "emulator", "extra")]
    for p in [out / "ca" / "ca-key.pem", *ca_keys, out / "operator" / "signing-key.pem"]:
        assert stat.S_IMODE(p.stat().st_mode) == 0o600
    for role in ("robot", "operator", "emulator", "observer"):
        assert not list((out / role).glob("*ca-key.pem"))
    assert not (out / "robot" / "signing-key.pem").exists() and not (out / "emulator" / "signing-key.pem").exists()


def test_the_robot_trusts_exactly_the_operator_signing_key(out: Path) -> None:
    sk = SigningKey.from_pem((out / "operator" / "signing-key.pem").read_bytes())
    pub = serialization.load_pem_public_key((out / "robot" / "trusted-operators" / "operator.pub.pem").read_bytes())
    raw = pub.public_bytes(serialization.Encoding.Raw, serialization.PublicFormat.Raw)
    assert sk.key_id == "ed25519:" + hashlib.sha256(raw).hexdigest()[:16]
    ring = SecureDeployment.load(out / "robot").keyring()
    assert ring.key_ids == (sk.key_id,)
    assert json.loads((out / "robot" / "deployment.json").read_text())["operator_key_ids"] == {"operator": sk.key_id}


def test_another_run_makes_another_ca(out: Path, tmp_path: Path) -> None:
    assert main(["--out", str(tmp_path / "b")]) == 0
    with pytest.raises(Exception):
        _certs(tmp_path / "b" / "operator" / "cert.pem")[1].verify_directly_issued_by(_cert(out / "ca" / "ca.pem"))


def test_each_server_certificate_carries_only_its_own_hosts(tmp_path: Path) -> None:
    assert main(["--out", str(tmp_path / "h"), "--robot-host", "192.168.1.20", "--emulator-host", "192.168.1.30"]) == 0
    def ips(folder: str) -> set[str]:
        san = _cert(tmp_path / "h" / folder / "cert.pem").extensions.get_extension_for_class(x509.SubjectAlternativeName)
        return {str(a) for a in san.value.get_values_for_type(x509.IPAddress)}

    assert ips("robot") == {"192.168.1.20"} and ips("emulator") == {"192.168.1.30"} and ips("operator") == set()
    m = json.loads((tmp_path / "h" / "operator" / "deployment.json").read_text())
    assert m["server_hosts"] == {"robot": ["192.168.1.20"], "emulator": ["192.168.1.30"]}
    assert main(["--out", str(tmp_path / "h2"), "--robot-host", "192.168.1.20"]) == 2  # the emulator's is missing


def test_existing_deployment_is_not_overwritten_without_force(out: Path, tmp_path: Path, capsys) -> None:  # type: ignore[no-untyped-def]
    d = tmp_path / "c"
    assert main(["--out", str(d)]) == 0
    before = (d / "ca" / "ca.pem").read_bytes()
    assert main(["--out", str(d)]) == 2
    assert "--force" in capsys.readouterr().err
    assert (d / "ca" / "ca.pem").read_bytes() == before
    assert main(["--out", str(d), "--force"]) == 0
    assert (d / "ca" / "ca.pem").read_bytes() != before


@pytest.mark.parametrize("kwargs", [{"operator": "robot"}, {"operator": "has space"}, {"extra": ("robot",)},
                                    {"extra": ("ca",)}, {"hosts": ()}, {"hosts": (), "robot_hosts": ("10.0.0.1",)},
                                    {"emulator": None, "emulator_hosts": ("10.0.0.1",)},
                                    {"robot_id": "bad/id"}, {"valid_days": 0}])  # fmt: skip
def test_bad_configs_are_refused(kwargs: dict) -> None:
    with pytest.raises(ConfigError):
        CertsConfig(**kwargs)


def test_without_emulator_there_is_no_emulator_folder(tmp_path: Path) -> None:
    assert main(["--out", str(tmp_path / "d"), "--emulator", ""]) == 0
    assert not (tmp_path / "d" / "emulator").exists()
    dep = SecureDeployment.load(tmp_path / "d" / "robot")
    acl = json.loads(dict(secure_transport(dep, TransportConfig(listen=("tls/127.0.0.1:1",)), side="robot").extra_json5)["access_control"])
    assert acl["subjects"] == [{"id": "operator_side", "cert_common_names": ["operator"]}]
    assert {role_of_ca(c) for c in _certs(tmp_path / "d" / "operator" / "trust-connect.pem")} == {"robot"}
    assert {role_of_ca(c) for c in _certs(tmp_path / "d" / "robot" / "trust-listen.pem")} == {"operator"}
    assert not list((tmp_path / "d" / "ca").glob("emulator*"))


# ------------------------------------------------------------------------------------ preflight
@pytest.fixture
def copy(out: Path, tmp_path: Path):  # type: ignore[no-untyped-def]
    def make(role: str, name: str | None = None) -> Path:
        d = tmp_path / (name or role)
        shutil.copytree(out / role, d)
        return d

    return make


def test_preflight_accepts_a_good_folder_and_refuses_broken_ones(copy, out: Path, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    now = dt.datetime.now(dt.timezone.utc)
    for role in ("operator", "robot", "emulator"):
        SecureDeployment.load(copy(role)).preflight(now=now)
    with pytest.raises(ConfigError, match="not now"):
        SecureDeployment.load(out / "operator").preflight(now=now + dt.timedelta(days=900))
    d = tmp_path / "robot"
    shutil.copy(out / "emulator" / "key.pem", d / "key.pem")
    with pytest.raises(ConfigError, match="is not the key of"):
        SecureDeployment.load(d).preflight(now=now)
    assert main(["--out", str(tmp_path / "x")]) == 0
    d2 = tmp_path / "emulator"
    shutil.copy(tmp_path / "x" / "ca" / "ca.pem", d2 / "ca.pem")
    with pytest.raises(ConfigError, match="was not issued by"):
        SecureDeployment.load(d2).preflight(now=now)
    (d2 / "cert.pem").unlink()
    with pytest.raises(ConfigError, match="is missing"):
        SecureDeployment.load(d2)
    with pytest.raises(ConfigError, match="teleop certs"):
        SecureDeployment.load(tmp_path)


def test_preflight_refuses_a_certificate_of_another_role_and_tampered_trust_files(copy, out: Path) -> None:  # type: ignore[no-untyped-def]
    now = dt.datetime.now(dt.timezone.utc)
    d = copy("operator", "op1")
    for f in ("cert.pem", "key.pem"):  # the emulator's certificate and key in the operator's folder
        shutil.copy(out / "emulator" / f, d / f)
    with pytest.raises(ConfigError, match="CA of the 'emulator' role"):
        SecureDeployment.load(d).preflight(now=now)
    d = copy("emulator")
    (d / "cert.pem").write_bytes((out / "emulator" / "cert.pem").read_bytes().split(b"-----END CERTIFICATE-----")[0]
                                 + b"-----END CERTIFICATE-----\n")  # fmt: skip
    with pytest.raises(ConfigError, match="holds 1 certificate.*teleop certs"):
        SecureDeployment.load(d).preflight(now=now)
    d = copy("operator", "op2")
    trust = d / "trust-connect.pem"
    trust.write_bytes(trust.read_bytes() + (out / "ca" / "ca.pem").read_bytes())  # trusting the root: any role
    with pytest.raises(ConfigError, match="holds a root CA"):
        SecureDeployment.load(d).preflight(now=now)
    trust.write_bytes((out / "ca" / "robot-ca.pem").read_bytes() + (out / "ca" / "extra-ca.pem").read_bytes())
    with pytest.raises(ConfigError, match="trusts the roles"):
        SecureDeployment.load(d).preflight(now=now)
    (d / "trust-connect.pem").unlink()
    with pytest.raises(ConfigError, match="trust-connect.pem is missing"):
        SecureDeployment.load(d)


def test_a_folder_of_an_earlier_teleop_certs_is_refused_with_the_fix(copy) -> None:  # type: ignore[no-untyped-def]
    d = copy("robot")
    m = json.loads((d / "deployment.json").read_text())
    for version in (1, None):
        (d / "deployment.json").write_text(json.dumps({**m, "version": version}))
        with pytest.raises(ConfigError, match=r"deployment version .*run `teleop certs` again"):
            SecureDeployment.load(d)


def test_sessions_that_do_not_exist_are_refused_with_the_way_round(out: Path) -> None:
    op, emu = SecureDeployment.load(out / "operator"), SecureDeployment.load(out / "emulator")
    with pytest.raises(ConfigError, match="no server use.*connects"):
        secure_transport(op, TransportConfig(listen=("tls/127.0.0.1:1",)), side="operator")
    with pytest.raises(ConfigError, match="operator side listens"):
        secure_transport(emu, TransportConfig(connect=("tls/127.0.0.1:1",)), side="emulator_operator_side")
    with pytest.raises(ConfigError, match="either listens or connects"):
        secure_transport(emu, TransportConfig(listen=("tls/127.0.0.1:1",), connect=("tls/127.0.0.1:2",)),
                         side="emulator_robot_side")  # fmt: skip


def test_each_session_trusts_its_own_file(out: Path) -> None:
    for s in SESSIONS:
        dep = SecureDeployment.load(out / s.folder)
        ep = ("tls/127.0.0.1:7447",)
        cfg = TransportConfig(listen=ep) if s.direction == "listen" else TransportConfig(connect=ep)
        tls = json.loads(dict(secure_transport(dep, cfg, side=s.side).extra_json5)["transport/link/tls"])  # type: ignore[arg-type]
        assert tls["root_ca_certificate"] == str(out.resolve() / s.folder / s.trust_file)
        assert tls[f"{s.direction}_certificate"] == str(dep.cert_file)
        assert not any(k.startswith("listen" if s.direction == "connect" else "connect") for k in tls)


def test_secure_settings_are_accepted_by_zenoh(out: Path) -> None:
    """Every side's settings load into a real zenoh.Config (unknown keys or bad ACL shapes would fail here)."""
    for role, side, cfg in [
        ("robot", "robot", TransportConfig(listen=("tls/127.0.0.1:7447",))),
        ("operator", "operator", TransportConfig(connect=("tls/127.0.0.1:7447",))),
        ("emulator", "emulator_operator_side", TransportConfig(listen=("tls/127.0.0.1:7446",))),
        ("emulator", "emulator_robot_side", TransportConfig(connect=("tls/127.0.0.1:7447",))),
        ("emulator", "emulator_robot_side", TransportConfig(listen=("quic/127.0.0.1:7448",))),
    ]:
        sec = secure_transport(SecureDeployment.load(out / role), cfg, side=side)  # type: ignore[arg-type]
        conf = sec.to_zenoh()
        assert json.loads(conf.get_json("transport/link/protocols")) == ["tls", "quic"]
        assert json.loads(conf.get_json("transport/link/tls"))["enable_mtls"] is True
        assert json.loads(conf.get_json("mode")) == ("router" if cfg.listen else "client")
        if cfg.listen:
            acl = json.loads(conf.get_json("access_control"))
            assert acl["enabled"] is True and acl["default_permission"] == "deny"


def test_acl_puts_flow_only_in_their_own_direction() -> None:
    k = Keys("icub")
    acl = access_control_block(k, operator_side=["op"], robot_side=["rb"])
    rules = {r["id"]: r for r in acl["rules"]}
    pol = {p["id"]: set(p["rules"]) for p in acl["policies"]}
    def puts(policy: str, flow: str) -> set[str]:
        return {ke for r in pol[policy] if rules[r]["flows"] == [flow] and rules[r]["messages"] == ["put"]
                for ke in rules[r]["key_exprs"]}  # fmt: skip

    assert k.command in puts("operator_side", "ingress") and k.command not in puts("operator_side", "egress")
    assert k.video_all in puts("operator_side", "egress") and k.video_all not in puts("operator_side", "ingress")
    assert k.command in puts("robot_side", "egress") and k.command not in puts("robot_side", "ingress")
    assert k.telemetry in puts("robot_side", "ingress") and k.telemetry not in puts("robot_side", "egress")
    with pytest.raises(ConfigError):
        access_control_block(k)
