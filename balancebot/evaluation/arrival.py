"""A long plan that arrives while the robot balances, for ``bench control --plan-laps N``.

The controller reads and prepares a plan off its loop (``link.PlanFetch`` on a thread of its
own, ``controller/mission/plan_intake.py``); what the loop itself spends in the period the
plan arrives must not grow with the plan. :class:`ArrivingPlan` stands in for the planning
service's client: it answers the controller's request with the reply payload of a timed plan
of ``laps`` circles (compact on the wire, as the service sends one that long), once the robot
has balanced for :data:`ARRIVAL_DELAY_S`, and says the service is healthy. The reply is decoded
as a real one is (``plan_reply.decode_reply``), on the fetch's thread.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import replace

import numpy as np

from balancebot.interface import plan_reply as replies
from balancebot.model.limits import DriveLimits
from balancebot.planner_service.trajectory.mission import time_mission

RADIUS_M = 0.6
ARRIVAL_DELAY_S = 0.5
"""Wall seconds the robot balances before the plan arrives."""
BENCH_SPEED_MPS = 0.6
"""Rim speed bound of the bench's plan (within the robot's: the stand-in's model is linear)."""


def circle_plan(laps: int, limits: DriveLimits) -> dict:
    """The plan object of ``laps`` counter-clockwise circles of :data:`RADIUS_M` from the
    origin facing +x (a lead-in to (1, 0), the laps, a quarter turn to the goal), timed at
    :data:`BENCH_SPEED_MPS`, a ``cross`` waypoint at the top of each lap."""
    slow = replace(limits, wheel_speed_mps=min(limits.wheel_speed_mps, BENCH_SPEED_MPS))

    def arc(turns: float, n: int) -> np.ndarray:
        a = np.linspace(0.0, 2.0 * math.pi * turns, n)
        return np.column_stack([1.0 + RADIUS_M * np.sin(a), RADIUS_M * (1.0 - np.cos(a))])

    lead = np.column_stack([np.linspace(0.0, 1.0, 20), np.zeros(20)])
    traj = time_mission(lead, arc(1.0, 200), laps, arc(0.25, 50), slow, start_heading=0.0)
    top = {"x": 1.0, "y": 2.0 * RADIUS_M, "kind": "cross", "gate": "top"}
    end = {"x": float(traj.x[-1]), "y": float(traj.y[-1]), "kind": "goal", "gate": None}
    return {
        "planner": "bench",
        "scenario": "circles",
        "length_m": float(np.sum(np.hypot(np.diff(traj.x), np.diff(traj.y)))),
        "planning_time_s": 0.0,
        "waypoints": [{"x": 0.0, "y": 0.0, "kind": "start", "gate": None}, *[top] * laps, end],
        "legs": [],
        "objective": "time",
        "trajectory": traj.to_wire(),
    }


class _Arriving:
    """A plan request's handle: done once the robot has balanced a while."""

    def __init__(self, payload: bytes, ready: Callable[[], bool]) -> None:
        self._payload = payload
        self._ready = ready
        self._since: float | None = None

    def done(self) -> bool:
        if self._since is None:
            self._since = time.monotonic() if self._ready() else None
            return False
        return time.monotonic() - self._since >= ARRIVAL_DELAY_S

    def result(self, timeout: float | None = None) -> dict:
        return replies.decode_reply(self._payload, is_error=False)["plan"]


class ArrivingPlan:
    """The planning service's client for the bench (module docstring)."""

    namespace = "bench"

    def __init__(self, plan: dict, ready: Callable[[], bool]) -> None:
        self.payload = replies.ok_reply(plan, "bench")
        self._ready = ready

    def plan(self, request: dict, timeout: float | None = None) -> _Arriving:
        return _Arriving(self.payload, self._ready)

    def health(self, timeout: float = 2.0) -> list[dict]:
        return [{"ok": True}]

    def close(self) -> None:
        pass
