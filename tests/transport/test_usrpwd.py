"""The user-name-and-password alternative, configs/zenoh-secure/usrpwd/: credentials are checked
and the access-control rules are the TLS router's (test_access_control.py tests those in full).
"""

from __future__ import annotations

import json
import subprocess
import sys

import pytest
import zenoh
from secure_network import CMD_VEL, SECURE, Inbox, send
from zenoh_fixtures import loopback_endpoint

from balancebot.errors import BalanceBotError
from balancebot.transport import certs, zconfig

USRPWD = SECURE / "usrpwd"
REPO = SECURE.parents[1]


def access_control(path) -> dict:
    return json.loads(zenoh.Config.from_file(str(path)).get_json("access_control"))


def test_both_routers_have_the_same_rules_and_policies():
    tls, usrpwd = access_control(SECURE / "router.json5"), access_control(USRPWD / "router.json5")
    assert tls["enabled"] and usrpwd["enabled"]
    for part in ("default_permission", "rules", "policies"):
        assert tls[part] == usrpwd[part], part
    assert [s["id"] for s in tls["subjects"]] == [s["id"] for s in usrpwd["subjects"]]
    # Every subject is one identity, known by its certificate's common name or its user name.
    assert all(s["cert_common_names"] == [s["id"]] for s in tls["subjects"])
    assert all(s["usernames"] == [s["id"]] for s in usrpwd["subjects"])


def test_every_identity_has_its_files():
    subjects = [s["id"] for s in access_control(SECURE / "router.json5")["subjects"]]
    assert ["router", *subjects] == list(certs.IDENTITIES)
    users = [line.split(":")[0] for line in (USRPWD / "users.txt").read_text().splitlines()]
    assert users == subjects
    for who in subjects:
        for folder in (SECURE, USRPWD):
            zenoh.Config.from_file(str(folder / f"{who}.json5"))  # each one loads


@pytest.fixture(scope="module")
def usrpwd_router():
    """``balancebot router`` with the usrpwd sample, run from the repository root (its
    dictionary file's path is relative to it)."""
    endpoint = loopback_endpoint()
    command = [sys.executable, "-m", "balancebot.cli.main", "router", "--listen", endpoint]
    command += ["--zenoh-config", str(USRPWD / "router.json5")]
    proc = subprocess.Popen(
        command, cwd=REPO, stdin=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True
    )
    line = proc.stderr.readline()
    assert "routing on" in line, line + proc.stderr.read()
    yield endpoint
    proc.terminate()
    assert proc.wait(30) == 0
    proc.stderr.close()


def usrpwd_config(endpoint: str, who: str | None) -> zenoh.Config:
    path = None if who is None else USRPWD / f"{who}.json5"
    return zconfig.build_config(mode="client", connect=[endpoint], config_file=path)


@pytest.mark.parametrize("user, password", [(None, None), ("teleop", "wrong"), ("mallory", "x")])
def test_a_client_without_valid_credentials_is_refused(usrpwd_router, user, password):
    config = usrpwd_config(usrpwd_router, None)
    if user is not None:
        config.insert_json5("transport/auth/usrpwd/user", json.dumps(user))
        config.insert_json5("transport/auth/usrpwd/password", json.dumps(password))
    with pytest.raises(BalanceBotError) as caught:
        zconfig.open_session(config)
    assert "cannot open" in caught.value.message


def test_the_rules_apply_to_the_users(usrpwd_router):
    opened = {
        who: zenoh.open(usrpwd_config(usrpwd_router, who))
        for who in ("controller", "teleop", "operator")
    }
    inbox = Inbox(opened["controller"], CMD_VEL)
    try:
        inbox.deliver(opened["teleop"], CMD_VEL, "teleop")
        refused = send(opened["operator"], CMD_VEL, "operator")
        health = opened["operator"].get("balancebot/planner/health", timeout=2.0)
        list(health)  # the operator's link, drained: its put was handled before this ends
        inbox.deliver(opened["teleop"], CMD_VEL, "after")
        assert refused not in inbox.payloads
    finally:
        inbox.close()
        for session in opened.values():
            session.close()
