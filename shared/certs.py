"""``teleop certs``: a certificate authority, the per-hop TLS certificates and the operator's signing key.

One command creates everything a secure deployment needs (see ``docs/security.md``)::

    teleop certs --out secure --operator operator --robot robot --emulator emulator

Layout of ``--out DIR`` (each role's folder is what that host needs; copy it there and nothing else)::

    DIR/ca/ca.pem, ca-key.pem          the CA (keep ca-key.pem offline: whoever holds it can mint certificates)
    DIR/<role>/ca.pem                  the CA certificate every hop trusts (and only it)
    DIR/<role>/cert.pem, key.pem       the hop's TLS certificate (common name = the name the ACLs match) and key
    DIR/<role>/deployment.json         role, common names of every hop, robot id, trusted operator key ids
    DIR/operator/signing-key.pem       the operator's Ed25519 command-signing key (never leaves the operator host)
    DIR/robot/trusted-operators/<operator>.pub.pem   the operator's public signing key, trusted by the robot

``role`` is ``robot``, ``operator``, ``emulator`` and any ``--extra NAME`` (a certificate from the same CA with
no rights in the ACLs: for a monitoring host added later, or to check that the ACL refuses it).

TLS keys are ECDSA P-256 (accepted by rustls, which Zenoh uses). Certificates carry the hop's common name and
subject alternative names (``--host``, default ``127.0.0.1`` and ``localhost``): a client checks the address it
connects to against the server certificate's names, so list every address the robot and the emulator are reached
at. The pure functions (:func:`make_ca`, :func:`issue_certificate`, :func:`build_deployment`) take the time as an
argument; only :func:`write_deployment` and :func:`main` touch files and the clock.
"""

from __future__ import annotations

import argparse
import datetime as dt
import ipaddress
import json
import os
import re
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Mapping, Sequence

from cryptography import x509
from cryptography.hazmat.primitives import hashes, serialization
from cryptography.hazmat.primitives.asymmetric import ec
from cryptography.x509.oid import ExtendedKeyUsageOID, NameOID

from shared.command_auth import SigningKey
from shared.errors import ConfigError

__all__ = [
    "ROLES",
    "DEPLOYMENT_FILE",
    "CertificateAuthority",
    "IssuedCertificate",
    "CertsConfig",
    "Deployment",
    "make_ca",
    "issue_certificate",
    "build_deployment",
    "write_deployment",
    "main",
]

#: the hops of a deployment (``--extra`` names add certificates without rights)
ROLES = ("robot", "operator", "emulator")
#: the manifest in every role folder
DEPLOYMENT_FILE = "deployment.json"
DEPLOYMENT_VERSION = 1

_NAME = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.\-]{0,63}$")


def _check_name(what: str, name: str) -> str:
    if not _NAME.match(name):
        raise ConfigError(
            f"{what} {name!r} must be 1-64 characters among letters, digits, '.', '_' and '-' (it becomes a "
            "certificate common name that the access-control lists match literally)"
        )
    return name


@dataclass(frozen=True, eq=False)
class CertificateAuthority:
    """A CA: its self-signed certificate and private key."""

    certificate: x509.Certificate
    key: ec.EllipticCurvePrivateKey

    @property
    def common_name(self) -> str:
        return str(self.certificate.subject.get_attributes_for_oid(NameOID.COMMON_NAME)[0].value)


@dataclass(frozen=True, eq=False)
class IssuedCertificate:
    """A hop's certificate and private key, issued by a CA."""

    certificate: x509.Certificate
    key: ec.EllipticCurvePrivateKey

    @property
    def common_name(self) -> str:
        return str(self.certificate.subject.get_attributes_for_oid(NameOID.COMMON_NAME)[0].value)


def _pem_cert(c: x509.Certificate) -> bytes:
    return c.public_bytes(serialization.Encoding.PEM)


def _pem_key(k: ec.EllipticCurvePrivateKey) -> bytes:
    return k.private_bytes(serialization.Encoding.PEM, serialization.PrivateFormat.PKCS8, serialization.NoEncryption())


