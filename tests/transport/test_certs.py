"""``balancebot certs`` and its module: a CA and, for each identity, a key and a certificate
that an independent verifier (cryptography's X.509 path validation, the same rules as rustls'
webpki) accepts for the right names and uses, with keys only their owner can read. Only the
router's certificate may serve; the others are refused as servers, also in a real TLS handshake
(OpenSSL, through Python's ``ssl``) on loopback.
"""

from __future__ import annotations

import datetime as dt
import ipaddress
import json
import socket
import ssl
import stat
import threading
from pathlib import Path

import pytest
from cryptography import x509
from cryptography.hazmat.primitives import serialization
from cryptography.x509.oid import NameOID
from cryptography.x509.verification import PolicyBuilder, Store, VerificationError

from balancebot.cli.main import main
from balancebot.transport import certs

NOW = dt.datetime.now(dt.UTC)


def load_certificate(path: Path) -> x509.Certificate:
    return x509.load_pem_x509_certificate(path.read_bytes())


def verify_as_server(folder: Path, name: str, host: str, at: dt.datetime | None = None) -> None:
    """Raises VerificationError unless ``name``'s certificate is good for a TLS server ``host``."""
    store = Store([load_certificate(folder / "ca.pem")])
    subject = (
        x509.IPAddress(ipaddress.ip_address(host)) if host[0].isdigit() else x509.DNSName(host)
    )
    at = at if at is not None else dt.datetime.now(dt.UTC)
    verifier = PolicyBuilder().store(store).time(at).build_server_verifier(subject)
    verifier.verify(load_certificate(folder / f"{name}.pem"), [])


def verify_as_client(folder: Path, name: str) -> None:
    store = Store([load_certificate(folder / "ca.pem")])
    verifier = PolicyBuilder().store(store).time(dt.datetime.now(dt.UTC)).build_client_verifier()
    verifier.verify(load_certificate(folder / f"{name}.pem"), [])


@pytest.fixture(scope="module")
def bundle(tmp_path_factory):
    folder = tmp_path_factory.mktemp("certs")
    written = certs.write_bundle(folder, ["laptop.local", "192.168.1.20"], now=NOW)
    return folder, written


def test_every_identity_gets_a_key_and_a_certificate_named_for_it(bundle):
    folder, written = bundle
    assert [i["name"] for i in written["identities"]] == list(certs.IDENTITIES)
    for name in certs.IDENTITIES:
        cert = load_certificate(folder / f"{name}.pem")
        assert cert.subject.get_attributes_for_oid(NameOID.COMMON_NAME)[0].value == name
        key = serialization.load_pem_private_key((folder / f"{name}.key").read_bytes(), None)
        assert key.public_key() == cert.public_key()


HOSTS = ["laptop.local", "192.168.1.20", "localhost", "127.0.0.1"]
CLIENTS = [name for name in certs.IDENTITIES if name not in certs.SERVERS]


@pytest.mark.parametrize("host", HOSTS)
def test_the_router_serves_for_every_host_and_everyone_connects(bundle, host):
    folder, _ = bundle
    verify_as_server(folder, "router", host)
    for name in certs.IDENTITIES:
        verify_as_client(folder, name)


@pytest.mark.parametrize("name", CLIENTS)
def test_no_certificate_but_the_routers_is_a_server_certificate(bundle, name):
    """The robot's (or any client's) key must not pose as the router (issue 23, item 7)."""
    folder, _ = bundle
    assert CLIENTS and certs.SERVERS == ("router",)
    cert = load_certificate(folder / f"{name}.pem")
    usages = cert.extensions.get_extension_for_class(x509.ExtendedKeyUsage).value
    assert list(usages) == [x509.oid.ExtendedKeyUsageOID.CLIENT_AUTH]
    names = cert.extensions.get_extension_for_class(x509.SubjectAlternativeName).value
    assert list(names) == [x509.UniformResourceIdentifier(f"urn:balancebot:identity:{name}")]
    for host in HOSTS:
        with pytest.raises(VerificationError):
            verify_as_server(folder, name, host)


def tls_handshake(folder: Path, server: str, client: str, host: str = "localhost") -> str:
    """A TLS 1.3 handshake on loopback, with mutual authentication against ``folder``'s CA:
    ``server``'s certificate serves, ``client``'s connects and checks the server's name
    ``host``. Returns the common name the server saw; raises ssl.SSLError from the client's
    side when it refuses the server."""
    serving = ssl.SSLContext(ssl.PROTOCOL_TLS_SERVER)
    serving.minimum_version = ssl.TLSVersion.TLSv1_3
    serving.load_cert_chain(folder / f"{server}.pem", folder / f"{server}.key")
    serving.load_verify_locations(folder / "ca.pem")
    serving.verify_mode = ssl.CERT_REQUIRED
    connecting = ssl.create_default_context(ssl.Purpose.SERVER_AUTH, cafile=folder / "ca.pem")
    connecting.load_cert_chain(folder / f"{client}.pem", folder / f"{client}.key")
    seen: list[str] = []
    with socket.create_server(("127.0.0.1", 0)) as listener:

        def serve() -> None:
            conn, _ = listener.accept()
            try:
                with serving.wrap_socket(conn, server_side=True) as tls:
                    subject = dict(item for rdn in tls.getpeercert()["subject"] for item in rdn)
                    seen.append(subject["commonName"])
                    tls.sendall(b"ok")
            except (ssl.SSLError, OSError):
                conn.close()  # the client refused us: its side raises

        thread = threading.Thread(target=serve, daemon=True)
        thread.start()
        port = listener.getsockname()[1]
        try:
            with (
                socket.create_connection(("127.0.0.1", port), timeout=10) as raw,
                connecting.wrap_socket(raw, server_hostname=host) as tls,
            ):
                assert tls.recv(2) == b"ok"
        finally:
            thread.join(10)
    return seen[0]


