"""The secure deployment's Zenoh settings: TLS with mutual authentication and deny-by-default access control.

A deployment folder written by ``teleop certs`` (:mod:`shared.certs`) holds one hop's certificate (with its
role's intermediate CA) and key, the root CA certificate, one trust file per session of the role and a
``deployment.json`` naming every hop. From it, :func:`secure_transport` turns a station's plain
:class:`shared.transport.TransportConfig` into the secure one:

- only ``tls/`` (or ``quic/``) endpoints, and ``transport/link/protocols`` limited to them, so plain tcp/udp
  links are refused in both directions;
- mutual TLS bound to roles: a session either listens or connects, and its ``root_ca_certificate`` is its
  trust file, which holds only the intermediate CAs of the roles it expects as peers (:data:`shared.certs.SESSIONS`:
  the operator accepts only an emulator or a robot as its server, the emulator's robot side only the robot,
  the robot's router only the operator and the emulator as clients, ...), never the root; the hop's
  certificate as listen *or* connect certificate, ``enable_mtls: true`` (Zenoh 1.10 sends no client
  certificate without it, on either side); only robot and emulator certificates may serve (EKU serverAuth),
  so a certificate of another role is refused at the handshake whatever its names;
- scouting off, static endpoints, shared memory off (as always in this project), and client/router modes only:
  a session that listens is a router, one that only connects is a client, so no two hops can meet directly
  and bypass the access control enforced by the router between them (zenoh issue #2137);
- on every session that listens, an ``access_control`` block (``enabled: true``, ``default_permission: deny``)
  that lets only the hop's expected neighbours, identified by certificate common name, use the teleoperation
  keys in their own direction: the operator (or the emulator forwarding for it) may publish commands, stops,
  clock pongs and operator announcements and receive video, telemetry, pings and robot announcements; the
  robot the reverse (when it connects to the emulator). A certificate of an admitted role under another
  common name gets nothing.

TLS and ACLs are per hop; commands are also signed end to end (:mod:`shared.command_auth`).

When authentication fails Zenoh reports only "Unable to connect" (client) or nothing (the listening side logs
the reason): :func:`open_secure_session` adds a list of what to check, with what it can check itself
(certificate chain up to the root, role, usages, validity, key match, trust files, the connect address among
the server certificates' names) done first by :meth:`SecureDeployment.preflight`.
"""

from __future__ import annotations

import dataclasses
import datetime as dt
import ipaddress
import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal, Mapping, Sequence

import zenoh
from cryptography import x509
from cryptography.exceptions import InvalidSignature
from cryptography.hazmat.primitives import serialization
from cryptography.x509 import verification
from cryptography.x509.oid import NameOID

from shared.certs import DEPLOYMENT_VERSION, SIDE_ROLE, role_of_ca
from shared.command_auth import CommandSigner, CommandVerifier, Keyring, SigningKey
from shared.errors import ConfigError, TransportError
from shared.keys import Keys
from shared.transport import Mode, TransportConfig, open_session

__all__ = [
    "Side",
    "SIDES",
    "Direction",
    "SECURE_PROTOCOLS",
    "TrustFile",
    "SecureDeployment",
    "access_control_block",
    "tls_block",
    "secure_transport",
    "open_secure_session",
    "connect_failure_help",
    "silence_help",
]

#: which hop a session is: the robot station, the operator station, one of the emulator's two sessions, or a
#: standalone router on the robot host (e.g. zenohd) that the robot station joins as a client
Side = Literal["robot", "operator", "emulator_operator_side", "emulator_robot_side", "router"]
SIDES: tuple[str, ...] = ("robot", "operator", "emulator_operator_side", "emulator_robot_side", "router")
#: the only link protocols a secure session accepts
SECURE_PROTOCOLS: tuple[str, ...] = ("tls", "quic")

_ROLE_OF_SIDE: Mapping[str, str] = SIDE_ROLE
#: a session either listens (router) or connects (client)
Direction = Literal["listen", "connect"]


def _load_cert(path: Path) -> x509.Certificate:
    try:
        return x509.load_pem_x509_certificate(path.read_bytes())
    except ValueError as e:
        raise ConfigError(f"{path} is not a PEM certificate: {e}") from e