def make_ca(common_name: str, *, now: dt.datetime, valid_days: int = 3650) -> CertificateAuthority:
    """A new self-signed CA (ECDSA P-256) valid from ``now`` (minus one hour of clock slack) for ``valid_days``."""
    if valid_days < 1:
        raise ConfigError(f"valid_days = {valid_days!r} must be >= 1")
    key = ec.generate_private_key(ec.SECP256R1())
    name = x509.Name([x509.NameAttribute(NameOID.COMMON_NAME, common_name),
                      x509.NameAttribute(NameOID.ORGANIZATION_NAME, "Prescient teleoperation")])  # fmt: skip
    cert = (
        x509.CertificateBuilder()
        .subject_name(name)
        .issuer_name(name)
        .public_key(key.public_key())
        .serial_number(x509.random_serial_number())
        .not_valid_before(now - dt.timedelta(hours=1))
        .not_valid_after(now + dt.timedelta(days=valid_days))
        .add_extension(x509.BasicConstraints(ca=True, path_length=0), critical=True)
        .add_extension(
            x509.KeyUsage(digital_signature=True, key_cert_sign=True, crl_sign=True, content_commitment=False,
                          key_encipherment=False, data_encipherment=False, key_agreement=False,
                          encipher_only=False, decipher_only=False),
            critical=True,
        )  # fmt: skip
        .add_extension(x509.SubjectKeyIdentifier.from_public_key(key.public_key()), critical=False)
        .sign(key, hashes.SHA256())
    )
    return CertificateAuthority(cert, key)


def _san(hosts: Sequence[str]) -> list[x509.GeneralName]:
    out: list[x509.GeneralName] = []
    for h in hosts:
        try:
            out.append(x509.IPAddress(ipaddress.ip_address(h)))
        except ValueError:
            out.append(x509.DNSName(h))
    return out


def issue_certificate(
    ca: CertificateAuthority, common_name: str, *, hosts: Sequence[str], now: dt.datetime, valid_days: int = 825
) -> IssuedCertificate:
    """A leaf certificate for one hop, usable as TLS server and client (a hop may listen and connect).

    Args:
        ca: the issuing CA.
        common_name: what the access-control lists match (literally).
        hosts: subject alternative names: IP addresses or DNS names the hop is reached at (a client connecting
            to ``tls/<host>:<port>`` checks ``host`` against them). The common name is always added as a DNS name.
        now: issue time (validity starts one hour earlier to absorb clock differences between hosts).
        valid_days: validity [days].
    """
    _check_name("common name", common_name)
    if valid_days < 1:
        raise ConfigError(f"valid_days = {valid_days!r} must be >= 1")
    key = ec.generate_private_key(ec.SECP256R1())
    names = list(dict.fromkeys([*hosts, common_name]))
    cert = (
        x509.CertificateBuilder()
        .subject_name(x509.Name([x509.NameAttribute(NameOID.COMMON_NAME, common_name)]))
        .issuer_name(ca.certificate.subject)
        .public_key(key.public_key())
        .serial_number(x509.random_serial_number())
        .not_valid_before(now - dt.timedelta(hours=1))
        .not_valid_after(now + dt.timedelta(days=valid_days))
        .add_extension(x509.BasicConstraints(ca=False, path_length=None), critical=True)
        .add_extension(
            x509.KeyUsage(digital_signature=True, key_cert_sign=False, crl_sign=False, content_commitment=False,
                          key_encipherment=False, data_encipherment=False, key_agreement=True,
                          encipher_only=False, decipher_only=False),
            critical=True,
        )  # fmt: skip
        .add_extension(x509.ExtendedKeyUsage([ExtendedKeyUsageOID.SERVER_AUTH, ExtendedKeyUsageOID.CLIENT_AUTH]), critical=False)
        .add_extension(x509.SubjectAlternativeName(_san(names)), critical=False)
        .add_extension(x509.AuthorityKeyIdentifier.from_issuer_public_key(ca.key.public_key()), critical=False)
        .sign(ca.key, hashes.SHA256())
    )
    return IssuedCertificate(cert, key)


