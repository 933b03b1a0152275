"""The mission metrics' clearance batch with the loader's 1000 obstacles, against its peer.

The peer is the batch as it was before controller/mission/path_metrics.py: every point against
every post and circle (numpy) and every polygon rebuilt and measured (shapely), per batch.
Both see the same 40 batches of 256 periods of a random drive at 0.6 m/s and must agree on the
least clearance; the figure is their time per batch and its ratio, in the same run.

    .venv/bin/python balancebot/evaluation/clearance_batch.py
"""

from __future__ import annotations

import math
import time

import numpy as np
import shapely

from balancebot.controller.mission.path_metrics import ClearanceField, post_disks
from balancebot.scenario.model import (
    Arena,
    CircleObstacle,
    PolygonObstacle,
    Pose,
    RobotSpec,
    Scenario,
)

BATCH, BATCHES, OBSTACLES = 256, 40, 1000


def peer(xy: np.ndarray, scenario: Scenario) -> float:
    """The old batch: brute force, geometry rebuilt every call."""
    disks = post_disks(scenario)
    d = np.hypot(xy[:, None, 0] - disks[None, :, 0], xy[:, None, 1] - disks[None, :, 1])
    best = float(np.min(d - disks[None, :, 2]))
    points = shapely.points(xy)
    for ob in scenario.obstacles:
        if isinstance(ob, PolygonObstacle):
            best = min(best, float(np.min(shapely.distance(shapely.Polygon(ob.vertices), points))))
    return best - scenario.robot.radius


def main() -> None:
    rng = np.random.default_rng(0)
    obstacles = []
    for i in range(OBSTACLES):
        x, y = rng.uniform(-9.0, 9.0, 2)
        corner = ((x, y), (x + 0.1, y), (x, y + 0.1))
        obstacles.append(CircleObstacle((x, y), 0.05) if i % 2 else PolygonObstacle(corner))
    scenario = Scenario(
        "clearance-bench", Arena(-10, 10, -10, 10), RobotSpec(), Pose(0, 0, 0), Pose(0, 0),
        obstacles=tuple(obstacles),
    )  # fmt: skip
    steps = rng.normal(size=(BATCH * BATCHES, 2))
    steps *= 0.006 / np.linalg.norm(steps, axis=1)[:, None]
    batches = np.array_split(np.cumsum(steps, axis=0), BATCHES)
    began = time.perf_counter()
    expected = min(peer(b, scenario) for b in batches)
    peer_s = (time.perf_counter() - began) / BATCHES
    began = time.perf_counter()
    field, least = ClearanceField(scenario), math.inf  # the geometry built once, timed too
    for b in batches:
        least = field.min_over(b, least)
    ours_s = (time.perf_counter() - began) / BATCHES
    assert least == expected, (least, expected)
    print(
        f"{OBSTACLES} obstacles, batches of {BATCH}: path_metrics {1e3 * ours_s:.2f} ms, "
        f"peer {1e3 * peer_s:.1f} ms per batch ({peer_s / ours_s:.0f}x); least {least:.4f} m"
    )


if __name__ == "__main__":
    main()
