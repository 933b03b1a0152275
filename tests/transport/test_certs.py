"""``balancebot certs`` and its module: a CA and, for each identity, a key and a certificate
that an independent verifier (cryptography's X.509 path validation, the same rules as rustls'
webpki) accepts for the right names and uses, with keys only their owner can read.
"""

from __future__ import annotations

import datetime as dt
import ipaddress
import json
import stat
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


@pytest.mark.parametrize("host", ["laptop.local", "192.168.1.20", "localhost", "127.0.0.1"])
def test_the_certificates_serve_and_connect_for_every_host(bundle, host):
    folder, _ = bundle
    for name in certs.IDENTITIES:
        verify_as_server(folder, name, host)
        verify_as_client(folder, name)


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
    verify_as_server(tmp_path, "teleop", "robot.local")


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
    verify_as_server(out, "controller", "robot.local")
    assert main(["certs", "--out", str(out)]) == 0  # the text summary, all of them, same CA
    assert "kept the CA" in capsys.readouterr().out
    verify_as_client(out, "viewer")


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
