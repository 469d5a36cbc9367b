"""``teleop certs``: a certificate authority per role, the per-hop TLS certificates and the operator's signing key.

One command creates everything a secure deployment needs (see ``docs/security.md``)::

    teleop certs --out secure --operator operator --robot robot --emulator emulator

Certificates are bound to roles. A root CA issues one intermediate CA per role (robot, operator, emulator, and
one for every ``--extra`` certificate; ``pathlen`` 0); each hop's certificate is issued by its role's
intermediate. A session does not trust the root: its trust file holds only the intermediates of the roles it
expects as peers (:data:`SESSIONS`), so a valid certificate of another role fails the TLS handshake, whatever
its names (on loopback every host is 127.0.0.1, so a name check alone cannot tell roles apart). Usages are
bound too: only the robot and the emulator certificates may serve (EKU serverAuth); every certificate may
connect (clientAuth).

Layout of ``--out DIR`` (each role's folder is what that host needs; copy it there and nothing else)::

    DIR/ca/ca.pem, ca-key.pem                the root CA (keep the keys offline: whoever holds them can mint
    DIR/ca/<role>-ca.pem, <role>-ca-key.pem  certificates); the intermediate CA of each role
    DIR/<role>/ca.pem                        the root CA certificate (for the local chain checks and the
                                             fingerprint; no session trusts it directly)
    DIR/<role>/cert.pem, key.pem             the hop's TLS certificate followed by its role's intermediate
                                             (common name = the name the ACLs match), and its key
    DIR/<role>/trust-*.pem                   one trust file per session of the role: the intermediates of
                                             the roles that session accepts as peers
    DIR/<role>/deployment.json               role, common names of every hop, robot id, the sessions and
                                             their trust files, trusted operator key ids
    DIR/operator/signing-key.pem             the operator's Ed25519 command-signing key (never leaves the
                                             operator host)
    DIR/robot/trusted-operators/<operator>.pub.pem   the operator's public signing key, trusted by the robot

``role`` is ``robot``, ``operator``, ``emulator`` and any ``--extra NAME`` (a client certificate issued by the
extras' own intermediate, which no session trusts: every hop refuses it at the handshake; for checking that).

TLS keys are ECDSA P-256 (accepted by rustls, which Zenoh uses). Each certificate carries only its own names:
the robot's the addresses the robot is reached at (``--robot-host`` and ``--host``), the emulator's those of
the emulator (``--emulator-host`` and ``--host``), default ``127.0.0.1`` and ``localhost``; every certificate
also has its common name as a DNS name. A client checks the address it connects to against the server
certificate's names. The pure functions (:func:`make_ca`, :func:`make_role_ca`, :func:`issue_certificate`,
:func:`build_deployment`) take the time as an argument; only :func:`write_deployment` and :func:`main` touch
files and the clock.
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
    "SERVER_ROLES",
    "EXTRA_ROLE",
    "DEPLOYMENT_FILE",
    "DEPLOYMENT_VERSION",
    "DEFAULT_HOSTS",
    "Session",
    "SESSIONS",
    "SIDE_ROLE",
    "role_of_ca",
    "CertificateAuthority",
    "IssuedCertificate",
    "CertsConfig",
    "Deployment",
    "make_ca",
    "make_role_ca",
    "issue_certificate",
    "build_deployment",
    "write_deployment",
    "main",
]

#: the hops of a deployment (``--extra`` names add certificates without rights)
ROLES = ("robot", "operator", "emulator")
#: the roles whose certificates may serve (EKU serverAuth): the only ones that listen
SERVER_ROLES = ("robot", "emulator")
#: the role of the intermediate CA that issues every ``--extra`` certificate (trusted by no session)
EXTRA_ROLE = "extra"
#: the manifest in every role folder
DEPLOYMENT_FILE = "deployment.json"
#: 2: certificates bound to roles (one intermediate CA per role, one trust file per session); 1 had one CA
#: that every session trusted, so any certificate of the deployment could pose as any server
DEPLOYMENT_VERSION = 2
#: the certificates' names when no ``--host`` is given
DEFAULT_HOSTS = ("127.0.0.1", "localhost")

_NAME = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.\-]{0,63}$")


@dataclass(frozen=True)
class Session:
    """One kind of Zenoh session of a deployment and whom it accepts at the TLS handshake.

    Attributes:
        side: the hop (:data:`shared.secure_transport.SIDES`).
        direction: "listen" (a router: its peers are clients) or "connect" (a client: its peer is a router);
            a secure session does only one of the two, since its trust file is for one kind of peer.
        folder: the role folder the session runs from.
        peers: the roles whose certificates it accepts as its peer.
        trust_file: the file in the role folder holding the intermediates of ``peers``.
    """

    side: str
    direction: str
    folder: str
    peers: tuple[str, ...]
    trust_file: str


#: every session of a deployment. The operator only connects (to the emulator or the robot); the emulator
#: listens for the operator and connects to the robot (or listens for it); the robot listens for the operator
#: and the emulator, or connects to a standalone router on its host (which holds the robot's certificate) or
#: to an emulator that listens; the standalone router admits all three.
SESSIONS: tuple[Session, ...] = (
    Session("robot", "listen", "robot", ("operator", "emulator"), "trust-listen.pem"),
    Session("robot", "connect", "robot", ("robot", "emulator"), "trust-connect.pem"),
    Session("router", "listen", "robot", ("operator", "emulator", "robot"), "trust-router.pem"),
    Session("operator", "connect", "operator", ("emulator", "robot"), "trust-connect.pem"),
    Session("emulator_operator_side", "listen", "emulator", ("operator",), "trust-operator-side.pem"),
    Session("emulator_robot_side", "connect", "emulator", ("robot",), "trust-robot-side.pem"),
    Session("emulator_robot_side", "listen", "emulator", ("robot",), "trust-robot-side.pem"),
)
#: the role folder each side runs from
SIDE_ROLE: Mapping[str, str] = {s.side: s.folder for s in SESSIONS}
#: an extra certificate's folder is a client's (for checking that every server refuses it)
_EXTRA_SESSIONS = (Session("operator", "connect", EXTRA_ROLE, ("emulator", "robot"), "trust-connect.pem"),)

_ROLE_ATTR = NameOID.ORGANIZATIONAL_UNIT_NAME  # an intermediate CA's role, in its subject


def _check_name(what: str, name: str) -> str:
    if not _NAME.match(name):
        raise ConfigError(
            f"{what} {name!r} must be 1-64 characters among letters, digits, '.', '_' and '-' (it becomes a "
            "certificate common name that the access-control lists match literally)"
        )
    return name


def _cn_of(name: x509.Name) -> str:
    attrs = name.get_attributes_for_oid(NameOID.COMMON_NAME)
    return str(attrs[0].value) if attrs else ""


def role_of_ca(certificate: x509.Certificate) -> str | None:
    """The role an intermediate CA certificate issues for (its subject's OU), or None (the root, or not ours)."""
    attrs = certificate.subject.get_attributes_for_oid(_ROLE_ATTR)
    return str(attrs[0].value) if attrs else None


@dataclass(frozen=True, eq=False)
class CertificateAuthority:
    """A CA: its certificate and private key.

    Attributes:
        certificate: self-signed for the root, issued by the root for a role's intermediate.
        key: its private key.
        role: the role it issues certificates for (None: the root, which issues only intermediates).
    """

    certificate: x509.Certificate
    key: ec.EllipticCurvePrivateKey
    role: str | None = None

    @property
    def common_name(self) -> str:
        return _cn_of(self.certificate.subject)


@dataclass(frozen=True, eq=False)
class IssuedCertificate:
    """A hop's certificate and private key, issued by its role's intermediate CA.

    Attributes:
        certificate: the leaf.
        key: its private key.
        role: the role it was issued for.
        chain: the certificates between the leaf and the root (its role's intermediate), sent in the handshake.
    """

    certificate: x509.Certificate
    key: ec.EllipticCurvePrivateKey
    role: str = EXTRA_ROLE
    chain: tuple[x509.Certificate, ...] = ()

    @property
    def common_name(self) -> str:
        return _cn_of(self.certificate.subject)

    def chain_pem(self) -> bytes:
        """``cert.pem``: the leaf, then its intermediate (what Zenoh presents in the TLS handshake)."""
        return b"".join(_pem_cert(c) for c in (self.certificate, *self.chain))


def _pem_cert(c: x509.Certificate) -> bytes:
    return c.public_bytes(serialization.Encoding.PEM)


def _pem_key(k: ec.EllipticCurvePrivateKey) -> bytes:
    return k.private_bytes(serialization.Encoding.PEM, serialization.PrivateFormat.PKCS8, serialization.NoEncryption())


_CA_USAGE = x509.KeyUsage(digital_signature=True, key_cert_sign=True, crl_sign=True, content_commitment=False,
                          key_encipherment=False, data_encipherment=False, key_agreement=False,
                          encipher_only=False, decipher_only=False)  # fmt: skip


def _check_days(valid_days: int) -> None:
    if valid_days < 1:
        raise ConfigError(f"valid_days = {valid_days!r} must be >= 1")


def make_ca(common_name: str, *, now: dt.datetime, valid_days: int = 3650) -> CertificateAuthority:
    """A new self-signed root CA (ECDSA P-256, ``pathlen`` 1: it issues only the roles' intermediates), valid
    from ``now`` (minus one hour of clock slack) for ``valid_days`` [days]."""
    _check_days(valid_days)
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
        .add_extension(x509.BasicConstraints(ca=True, path_length=1), critical=True)
        .add_extension(_CA_USAGE, critical=True)
        .add_extension(x509.SubjectKeyIdentifier.from_public_key(key.public_key()), critical=False)
        .sign(key, hashes.SHA256())
    )
    return CertificateAuthority(cert, key)


