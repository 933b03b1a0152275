"""The secured Zenoh network of configs/zenoh-secure/: usrpwd authentication and access control.

A real ``balancebot router`` runs the sample router config (on a loopback port chosen at run
time) and a real ``balancebot serve`` joins it as the ``service`` identity; the other identities
are Zenoh sessions of this process opened with the sample configs. Every "denied" claim has a
positive control on the same path: an authorised message that does arrive, waited for, after
which the observer drains its link with a round trip through the router (a health query). A
message the router had let through would have arrived before the answer, so none is missed by
looking too early, and nothing is slept for.
"""

from __future__ import annotations

import itertools
import json
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import pytest
import zenoh
from zenoh_fixtures import TESTS_DIR, _env, loopback_endpoint

from balancebot.cli.main import main
from balancebot.errors import BalanceBotError
from balancebot.planner_service.service import wire
from balancebot.planner_service.service.client import NoReply, PlannerClient
from balancebot.transport import zconfig

REPO = TESTS_DIR.parent
SECURE = REPO / "configs" / "zenoh-secure"
NS = "balancebot"  # the namespace the sample access-control rules are written for
WAIT_S = 60.0
RETRY_S = 0.2
"""Seconds a positive control waits for one put before it sends the next."""
CMD_VEL, ESTOP, TELEMETRY = (f"{NS}/robot/{k}" for k in ("cmd_vel", "estop", "telemetry"))


def send(session: zenoh.Session, key: str, tag: str) -> bytes:
    payload = json.dumps({"version": 1, "linear": 0.0, "angular": 0.0, "tag": tag}).encode()
    # BLOCK: a put's default congestion control drops it after 1 ms of a full queue, which a
    # loaded CI machine reached once - a positive control lost looks like a denial.
    session.put(key, payload, congestion_control=zenoh.CongestionControl.BLOCK)
    return payload


def identity_config(endpoint: str, who: str | None, mode: str = "client") -> zenoh.Config:
    """The sample config of ``who`` (None: no credentials at all) pointed at ``endpoint``."""
    path = None if who is None else SECURE / f"{who}.json5"
    return zconfig.build_config(mode=mode, connect=[endpoint], config_file=path)


class Inbox:
    """What one subscriber received: payloads in order, and a condition to wait on."""

    def __init__(self, session: zenoh.Session, key: str):
        self.payloads: list[bytes] = []
        self._cond = threading.Condition()
        self._sub = session.declare_subscriber(key, self._on)

    def _on(self, sample: zenoh.Sample) -> None:
        with self._cond:
            self.payloads.append(sample.payload.to_bytes())
            self._cond.notify_all()

    def wait_until(self, predicate, timeout: float = WAIT_S) -> bool:
        """True once ``predicate(payloads)`` holds; False after ``timeout`` seconds."""
        with self._cond:
            return self._cond.wait_for(lambda: predicate(self.payloads), timeout)

    def deliver(self, session: zenoh.Session, key: str, tag: str) -> bytes:
        """Put from ``session`` until one arrives here (a put sent before the router knew of
        this subscriber is lost, and that is no denial); the payload that arrived."""
        deadline = time.monotonic() + WAIT_S
        for attempt in itertools.count():
            payload = send(session, key, f"{tag}-{attempt}")
            if self.wait_until(lambda payloads, p=payload: p in payloads, RETRY_S):
                return payload
            assert time.monotonic() < deadline, f"nothing from {tag} arrived on {key}"
        raise AssertionError("unreachable")

    def close(self) -> None:
        self._sub.undeclare()


@pytest.fixture(scope="module")
def secure_router():
    """``balancebot router`` with the sample router config, on a free loopback port."""
    endpoint = loopback_endpoint()
    command = [sys.executable, "-m", "balancebot.cli.main", "router"]
    command += ["--zenoh-config", str(SECURE / "router.json5"), "--listen", endpoint]
    # The dictionary file's path in the sample is relative to the repository root.
    proc = subprocess.Popen(
        command, cwd=REPO, stdin=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True
    )
    line = proc.stderr.readline()
    assert "routing on" in line, line + proc.stderr.read()
    yield endpoint
    proc.terminate()
    assert proc.wait(30) == 0
    proc.stderr.close()


@pytest.fixture(scope="module")
def sessions(secure_router):
    """One open session per identity of the sample configs, in client mode."""
    opened = {
        who: zenoh.open(identity_config(secure_router, who))
        for who in ("service", "controller", "teleop", "operator")
    }
    yield opened
    for session in opened.values():
        session.close()