def _load_certs(path: Path) -> list[x509.Certificate]:
    try:
        return x509.load_pem_x509_certificates(path.read_bytes())
    except ValueError as e:
        raise ConfigError(f"{path} is not a file of PEM certificates ({e}): copy this host's folder again") from e


def _subject(host: str) -> verification.Subject:
    try:
        return verification.IPAddress(ipaddress.ip_address(host))
    except ValueError:
        return verification.DNSName(host)


_RERUN = ("run `teleop certs` again (same names and --host options) and copy each host its new folder: a "
          "folder of the new run works only with folders of the same run")  # fmt: skip


@dataclass(frozen=True)
class TrustFile:
    """The trust file of one session: who it accepts as its TLS peer.

    Attributes:
        path: the PEM bundle (Zenoh's ``root_ca_certificate``): the intermediate CAs of ``peer_roles``.
        peer_roles: the roles whose certificates the session accepts.
    """

    path: Path
    peer_roles: tuple[str, ...]


def _cn(cert: x509.Certificate) -> str:
    attrs = cert.subject.get_attributes_for_oid(NameOID.COMMON_NAME)
    return str(attrs[0].value) if attrs else ""


@dataclass(frozen=True)
class SecureDeployment:
    """One hop's deployment folder (written by ``teleop certs``), read and checked.

    Attributes:
        directory: the folder.
        role: "robot", "operator", "emulator" (or an extra name): the folder, and which sides may use it.
        common_name: this hop's certificate common name.
        robot_id: the robot whose keys the ACLs open.
        common_names: role -> common name of every hop ("emulator" may be None).
        hosts: the addresses and names in the server certificates (where the robot and emulator are reached).
        ca_file: the root CA certificate (for the chain checks and the fingerprint; no session trusts it).
        cert_file: this hop's certificate followed by its role's intermediate CA.
        key_file: this hop's private key.
        certificate_role: the role the certificate was issued for (``extra`` for an extra certificate).
        server_hosts: server role -> the names in its certificate.
        sessions: (side, direction) -> the trust file of each session this folder is for.
    """

    directory: Path
    role: str
    common_name: str
    robot_id: str
    common_names: Mapping[str, str | None]
    hosts: tuple[str, ...]
    ca_file: Path
    cert_file: Path
    key_file: Path
    certificate_role: str = ""
    server_hosts: Mapping[str, tuple[str, ...]] = dataclasses.field(default_factory=dict)
    sessions: Mapping[tuple[str, str], TrustFile] = dataclasses.field(default_factory=dict)

    @classmethod
    def load(cls, directory: str | Path) -> "SecureDeployment":
        """Read ``directory/deployment.json`` and check the files it needs exist.

        Raises:
            ConfigError: with what is missing and how to create it.
        """
        d = Path(directory).resolve()  # Zenoh resolves file paths against its working directory
        manifest = d / "deployment.json"
        if not manifest.is_file():
            raise ConfigError(
                f"{d} is not a deployment folder (no deployment.json): create one with `teleop certs --out DIR` "
                "and pass DIR/<role> (robot, operator or emulator) to --secure"
            )
        try:
            m = json.loads(manifest.read_text())
        except ValueError as e:
            raise ConfigError(f"{manifest} is malformed ({e!r}): recreate the deployment with `teleop certs`") from e
        version = m.get("version") if isinstance(m, dict) else None
        if version != DEPLOYMENT_VERSION:
            raise ConfigError(
                f"{d} was written by another version of `teleop certs` (deployment version {version!r}; this one "
                f"needs {DEPLOYMENT_VERSION}, where every certificate is bound to its role and each session trusts "
                f"only the roles it expects as peers): {_RERUN}"
            )
        try:
            dep = cls(
                directory=d,
                role=str(m["role"]),
                common_name=str(m["common_name"]),
                robot_id=str(m["robot_id"]),
                common_names={k: (None if v is None else str(v)) for k, v in dict(m["common_names"]).items()},
                hosts=tuple(str(h) for h in m.get("hosts", ())),
                ca_file=d / "ca.pem",
                cert_file=d / "cert.pem",
                key_file=d / "key.pem",
                certificate_role=str(m["certificate_role"]),
                server_hosts={str(r): tuple(str(h) for h in hs) for r, hs in dict(m["server_hosts"]).items()},
                sessions={(str(x["side"]), str(x["direction"])): TrustFile(d / str(x["trust_file"]),
                                                                          tuple(str(r) for r in x["peer_roles"]))
                          for x in m["sessions"]},  # fmt: skip
            )
        except (ValueError, KeyError, TypeError, AttributeError) as e:
            raise ConfigError(f"{manifest} is malformed ({e!r}): recreate the deployment with `teleop certs`") from e
        for f in (dep.ca_file, dep.cert_file, dep.key_file, *(t.path for t in dep.sessions.values())):
            if not f.is_file():
                raise ConfigError(f"{f} is missing: copy the whole {d.name}/ folder written by `teleop certs`")
        return dep

    def trust(self, side: str, direction: str) -> TrustFile:
        """The trust file of this folder's session ``side`` that listens or connects (``direction``).

        Raises:
            ConfigError: this folder has no such session, saying which way round the hop works.
        """
        t = self.sessions.get((side, direction))
        if t is not None:
            return t
        if side == "operator" and direction == "listen":
            hint = ("the operator's certificate has no server use: the operator connects (--connect tls/HOST:PORT) "
                    "to the emulator or to the robot, which listen")  # fmt: skip
        elif side == "emulator_operator_side" and direction == "connect":
            hint = "the emulator's operator side listens (--operator-listen tls/HOST:PORT) and the operator connects to it"
        else:
            have = ", ".join(f"{s} {d}" for s, d in self.sessions) or "none"
            hint = f"this folder is for these sessions only: {have}"
        raise ConfigError(f"{self.directory} (role {self.role!r}) has no session for the {side.replace('_', ' ')} to "
                          f"{direction}: {hint}")  # fmt: skip

    def preflight(self, *, now: dt.datetime) -> None:
        """Check locally what would otherwise show up only as a refused connection.

        The certificate is issued by this folder's role's intermediate CA, itself issued by ``ca.pem`` (the
        root); both are valid at ``now``; the certificate carries the expected common name and the usage every
        session of the folder needs (checked as the peers check it: the role's CA as the only trust anchor,
        with ``cryptography``'s verifier); the private key belongs to it; each trust file holds exactly the
        intermediates of its session's peer roles, issued by the same root, and not the root itself.

        Raises:
            ConfigError: naming the problem and the fix.
        """
        root = _load_cert(self.ca_file)
        chain = _load_certs(self.cert_file)
        if len(chain) != 2:
            raise ConfigError(
                f"{self.cert_file} holds {len(chain)} certificate(s); it must hold this hop's certificate followed by "
                f"its role's CA: {_RERUN}"
            )
        cert, role_ca = chain

        def issued_by(child: x509.Certificate, parent: x509.Certificate, what: str, parent_path: Path) -> None:
            try:
                child.verify_directly_issued_by(parent)
            except (InvalidSignature, ValueError, TypeError) as e:
                raise ConfigError(
                    f"{what} in {self.cert_file} was not issued by {parent_path} ({e.__class__.__name__}): every "
                    "hop needs the files of one `teleop certs` run; copy this host's folder again"
                ) from e

        issued_by(role_ca, root, f"the role CA {_cn(role_ca)!r}", self.ca_file)
        issued_by(cert, role_ca, "the certificate", self.cert_file)
        if role_of_ca(role_ca) != self.certificate_role:
            raise ConfigError(
                f"{self.cert_file} was issued by the CA of the {role_of_ca(role_ca)!r} role, deployment.json says "
                f"{self.certificate_role!r}: copy this host's folder again (cert.pem, key.pem and deployment.json together)"
            )
        for c, what in ((cert, self.cert_file), (role_ca, f"the role CA in {self.cert_file}")):
            if not c.not_valid_before_utc <= now <= c.not_valid_after_utc:
                raise ConfigError(
                    f"{what} is valid from {c.not_valid_before_utc:%Y-%m-%d %H:%M} to "
                    f"{c.not_valid_after_utc:%Y-%m-%d %H:%M} UTC, not now ({now:%Y-%m-%d %H:%M} UTC): check this "
                    "host's clock, or issue new certificates with `teleop certs`"
                )
        if _cn(cert) != self.common_name:
            raise ConfigError(f"{self.cert_file} has common name {_cn(cert)!r}, deployment.json says {self.common_name!r}")
        try:
            key = serialization.load_pem_private_key(self.key_file.read_bytes(), password=None)
        except (ValueError, TypeError) as e:
            raise ConfigError(f"{self.key_file} is not an unencrypted PEM private key: {e}") from e
        pub = serialization.PublicFormat.SubjectPublicKeyInfo
        if key.public_key().public_bytes(serialization.Encoding.PEM, pub) != cert.public_key().public_bytes(
            serialization.Encoding.PEM, pub
        ):
            raise ConfigError(f"{self.key_file} is not the key of {self.cert_file}: copy both from the same folder")
        policy = verification.PolicyBuilder().store(verification.Store([role_ca])).time(now)
        for (side, direction), trust in self.sessions.items():
            names = self.server_hosts.get(self.certificate_role, ())
            try:
                if direction == "listen":
                    if not names:
                        raise ValueError(f"a {self.certificate_role!r} certificate has no server use")
                    for host in names:
                        policy.build_server_verifier(_subject(host)).verify(cert, [])
                else:
                    policy.build_client_verifier().verify(cert, [])
            except (verification.VerificationError, ValueError) as e:
                raise ConfigError(
                    f"{self.cert_file} cannot {direction} as the {side.replace('_', ' ')} ({e}): {_RERUN}"
                ) from e
            self._check_trust_file(trust, root)

    def _check_trust_file(self, trust: TrustFile, root: x509.Certificate) -> None:
        """A trust file holds exactly the intermediates of its peer roles, issued by ``root``, never the root."""
        roles: list[str | None] = []
        for c in _load_certs(trust.path):
            if c == root or c.issuer == c.subject:
                raise ConfigError(
                    f"{trust.path} holds a root CA ({_cn(c)!r}): a session trusting the root would accept every "
                    f"certificate of the deployment in any role; restore the file from `teleop certs` (it holds the "
                    f"CAs of the roles {list(trust.peer_roles)} only)"
                )
            try:
                c.verify_directly_issued_by(root)
            except (InvalidSignature, ValueError, TypeError) as e:
                raise ConfigError(
                    f"{trust.path} holds {_cn(c)!r}, which was not issued by {self.ca_file}: every hop needs the "
                    "files of one `teleop certs` run; copy this host's folder again"
                ) from e
            roles.append(role_of_ca(c))
        if sorted(r or "" for r in roles) != sorted(trust.peer_roles):
            raise ConfigError(
                f"{trust.path} trusts the roles {roles}, deployment.json says {list(trust.peer_roles)}: restore the "
                "folder written by `teleop certs`"
            )

    def ca_fingerprint(self) -> str:
        """SHA-256 fingerprint of the CA certificate (compare it across hosts: it must be the same everywhere)."""
        from cryptography.hazmat.primitives import hashes

        return _load_cert(self.ca_file).fingerprint(hashes.SHA256()).hex(":")[:47]

    def signer(self) -> CommandSigner:
        """The operator's command signer (``signing-key.pem``; operator folder only)."""
        path = self.directory / "signing-key.pem"
        if not path.is_file():
            raise ConfigError(f"{path} is missing: only the operator folder written by `teleop certs` holds the signing key")
        return CommandSigner(SigningKey.from_pem(path.read_bytes()), robot_id=self.robot_id)

    def keyring(self) -> Keyring:
        """The trusted operator keys (``trusted-operators/*.pub.pem``; robot folder only)."""
        folder = self.directory / "trusted-operators"
        pems = {p.name[: -len(".pub.pem")]: p.read_bytes() for p in sorted(folder.glob("*.pub.pem"))} if folder.is_dir() else {}
        if not pems:
            raise ConfigError(f"no trusted operator keys in {folder}: copy the robot folder written by `teleop certs`")
        return Keyring.from_pems(pems)

    def verifier(self, *, window_size: int = 1024) -> CommandVerifier:
        """A command verifier for this robot (signatures required)."""
        return CommandVerifier(self.keyring(), robot_id=self.robot_id, window_size=window_size)