def make_role_ca(root: CertificateAuthority, role: str, *, now: dt.datetime, valid_days: int = 3650) -> CertificateAuthority:
    """The intermediate CA of one role (``pathlen`` 0: it issues only leaf certificates), issued by ``root``.

    Its subject is the root's common name with the role appended, and the role as organisational unit
    (:func:`role_of_ca`). Validity: from ``now`` minus one hour for ``valid_days`` [days], within the root's.
    """
    _check_days(valid_days)
    if root.role is not None:
        raise ConfigError(f"a role's CA is issued by the root CA, not by the {root.role!r} intermediate")
    _check_name("role", role)
    key = ec.generate_private_key(ec.SECP256R1())
    name = x509.Name([x509.NameAttribute(NameOID.COMMON_NAME, f"{root.common_name}: {role} role"),
                      x509.NameAttribute(NameOID.ORGANIZATION_NAME, "Prescient teleoperation"),
                      x509.NameAttribute(_ROLE_ATTR, role)])  # fmt: skip
    not_after = min(now + dt.timedelta(days=valid_days), root.certificate.not_valid_after_utc)
    cert = (
        x509.CertificateBuilder()
        .subject_name(name)
        .issuer_name(root.certificate.subject)
        .public_key(key.public_key())
        .serial_number(x509.random_serial_number())
        .not_valid_before(now - dt.timedelta(hours=1))
        .not_valid_after(not_after)
        .add_extension(x509.BasicConstraints(ca=True, path_length=0), critical=True)
        .add_extension(_CA_USAGE, critical=True)
        .add_extension(x509.SubjectKeyIdentifier.from_public_key(key.public_key()), critical=False)
        .add_extension(x509.AuthorityKeyIdentifier.from_issuer_public_key(root.key.public_key()), critical=False)
        .sign(root.key, hashes.SHA256())
    )
    return CertificateAuthority(cert, key, role=role)


