"""The fleet's certificates: one certificate authority (CA) per fleet, one certificate per process.

:func:`issue_fleet_certificates` writes into a folder (made private, mode 0700)::

    ca.pem                       the fleet's CA certificate (every process trusts it and nothing else)
    gate.pem, gate.key           the gate's (the zenoh router's) certificate and private key
    monitor.pem, monitor.key     the launcher's / operator's session
    agent-<i>.pem, agent-<i>.key one per vehicle id i

Private keys are written readable by their owner only (0600).  The CA's own private key is never written:
once the certificates are issued nobody, not even the operator, can issue another one that the fleet
trusts (a new member means issuing the fleet's certificates again).  Each certificate's subject common
name is its process's name (:data:`GATE`, :data:`MONITOR`, :func:`agent_name`): the router's access
control rules (:mod:`network.acl`) name their subjects by it.  The gate's certificate also carries the
router's IP addresses as subject alternative names (the clients verify the address they connect to);
127.0.0.1 by default.

Keys are ECDSA P-256, certificates signed with SHA-256, valid from five minutes ago for ``days`` days;
all the cryptography is the ``cryptography`` package's.  :func:`load_tls` checks one process's three
files before a session is opened (a clear :class:`TlsError` instead of zenoh's "Unable to connect").
"""

from __future__ import annotations

import datetime
import ipaddress
import os
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path

from cryptography import x509
from cryptography.hazmat.primitives import hashes, serialization
from cryptography.hazmat.primitives.asymmetric import ec
from cryptography.x509.oid import ExtendedKeyUsageOID, NameOID

from network.zenoh_config import ZenohTls

CA_FILE = "ca.pem"
GATE = "gate"
MONITOR = "monitor"
DEFAULT_DAYS = 30


class TlsError(ValueError):
    """A certificate or key file that cannot be used; the message names the file."""


def agent_name(vid: int) -> str:
    """The common name of vehicle ``vid``'s agent: ``agent-<vid>``."""
    return f"agent-{vid}"


@dataclass(frozen=True)
class TlsFiles:
    """One process's credentials: the fleet's CA certificate, its own certificate and private key."""

    ca: Path
    certificate: Path
    private_key: Path

    def zenoh(self) -> ZenohTls:
        return ZenohTls(str(self.ca), str(self.certificate), str(self.private_key))


def member_files(folder: str | os.PathLike, name: str) -> TlsFiles:
    """The files of member ``name`` in a folder written by :func:`issue_fleet_certificates`."""
    d = Path(folder)
    return TlsFiles(d / CA_FILE, d / f"{name}.pem", d / f"{name}.key")


def _name(cn: str) -> x509.Name:
    return x509.Name([x509.NameAttribute(NameOID.COMMON_NAME, cn)])


def _write(path: Path, data: bytes, mode: int) -> None:
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, mode)
    with os.fdopen(fd, "wb") as f:
        f.write(data)
    os.chmod(path, mode)  # an existing file keeps its mode through O_CREAT


def issue_fleet_certificates(
    folder: str | os.PathLike,
    ids: Iterable[int],
    gate_hosts: Sequence[str] = ("127.0.0.1",),
    days: float = DEFAULT_DAYS,
) -> dict[str, TlsFiles]:
    """A fresh CA and the certificates of the gate, the monitor and one agent per id (module docstring);
    returns each member's files by common name."""
    try:
        hosts = [ipaddress.ip_address(h) for h in gate_hosts]
    except ValueError as exc:
        raise TlsError(f"gate host: {exc} (an IP address the agents connect to)") from None
    d = Path(folder)
    d.mkdir(parents=True, exist_ok=True)
    os.chmod(d, 0o700)
    now = datetime.datetime.now(datetime.UTC)
    start, end = now - datetime.timedelta(minutes=5), now + datetime.timedelta(days=days)
    ca_key = ec.generate_private_key(ec.SECP256R1())
    ca_name = _name("etc-fleet CA")
    ca = (
        x509.CertificateBuilder()
        .subject_name(ca_name)
        .issuer_name(ca_name)
        .public_key(ca_key.public_key())
        .serial_number(x509.random_serial_number())
        .not_valid_before(start)
        .not_valid_after(end)
        .add_extension(x509.BasicConstraints(ca=True, path_length=0), critical=True)
        .add_extension(
            x509.KeyUsage(
                digital_signature=True,
                content_commitment=False,
                key_encipherment=False,
                data_encipherment=False,
                key_agreement=False,
                key_cert_sign=True,
                crl_sign=True,
                encipher_only=False,
                decipher_only=False,
            ),
            critical=True,
        )
        .sign(ca_key, hashes.SHA256())
    )
    _write(d / CA_FILE, ca.public_bytes(serialization.Encoding.PEM), 0o644)
    members = [GATE, MONITOR, *(agent_name(i) for i in ids)]
    out = {}
    for cn in members:
        key = ec.generate_private_key(ec.SECP256R1())
        b = (
            x509.CertificateBuilder()
            .subject_name(_name(cn))
            .issuer_name(ca_name)
            .public_key(key.public_key())
            .serial_number(x509.random_serial_number())
            .not_valid_before(start)
            .not_valid_after(end)
            .add_extension(x509.BasicConstraints(ca=False, path_length=None), critical=True)
            .add_extension(
                x509.ExtendedKeyUsage([ExtendedKeyUsageOID.SERVER_AUTH, ExtendedKeyUsageOID.CLIENT_AUTH]),
                critical=False,
            )
        )
        if cn == GATE:
            b = b.add_extension(
                x509.SubjectAlternativeName([x509.IPAddress(h) for h in hosts]), critical=False
            )
        cert = b.sign(ca_key, hashes.SHA256())
        files = member_files(d, cn)
        _write(files.certificate, cert.public_bytes(serialization.Encoding.PEM), 0o644)
        pem = key.private_bytes(
            serialization.Encoding.PEM, serialization.PrivateFormat.PKCS8, serialization.NoEncryption()
        )
        _write(files.private_key, pem, 0o600)
        out[cn] = files
    return out


