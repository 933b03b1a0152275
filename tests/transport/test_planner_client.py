"""The client and its instance selection, against fake instances declared in this process."""

from __future__ import annotations

import threading

import pytest
import zenoh
from hypothesis import given
from hypothesis import strategies as st
from zenoh_fixtures import loopback_endpoint, new_namespace

from balancebot.errors import BalanceBotError, ErrorCode, Problem
from balancebot.interface import plan_reply, plan_request
from balancebot.interface.keys import alive_key, health_key, instance_plan_key
from balancebot.transport import zconfig
from balancebot.transport.planner_client import NoReply, PlannerClient
from balancebot.transport.planner_dispatch import InstanceSelector

WAIT_S = 30.0
PLAN = {
    "planner": "astar",
    "scenario": "s",
    "length_m": 1.0,
    "planning_time_s": 0.001,
    "waypoints": [
        {"x": 0.0, "y": 0.0, "kind": "start", "gate": None},
        {"x": 1.0, "y": 0.0, "kind": "goal", "gate": None},
    ],
    "legs": [],
}
REQUEST = plan_request.build_request("seed-gates-x10", time_limit_s=2.0)


# --- instance selection ------------------------------------------------------------------------


def test_least_outstanding_instance_is_chosen():
    selector = InstanceSelector()
    for name in ("a", "b", "c"):
        selector.add(name)
    first = [selector.acquire() for _ in range(3)]
    assert sorted(first) == ["a", "b", "c"]
    selector.release("b")
    assert selector.acquire() == "b"


def test_ties_are_taken_in_turn_so_sequential_requests_spread():
    selector = InstanceSelector()
    selector.add("a")
    selector.add("b")
    chosen = []
    for _ in range(4):
        instance = selector.acquire()
        chosen.append(instance)
        selector.release(instance)
    assert chosen == ["a", "b", "a", "b"]


def test_excluded_and_removed_instances_are_not_chosen():
    selector = InstanceSelector()
    assert selector.acquire() is None
    selector.add("a")
    selector.add("b")
    assert selector.acquire(exclude=["a"]) == "b"
    selector.remove("b")
    selector.release("b")  # a reply from an instance that left is ignored
    assert selector.instances() == ["a"]
    assert selector.acquire(exclude=["a"]) is None


@given(
    st.lists(
        st.tuples(
            st.sampled_from(["add", "remove", "acquire", "release"]),
            st.sampled_from(["a", "b", "c", "d"]),
        )
    )
)
def test_the_chosen_instance_never_has_more_outstanding_than_another(ops):
    selector = InstanceSelector()
    held: list[str] = []
    model: dict[str, int] = {}  # the live instances and the requests outstanding on each
    for op, name in ops:
        if op == "add":
            selector.add(name)
            model.setdefault(name, 0)
        elif op == "remove":
            selector.remove(name)
            model.pop(name, None)
        elif op == "release" and name in held:
            held.remove(name)
            selector.release(name)
            if model.get(name, 0) > 0:  # a request to an instance that left counts nowhere
                model[name] -= 1
        elif op == "acquire":
            chosen = selector.acquire()
            if model:
                assert model[chosen] == min(model.values())
                model[chosen] += 1
                held.append(chosen)
            else:
                assert chosen is None
        assert selector.instances() == sorted(model)
        assert {i: selector.outstanding(i) for i in model} == model


# --- the client against fake instances ---------------------------------------------------------


class FakeInstances:
    """Instances that answer as told: "ok", "err", "mute" (closes the query without a reply)
    or "held" (replies ok once ``release`` is set)."""

    def __init__(self, session: zenoh.Session, endpoint: str, namespace: str) -> None:
        self.session = session
        self.endpoint = endpoint
        self.namespace = namespace
        self.release = threading.Event()
        self._entities = []

    def add(self, name: str, behaviour: str) -> None:
        ns = self.namespace
        self._entities += [
            self.session.declare_queryable(
                instance_plan_key(ns, name), lambda q: self._answer(q, name, behaviour)
            ),
            self.session.declare_queryable(health_key(ns), lambda q: self._health(q, name)),
            self.session.liveliness().declare_token(alive_key(ns, name)),
        ]

    def _answer(self, query: zenoh.Query, name: str, behaviour: str) -> None:
        if behaviour == "held":
            threading.Thread(target=self._held, args=(query, name)).start()
            return
        with query:
            if behaviour == "ok":
                query.reply(query.key_expr, plan_reply.ok_reply(PLAN, name))
            elif behaviour == "err":
                error = BalanceBotError(
                    [
                        Problem(ErrorCode.GATE_TOO_NARROW, "narrow", "gates[0]"),
                        Problem(ErrorCode.INVALID_SCENARIO, "odd", "laps"),
                    ]
                )
                query.reply_err(plan_reply.error_reply(error, name))

    def _held(self, query: zenoh.Query, name: str) -> None:
        with query:
            if self.release.wait(WAIT_S):
                query.reply(query.key_expr, plan_reply.ok_reply(PLAN, name))

    def _health(self, query: zenoh.Query, name: str) -> None:
        with query:
            query.reply(
                query.key_expr,
                plan_reply.health_reply(
                    workers=1, instance=name, ready=1, busy=0, queued=0, pid=0, worker_pids=[]
                ),
            )

    def close(self) -> None:
        for entity in self._entities:
            entity.undeclare()
        self._entities.clear()


