"""The arena as it is now, for a process that starts late (docs/interface.md, "Arena updates").

The updates of ``NS/arena/update`` are published once, by a command that then exits: a
planning service, a controller or a viewer started after them would never hear them. Each
process that follows the updates therefore also answers ``NS/arena/state`` (a queryable) with
the whole arena of each scenario it heard of, one reply per scenario (only the one asked with
``?scenario=NAME``), and asks there once as it starts: what the replies hold replaces what it
held when newer (the highest ``seq`` wins, whoever answered). Access control says who may
answer (the service and the controller) and who may ask (they, the operator and the viewers).
"""

from __future__ import annotations

import logging
import threading
from collections.abc import Callable

import zenoh
from zenoh.handlers import Callback

from balancebot.errors import BalanceBotError
from balancebot.scenario.arena_update import (
    Arenas,
    ArenaUpdate,
    decode_state,
    encode_update,
    state_key,
)

logger = logging.getLogger(__name__)

ASK_TIMEOUT_S = 2.0
"""Seconds a start-up question on NS/arena/state waits for its answers."""


def declare_state(session: zenoh.Session, namespace: str, arenas: Arenas):
    """The queryable of ``NS/arena/state`` answering from ``arenas`` (undeclare it to stop)."""
    key = state_key(namespace)

    def answer(query: zenoh.Query) -> None:
        with query:
            wanted = query.parameters.get("scenario")
            for snapshot in arenas.snapshots(wanted):
                query.reply(key, encode_update(snapshot), encoding=zenoh.Encoding.APPLICATION_JSON)

    return session.declare_queryable(key, answer)


class StateAsk:
    """One question on ``NS/arena/state``, sent as soon as a holder of the arena elsewhere is
    there (a querier's matching status: declarations take a moment to arrive, and a question
    sent before would go nowhere). Each snapshot that comes (checked; a bad one is said and
    dropped) goes to ``on_snapshot`` on a Zenoh thread; ``done`` is set once the answers are
    all in. ``close()`` withdraws the querier."""

    def __init__(
        self,
        session: zenoh.Session,
        namespace: str,
        on_snapshot: Callable[[ArenaUpdate], None],
        *,
        scenario: str | None = None,
        timeout_s: float = ASK_TIMEOUT_S,
    ) -> None:
        self.on_snapshot = on_snapshot
        self.done = threading.Event()
        self._parameters = f"scenario={scenario}" if scenario else None
        self._lock = threading.Lock()
        self._sent = False
        self._querier = session.declare_querier(
            state_key(namespace),
            target=zenoh.QueryTarget.ALL,
            consolidation=zenoh.ConsolidationMode.NONE,
            timeout=timeout_s,
            allowed_destination=zenoh.Locality.REMOTE,  # our own answer would be no news
        )
        self._listener = self._querier.declare_matching_listener(self._on_matching)
        if self._querier.matching_status.matching:
            self._send()

    def _on_matching(self, status) -> None:
        if status.matching:
            self._send()

    def _send(self) -> None:
        with self._lock:
            if self._sent:
                return
            self._sent = True
        self._querier.get(Callback(self._on_reply, self.done.set), parameters=self._parameters)

    def _on_reply(self, reply: zenoh.Reply) -> None:
        if reply.ok is None:
            return
        try:
            self.on_snapshot(decode_state(reply.ok.payload.to_bytes()))
        except BalanceBotError as exc:
            logger.warning("an arena state from %s was refused: %s", reply.ok.key_expr, exc)

    def undeclare(self) -> None:
        self._listener.undeclare()
        self._querier.undeclare()


def ask_state(
    session: zenoh.Session,
    namespace: str,
    on_snapshot: Callable[[ArenaUpdate], None],
    *,
    scenario: str | None = None,
    timeout_s: float = ASK_TIMEOUT_S,
) -> StateAsk:
    """Ask ``NS/arena/state`` without waiting (:class:`StateAsk`); undeclare it when closing."""
    return StateAsk(session, namespace, on_snapshot, scenario=scenario, timeout_s=timeout_s)


def fetch_state(
    session: zenoh.Session, namespace: str, scenario: str | None = None, wait_s: float = 3.0
) -> Arenas:
    """The arenas the answers of ``NS/arena/state`` make: waits up to ``wait_s`` seconds for a
    holder and its answers (none: empty arenas)."""
    arenas = Arenas()
    asked = ask_state(session, namespace, arenas.apply, scenario=scenario)
    try:
        asked.done.wait(wait_s)
    finally:
        asked.undeclare()
    return arenas