@pytest.fixture(scope="module")
def secure_service(secure_router, sessions):
    """``balancebot serve`` as the ``service`` identity; yields the operator's health of it."""
    log = Path(tempfile.mkstemp(prefix="secure-serve-", suffix=".log")[1])
    command = [sys.executable, "-m", "balancebot.cli.main", "serve", "--mode", "client"]
    command += ["--zenoh-config", str(SECURE / "service.json5"), "--connect", secure_router]
    command += ["--workers", "1", "--plan-function", "fake_planners:plan", "--namespace", NS]
    with log.open("wb") as err:
        proc = subprocess.Popen(command, stdin=subprocess.DEVNULL, stderr=err, env=_env())
    client = PlannerClient(sessions["operator"], NS)
    try:
        found = client.wait_for_service(1, WAIT_S)
    except BalanceBotError:
        proc.kill()
        raise AssertionError(f"the secure service did not start:\n{log.read_text()}") from None
    yield next(h for h in found if h["pid"] == proc.pid)
    client.close()
    proc.terminate()
    assert proc.wait(30) == 0, log.read_text()


class Net:
    """The identities' sessions, the controller's and the viewers' subscribers (each already
    hearing its authorised publishers), and the round trips that order the checks."""

    def __init__(self, endpoint: str, sessions: dict[str, zenoh.Session]):
        self.endpoint = endpoint
        self.sessions = sessions
        self.inbox = {
            ("controller", CMD_VEL): Inbox(sessions["controller"], CMD_VEL),
            ("controller", ESTOP): Inbox(sessions["controller"], ESTOP),
            ("operator", TELEMETRY): Inbox(sessions["operator"], TELEMETRY),
            ("teleop", TELEMETRY): Inbox(sessions["teleop"], TELEMETRY),
        }
        for (_, key), inbox in self.inbox.items():
            publishers = {CMD_VEL: ["teleop"], ESTOP: ["teleop", "operator"]}.get(
                key, ["controller"]
            )
            for who in publishers:
                inbox.deliver(sessions[who], key, f"prime-{who}")

    def settle(self, who: str) -> None:
        """Return once the router has handled everything ``who`` sent before: something ``who``
        may send, sent now and seen arrive (one link, in order)."""
        if who == "teleop":
            self.inbox["controller", CMD_VEL].deliver(self.sessions[who], CMD_VEL, "settle")
        elif who == "service":
            self.answer(who)
        else:
            health = self.sessions[who].get(f"{NS}/planner/health", timeout=WAIT_S)
            assert any(r.ok is not None for r in health), f"{who}: no health reply"

    def drain(self, who: str) -> None:
        """Return once everything the router forwarded to ``who`` before has arrived."""
        if who == "teleop":
            self.inbox["teleop", TELEMETRY].deliver(self.sessions["controller"], TELEMETRY, "drain")
        else:
            self.settle(who)  # a round trip: its reply comes after what was forwarded before

    def answer(self, who: str) -> None:
        """``who`` answers a query of the operator's (a queryable of its own on NS/planner)."""
        key = f"{NS}/planner/probe-{who}"
        queryable = self.sessions[who].declare_queryable(key, lambda q: q.reply(key, b"{}"))
        deadline = time.monotonic() + WAIT_S
        while not any(r.ok is not None for r in self.sessions["operator"].get(key, timeout=1.0)):
            assert time.monotonic() < deadline, f"{who} never answered"
        queryable.undeclare()

    def close(self) -> None:
        for inbox in self.inbox.values():
            inbox.close()


@pytest.fixture(scope="module")
def net(secure_router, sessions, secure_service):
    network = Net(secure_router, sessions)
    yield network
    network.close()


# --- authentication ---------------------------------------------------------------------------


@pytest.mark.parametrize("user, password", [(None, None), ("teleop", "wrong"), ("mallory", "x")])
def test_a_client_without_valid_credentials_is_refused(secure_router, user, password):
    config = identity_config(secure_router, None)
    if user is not None:
        config.insert_json5("transport/auth/usrpwd/user", json.dumps(user))
        config.insert_json5("transport/auth/usrpwd/password", json.dumps(password))
    with pytest.raises(BalanceBotError) as caught:
        zconfig.open_session(config)
    assert "cannot open" in caught.value.message


def test_query_without_credentials_reaches_no_planner(secure_service, secure_router, capsys):
    status = main(["query", "seed-gates-x10", "--connect", secure_router, "--json"])
    assert status == 2
    assert json.loads(capsys.readouterr().out)["error"]["code"] == "TIMEOUT"