@dataclass(frozen=True)
class CertsConfig:
    """What :func:`build_deployment` creates.

    Attributes:
        operator, robot, emulator: common names of the hops (emulator None: no emulator in this deployment).
        robot_id: the robot whose key space the ACLs open (:class:`shared.keys.Keys`).
        hosts: subject alternative names of every certificate (addresses the robot and the emulator are reached at).
        extra: more certificates from the same CA, with no rights in the ACLs.
        ca_name: common name of the CA.
        valid_days: validity of the hop certificates [days].
    """

    operator: str = "operator"
    robot: str = "robot"
    emulator: str | None = "emulator"
    robot_id: str = "icub"
    hosts: tuple[str, ...] = ("127.0.0.1", "localhost")
    extra: tuple[str, ...] = ()
    ca_name: str = "Prescient deployment CA"
    valid_days: int = 825

    def __post_init__(self) -> None:
        from shared.keys import Keys

        Keys(self.robot_id)  # validates the id
        names = [self.operator, self.robot, *([self.emulator] if self.emulator else []), *self.extra]
        for n in names:
            _check_name("name", n)
        if len(set(names)) != len(names):
            raise ConfigError(f"every hop needs its own common name, got {names}: the ACLs tell hops apart by it")
        clash = set(self.extra) & set(ROLES)
        if clash:
            raise ConfigError(f"--extra names {sorted(clash)} clash with the role folders {ROLES}")
        if not self.hosts:
            raise ConfigError("at least one host name or address is needed for the certificates (e.g. 127.0.0.1)")
        if self.valid_days < 1:
            raise ConfigError(f"valid_days = {self.valid_days!r} must be >= 1")


@dataclass(frozen=True, eq=False)
class Deployment:
    """Everything :func:`build_deployment` made, in memory: the CA, one certificate per role, the signing key.

    Attributes:
        config: what was asked.
        ca: the CA.
        certificates: role (or extra name) -> its certificate.
        signing_key: the operator's Ed25519 command-signing key.
    """

    config: CertsConfig
    ca: CertificateAuthority
    certificates: Mapping[str, IssuedCertificate]
    signing_key: SigningKey = field(repr=False)

    def manifest(self, role: str) -> dict:
        """The ``deployment.json`` of one role folder (common names of all hops, robot id, trusted key ids)."""
        c = self.config
        return {
            "version": DEPLOYMENT_VERSION,
            "role": role,
            "common_name": self.certificates[role].common_name,
            "robot_id": c.robot_id,
            "ca_common_name": self.ca.common_name,
            "hosts": list(c.hosts),
            "common_names": {"operator": c.operator, "robot": c.robot, "emulator": c.emulator},
            "operator_key_ids": {c.operator: self.signing_key.key_id},
        }


def build_deployment(config: CertsConfig, *, now: dt.datetime) -> Deployment:
    """Create the CA, a certificate per hop and the operator's signing key (in memory; nothing written)."""
    ca = make_ca(config.ca_name, now=now)
    certs: dict[str, IssuedCertificate] = {}
    cns = {"operator": config.operator, "robot": config.robot, "emulator": config.emulator}
    for role in ROLES:
        cn = cns[role]
        if cn is not None:
            certs[role] = issue_certificate(ca, cn, hosts=config.hosts, now=now, valid_days=config.valid_days)
    for name in config.extra:
        certs[name] = issue_certificate(ca, name, hosts=config.hosts, now=now, valid_days=config.valid_days)
    return Deployment(config, ca, certs, SigningKey.generate())


def _write(path: Path, data: bytes, *, secret: bool = False) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    if secret:
        fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
        with os.fdopen(fd, "wb") as f:
            f.write(data)
        os.chmod(path, 0o600)
    else:
        path.write_bytes(data)