def _san(hosts: Sequence[str]) -> list[x509.GeneralName]:
    out: list[x509.GeneralName] = []
    for h in hosts:
        try:
            out.append(x509.IPAddress(ipaddress.ip_address(h)))
        except ValueError:
            out.append(x509.DNSName(h))
    return out


def issue_certificate(
    ca: CertificateAuthority,
    common_name: str,
    *,
    hosts: Sequence[str] = (),
    now: dt.datetime,
    valid_days: int = 825,
) -> IssuedCertificate:
    """A leaf certificate for one hop, issued by its role's intermediate ``ca``; its usage follows the role.

    Args:
        ca: the intermediate CA of the hop's role (:func:`make_role_ca`); its role decides the usage: TLS
            client always (EKU clientAuth), TLS server (serverAuth) only for :data:`SERVER_ROLES`.
        common_name: what the access-control lists match (literally).
        hosts: subject alternative names: the IP addresses or DNS names this hop is reached at (a client
            connecting to ``tls/<host>:<port>`` checks ``host`` against them); only for a server role. The
            common name is always added as a DNS name.
        now: issue time (validity starts one hour earlier to absorb clock differences between hosts).
        valid_days: validity [days] (within the intermediate's).

    Raises:
        ConfigError: ``ca`` is the root, a bad name, or host names for a role that does not serve.
    """
    _check_name("common name", common_name)
    _check_days(valid_days)
    if ca.role is None:
        raise ConfigError("hop certificates are issued by their role's intermediate CA (make_role_ca), not the root")
    server = ca.role in SERVER_ROLES
    if hosts and not server:
        raise ConfigError(f"a {ca.role!r} certificate never serves, so it carries no host names (got {list(hosts)}); "
                          f"only {SERVER_ROLES} are reached at an address")  # fmt: skip
    key = ec.generate_private_key(ec.SECP256R1())
    names = list(dict.fromkeys([*hosts, common_name]))
    usages = [ExtendedKeyUsageOID.SERVER_AUTH, ExtendedKeyUsageOID.CLIENT_AUTH] if server else [ExtendedKeyUsageOID.CLIENT_AUTH]
    not_after = min(now + dt.timedelta(days=valid_days), ca.certificate.not_valid_after_utc)
    cert = (
        x509.CertificateBuilder()
        .subject_name(x509.Name([x509.NameAttribute(NameOID.COMMON_NAME, common_name)]))
        .issuer_name(ca.certificate.subject)
        .public_key(key.public_key())
        .serial_number(x509.random_serial_number())
        .not_valid_before(now - dt.timedelta(hours=1))
        .not_valid_after(not_after)
        .add_extension(x509.BasicConstraints(ca=False, path_length=None), critical=True)
        .add_extension(
            x509.KeyUsage(digital_signature=True, key_cert_sign=False, crl_sign=False, content_commitment=False,
                          key_encipherment=False, data_encipherment=False, key_agreement=True,
                          encipher_only=False, decipher_only=False),
            critical=True,
        )  # fmt: skip
        .add_extension(x509.ExtendedKeyUsage(usages), critical=False)
        .add_extension(x509.SubjectAlternativeName(_san(names)), critical=False)
        .add_extension(x509.SubjectKeyIdentifier.from_public_key(key.public_key()), critical=False)
        .add_extension(x509.AuthorityKeyIdentifier.from_issuer_public_key(ca.key.public_key()), critical=False)
        .sign(ca.key, hashes.SHA256())
    )
    return IssuedCertificate(cert, key, role=ca.role, chain=(ca.certificate,))


