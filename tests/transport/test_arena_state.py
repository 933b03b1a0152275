"""NS/arena/state on loopback: a process started after an arena update gets the arena as it is
from those that heard it (docs/interface.md, "Arena updates"). Readiness from Zenoh itself (a
publisher's matching status, the late joiner's question answered), never from sleeping."""

from __future__ import annotations

import contextlib
import threading
import time

import zenoh

from balancebot.controller.node.link import ControlLink
from balancebot.planner_service.service.node import PlanningService
from balancebot.scenario.arena_update import arena_key, encode_update
from balancebot.scenario.loader import load_scenario
from balancebot.transport import zconfig
from balancebot.transport.arena_state import fetch_state

NS = "arena-state-test"
WAIT_S = 10.0
BOX = {"id": "box", "circle": {"center": [0.5, 0.2], "radius": 0.1}}
MOVED = {"name": "g2", "left": [-0.61, 0.85], "right": [0.02, 0.82]}


class NoPool:
    """The service's worker pool, unused: only its arena is looked at."""

    def shutdown(self, grace_s: float) -> None:
        pass


@contextlib.contextmanager
def first_peer():
    config = zconfig.reporting_locators(zconfig.peer_config([], ["tcp/127.0.0.1:0"]))
    session = zenoh.open(config)
    try:
        (endpoint,) = zconfig.listening_locators(session)
        yield session, endpoint
    finally:
        session.close()


@contextlib.contextmanager
def late_peer(endpoint: str):
    session = zenoh.open(zconfig.peer_config([endpoint], []))
    try:
        yield session
    finally:
        session.close()


def publish(session: zenoh.Session, update: dict) -> None:
    """Put an update once a subscriber (other than this session's own) hears it."""
    publisher = session.declare_publisher(arena_key(NS), allowed_destination=zenoh.Locality.REMOTE)
    matched = threading.Event()
    listener = publisher.declare_matching_listener(lambda s: s.matching and matched.set())
    if publisher.matching_status.matching:
        matched.set()
    assert matched.wait(WAIT_S)
    publisher.put(encode_update(update))
    listener.undeclare()
    publisher.undeclare()


def heard(service: PlanningService, seq: int) -> threading.Event:
    """Set once the service's arena of task4 has reached ``seq``."""
    done = threading.Event()
    real = service._on_arena

    def on_arena(sample):
        real(sample)
        state = service.arenas.get("task4-gates-3laps")
        if state is not None and state.seq >= seq:
            done.set()

    service._on_arena = on_arena
    return done


def test_a_controller_started_after_an_update_gets_the_arena_from_the_service():
    scenario = load_scenario("task4-gates-3laps")
    update = {"version": 1, "scenario": scenario.name, "seq": 5, "add": [BOX], "gates": [MOVED]}
    with first_peer() as (service_session, endpoint):
        service = PlanningService(service_session, NoPool(), namespace=NS)
        got = heard(service, 5)  # before start: the subscriber calls what is set then
        service.start()
        try:
            with late_peer(endpoint) as operator:
                publish(operator, update)
            assert got.wait(WAIT_S)
            # The controller comes now: the update is gone, the service holds the arena.
            with late_peer(endpoint) as control_session:
                link = ControlLink(control_session, NS)
                try:
                    assert link.arena_asked.done.wait(WAIT_S)
                    (snapshot,) = link.inbox.take_arena()
                    assert snapshot.whole and snapshot.seq == 5
                    held = link.inbox.arenas.get(scenario.name)
                    assert held.world(scenario) == service.arenas.get(scenario.name).world(scenario)
                    assert list(held.obstacles) == ["box"]
                finally:
                    link.close()
        finally:
            service.stop(0.0)


def test_a_service_started_after_an_update_gets_the_arena_from_the_controller():
    scenario = load_scenario("task4-gates-3laps")
    update = {"version": 1, "scenario": scenario.name, "seq": 8, "add": [BOX]}
    with first_peer() as (control_session, endpoint):
        link = ControlLink(control_session, NS)
        try:
            with late_peer(endpoint) as operator:
                publish(operator, update)
                # Readiness: the controller's own answer has the update (asked as a viewer
                # would, with the scenario named).
                deadline = time.monotonic() + WAIT_S
                while not fetch_state(operator, NS, scenario.name).snapshots():
                    assert time.monotonic() < deadline and link.inbox.arena_refused is None
            with late_peer(endpoint) as service_session:
                service = PlanningService(service_session, NoPool(), namespace=NS)
                service.start()
                try:
                    assert service.arena_asked.done.wait(WAIT_S)
                    state = service.arenas.get(scenario.name)
                    assert state is not None and state.seq == 8
                    assert list(state.obstacles) == ["box"]
                finally:
                    service.stop(0.0)
        finally:
            link.close()


def test_nobody_holding_an_arena_answers_nothing():
    with first_peer() as (session, endpoint):
        link = ControlLink(session, NS)
        try:
            with late_peer(endpoint) as viewer:
                assert fetch_state(viewer, NS, wait_s=WAIT_S).snapshots() == []
        finally:
            link.close()
