"""``NS/robot/plan`` (docs/interface.md, "Live view"): the plan the controller drives, for viewers.

The message is ``{"version": 1, "plan": {...} | null, "scenario": {...}}``: the plan object as
the service returned it (null until it comes, and in manual mode) and the resolved scenario (as
``scenario show`` prints it), so a viewer can draw the arena before the plan arrives. It is put
on the key when the controller starts and again when it starts driving a plan, and a queryable
on the same key answers with the latest one, so a viewer started late gets it too. The
queryable's callback runs on a Zenoh thread and only reads the prepared payload: it never
touches the control loop. The telemetry log gets the same message (its ``/arena`` and ``/plan``).
"""

from __future__ import annotations

import threading

import zenoh

from balancebot.interface.keys import robot_plan_key
from balancebot.interface.telemetry import encode_message
from balancebot.scenario.model import Scenario
from balancebot.scenario.resolved import resolved


def plan_message(scenario: Scenario, plan: dict | None) -> dict:
    return {"version": 1, "plan": plan, "scenario": resolved(scenario)}


class PlanShare:
    """Puts the plan message on ``NS/robot/plan`` and answers queries there with it."""

    def __init__(self, session: zenoh.Session, namespace: str, scenario: Scenario, log=None):
        self.key = robot_plan_key(namespace)
        self.scenario = scenario
        self.log = log
        self.message = plan_message(scenario, None)
        self._payload = encode_message(self.message)
        self._lock = threading.Lock()
        self._publisher = session.declare_publisher(
            self.key, encoding=zenoh.Encoding.APPLICATION_JSON
        )
        self._queryable = session.declare_queryable(self.key, self._answer)
        self._send(0.0)

    def publish(self, plan: dict | None, t: float) -> None:
        """The plan now driven (at robot time ``t`` s): out on the key, in the log."""
        message = plan_message(self.scenario, plan)
        with self._lock:
            self.message, self._payload = message, encode_message(message)
        self._send(t)

    def _send(self, t: float) -> None:
        with self._lock:
            payload, message = self._payload, self.message
        self._publisher.put(payload)
        if self.log is not None:
            self.log.write_plan(message, max(0.0, t))

    def _answer(self, query: zenoh.Query) -> None:
        with self._lock:
            payload = self._payload
        query.reply(self.key, payload, encoding=zenoh.Encoding.APPLICATION_JSON)

    def close(self) -> None:
        self._queryable.undeclare()
        self._publisher.undeclare()