# ---------------------------------------------------------------------------------------------- settings
def tls_block(dep: SecureDeployment, side: Side, direction: Direction) -> dict[str, Any]:
    """The ``transport/link/tls`` block of one session: its trust file (the intermediates of the roles it accepts
    as peers), this hop's certificate chain and key for listening or for connecting, mTLS, name check."""
    return {
        "root_ca_certificate": str(dep.trust(side, direction).path),
        f"{direction}_certificate": str(dep.cert_file),
        f"{direction}_private_key": str(dep.key_file),
        "enable_mtls": True,
        "verify_name_on_connect": True,
    }


def _directional_keys(keys: Keys) -> tuple[list[str], list[str]]:
    """(operator -> robot keys, robot -> operator keys)."""
    up = [keys.command, keys.estop, keys.clock_pong, keys.announce_operator]
    down = [keys.video_all, keys.telemetry, keys.clock_ping, keys.announce_robot]
    return up, down


def access_control_block(
    keys: Keys, *, operator_side: Sequence[str] = (), robot_side: Sequence[str] = (), emulator_keys: bool = False
) -> dict[str, Any]:
    """A deny-by-default ``access_control`` block for a listening session.

    Args:
        keys: the robot's keys.
        operator_side: common names of the neighbours that speak for the operator (the operator, or the
            emulator forwarding for it): they may put operator -> robot keys and receive robot -> operator keys.
        robot_side: common names of the neighbours that speak for the robot: the reverse.
        emulator_keys: also let the operator side switch the emulator's profile and read its statistics.

    Declaring subscribers is allowed on the whole teleoperation space in both directions (it moves no data,
    and the emulator subscribes to all of it); every ``put`` is allowed only in its own direction. Presence
    tokens likewise: either side may watch both liveliness keys, but declares only its own side's token.
    """
    if not operator_side and not robot_side:
        raise ConfigError("an access-control block needs at least one allowed neighbour (Zenoh refuses empty subjects)")
    up, down = _directional_keys(keys)
    netem = [keys.netem_control, keys.netem_stats] if emulator_keys else []
    rules: list[dict[str, Any]] = [
        {"id": "declare_subscribers", "permission": "allow", "flows": ["ingress", "egress"],
         "messages": ["declare_subscriber"], "key_exprs": [keys.teleop_space, *([f"{keys.base}/netem/*"] if netem else [])]},
        {"id": "put_operator_to_robot", "permission": "allow", "flows": ["ingress"], "messages": ["put"],
         "key_exprs": up + ([keys.netem_control] if netem else [])},
        {"id": "get_robot_to_operator", "permission": "allow", "flows": ["egress"], "messages": ["put"],
         "key_exprs": down + ([keys.netem_stats] if netem else [])},
        {"id": "put_robot_to_operator", "permission": "allow", "flows": ["ingress"], "messages": ["put"], "key_exprs": down},
        {"id": "get_operator_to_robot", "permission": "allow", "flows": ["egress"], "messages": ["put"], "key_exprs": up},
        # presence (shared.presence): watch both tokens; declare only one's own side's token, receive the other's
        {"id": "watch_presence", "permission": "allow", "flows": ["ingress", "egress"],
         "messages": ["declare_liveliness_subscriber", "liveliness_query", "reply"],
         "key_exprs": [keys.liveliness_operator, keys.liveliness_robot]},
        {"id": "token_operator", "permission": "allow", "flows": ["ingress"], "messages": ["liveliness_token"],
         "key_exprs": [keys.liveliness_operator]},
        {"id": "see_token_robot", "permission": "allow", "flows": ["egress"], "messages": ["liveliness_token"],
         "key_exprs": [keys.liveliness_robot]},
        {"id": "token_robot", "permission": "allow", "flows": ["ingress"], "messages": ["liveliness_token"],
         "key_exprs": [keys.liveliness_robot]},
        {"id": "see_token_operator", "permission": "allow", "flows": ["egress"], "messages": ["liveliness_token"],
         "key_exprs": [keys.liveliness_operator]},
    ]  # fmt: skip
    subjects: list[dict[str, Any]] = []
    policies: list[dict[str, Any]] = []
    if operator_side:
        subjects.append({"id": "operator_side", "cert_common_names": list(operator_side)})
        policies.append({"id": "operator_side", "subjects": ["operator_side"],
                         "rules": ["declare_subscribers", "put_operator_to_robot", "get_robot_to_operator",
                                   "watch_presence", "token_operator", "see_token_robot"]})  # fmt: skip
    if robot_side:
        subjects.append({"id": "robot_side", "cert_common_names": list(robot_side)})
        policies.append({"id": "robot_side", "subjects": ["robot_side"],
                         "rules": ["declare_subscribers", "put_robot_to_operator", "get_operator_to_robot",
                                   "watch_presence", "token_robot", "see_token_operator"]})  # fmt: skip
    return {"enabled": True, "default_permission": "deny", "rules": rules, "subjects": subjects, "policies": policies}


