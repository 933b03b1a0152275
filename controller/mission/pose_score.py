"""How good the robot's pose was: truth - estimate, scored like the report's Table 4.

The report measures its odometry against Optitrack by the mean of the differences over the
run. :class:`PoseScore` keeps that mean for two poses at once: the one the controller steered
by (the fused estimate when there is one: ``mean_diff``) and the odometry alone
(``mean_diff_odometry``), and the last difference of each (``final_error``,
``final_error_odometry``; ``final_pose_error_m`` is the estimate's distance from the truth at
the end, ``max_pose_error_m`` its largest over the run, a dropout's worst). Running sums:
nothing grows with the length of the run. Headings are wrapped.
:func:`pose_fields` gives the telemetry's poses and ``pose_source``.
"""

from __future__ import annotations

import math

import numpy as np

from balancebot.controller.control.pose_fusion import FUSED, ODOMETRY
from balancebot.geometry.angles import wrap_angle

KEYS = ("x", "y", "theta")


def odometry_pose(rig) -> tuple[float, float, float]:
    """The rig's odometry alone (its ``pose`` when it has no ``odometry``)."""
    odometry = getattr(rig, "odometry", None)
    if odometry is None:
        return rig.pose
    return odometry.x, odometry.y, odometry.theta


def pose_source(rig) -> str:
    """``"fused"`` or ``"odometry"``: where the rig's ``pose`` comes from now."""
    estimator = getattr(rig, "estimator", None)
    return ODOMETRY if estimator is None else estimator.source


def estimator_stats(rig) -> dict:
    """What became of the rig's capture samples (empty without an estimator)."""
    estimator = getattr(rig, "estimator", None)
    return {} if estimator is None else estimator.stats()


def pose_fields(rig) -> dict:
    """Telemetry: the odometry pose, the pose the controller uses, and its source."""
    ox, oy, otheta = odometry_pose(rig)
    x, y, theta = rig.pose
    fusion = getattr(getattr(rig, "estimator", None), "fusion", None)
    return {
        "pose_odom": {"x": ox, "y": oy, "theta": otheta},
        "pose": {"x": x, "y": y, "theta": theta},
        "pose_source": pose_source(rig),
        # A sideways skid turns no wheel: only capture sees it, and says so here.
        "capture_disagreement_m": None if fusion is None else fusion.disagreement_m,
        "capture_disagrees": False if fusion is None else fusion.disagrees,
    }


def _difference(truth, pose) -> np.ndarray:
    d = np.asarray(truth[:3], dtype=float) - np.asarray(pose[:3], dtype=float)
    d[2] = wrap_angle(d[2])
    return d


class PoseScore:
    """Running mean and last value of truth - estimate and truth - odometry."""

    _DISTANCES = ("final_pose_error_m", "max_pose_error_m")

    def __init__(self) -> None:
        self.count = 0
        self._sum = np.zeros(3)
        self._sum_odometry = np.zeros(3)
        self._last = np.full(3, math.nan)
        self._last_odometry = np.full(3, math.nan)
        self.max_pose_error_m = 0.0

    def add(self, truth, estimate, odometry) -> None:
        """One period's (x, y, theta) of the truth, the estimate and the odometry."""
        self._last = _difference(truth, estimate)
        self._last_odometry = _difference(truth, odometry)
        self._sum += self._last
        self._sum_odometry += self._last_odometry
        self.count += 1
        self.max_pose_error_m = max(self.max_pose_error_m, self.final_pose_error_m)

    def add_rig(self, rig) -> None:
        """The rig's poses now; nothing when it has no truth (the real robot)."""
        truth = rig.truth
        if truth is not None:
            self.add((truth.x, truth.y, truth.theta), rig.pose, odometry_pose(rig))

    @classmethod
    def of_trace(cls, trace) -> PoseScore:
        """The score of a rig's recorded trace (:class:`~.experiments.Trace`)."""
        score = cls()
        for truth, estimate, odometry in zip(
            trace.truth, trace.estimate, trace.odometry, strict=True
        ):
            score.add(truth, estimate, odometry)
        return score

    @property
    def mean_diff(self) -> tuple[float, float, float]:
        return self._mean(self._sum)

    @property
    def mean_diff_odometry(self) -> tuple[float, float, float]:
        return self._mean(self._sum_odometry)

    @property
    def final_error(self) -> tuple[float, float, float]:
        return tuple(float(v) for v in self._last)  # type: ignore[return-value]

    @property
    def final_pose_error_m(self) -> float:
        return float(math.hypot(self._last[0], self._last[1]))

    def _mean(self, total: np.ndarray) -> tuple[float, float, float]:
        if self.count == 0:
            return (math.nan,) * 3  # type: ignore[return-value]
        return tuple(float(v) for v in total / self.count)  # type: ignore[return-value]

    def to_json(self) -> dict:
        """The score's fields (null without a single sample)."""
        if self.count == 0:
            names = ("mean_diff", "mean_diff_odometry", "final_error", "final_error_odometry")
            return {name: None for name in names} | dict.fromkeys(self._DISTANCES)
        return {
            "mean_diff": dict(zip(KEYS, self.mean_diff, strict=True)),
            "mean_diff_odometry": dict(zip(KEYS, self.mean_diff_odometry, strict=True)),
            "final_error": dict(zip(KEYS, self.final_error, strict=True)),
            "final_error_odometry": dict(
                zip(KEYS, (float(v) for v in self._last_odometry), strict=True)
            ),
            "final_pose_error_m": self.final_pose_error_m,
            "max_pose_error_m": self.max_pose_error_m,
        }


def pose_report(rig) -> dict:
    """A recorded run's score (:class:`PoseScore`), its pose source and, with an estimator,
    what became of the capture samples."""
    report = PoseScore.of_trace(rig.trace).to_json()
    if getattr(rig, "estimator", None) is None:
        return report | {"pose_source": ODOMETRY}
    return report | {"pose_source": FUSED, "mocap": estimator_stats(rig)}
