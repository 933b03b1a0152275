"""The speed a plan may drive where the room is small (docs/interface.md, "Timed trajectories").

At each point of the path the footprint's clearance from the posts, the obstacles and the walls
(a gate's bar is no body: the robot passes through it) bounds the speed twice
(``model/margins.py``):

- the tracker's error at a speed must fit the room there (:func:`tracked_speeds`), else the
  true footprint touches;
- the plan monitor must let the planned speed through: it sweeps the path ahead out to the
  braking distance of the commanded speed and cuts any speed whose margin does not fit there
  (:func:`monitored_speeds`), after which the robot falls behind its reference and cuts the
  bends. So the plan slows *before* a narrow gate as the monitor would make it.

Where a gate leaves a few millimetres a side the trajectory passes it slowly; where the room is
wide (a margin of 3 cm or more at every shipped course's speeds) it caps nothing.
"""

from __future__ import annotations

import numpy as np

from balancebot.geometry.shapes import obstacle_shapes
from balancebot.model import margins
from balancebot.planner_service.trajectory.obstacles import Obstacles
from balancebot.planner_service.trajectory.timing import SpeedCap
from balancebot.scenario.model import Scenario

SPEED_STEP_MPS = 0.005
"""Resolution of the monitored speeds below the speed at which the monitor's margin is full."""
INTERVAL_SAMPLES = 8
"""Samples of each interval's room, its end included (the timing's intervals are 3 cm at most)."""
SLACK_M = 0.03
"""Metres the monitor's braking distance is kept short of the first point without its margin:
the timing's node spacing (``timing.MAX_SPACING_M``), within which that point may lie earlier
than the node that shows it."""


def tracked_speeds(clearance: np.ndarray) -> np.ndarray:
    """The highest speed whose tracking error fits each clearance (m), m/s."""
    c = np.asarray(clearance, dtype=float)
    room = c - margins.TRACKING_ERROR_FLOOR_M
    return np.maximum(room / margins.TRACKING_ERROR_PER_SPEED_S, 0.0)


def _room_ahead(s: np.ndarray, clearance: np.ndarray, margin: float) -> np.ndarray:
    """Per node, the arc length to the first node at or after it whose clearance is under
    ``margin`` (inf if none), m."""
    bad = np.where(clearance < margin, s, np.inf)
    return np.minimum.accumulate(bad[::-1])[::-1] - s - SLACK_M


def monitored_speeds(s: np.ndarray, clearance: np.ndarray) -> np.ndarray:
    """Per node of a path (arc lengths ``s``, clearances, m), the highest speed the plan
    monitor lets through there, m/s: its margin at that speed (``margins.stop_margin``) holds
    out to that speed's braking distance (``margins.braking_distance``)."""
    top = margins.full_margin_speed()
    # Above ``top`` the margin is whole: the speed is the one that stops short of the first
    # point without it.
    free = _room_ahead(s, clearance, margins.PLAN_STOP_MARGIN_M)
    far = free > margins.braking_distance(top)
    allowed = np.where(far, margins.stopping_speed(np.where(far, free, 0.0)), 0.0)
    for speed in np.arange(top, 0.0, -SPEED_STEP_MPS):
        if np.all(allowed > 0.0):
            break
        fits = _room_ahead(s, clearance, margins.stop_margin(speed))
        ok = (allowed == 0.0) & (fits >= margins.braking_distance(speed))
        allowed = np.where(ok, speed, allowed)
    return allowed


def room_speeds(s: np.ndarray, clearance: np.ndarray) -> np.ndarray:
    """Per node of a path (arc lengths ``s``, the footprint's clearances, m), the highest speed
    a plan may drive there, m/s: the lower of :func:`tracked_speeds` and
    :func:`monitored_speeds`."""
    return np.minimum(tracked_speeds(clearance), monitored_speeds(s, clearance))


def room_cap(scenario: Scenario, widened_by_m: float = 0.0) -> SpeedCap:
    """The speed cap by place (:func:`room_speeds`) of the robot's true footprint in
    ``scenario``, whose footprint was widened by ``widened_by_m`` a side for planning (m: the
    plan's ``clearance_m``)."""
    shapes = obstacle_shapes(scenario)
    bodies = Obstacles.build(shapes.disks, (), shapes.polygons, shapes.box)
    radius = scenario.robot.radius - widened_by_m

    def cap(xy: np.ndarray) -> np.ndarray:
        # The room of each interval, sampled at its ends and seven points between (a post
        # beside a 3 cm interval's middle is nearer than to either end; between samples 4 mm
        # apart the distance dips by well under 0.1 mm); between two nodes the speed is at most
        # the faster one's, so each node takes the room of both intervals beside it.
        u = np.linspace(0.0, 1.0, INTERVAL_SAMPLES + 1)
        points = xy[:-1, None, :] + u[None, :, None] * np.diff(xy, axis=0)[:, None, :]
        distance, _ = bodies.distance(points.reshape(-1, 2))
        interval = distance.reshape(len(xy) - 1, -1).min(axis=1) - radius
        clearance = np.empty(len(xy))
        clearance[0], clearance[-1] = interval[0], interval[-1]
        clearance[1:-1] = np.minimum(interval[:-1], interval[1:])
        s = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(xy, axis=0).T))])
        return room_speeds(s, clearance)

    return cap