def _neighbours(dep: SecureDeployment, side: Side) -> tuple[list[str], list[str]]:
    """(operator-side, robot-side) common names a listening session of ``side`` accepts."""
    cn = dep.common_names
    op, robot, emu = cn.get("operator"), cn.get("robot"), cn.get("emulator")
    if side == "robot":
        return [c for c in (op, emu) if c], []
    if side == "router":
        return [c for c in (op, emu) if c], [c for c in (robot,) if c]
    if side == "emulator_operator_side":
        return [c for c in (op,) if c], []
    if side == "emulator_robot_side":
        return [], [c for c in (robot,) if c]
    raise ConfigError(f"the {side} never listens")  # refused earlier by SecureDeployment.trust


def secure_transport(dep: SecureDeployment, base: TransportConfig, *, side: Side) -> TransportConfig:
    """The secure version of ``base`` for one hop (see the module docstring).

    Args:
        dep: this hop's deployment folder.
        base: the plain settings (endpoints must already be ``tls/host:port`` or ``quic/host:port``).
        side: which hop this session is.

    Raises:
        ConfigError: a plain endpoint, scouting or shared memory asked for, a session that would both listen and
            connect, a side that does not work that way round (the operator never listens), or a folder of the
            wrong role.
    """
    if side not in SIDES:
        raise ConfigError(f"side {side!r} must be one of {SIDES}")
    if dep.role != _ROLE_OF_SIDE[side]:
        raise ConfigError(
            f"{dep.directory} is the {dep.role!r} folder; the {side.replace('_', ' ')} needs the "
            f"{_ROLE_OF_SIDE[side]!r} folder of the same `teleop certs` run"
        )
    plain = [ep for ep in base.listen + base.connect if ep.split("/", 1)[0] not in SECURE_PROTOCOLS]
    if plain:
        fixed = ", ".join("tls/" + ep.split("/", 1)[1] for ep in plain)
        raise ConfigError(f"secure mode accepts only tls/ or quic/ endpoints, got {plain}: use {fixed}")
    if not base.listen and not base.connect:
        raise ConfigError("secure mode needs static endpoints: give --listen or --connect (scouting stays off)")
    if base.multicast_scouting or base.gossip_scouting or base.shared_memory:
        raise ConfigError("secure mode keeps scouting and shared memory off (they would bypass the access control)")
    if base.listen and base.connect:
        raise ConfigError(
            f"a secure session either listens or connects, not both (got listen={list(base.listen)}, connect="
            f"{list(base.connect)}): its trust file admits one kind of peer; give only --listen or only --connect"
        )
    direction: Direction = "listen" if base.listen else "connect"
    mode: Mode = "router" if base.listen else "client"
    settings: list[tuple[str, str]] = [
        ("transport/link/protocols", json.dumps([p for p in SECURE_PROTOCOLS])),
        ("transport/link/tls", json.dumps(tls_block(dep, side, direction))),
    ]
    if base.listen:
        operator_side, robot_side = _neighbours(dep, side)
        acl = access_control_block(
            Keys(dep.robot_id), operator_side=operator_side, robot_side=robot_side,
            emulator_keys=side.startswith("emulator"),
        )  # fmt: skip
        settings.append(("access_control", json.dumps(acl)))
    return dataclasses.replace(base, mode=mode, extra_json5=tuple(base.extra_json5) + tuple(settings))


