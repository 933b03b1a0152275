"""Certificates for a Zenoh network with mutual TLS: a certificate authority and one key and
certificate per identity, as ``balancebot certs`` writes them.

Every process of a secured network presents a certificate signed by the network's own CA, and
accepts only peers whose certificate that CA signed (``enable_mtls``). The router's access
control then knows each session by its certificate's common name: the identity's name.

Layout of the output folder (``configs/zenoh-secure/`` refers to it as ``certs/``):

- ``ca.pem``: the CA certificate, which every process needs to check the others;
- ``ca.key``: the CA's private key, needed only to issue more certificates (keep it off the
  robot);
- ``NAME.pem`` and ``NAME.key`` for each identity: its certificate and private key.

Keys are ECDSA P-256 (what rustls, under Zenoh, and every TLS stack accept), written in PKCS#8
and readable by their owner only (mode 0600). Only the router's certificate may serve (extended
key usage serverAuth, and clientAuth since a router connects to other routers): it names the
given hosts (DNS names or IP addresses) and ``localhost`` and ``127.0.0.1`` as subject
alternative names, so a client checking the router's name (``verify_name_on_connect``) accepts
it on any of them. Every other identity's certificate may only connect (clientAuth, and a
``urn:balancebot:identity:NAME`` subject alternative name instead of host names): a stolen robot
key cannot pose as the router toward teleop, the operator or the viewer. A folder that already
holds a CA keeps it: certificates issued before stay valid.
"""

from __future__ import annotations

import datetime as dt
import ipaddress
import os
import re
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

from cryptography import x509
from cryptography.hazmat.primitives import hashes, serialization
from cryptography.hazmat.primitives.asymmetric import ec
from cryptography.x509.oid import ExtendedKeyUsageOID, NameOID

from balancebot.errors import BalanceBotError, ErrorCode

IDENTITIES = ("router", "service", "controller", "teleop", "operator", "viewer", "mocap")
"""The identities of configs/zenoh-secure/, each a common name the router's rules know."""
SERVERS = ("router",)
"""The identities whose certificate may serve TLS (serverAuth, host names); the others only
connect (clientAuth)."""
LOOPBACK_HOSTS = ("localhost", "127.0.0.1")
CA_NAME = "balancebot CA"
CA_DAYS = 3650
"""Days a new CA is valid."""
DEFAULT_DAYS = 365
"""Days an identity's certificate is valid."""
BACKDATE = dt.timedelta(minutes=5)
"""How far before now a certificate's validity begins: room for clocks a little apart."""
_DNS_LABEL = re.compile(r"(?!-)[A-Za-z0-9-]{1,63}(?<!-)")
Key = ec.EllipticCurvePrivateKey
_BOTH_ENDS = [ExtendedKeyUsageOID.SERVER_AUTH, ExtendedKeyUsageOID.CLIENT_AUTH]
_CLIENT_ONLY = [ExtendedKeyUsageOID.CLIENT_AUTH]


@dataclass(frozen=True)
class Authority:
    """A CA: its private key and self-signed certificate."""

    key: Key
    certificate: x509.Certificate


@dataclass(frozen=True)
class Credential:
    """An identity's private key and the certificate the CA signed for it."""

    name: str
    key: Key
    certificate: x509.Certificate


def host_names(hosts: Sequence[str]) -> list[x509.GeneralName]:
    """Subject alternative names for ``hosts`` and the loopback names, without repeats.

    Raises BalanceBotError (field ``--host``) for a name that is neither an IP address nor a
    DNS name.
    """
    names: list[x509.GeneralName] = []
    for host in [*hosts, *LOOPBACK_HOSTS]:
        name = _general_name(host)
        if name not in names:
            names.append(name)
    return names


def _general_name(host: str) -> x509.GeneralName:
    try:
        return x509.IPAddress(ipaddress.ip_address(host))
    except ValueError:
        pass
    labels = host.rstrip(".").split(".")
    if len(host) > 253 or not all(_DNS_LABEL.fullmatch(label) for label in labels):
        raise BalanceBotError.of(
            ErrorCode.INVALID_REQUEST,
            f"{host!r} is neither an IP address nor a host name (letters, digits, '-' and '.')",
            "--host",
        )
    return x509.DNSName(host.rstrip(".").lower())


def identity_uri(name: str) -> x509.UniformResourceIdentifier:
    """``urn:balancebot:identity:NAME``: the one name a client-only certificate carries, no
    host a TLS client could check a server against."""
    return x509.UniformResourceIdentifier(f"urn:balancebot:identity:{name}")


def new_key() -> Key:
    return ec.generate_private_key(ec.SECP256R1())


def make_authority(now: dt.datetime, days: int = CA_DAYS, name: str = CA_NAME) -> Authority:
    """A new self-signed CA valid from ``now`` (less :data:`BACKDATE`) for ``days`` days."""
    key = new_key()
    subject = x509.Name([x509.NameAttribute(NameOID.COMMON_NAME, name)])
    public = key.public_key()
    certificate = (
        x509.CertificateBuilder()
        .subject_name(subject)
        .issuer_name(subject)
        .public_key(public)
        .serial_number(x509.random_serial_number())
        .not_valid_before(now - BACKDATE)
        .not_valid_after(now + dt.timedelta(days=days))
        .add_extension(x509.BasicConstraints(ca=True, path_length=0), critical=True)
        .add_extension(_key_usage(ca=True), critical=True)
        .add_extension(x509.SubjectKeyIdentifier.from_public_key(public), critical=False)
        .sign(key, hashes.SHA256())
    )
    return Authority(key, certificate)