def _read(path: Path, what: str) -> bytes:
    try:
        return Path(path).read_bytes()
    except OSError as exc:
        raise TlsError(f"{what} {str(path)!r}: {exc.strerror or exc}") from None


def load_tls(
    ca: str | os.PathLike, certificate: str | os.PathLike, private_key: str | os.PathLike
) -> TlsFiles:
    """``TlsFiles`` of three files, checked: the CA and the certificate parse as PEM certificates, the
    certificate was issued by the CA, the key parses as a PEM private key and matches the certificate."""
    f = TlsFiles(Path(ca), Path(certificate), Path(private_key))
    try:
        ca_cert = x509.load_pem_x509_certificate(_read(f.ca, "CA certificate"))
    except ValueError:
        raise TlsError(f"CA certificate {str(f.ca)!r}: not a PEM certificate") from None
    try:
        cert = x509.load_pem_x509_certificate(_read(f.certificate, "certificate"))
    except ValueError:
        raise TlsError(f"certificate {str(f.certificate)!r}: not a PEM certificate") from None
    try:
        key = serialization.load_pem_private_key(_read(f.private_key, "private key"), password=None)
    except (ValueError, TypeError):
        raise TlsError(f"private key {str(f.private_key)!r}: not an unencrypted PEM private key") from None
    try:
        cert.verify_directly_issued_by(ca_cert)
    except Exception:
        raise TlsError(f"certificate {str(f.certificate)!r} was not issued by CA {str(f.ca)!r}") from None
    if key.public_key() != cert.public_key():
        raise TlsError(f"private key {str(f.private_key)!r} does not match {str(f.certificate)!r}")
    return f


def common_name(certificate: str | os.PathLike) -> str:
    """The subject common name of a PEM certificate file."""
    cert = x509.load_pem_x509_certificate(_read(Path(certificate), "certificate"))
    names = cert.subject.get_attributes_for_oid(NameOID.COMMON_NAME)
    return str(names[0].value) if names else ""


def add_tls_arguments(parser, what: str = "this session") -> None:
    """``--tls-ca``, ``--tls-cert``, ``--tls-key``: the TLS files of ``what`` (all three or none)."""
    parser.add_argument("--tls-ca", type=Path, metavar="PEM", help="the fleet's CA certificate (zenoh TLS)")
    parser.add_argument("--tls-cert", type=Path, metavar="PEM", help=f"the certificate of {what}")
    parser.add_argument("--tls-key", type=Path, metavar="PEM", help=f"the private key of {what}")


def tls_from_args(args) -> TlsFiles | None:
    """The checked files of ``--tls-ca/--tls-cert/--tls-key`` (:func:`load_tls`), None when none is given;
    TlsError when only some are."""
    given = (args.tls_ca, args.tls_cert, args.tls_key)
    if all(g is None for g in given):
        return None
    if any(g is None for g in given):
        raise TlsError("--tls-ca, --tls-cert and --tls-key go together")
    return load_tls(*given)


def tls_argv(files: TlsFiles | None) -> list[str]:
    """The command line flags that give ``files`` to a child (nothing for None)."""
    if files is None:
        return []
    f = files
    return ["--tls-ca", str(f.ca), "--tls-cert", str(f.certificate), "--tls-key", str(f.private_key)]