@pytest.fixture(scope="module")
def server_session():
    endpoint = loopback_endpoint()
    session = zconfig.open_session(zconfig.build_config(mode="peer", listen=[endpoint]))
    yield session, endpoint
    session.close()


@pytest.fixture
def fakes(server_session):
    instances = FakeInstances(*server_session, new_namespace())
    yield instances
    instances.release.set()
    instances.close()


def client_for(fakes: FakeInstances, count: int) -> PlannerClient:
    """A new client (fresh selection state) that has discovered ``count`` instances."""
    config = zconfig.build_config(mode="client", connect=[fakes.endpoint])
    client = PlannerClient(config, fakes.namespace)
    assert client.selector.wait_until(lambda ids: len(ids) == count, WAIT_S)
    return client


def test_a_plan_reply_is_the_result(fakes):
    fakes.add("a", "ok")
    with client_for(fakes, 1) as client:
        handle = client.plan(REQUEST)
        assert handle.result() == PLAN
        assert handle.done() and handle.replied and handle.asked == ("a",)


def test_an_error_reply_raises_the_services_problems(fakes):
    fakes.add("a", "err")
    with client_for(fakes, 1) as client, pytest.raises(BalanceBotError) as caught:
        client.plan(REQUEST).result()
    assert caught.value.code == ErrorCode.GATE_TOO_NARROW
    assert [p.field for p in caught.value.problems] == ["gates[0]", "laps"]
    assert not isinstance(caught.value, NoReply)


def test_the_result_does_not_block_the_caller(fakes):
    fakes.add("a", "held")
    with client_for(fakes, 1) as client:
        handle = client.plan(REQUEST)
        assert not handle.done()
        with pytest.raises(TimeoutError):
            handle.result(timeout=0.01)
        fakes.release.set()
        assert handle.result() == PLAN and handle.done()


def test_a_query_closed_without_reply_is_sent_once_to_another_instance(fakes):
    fakes.add("a-mute", "mute")
    fakes.add("b-good", "ok")
    with client_for(fakes, 2) as client:
        handle = client.plan(REQUEST)
        assert handle.result() == PLAN
        assert handle.asked == ("a-mute", "b-good")
        assert client.selector.outstanding("a-mute") == client.selector.outstanding("b-good") == 0


def test_no_reply_from_the_only_instance_is_reported(fakes):
    fakes.add("a-mute", "mute")
    with client_for(fakes, 1) as client, pytest.raises(NoReply) as caught:
        client.plan(REQUEST).result()
    assert caught.value.code == ErrorCode.TIMEOUT and "a-mute" in caught.value.message


def test_without_any_instance_the_shared_key_is_tried_and_the_user_told(fakes):
    with client_for(fakes, 0) as client:
        handle = client.plan(REQUEST, timeout=0.5)
        with pytest.raises(NoReply) as caught:
            handle.result()
    assert handle.asked == (None,)
    assert caught.value.message.startswith(
        f"no planning service answered on {fakes.namespace} within 0.5 s"
    )
    assert "balancebot serve" in caught.value.message


def test_instances_joining_and_leaving_are_followed(fakes):
    with client_for(fakes, 0) as client:
        fakes.add("late", "ok")
        assert client.selector.wait_until(lambda ids: ids == ["late"], WAIT_S)
        fakes.close()
        assert client.selector.wait_until(lambda ids: ids == [], WAIT_S)


def test_health_lists_every_instance(fakes):
    fakes.add("a", "ok")
    fakes.add("b", "ok")
    with client_for(fakes, 2) as client:
        assert sorted(h["instance"] for h in client.health()) == ["a", "b"]
        assert len(client.wait_for_service(2, WAIT_S)) == 2


def test_a_request_that_is_not_json_is_refused_before_sending(fakes):
    with client_for(fakes, 0) as client, pytest.raises(BalanceBotError) as caught:
        client.plan({**REQUEST, "seed": float("nan")})
    assert caught.value.code == ErrorCode.INVALID_REQUEST
