"""``teleop certs`` and the deployment folders: certificates checked with ``cryptography``'s own verification
(issuer signature, names, usages, validity), keys against certificates, the signing key across folders, and the
local preflight of :class:`shared.secure_transport.SecureDeployment` on broken folders."""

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
from cryptography.x509.oid import ExtendedKeyUsageOID, NameOID

from shared.certs import CertsConfig, main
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
                 "--extra", "observer"]) == 0  # fmt: skip
    return d


def _cert(p: Path) -> x509.Certificate:
    return x509.load_pem_x509_certificate(p.read_bytes())


@pytest.mark.parametrize("role, cn", [("robot", "robot"), ("operator", "operator"), ("emulator", "emulator"),
                                      ("observer", "observer")])  # fmt: skip
def test_each_hop_certificate_is_issued_by_the_ca_with_its_name_and_hosts(out: Path, role: str, cn: str) -> None:
    ca = _cert(out / "ca" / "ca.pem")
    cert = _cert(out / role / "cert.pem")
    cert.verify_directly_issued_by(ca)  # raises if the signature or issuer is wrong
    assert (out / role / "ca.pem").read_bytes() == (out / "ca" / "ca.pem").read_bytes()
    assert cert.subject.get_attributes_for_oid(NameOID.COMMON_NAME)[0].value == cn
    san = cert.extensions.get_extension_for_class(x509.SubjectAlternativeName).value
    assert ipaddress.ip_address("10.0.0.2") in san.get_values_for_type(x509.IPAddress)
    assert {"robot.lan", cn} <= set(san.get_values_for_type(x509.DNSName))
    eku = cert.extensions.get_extension_for_class(x509.ExtendedKeyUsage).value
    assert ExtendedKeyUsageOID.SERVER_AUTH in eku and ExtendedKeyUsageOID.CLIENT_AUTH in eku
    assert not cert.extensions.get_extension_for_class(x509.BasicConstraints).value.ca
    assert ca.extensions.get_extension_for_class(x509.BasicConstraints).value.ca
    now = dt.datetime.now(dt.timezone.utc)
    assert cert.not_valid_before_utc <= now <= cert.not_valid_after_utc
    key = serialization.load_pem_private_key((out / role / "key.pem").read_bytes(), password=None)
    spki = serialization.PublicFormat.SubjectPublicKeyInfo
    assert key.public_key().public_bytes(serialization.Encoding.PEM, spki) == cert.public_key().public_bytes(
        serialization.Encoding.PEM, spki
    )
    assert stat.S_IMODE((out / role / "key.pem").stat().st_mode) == 0o600
    m = json.loads((out / role / "deployment.json").read_text())
    assert m["role"] == role and m["common_name"] == cn and m["robot_id"] == "icub7"


def test_private_keys_are_owner_only_and_the_ca_key_stays_out_of_the_role_folders(out: Path) -> None:
    for p in [out / "ca" / "ca-key.pem", out / "operator" / "signing-key.pem"]:
        assert stat.S_IMODE(p.stat().st_mode) == 0o600
    for role in ("robot", "operator", "emulator", "observer"):
        assert not (out / role / "ca-key.pem").exists()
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
        _cert(tmp_path / "b" / "operator" / "cert.pem").verify_directly_issued_by(_cert(out / "ca" / "ca.pem"))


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
                                    {"hosts": ()}, {"robot_id": "bad/id"}, {"valid_days": 0}])  # fmt: skip
def test_bad_configs_are_refused(kwargs: dict) -> None:
    with pytest.raises(ConfigError):
        CertsConfig(**kwargs)


def test_without_emulator_there_is_no_emulator_folder(tmp_path: Path) -> None:
    assert main(["--out", str(tmp_path / "d"), "--emulator", ""]) == 0
    assert not (tmp_path / "d" / "emulator").exists()
    dep = SecureDeployment.load(tmp_path / "d" / "robot")
    acl = json.loads(dict(secure_transport(dep, TransportConfig(listen=("tls/127.0.0.1:1",)), side="robot").extra_json5)["access_control"])
    assert acl["subjects"] == [{"id": "operator_side", "cert_common_names": ["operator"]}]


# ------------------------------------------------------------------------------------ preflight
@pytest.fixture
def copy(out: Path, tmp_path: Path):  # type: ignore[no-untyped-def]
    def make(role: str) -> Path:
        d = tmp_path / role
        shutil.copytree(out / role, d)
        return d

    return make


def test_preflight_accepts_a_good_folder_and_refuses_broken_ones(copy, out: Path, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    now = dt.datetime.now(dt.timezone.utc)
    SecureDeployment.load(copy("operator")).preflight(now=now)
    with pytest.raises(ConfigError, match="not now"):
        SecureDeployment.load(out / "operator").preflight(now=now + dt.timedelta(days=900))
    d = copy("robot")
    shutil.copy(out / "emulator" / "key.pem", d / "key.pem")
    with pytest.raises(ConfigError, match="is not the key of"):
        SecureDeployment.load(d).preflight(now=now)
    assert main(["--out", str(tmp_path / "x")]) == 0
    d2 = copy("emulator")
    shutil.copy(tmp_path / "x" / "ca" / "ca.pem", d2 / "ca.pem")
    with pytest.raises(ConfigError, match="was not issued by"):
        SecureDeployment.load(d2).preflight(now=now)
    (d2 / "cert.pem").unlink()
    with pytest.raises(ConfigError, match="is missing"):
        SecureDeployment.load(d2)
    with pytest.raises(ConfigError, match="teleop certs"):
        SecureDeployment.load(tmp_path)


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