def test_query_with_the_operators_identity_gets_a_plan(secure_service, secure_router, capsys):
    operator = str(SECURE / "operator.json5")
    argv = ["query", "seed-gates-x10", "--connect", secure_router, "--zenoh-config", operator]
    assert main([*argv, "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["plan"]["scenario"] == "seed-gates-x10"


def test_an_unauthenticated_peer_reaches_neither_planner_nor_robot(net, secure_router):
    # A peer's session opens even when the router refuses it: it is simply alone.
    intruder = zenoh.open(identity_config(secure_router, None, mode="peer"))
    try:
        with pytest.raises(NoReply):
            PlannerClient(intruder, NS).plan(wire.build_request("seed-gates-x10")).result()
        sent = {key: send(intruder, key, "intruder") for key in (CMD_VEL, ESTOP)}
        net.settle("teleop")
        net.drain("controller")
        for key, payload in sent.items():
            assert payload not in net.inbox["controller", key].payloads
    finally:
        intruder.close()


# --- access control: the topics that move the robot -------------------------------------------


@pytest.mark.parametrize(
    "who, key, allowed",
    [
        ("teleop", CMD_VEL, True),
        ("teleop", ESTOP, True),
        ("operator", ESTOP, True),
        ("operator", CMD_VEL, False),
        ("service", CMD_VEL, False),
        ("service", ESTOP, False),
    ],
)
def test_only_the_authorised_identities_move_the_robot(net, who, key, allowed):
    payload = send(net.sessions[who], key, f"{who}-claim")
    net.settle(who)
    net.drain("controller")
    assert (payload in net.inbox["controller", key].payloads) is allowed


def test_nobody_but_the_controller_hears_the_robot_commands(net, secure_router):
    eavesdroppers = {
        who: Inbox(net.sessions[who], CMD_VEL) for who in ("teleop", "operator", "service")
    }
    # The driver is a session of its own: a session hears its own puts without the router.
    driver = zenoh.open(identity_config(secure_router, "teleop"))
    try:
        for who in eavesdroppers:
            net.settle(who)  # the router has seen (and refused) each subscription
        net.inbox["controller", CMD_VEL].deliver(driver, CMD_VEL, "private")
        for who in eavesdroppers:
            net.drain(who)
        heard = {
            who: [p for p in e.payloads if b'"private' in p] for who, e in eavesdroppers.items()
        }
        assert heard == {who: [] for who in eavesdroppers}
    finally:
        for inbox in eavesdroppers.values():
            inbox.close()
        driver.close()


# --- access control: telemetry and the planner ------------------------------------------------


def test_only_the_controller_publishes_telemetry(net):
    spoofed = send(net.sessions["teleop"], TELEMETRY, "spoof")
    net.settle("teleop")
    net.drain("operator")
    watcher = net.inbox["operator", TELEMETRY]
    assert spoofed not in watcher.payloads
    watcher.deliver(net.sessions["controller"], TELEMETRY, "real")  # the positive control


def test_an_impostor_planner_is_never_asked(net, secure_service):
    teleop, operator = net.sessions["teleop"], net.sessions["operator"]
    plan = f"{NS}/planner/plan"
    impostor = teleop.declare_queryable(plan, lambda q: q.reply(plan, b"{}"), complete=True)
    token = teleop.liveliness().declare_token(f"{NS}/planner/alive/impostor")
    try:
        net.settle("teleop")
        genuine = f"{NS}/planner/alive/{secure_service['instance']}"
        # Wait until the genuine token has reached the operator (the positive control), then
        # the impostor's, declared before it, must be absent.
        deadline = time.monotonic() + WAIT_S
        while True:
            tokens = [
                str(r.ok.key_expr)
                for r in operator.liveliness().get(f"{NS}/planner/alive/*", timeout=WAIT_S)
            ]
            if genuine in tokens or time.monotonic() > deadline:
                break
        assert tokens == [genuine]
        replies = operator.get(
            plan,
            payload=json.dumps(wire.build_request("seed-gates-x10")).encode(),
            target=zenoh.QueryTarget.ALL,
            consolidation=zenoh.ConsolidationMode.NONE,
            timeout=WAIT_S,
        )
        instances = [json.loads(r.ok.payload.to_bytes()).get("instance") for r in replies]
        assert instances == [secure_service["instance"]]
    finally:
        token.undeclare()
        impostor.undeclare()


def test_teleop_may_not_ask_the_planner(net):
    with pytest.raises(NoReply):
        PlannerClient(net.sessions["teleop"], NS).plan(
            wire.build_request("seed-gates-x10")
        ).result()


# --- the controller process with its identity -------------------------------------------------


def test_the_controller_process_runs_with_its_identity(net, secure_router):
    """``balancebot control`` as the controller identity: it gets its plan, its telemetry
    reaches the operator, and the operator's estop stops it."""
    help_text = subprocess.run(
        [sys.executable, "-m", "balancebot.cli.main", "control", "--help"],
        capture_output=True,
        text=True,
    ).stdout
    mode = ["--mode", "client"] if "--mode" in help_text else []
    command = [sys.executable, "-m", "balancebot.cli.main", "control", "seed-gates-x10"]
    command += ["--zenoh-config", str(SECURE / "controller.json5"), "--connect", secure_router]
    command += [*mode, "--namespace", NS, "--laps", "20", "--plan-timeout", "10"]
    telemetry = net.inbox["operator", TELEMETRY]
    proc = subprocess.Popen(
        command, stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE
    )
    try:
        assert telemetry.wait_until(
            lambda payloads: (
                proc.poll() is not None
                or any(json.loads(p).get("state") == "driving" for p in payloads)
            )
        )
        assert proc.poll() is None, proc.stderr.read().decode()
        net.sessions["operator"].put(ESTOP, b'{"version": 1}')
        assert proc.wait(WAIT_S) == 3  # estopped
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        proc.stderr.close()
