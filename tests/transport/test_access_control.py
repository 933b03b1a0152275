"""The secured Zenoh network of configs/zenoh-secure/: mutual TLS, and access control by the
common name of each session's certificate.

A real ``balancebot router`` runs the sample router config (on a ``tls/`` loopback port chosen
at run time) and a real ``balancebot serve`` joins it as the ``service`` identity; the other
identities are Zenoh sessions of this process opened with the sample configs and the
certificates ``balancebot certs``' code wrote into a temporary folder. Every "denied" claim has
a positive control on the same path: an authorised message that does arrive, waited for, after
which the observer drains its link with a round trip through the router (a health query). A
message the router had let through would have arrived before the answer, so none is missed by
looking too early, and nothing is slept for.
"""

from __future__ import annotations

import json
import subprocess
import tempfile
import time
from pathlib import Path
from typing import ClassVar

import pytest
import zenoh
from secure_network import (
    CMD_VEL,
    ESTOP,
    MOCAP,
    NS,
    PLAN,
    RESUME,
    SECURE,
    TELEMETRY,
    WAIT_S,
    Inbox,
    SecureRouter,
    expired_credential,
    foreign_credential,
    identity_config,
    make_home,
    network_credential,
    point_at,
    send,
    start_child,
    stop_child,
    tls_endpoint,
)

from balancebot.cli.main import main
from balancebot.interface import plan_request
from balancebot.transport import zconfig
from balancebot.transport.planner_client import NoReply, PlannerClient

IDENTITIES = ("service", "controller", "teleop", "operator", "viewer", "mocap")
ARENA = f"{NS}/arena/update"


@pytest.fixture(scope="module")
def home():
    with tempfile.TemporaryDirectory(prefix="secure-") as folder:
        yield make_home(Path(folder))


@pytest.fixture(scope="module")
def router(home):
    running = SecureRouter(home)
    yield running
    running.stop()


@pytest.fixture(scope="module")
def sessions(home, router):
    """One open session per identity of the sample configs, in client mode."""
    opened = {who: zenoh.open(identity_config(home, who, router.endpoint)) for who in IDENTITIES}
    yield opened
    for session in opened.values():
        session.close()


@pytest.fixture(scope="module")
def secure_service(home, router, sessions):
    """``balancebot serve`` as the ``service`` identity; yields the operator's health of it."""
    log = home / "serve.log"
    args = ["serve", "--mode", "client", "--zenoh-config", str(SECURE / "service.json5")]
    args += ["--connect", router.endpoint, "--workers", "1", "--namespace", NS]
    proc = start_child(home, [*args, "--plan-function", "fake_planners:plan"], log)
    client = PlannerClient(sessions["operator"], NS)
    try:
        found = client.wait_for_service(1, WAIT_S)
    except Exception:
        stop_child(proc)
        raise AssertionError(f"the secure service did not start:\n{log.read_text()}") from None
    yield next(h for h in found if h["pid"] == proc.pid)
    client.close()
    assert stop_child(proc) == 0, log.read_text()


class Net:
    """The identities' sessions, the controller's and the viewers' subscribers (each already
    hearing its authorised publishers), and the round trips that order the checks."""

    WATCHED: ClassVar[dict[tuple[str, str], list[str]]] = {
        ("controller", CMD_VEL): ["teleop"],
        ("controller", ESTOP): ["teleop", "operator"],
        ("controller", MOCAP): ["mocap"],
        ("controller", RESUME): ["teleop"],
        ("operator", TELEMETRY): ["controller"],
        ("teleop", TELEMETRY): ["controller"],
        ("viewer", TELEMETRY): ["controller"],
        ("viewer", PLAN): ["controller"],
        ("controller", ARENA): ["operator", "mocap"],
    }

    def __init__(self, sessions: dict[str, zenoh.Session]):
        self.sessions = sessions
        self.inbox = {(who, key): Inbox(sessions[who], key) for who, key in self.WATCHED}
        for (who, key), publishers in self.WATCHED.items():
            for publisher in publishers:
                self.inbox[who, key].deliver(sessions[publisher], key, f"prime-{publisher}")

    def settle(self, who: str) -> None:
        """Return once the router has handled everything ``who`` sent before: something ``who``
        may send, sent now and seen arrive (one link, in order)."""
        if who == "teleop":
            self.inbox["controller", CMD_VEL].deliver(self.sessions[who], CMD_VEL, "settle")
        elif who == "mocap":
            self.inbox["controller", MOCAP].deliver(self.sessions[who], MOCAP, "settle")
        elif who == "viewer":
            self.inbox["viewer", TELEMETRY].deliver(self.sessions["controller"], TELEMETRY, "v")
        elif who == "service":
            self.answer(who)
        else:
            health = self.sessions[who].get(f"{NS}/planner/health", timeout=WAIT_S)
            assert any(r.ok is not None for r in health), f"{who}: no health reply"

    def drain(self, who: str) -> None:
        """Return once everything the router forwarded to ``who`` before has arrived."""
        if who in ("teleop", "viewer"):
            inbox = self.inbox[who, TELEMETRY]
            inbox.deliver(self.sessions["controller"], TELEMETRY, "drain")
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
def net(sessions, secure_service):
    network = Net(sessions)
    yield network
    network.close()