def issue(
    authority: Authority,
    name: str,
    *,
    serves: Sequence[x509.GeneralName] = (),
    not_before: dt.datetime,
    not_after: dt.datetime,
) -> Credential:
    """A key and a certificate for the common name ``name``, signed by ``authority``.

    ``serves``: the host names a TLS server with this certificate is reached by (see
    :func:`host_names`); the certificate then may serve and connect. Empty (the default): it
    may only connect (clientAuth) and names no host, only :func:`identity_uri` (a client
    certificate's subject alternative name, which path validators such as webpki require).
    """
    key = new_key()
    public = key.public_key()
    issuer_key = authority.certificate.extensions.get_extension_for_class(
        x509.SubjectKeyIdentifier
    ).value
    builder = (
        x509.CertificateBuilder()
        .subject_name(x509.Name([x509.NameAttribute(NameOID.COMMON_NAME, name)]))
        .issuer_name(authority.certificate.subject)
        .public_key(public)
        .serial_number(x509.random_serial_number())
        .not_valid_before(not_before)
        .not_valid_after(not_after)
        .add_extension(x509.BasicConstraints(ca=False, path_length=None), critical=True)
        .add_extension(_key_usage(ca=False), critical=True)
        .add_extension(
            x509.ExtendedKeyUsage(_BOTH_ENDS if serves else _CLIENT_ONLY), critical=False
        )
        .add_extension(x509.SubjectKeyIdentifier.from_public_key(public), critical=False)
        .add_extension(
            x509.AuthorityKeyIdentifier.from_issuer_subject_key_identifier(issuer_key),
            critical=False,
        )
    )
    names = list(serves) if serves else [identity_uri(name)]
    builder = builder.add_extension(x509.SubjectAlternativeName(names), critical=False)
    return Credential(name, key, builder.sign(authority.key, hashes.SHA256()))


def _key_usage(*, ca: bool) -> x509.KeyUsage:
    return x509.KeyUsage(
        digital_signature=not ca,
        content_commitment=False,
        key_encipherment=False,
        data_encipherment=False,
        key_agreement=False,
        key_cert_sign=ca,
        crl_sign=ca,
        encipher_only=False,
        decipher_only=False,
    )


# ----- files -----------------------------------------------------------------------------------


def certificate_path(folder: Path, name: str) -> Path:
    return folder / f"{name}.pem"


def key_path(folder: Path, name: str) -> Path:
    return folder / f"{name}.key"


def write_credential(folder: Path, name: str, key: Key, certificate: x509.Certificate) -> None:
    """``NAME.key`` (mode 0600, written so before any byte of the key) and ``NAME.pem``."""
    key_bytes = key.private_bytes(
        serialization.Encoding.PEM,
        serialization.PrivateFormat.PKCS8,
        serialization.NoEncryption(),
    )
    _write_private(key_path(folder, name), key_bytes)
    certificate_path(folder, name).write_bytes(certificate.public_bytes(serialization.Encoding.PEM))


def _write_private(path: Path, data: bytes) -> None:
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
    try:
        os.fchmod(fd, 0o600)  # an existing file keeps its mode through O_CREAT
        os.write(fd, data)
    finally:
        os.close(fd)


def load_authority(folder: Path) -> Authority | None:
    """The CA of ``folder`` (``ca.key`` and ``ca.pem``), or None when it holds none."""
    key_file, cert_file = key_path(folder, "ca"), certificate_path(folder, "ca")
    if not (key_file.is_file() and cert_file.is_file()):
        return None
    try:
        key = serialization.load_pem_private_key(key_file.read_bytes(), password=None)
        certificate = x509.load_pem_x509_certificate(cert_file.read_bytes())
    except (ValueError, TypeError) as exc:
        raise BalanceBotError.of(
            ErrorCode.INVALID_REQUEST, f"cannot read the CA in {folder}: {exc}", "--out"
        ) from None
    if not isinstance(key, Key) or key.public_key() != certificate.public_key():
        raise BalanceBotError.of(
            ErrorCode.INVALID_REQUEST,
            f"{key_file} and {cert_file} are not the key and certificate of one CA",
            "--out",
        )
    return Authority(key, certificate)


def write_bundle(
    folder: Path,
    hosts: Sequence[str],
    *,
    now: dt.datetime,
    days: int = DEFAULT_DAYS,
    identities: Sequence[str] = IDENTITIES,
) -> dict:
    """The CA (kept if ``folder`` has one) and a credential per identity, written to ``folder``;
    returns what was written, for the command's output."""
    names = host_names(hosts)
    folder.mkdir(parents=True, exist_ok=True)
    authority = load_authority(folder)
    kept = authority is not None
    if authority is None:
        authority = make_authority(now)
        write_credential(folder, "ca", authority.key, authority.certificate)
    not_after = min(now + dt.timedelta(days=days), authority.certificate.not_valid_after_utc)
    written = []
    for name in identities:
        credential = issue(
            authority,
            name,
            serves=names if name in SERVERS else (),
            not_before=now - BACKDATE,
            not_after=not_after,
        )
        write_credential(folder, name, credential.key, credential.certificate)
        written.append(
            {
                "name": name,
                "certificate": str(certificate_path(folder, name)),
                "key": str(key_path(folder, name)),
                "not_after": not_after.isoformat(),
            }
        )
    return {
        "out": str(folder),
        "ca": {
            "certificate": str(certificate_path(folder, "ca")),
            "key": str(key_path(folder, "ca")),
            "kept": kept,
            "not_after": authority.certificate.not_valid_after_utc.isoformat(),
        },
        "hosts": [str(n.value) for n in names],
        "identities": written,
    }