@dataclass(frozen=True)
class CertsConfig:
    """What :func:`build_deployment` creates.

    Attributes:
        operator, robot, emulator: common names of the hops (emulator None: no emulator in this deployment).
        robot_id: the robot whose key space the ACLs open (:class:`shared.keys.Keys`).
        hosts: names of both the robot's and the emulator's certificates (addresses they are reached at).
        robot_hosts, emulator_hosts: names of only the robot's, only the emulator's certificate.
        extra: more certificates, issued by the extras' intermediate (no session trusts it, no ACL lists them).
        ca_name: common name of the root CA.
        valid_days: validity of the hop certificates [days].
    """

    operator: str = "operator"
    robot: str = "robot"
    emulator: str | None = "emulator"
    robot_id: str = "icub"
    hosts: tuple[str, ...] = DEFAULT_HOSTS
    robot_hosts: tuple[str, ...] = ()
    emulator_hosts: tuple[str, ...] = ()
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
        clash = set(self.extra) & {*ROLES, "ca"}
        if clash:
            raise ConfigError(f"--extra names {sorted(clash)} clash with the folders {(*ROLES, 'ca')}")
        if not self.server_hosts("robot"):
            raise ConfigError("the robot's certificate needs at least one address or name it is reached at: "
                              "--robot-host or --host (e.g. 127.0.0.1)")  # fmt: skip
        if self.emulator and not self.server_hosts("emulator"):
            raise ConfigError("the emulator's certificate needs at least one address or name it is reached at: "
                              "--emulator-host or --host (e.g. 127.0.0.1)")  # fmt: skip
        if self.emulator is None and self.emulator_hosts:
            raise ConfigError("--emulator-host given for a deployment without emulator (--emulator '')")
        _check_days(self.valid_days)

    def server_hosts(self, role: str) -> tuple[str, ...]:
        """The names in a server role's certificate (``hosts`` then the role's own; none for other roles)."""
        own = {"robot": self.robot_hosts, "emulator": self.emulator_hosts}.get(role)
        return () if own is None else tuple(dict.fromkeys([*self.hosts, *own]))


