"""The run's totals on the robot: what it can say about itself without ground truth or geometry.

The simulators' :class:`~balancebot.controller.mission.report.MissionMetrics` scores the true
path against the scenario (clearance with shapely, laps by gate crossings); the robot has
neither truth nor shapely, so its summary carries the odometry's driven length, the
controller's largest |pitch| and the laps its pose scorer saw the robot drive (the mission
guard's, from the pose it steers by: never the plan's own progress), with clearance and drift
unknown.
"""

from __future__ import annotations

import math


class RobotMetrics:
    """Running totals for the summary of a run on the real robot, fed the rig every period."""

    def __init__(self, runner) -> None:
        self.runner = runner
        self.driven_length_m = 0.0
        self.max_abs_pitch = 0.0
        self.contact = None
        """Unknown: no truth to check the footprint against (the simulators' MissionMetrics)."""
        self._last_xy: tuple[float, float] | None = None

    def add(self, rig) -> None:
        xy = rig.pose[:2]
        if self._last_xy is not None:
            self.driven_length_m += math.dist(self._last_xy, xy)
        self._last_xy = xy
        self.max_abs_pitch = max(self.max_abs_pitch, abs(rig.controller.pitch))

    def _observed_laps(self) -> int:
        guard = self.runner.guard
        return 0 if guard is None else guard.scorer.laps

    def summary(self) -> dict:
        """The keys of ``MissionMetrics.summary``: clearance and drift are None (no truth)."""
        return {
            "laps_completed": self._observed_laps(),
            "driven_length_m": self.driven_length_m,
            "min_clearance_m": None,
            "max_abs_pitch": self.max_abs_pitch,
            "odometry_drift_m": None,
        }