# --- who gets in ------------------------------------------------------------------------------


def spoiled(home: Path, router, how: str, mode: str = "client") -> zenoh.Config:
    """The operator's config with one thing wrong, as ``how`` says."""
    folder = home / "spoiled"
    if how == "no certificate":
        config = identity_config(home, "operator", router.endpoint, mode=mode)
        point_at(config, home / "certs" / "ca.pem", None)
    elif how == "another CA's certificate":
        credential = foreign_credential(folder, "operator")
        config = identity_config(
            home, "operator", router.endpoint, mode=mode, credential=credential
        )
    elif how == "an expired certificate":
        credential = expired_credential(home, folder, "operator")
        config = identity_config(
            home, "operator", router.endpoint, mode=mode, credential=credential
        )
    elif how == "a plain tcp/ endpoint":
        tcp = router.endpoint.replace("tls/", "tcp/")
        config = zconfig.build_config(mode=mode, connect=[tcp])
    elif how == "no trust in the network's CA":
        config = identity_config(home, "operator", router.endpoint, mode=mode)
        config.insert_json5("transport/link/tls/root_ca_certificate", "null")
    else:
        raise AssertionError(how)
    return config


REFUSED = [
    "no certificate",
    "another CA's certificate",
    "an expired certificate",
    "a plain tcp/ endpoint",
    "no trust in the network's CA",
]


def test_every_identity_with_its_certificate_gets_in(home, router):
    for who in IDENTITIES:
        zconfig.open_session(identity_config(home, who, router.endpoint)).close()


@pytest.mark.parametrize("how", REFUSED)
def test_a_client_without_a_valid_certificate_is_refused(home, router, how):
    with pytest.raises(Exception) as caught:
        zconfig.open_session(spoiled(home, router, how))
    assert "cannot open" in str(caught.value)


def test_query_without_a_certificate_gets_no_plan(secure_service, router, capsys):
    status = main(["query", "seed-gates-x10", "--connect", router.endpoint, "--json"])
    assert status == 2
    assert json.loads(capsys.readouterr().out)["ok"] is False