@dataclass(frozen=True, eq=False)
class Deployment:
    """Everything :func:`build_deployment` made, in memory.

    Attributes:
        config: what was asked.
        ca: the root CA.
        role_cas: role (and :data:`EXTRA_ROLE` if there are extras) -> its intermediate CA.
        certificates: role (or extra name) -> its certificate.
        signing_key: the operator's Ed25519 command-signing key.
    """

    config: CertsConfig
    ca: CertificateAuthority
    role_cas: Mapping[str, CertificateAuthority]
    certificates: Mapping[str, IssuedCertificate]
    signing_key: SigningKey = field(repr=False)

    def sessions(self, folder: str) -> tuple[Session, ...]:
        """The sessions a role folder (or an extra's) is used for, limited to the roles this deployment has."""
        if folder in ROLES:
            return tuple(s for s in SESSIONS if s.folder == folder and self.peers(s))
        return _EXTRA_SESSIONS if folder in self.certificates else ()

    def peers(self, session: Session) -> tuple[str, ...]:
        """The peer roles of ``session`` that exist here (no emulator: not among anyone's peers)."""
        return tuple(r for r in session.peers if r in self.role_cas)

    def trust_bundle(self, session: Session) -> bytes:
        """A session's trust file: the intermediates of its peer roles, never the root."""
        return b"".join(_pem_cert(self.role_cas[r].certificate) for r in self.peers(session))

    def manifest(self, folder: str) -> dict:
        """The ``deployment.json`` of one folder (common names, robot id, sessions and trust files, key ids)."""
        c = self.config
        issued = self.certificates[folder]
        return {
            "version": DEPLOYMENT_VERSION,
            "role": folder,
            "certificate_role": issued.role,
            "common_name": issued.common_name,
            "robot_id": c.robot_id,
            "ca_common_name": self.ca.common_name,
            "hosts": list(dict.fromkeys([*c.server_hosts("robot"), *(c.server_hosts("emulator") if c.emulator else ())])),
            "server_hosts": {r: list(c.server_hosts(r)) for r in SERVER_ROLES if r in self.certificates},
            "common_names": {"operator": c.operator, "robot": c.robot, "emulator": c.emulator},
            "sessions": [{"side": s.side, "direction": s.direction, "peer_roles": list(self.peers(s)),
                          "trust_file": s.trust_file} for s in self.sessions(folder)],  # fmt: skip
            "operator_key_ids": {c.operator: self.signing_key.key_id},
        }