def _session_of(dep: SecureDeployment, cfg: TransportConfig) -> TrustFile | None:
    """The session of ``dep`` whose trust file ``cfg`` (an output of :func:`secure_transport`) uses."""
    tls = dict(cfg.extra_json5).get("transport/link/tls")
    path = json.loads(tls).get("root_ca_certificate") if tls else None
    return next((t for t in dep.sessions.values() if str(t.path) == path), None)


def connect_failure_help(dep: SecureDeployment, cfg: TransportConfig, error: BaseException) -> str:
    """What to check when a secure session could not be opened (Zenoh only says it could not connect)."""
    lines = [f"could not open a secure Zenoh session ({cfg.mode}, listen={list(cfg.listen)}, "
             f"connect={list(cfg.connect)}) as {dep.common_name!r}: {error}", "check, in order:"]  # fmt: skip
    n = 0

    def item(text: str) -> None:
        nonlocal n
        n += 1
        lines.append(f"  {n}. {text}")

    if cfg.connect:
        item("the router you connect to is running and listens on exactly that tls/ endpoint (a router refuses "
             "plain tcp/ links in secure mode, and a plain router refuses TLS)")  # fmt: skip
        session = _session_of(dep, cfg)
        peers = session.peer_roles if session else ()
        names = list(dict.fromkeys(h for r in peers for h in dep.server_hosts.get(r, ()))) or list(dep.hosts)
        hosts = {ep.split("/", 1)[1].rsplit(":", 1)[0].strip("[]") for ep in cfg.connect}
        missing = sorted(h for h in hosts if names and h not in names)
        if missing:
            whose = " or ".join(f"the {r}'s" for r in peers) or "the servers'"
            flags = " / ".join(f"--{r}-host" for r in peers if r in dep.server_hosts) or "--host"
            item(f"the address(es) {missing} are not among the names of {whose} certificate {names}: the TLS name "
                 f"check fails; re-run `teleop certs` with {flags} (or --host) for each address it is reached at")  # fmt: skip
        if peers:
            item(f"the server at that endpoint holds the certificate of a role this session accepts ({' or '.join(peers)}), "
                 "from its own folder: a certificate of any other role (the operator's, a spare, another hop's) is "
                 "refused at the handshake, whatever its names")  # fmt: skip
        item(f"both hosts use folders of the same `teleop certs` run: this host's root CA fingerprint is "
             f"{dep.ca_fingerprint()} (ca.pem); a certificate from another run is refused")  # fmt: skip
        item("the other side also runs with --secure (Zenoh sends no client certificate unless both sides enable "
             "mutual TLS), and its certificate and key are its own folder's")  # fmt: skip
        item(f"the router's access control lists this host's common name {dep.common_name!r} (literal match): it was "
             "written into the router's deployment.json by the same `teleop certs` run")  # fmt: skip
        item("the clocks of both hosts are right (a certificate not yet valid or expired is refused)")
        item("the router's log (run it with RUST_LOG=zenoh=debug) names the reason of a refused TLS handshake")
    else:
        item("the listen endpoint's port is free and its address exists on this host")
        item("the certificate files are readable (teleop certs makes key.pem mode 0600: run as the same user)")
    return "\n".join(lines)