def write_deployment(dep: Deployment, out_dir: str | Path, *, overwrite: bool = False) -> list[Path]:
    """Write the deployment's files (layout in the module docstring); private keys are mode 0600.

    Raises:
        ConfigError: ``out_dir`` already holds a deployment and ``overwrite`` is False.
    """
    out = Path(out_dir)
    if (out / "ca" / "ca.pem").exists() and not overwrite:
        raise ConfigError(
            f"{out} already holds a deployment (ca/ca.pem exists); pass --force to replace it (every host then "
            "needs its new folder) or choose another --out"
        )
    written: list[Path] = []

    def put(rel: str, data: bytes, secret: bool = False) -> None:
        p = out / rel
        _write(p, data, secret=secret)
        written.append(p)

    ca_pem = _pem_cert(dep.ca.certificate)
    put("ca/ca.pem", ca_pem)
    put("ca/ca-key.pem", _pem_key(dep.ca.key), secret=True)
    for role, issued in dep.certificates.items():
        put(f"{role}/ca.pem", ca_pem)
        put(f"{role}/cert.pem", _pem_cert(issued.certificate))
        put(f"{role}/key.pem", _pem_key(issued.key), secret=True)
        put(f"{role}/{DEPLOYMENT_FILE}", (json.dumps(dep.manifest(role), indent=2) + "\n").encode())
    put("operator/signing-key.pem", dep.signing_key.private_pem(), secret=True)
    put(f"robot/trusted-operators/{dep.config.operator}.pub.pem", dep.signing_key.public_pem())
    return written


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(
        prog="teleop certs",
        description="Create a certificate authority, one TLS certificate and key per hop (robot, operator, emulator; "
        "ECDSA P-256, common name = the name the access-control lists match) and the operator's Ed25519 "
        "command-signing key pair. Copy DIR/<role>/ to each host and start it with --secure DIR/<role>. "
        "Keep DIR/ca/ca-key.pem offline. Validity is in days.",
    )
    p.add_argument("--out", required=True, metavar="DIR", help="output directory (one folder per role inside)")
    p.add_argument("--operator", default="operator", metavar="NAME", help="operator certificate common name (default operator)")
    p.add_argument("--robot", default="robot", metavar="NAME", help="robot certificate common name (default robot)")
    p.add_argument("--emulator", default="emulator", metavar="NAME",
                   help="emulator certificate common name (default emulator; '' for a deployment without emulator)")
    p.add_argument("--robot-id", default="icub", help="robot id, the namespace of the keys the ACLs open (default icub)")
    p.add_argument("--host", action="append", default=[], metavar="HOST",
                   help="IP address or DNS name the robot and emulator are reached at, put in every certificate "
                   "(repeatable; default 127.0.0.1 and localhost)")
    p.add_argument("--extra", action="append", default=[], metavar="NAME",
                   help="also issue a certificate with no rights under this common name (repeatable)")
    p.add_argument("--valid-days", type=int, default=825, help="validity of the hop certificates [days] (default 825)")
    p.add_argument("--force", action="store_true", help="replace an existing deployment in --out")
    a = p.parse_args(argv)
    try:
        cfg = CertsConfig(operator=a.operator, robot=a.robot, emulator=a.emulator or None, robot_id=a.robot_id,
                          hosts=tuple(a.host) or ("127.0.0.1", "localhost"), extra=tuple(a.extra),
                          valid_days=a.valid_days)  # fmt: skip
        dep = build_deployment(cfg, now=dt.datetime.now(dt.timezone.utc))
        write_deployment(dep, a.out, overwrite=a.force)
    except ConfigError as e:
        print(f"teleop certs: {e}", file=sys.stderr)
        return 2
    out = Path(a.out)
    print(f"teleop certs: wrote a deployment for robot id {cfg.robot_id!r} to {out}")
    for role in dep.certificates:
        print(f"  {out / role}/  (common name {dep.certificates[role].common_name!r})")
    print(f"  operator signing key id {dep.signing_key.key_id} (trusted by the robot)")
    print(f"  keep {out / 'ca' / 'ca-key.pem'} offline; start each host with --secure <its folder>")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