def test_the_router_passes_a_real_handshake(bundle):
    folder, _ = bundle
    assert tls_handshake(folder, "router", "teleop") == "teleop"
    assert tls_handshake(folder, "router", "viewer", host="laptop.local") == "viewer"


@pytest.mark.parametrize("impostor", ["controller", "teleop", "mocap"])
def test_a_client_certificate_posing_as_the_router_is_refused_in_a_handshake(bundle, impostor):
    folder, _ = bundle
    with pytest.raises(ssl.SSLCertVerificationError):
        tls_handshake(folder, impostor, "teleop")


def test_a_host_not_given_is_refused(bundle):
    folder, _ = bundle
    with pytest.raises(VerificationError):
        verify_as_server(folder, "router", "robot.local")


def test_a_certificate_is_refused_after_it_expires(bundle):
    folder, _ = bundle
    verify_as_server(folder, "router", "localhost", NOW + dt.timedelta(days=364))
    with pytest.raises(VerificationError):
        verify_as_server(folder, "router", "localhost", NOW + dt.timedelta(days=366))


def test_only_their_owner_may_read_the_keys(bundle):
    folder, _ = bundle
    for name in ("ca", *certs.IDENTITIES):
        assert stat.S_IMODE((folder / f"{name}.key").stat().st_mode) == 0o600, name
        assert stat.S_IMODE((folder / f"{name}.pem").stat().st_mode) & 0o044, name


def test_an_existing_ca_is_kept_and_its_certificates_stay_valid(tmp_path):
    certs.write_bundle(tmp_path, [], now=NOW)
    ca, old = (tmp_path / "ca.pem").read_bytes(), (tmp_path / "teleop.pem").read_bytes()
    (tmp_path / "teleop.key").chmod(0o644)  # a key file made readable: rewritten at 0600
    written = certs.write_bundle(tmp_path, ["robot.local"], now=NOW)
    assert written["ca"]["kept"] and (tmp_path / "ca.pem").read_bytes() == ca
    assert (tmp_path / "teleop.pem").read_bytes() != old
    assert stat.S_IMODE((tmp_path / "teleop.key").stat().st_mode) == 0o600
    (tmp_path / "old.pem").write_bytes(old)
    verify_as_client(tmp_path, "old")
    verify_as_server(tmp_path, "router", "robot.local")


def test_an_identity_never_outlives_its_ca(tmp_path):
    written = certs.write_bundle(tmp_path, [], now=NOW, days=certs.CA_DAYS + 100)
    ca = load_certificate(tmp_path / "ca.pem")
    for name in certs.IDENTITIES:
        assert load_certificate(tmp_path / f"{name}.pem").not_valid_after_utc <= (
            ca.not_valid_after_utc
        )
    assert written["identities"][0]["not_after"] == ca.not_valid_after_utc.isoformat()


# --- the command ------------------------------------------------------------------------------


def test_the_command_writes_the_identities_asked_for(tmp_path, capsys):
    out = tmp_path / "certs"
    argv = ["certs", "--out", str(out), "--host", "robot.local", "--identity", "controller"]
    assert main([*argv, "--identity", "controller", "--json"]) == 0
    result = json.loads(capsys.readouterr().out)
    assert result["ok"] and [i["name"] for i in result["identities"]] == ["controller"]
    assert sorted(p.name for p in out.iterdir()) == [
        "ca.key",
        "ca.pem",
        "controller.key",
        "controller.pem",
    ]
    verify_as_client(out, "controller")
    with pytest.raises(VerificationError):
        verify_as_server(out, "controller", "robot.local")
    assert main(["certs", "--out", str(out)]) == 0  # the text summary, all of them, same CA
    assert "kept the CA" in capsys.readouterr().out
    verify_as_client(out, "viewer")
    verify_as_server(out, "router", "localhost")


@pytest.mark.parametrize(
    "args, field",
    [
        (["--host", "not a host"], "--host"),
        (["--host=-bad-.local"], "--host"),
        (["--host", "under_score.local"], "--host"),
        (["--days", "0"], "--days"),
        (["--identity", "mallory"], "--identity"),  # argparse names the option
    ],
)
def test_bad_input_is_refused_with_the_field(tmp_path, capsys, args, field):
    assert main(["certs", "--out", str(tmp_path / "c"), *args, "--json"]) == 2
    error = json.loads(capsys.readouterr().out)["error"]
    assert error["code"] == "INVALID_REQUEST" and error["field"] == field
    assert not (tmp_path / "c").exists() or not any((tmp_path / "c").iterdir())


def test_an_out_that_is_a_file_or_a_broken_ca_is_refused(tmp_path, capsys):
    (tmp_path / "file").write_text("x")
    assert main(["certs", "--out", str(tmp_path / "file")]) == 2
    broken = tmp_path / "broken"
    broken.mkdir()
    (broken / "ca.key").write_text("not a key")
    (broken / "ca.pem").write_text("not a certificate")
    assert main(["certs", "--out", str(broken), "--json"]) == 2
    assert json.loads(capsys.readouterr().out.splitlines()[-1])["error"]["field"] == "--out"