def test_query_with_the_operators_identity_gets_a_plan(
    secure_service, home, router, capsys, monkeypatch
):
    monkeypatch.chdir(home)  # the config's certs/ paths are relative to the working directory
    operator = str(SECURE / "operator.json5")
    argv = ["query", "seed-gates-x10", "--connect", router.endpoint, "--zenoh-config", operator]
    assert main([*argv, "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["plan"]["scenario"] == "seed-gates-x10"


@pytest.mark.parametrize("how", [*REFUSED, "a certificate no rule names"])
def test_a_peer_without_valid_credentials_reaches_no_key(net, home, router, how):
    # A peer's session opens even when the router refuses it: it is simply alone.
    if how == "a certificate no rule names":  # signed by the network's CA: in, but nobody
        credential = network_credential(home, home / "spoiled", "mallory", days=(0, 1))
        config = identity_config(
            home, "operator", router.endpoint, mode="peer", credential=credential
        )
    else:
        config = spoiled(home, router, how, mode="peer")
    intruder = zenoh.open(config)
    try:
        with pytest.raises(NoReply):
            PlannerClient(intruder, NS).plan(plan_request.build_request("seed-gates-x10")).result()
        sent = {key: send(intruder, key, "intruder") for key in (CMD_VEL, ESTOP, MOCAP)}
        net.settle("teleop")
        net.settle("mocap")
        net.drain("controller")
        for key, payload in sent.items():
            assert payload not in net.inbox["controller", key].payloads
    finally:
        intruder.close()


def listening_router(home: Path, credential: Path, ca: Path) -> tuple[zenoh.Session, str]:
    """A router of the sample config on a new loopback port, serving with ``credential``."""
    endpoint = tls_endpoint()
    config = zconfig.build_config(
        mode="router", listen=[endpoint], config_file=SECURE / "router.json5"
    )
    point_at(config, ca, credential, side="listen")
    return zenoh.open(config), endpoint


@pytest.mark.parametrize(
    "who, refused",
    [
        ("another CA's router", True),
        ("controller", True),  # a stolen robot key (issue 23): a client's, of the network's CA
        ("mocap", True),
        ("router", False),  # the positive control: the network's router certificate
    ],
)
def test_a_router_with_another_cas_or_a_clients_certificate_is_refused(
    home, tmp_path, who, refused
):
    """The identities check the router too: an impostor listening where they connect, with a
    certificate for the right names from another CA, or with a client's certificate of the
    network's own CA, gets no session."""
    if who == "another CA's router":
        credential = foreign_credential(tmp_path, "router")
        ca = credential.with_suffix(".pem")
    else:
        credential, ca = home / "certs" / who, home / "certs" / "ca.pem"
    impostor, endpoint = listening_router(home, credential, ca)
    try:
        if refused:
            with pytest.raises(Exception, match="cannot open"):
                zconfig.open_session(identity_config(home, "operator", endpoint))
        else:
            zconfig.open_session(identity_config(home, "operator", endpoint)).close()
    finally:
        impostor.close()


# --- access control: the topics that move the robot -------------------------------------------


@pytest.mark.parametrize(
    "who, key, allowed",
    [
        ("teleop", CMD_VEL, True),
        ("teleop", ESTOP, True),
        ("operator", ESTOP, True),
        ("mocap", MOCAP, True),
        ("operator", CMD_VEL, False),
        ("service", CMD_VEL, False),
        ("service", ESTOP, False),
        ("viewer", CMD_VEL, False),
        ("viewer", ESTOP, True),  # the console's E-STOP (issue 15): may stop, not drive
        ("mocap", CMD_VEL, False),
        ("mocap", ESTOP, False),
        ("teleop", MOCAP, False),
        ("teleop", RESUME, True),  # after a take-over, the driver resumes the plan (issue 23)
        ("operator", RESUME, False),
        ("viewer", RESUME, False),
        ("mocap", RESUME, False),
    ],
)
def test_only_the_authorised_identities_move_the_robot(net, who, key, allowed):
    payload = send(net.sessions[who], key, f"{who}-claim")
    net.settle(who)
    net.drain("controller")
    assert (payload in net.inbox["controller", key].payloads) is allowed


@pytest.mark.parametrize(
    "who, allowed",
    [
        ("operator", True),
        ("teleop", False),
        ("viewer", False),
        ("mocap", True),  # its tracked obstacles (balancebot mocap --obstacle)
        ("service", False),
    ],
)
def test_only_the_operator_and_the_capture_bridge_change_the_arena(net, who, allowed):
    payload = send(net.sessions[who], ARENA, f"{who}-arena")
    net.settle(who)
    net.drain("controller")
    assert (payload in net.inbox["controller", ARENA].payloads) is allowed


def test_only_the_service_and_the_controller_answer_the_arena_state(net):
    # NS/arena/state (docs/interface.md, Arena updates): a late joiner takes the newest arena
    # it is told of, so only the processes that follow the arena may tell; the operator and
    # the viewers may ask, the others not even that.
    key = f"{NS}/arena/state"
    answering = ("controller", "service", "teleop", "operator", "viewer", "mocap")
    queryables = [
        net.sessions[who].declare_queryable(
            key, lambda q, who=who: q.reply(key, json.dumps({"by": who}).encode())
        )
        for who in answering
    ]
    try:
        for who in answering:
            net.settle(who)

        def answers(who: str) -> list[str]:
            replies = net.sessions[who].get(
                key,
                target=zenoh.QueryTarget.ALL,
                consolidation=zenoh.ConsolidationMode.NONE,
                timeout=2.0,
            )
            by = [json.loads(r.ok.payload.to_bytes()).get("by") for r in replies if r.ok]
            return sorted(b for b in by if b is not None and b != who)

        for who in ("viewer", "operator"):
            deadline, got = time.monotonic() + WAIT_S, []
            while len(got) < 2 and time.monotonic() < deadline:
                got = answers(who)
            assert got == ["controller", "service"], who
        for who in ("teleop", "mocap"):
            assert answers(who) == [], who
    finally:
        for queryable in queryables:
            queryable.undeclare()


def test_nobody_but_the_controller_hears_the_robot_commands(net, home, router):
    listeners = ("teleop", "operator", "service", "viewer", "mocap")
    eavesdroppers = {who: Inbox(net.sessions[who], CMD_VEL) for who in listeners}
    # The driver is a session of its own: a session hears its own puts without the router.
    driver = zenoh.open(identity_config(home, "teleop", router.endpoint))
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


# --- access control: telemetry, the plan, the planner -----------------------------------------


# (A viewer's own put is not among the cases: a session hears its own puts without the router.)
@pytest.mark.parametrize("who, key", [("teleop", TELEMETRY), ("teleop", PLAN), ("mocap", PLAN)])
def test_only_the_controller_publishes_telemetry_and_its_plan(net, who, key):
    spoofed = send(net.sessions[who], key, "spoof")
    net.settle(who)
    watcher = net.inbox["viewer", key]
    net.drain("viewer")
    assert spoofed not in watcher.payloads
    watcher.deliver(net.sessions["controller"], key, "real")  # the positive control


def test_the_controllers_plan_answers_the_viewer_and_an_impostors_is_never_asked(net):
    controller, teleop = net.sessions["controller"], net.sessions["teleop"]
    genuine = controller.declare_queryable(PLAN, lambda q: q.reply(PLAN, b'{"by": "controller"}'))
    impostor = teleop.declare_queryable(PLAN, lambda q: q.reply(PLAN, b'{"by": "teleop"}'))
    try:
        net.settle("teleop")
        for who in ("viewer", "operator"):
            deadline, answers = time.monotonic() + WAIT_S, []
            while not answers and time.monotonic() < deadline:
                replies = net.sessions[who].get(
                    PLAN,
                    target=zenoh.QueryTarget.ALL,
                    consolidation=zenoh.ConsolidationMode.NONE,
                    timeout=2.0,
                )
                answers = [json.loads(r.ok.payload.to_bytes())["by"] for r in replies if r.ok]
            assert answers == ["controller"], who
    finally:
        impostor.undeclare()
        genuine.undeclare()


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
            payload=json.dumps(plan_request.build_request("seed-gates-x10")).encode(),
            target=zenoh.QueryTarget.ALL,
            consolidation=zenoh.ConsolidationMode.NONE,
            timeout=WAIT_S,
        )
        instances = [json.loads(r.ok.payload.to_bytes()).get("instance") for r in replies]
        assert instances == [secure_service["instance"]]
    finally:
        token.undeclare()
        impostor.undeclare()


@pytest.mark.parametrize("who", ["teleop", "viewer", "mocap"])
def test_only_the_controller_and_the_operator_may_ask_the_planner(net, who):
    with pytest.raises(NoReply):
        PlannerClient(net.sessions[who], NS).plan(
            plan_request.build_request("seed-gates-x10")
        ).result()


# --- the controller process with its identity -------------------------------------------------


def test_the_controller_process_runs_with_its_identity(net, home, router):
    """``balancebot control`` as the controller identity: it gets its plan, its telemetry
    reaches the operator, and the operator's estop stops it."""
    args = ["control", "seed-gates-x10", "--zenoh-config", str(SECURE / "controller.json5")]
    args += ["--connect", router.endpoint, "--laps", "20", "--plan-timeout", "10"]
    telemetry = net.inbox["operator", TELEMETRY]
    log = home / "control.log"
    proc = start_child(home, args, log, stdout=subprocess.DEVNULL)
    try:
        assert telemetry.wait_until(
            lambda payloads: (
                proc.poll() is not None
                or any(json.loads(p).get("state") == "driving" for p in payloads)
            )
        )
        assert proc.poll() is None, log.read_text()
        net.sessions["operator"].put(ESTOP, b'{"version": 1}')
        assert proc.wait(WAIT_S) == 3  # estopped
    finally:
        stop_child(proc)