def silence_help(dep: SecureDeployment, waited_s: float) -> str:
    """What to check when a secure session is connected but nothing arrives from the other station.

    A certificate of a role the router admits (issued by that role's CA) whose common name its access control
    does not list connects normally, and then every message to and from it is dropped silently: this is how
    that looks from the client. (A certificate of another role does not get this far: its handshake fails.)
    """
    other = "robot" if dep.role == "operator" else "operator"
    return (
        f"connected as {dep.common_name!r} but nothing from the {other} station for {waited_s:.0f} s; check: "
        f"1. the {other} station runs (and the emulator, if you connect through it); "
        f"2. the router's access control lists {dep.common_name!r}: its deployment.json must come from the same "
        f"`teleop certs` run (common names {dict(dep.common_names)}), the match is literal; "
        f"3. both stations use robot id {dep.robot_id!r} (--robot-id)"
    )


def open_secure_session(dep: SecureDeployment, cfg: TransportConfig, *, now: dt.datetime | None = None) -> zenoh.Session:
    """Check the deployment locally, then open the session; on failure raise a TransportError saying what to check.

    Args:
        dep: this hop's deployment folder.
        cfg: the output of :func:`secure_transport`.
        now: time for the certificate validity check (default: the system's UTC clock).
    """
    dep.preflight(now=now or dt.datetime.now(dt.timezone.utc))
    try:
        return open_session(cfg)
    except TransportError as e:
        raise TransportError(connect_failure_help(dep, cfg, e.__cause__ or e)) from e