def build_deployment(config: CertsConfig, *, now: dt.datetime) -> Deployment:
    """Create the root CA, an intermediate per role, a certificate per hop and the operator's signing key (in
    memory; nothing written)."""
    ca = make_ca(config.ca_name, now=now)
    cns = {"operator": config.operator, "robot": config.robot, "emulator": config.emulator}
    roles = [r for r in ROLES if cns[r] is not None] + ([EXTRA_ROLE] if config.extra else [])
    role_cas = {r: make_role_ca(ca, r, now=now) for r in roles}
    certs: dict[str, IssuedCertificate] = {}
    for role in ROLES:
        cn = cns[role]
        if cn is not None:
            certs[role] = issue_certificate(role_cas[role], cn, hosts=config.server_hosts(role), now=now,
                                            valid_days=config.valid_days)  # fmt: skip
    for name in config.extra:
        certs[name] = issue_certificate(role_cas[EXTRA_ROLE], name, now=now, valid_days=config.valid_days)
    return Deployment(config, ca, role_cas, certs, SigningKey.generate())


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
    for role, rca in dep.role_cas.items():
        put(f"ca/{role}-ca.pem", _pem_cert(rca.certificate))
        put(f"ca/{role}-ca-key.pem", _pem_key(rca.key), secret=True)
    for folder, issued in dep.certificates.items():
        for old in (out / folder).glob("trust-*.pem"):  # --force: no trust file of an earlier run survives
            old.unlink()
        put(f"{folder}/ca.pem", ca_pem)
        put(f"{folder}/cert.pem", issued.chain_pem())
        put(f"{folder}/key.pem", _pem_key(issued.key), secret=True)
        for s in dep.sessions(folder):
            put(f"{folder}/{s.trust_file}", dep.trust_bundle(s))
        put(f"{folder}/{DEPLOYMENT_FILE}", (json.dumps(dep.manifest(folder), indent=2) + "\n").encode())
    put("operator/signing-key.pem", dep.signing_key.private_pem(), secret=True)
    put(f"robot/trusted-operators/{dep.config.operator}.pub.pem", dep.signing_key.public_pem())
    return written


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(
        prog="teleop certs",
        description="Create a root CA, an intermediate CA per role, one TLS certificate and key per hop (robot, "
        "operator, emulator; ECDSA P-256, common name = the name the access-control lists match) and the "
        "operator's Ed25519 command-signing key pair. Each session trusts only the roles it expects as peers. "
        "Copy DIR/<role>/ to each host and start it with --secure DIR/<role>. Keep DIR/ca/ offline. "
        "Validity is in days.",
    )
    p.add_argument("--out", required=True, metavar="DIR", help="output directory (one folder per role inside)")
    p.add_argument("--operator", default="operator", metavar="NAME", help="operator certificate common name (default operator)")
    p.add_argument("--robot", default="robot", metavar="NAME", help="robot certificate common name (default robot)")
    p.add_argument("--emulator", default="emulator", metavar="NAME",
                   help="emulator certificate common name (default emulator; '' for a deployment without emulator)")
    p.add_argument("--robot-id", default="icub", help="robot id, the namespace of the keys the ACLs open (default icub)")
    p.add_argument("--host", action="append", default=[], metavar="HOST",
                   help="IP address or DNS name put in both the robot's and the emulator's certificates (repeatable; "
                   "default 127.0.0.1 and localhost unless --robot-host or --emulator-host is given)")
    p.add_argument("--robot-host", action="append", default=[], metavar="HOST",
                   help="IP address or DNS name the robot is reached at, put in its certificate only (repeatable)")
    p.add_argument("--emulator-host", action="append", default=[], metavar="HOST",
                   help="IP address or DNS name the emulator is reached at, put in its certificate only (repeatable)")
    p.add_argument("--extra", action="append", default=[], metavar="NAME",
                   help="also issue a client certificate of no role under this common name: every hop refuses it "
                   "(repeatable)")
    p.add_argument("--valid-days", type=int, default=825, help="validity of the hop certificates [days] (default 825)")
    p.add_argument("--force", action="store_true", help="replace an existing deployment in --out")
    a = p.parse_args(argv)
    hosts = tuple(a.host) or (() if a.robot_host or a.emulator_host else DEFAULT_HOSTS)
    try:
        cfg = CertsConfig(operator=a.operator, robot=a.robot, emulator=a.emulator or None, robot_id=a.robot_id,
                          hosts=hosts, robot_hosts=tuple(a.robot_host), emulator_hosts=tuple(a.emulator_host),
                          extra=tuple(a.extra), valid_days=a.valid_days)  # fmt: skip
        dep = build_deployment(cfg, now=dt.datetime.now(dt.timezone.utc))
        write_deployment(dep, a.out, overwrite=a.force)
    except ConfigError as e:
        print(f"teleop certs: {e}", file=sys.stderr)
        return 2
    out = Path(a.out)
    print(f"teleop certs: wrote a deployment for robot id {cfg.robot_id!r} to {out}")
    for folder, issued in dep.certificates.items():
        names = cfg.server_hosts(issued.role)
        serves = f", serves as {', '.join(names)}" if names else ", client only"
        print(f"  {out / folder}/  (common name {issued.common_name!r}, role {issued.role}{serves})")
    print(f"  operator signing key id {dep.signing_key.key_id} (trusted by the robot)")
    print(f"  keep {out / 'ca'}/ offline (the CA keys); start each host with --secure <its folder>")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
