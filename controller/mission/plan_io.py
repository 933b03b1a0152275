"""A contract plan object read for driving: its waypoints and its timed trajectory's rows."""

from __future__ import annotations

import numpy as np

from balancebot.planner_service.api import Waypoint


def plan_waypoints(plan: dict) -> list[Waypoint]:
    """The waypoints of a contract plan object (``{"waypoints": [{"x", "y", "kind", "gate"}]}``)."""
    return [
        Waypoint(float(w["x"]), float(w["y"]), str(w.get("kind", "turn")), w.get("gate"))
        for w in plan["waypoints"]
    ]


def plan_trajectory(plan: dict) -> np.ndarray | None:
    """The rows (t, x, y, theta, v, omega) of a plan's ``trajectory``, expanded; None when the
    plan has none (a service older than CONTRACT section 6)."""
    if "trajectory" not in plan:
        return None
    from balancebot.planner_service.trajectory.model import from_wire

    return from_wire(plan["trajectory"]).rows()
