"""Scoring the pose like Table 4, the telemetry's pose fields, and the rig steering by fusion."""

from __future__ import annotations

import math
from types import SimpleNamespace

import pytest

from balancebot.controller.mission.fused_pose import FusedPose
from balancebot.controller.mission.pose_score import PoseScore, pose_fields
from balancebot.controller.sim.mocap import MocapFaults
from balancebot.controller.sim.rig import Trace
from balancebot.evaluation.tasks import TaskOptions, run_square


def test_means_and_final_errors_of_estimate_and_odometry():
    score = PoseScore()
    score.add((1.0, 1.0, 3.1), (0.99, 1.0, -3.1), (0.9, 1.1, 3.0))
    score.add((2.0, 0.0, 0.0), (1.97, 0.04, 0.0), (1.8, 0.2, 0.1))
    assert score.mean_diff == pytest.approx((0.02, -0.02, (6.2 - 2 * math.pi) / 2))
    assert score.mean_diff_odometry == pytest.approx((0.15, -0.15, 0.0))
    obj = score.to_json()
    assert obj["final_error"] == pytest.approx({"x": 0.03, "y": -0.04, "theta": 0.0})
    assert obj["final_error_odometry"] == pytest.approx({"x": 0.2, "y": -0.2, "theta": -0.1})
    assert obj["final_pose_error_m"] == pytest.approx(0.05)
    assert obj["max_pose_error_m"] == pytest.approx(0.05)
    score.add((0.0, 0.0, 0.0), (0.0, 0.01, 0.0), (0.0, 0.0, 0.0))
    assert score.to_json()["max_pose_error_m"] == pytest.approx(0.05)
    assert score.final_pose_error_m == pytest.approx(0.01)


def test_an_empty_score_is_null():
    obj = PoseScore().to_json()
    assert obj["mean_diff"] is None and obj["final_pose_error_m"] is None
    assert obj["max_pose_error_m"] is None


def test_of_trace_reads_the_recorded_columns():
    trace = Trace()
    trace.truth = [(1.0, 0.0, 0.0, 0.0, 0.0, 0.0)]
    trace.estimate = [(0.9, 0.0, 0.0)]
    trace.odometry = [(0.5, 0.0, 0.0)]
    score = PoseScore.of_trace(trace)
    assert score.mean_diff[0] == pytest.approx(0.1)
    assert score.mean_diff_odometry[0] == pytest.approx(0.5)


def test_telemetry_pose_fields_keep_odometry_and_estimate_apart():
    odometry = SimpleNamespace(x=1.0, y=2.0, theta=0.1)
    estimator = SimpleNamespace(pose=(1.1, 2.1, 0.2), source="fused")
    rig = SimpleNamespace(odometry=odometry, estimator=estimator, pose=estimator.pose)
    fields = pose_fields(rig)
    assert fields["pose_odom"] == {"x": 1.0, "y": 2.0, "theta": 0.1}
    assert fields["pose"] == {"x": 1.1, "y": 2.1, "theta": 0.2}
    assert fields["pose_source"] == "fused"
    bare = SimpleNamespace(pose=(0.0, 0.0, 0.0))
    assert pose_fields(bare)["pose_source"] == "odometry"


def test_without_mocap_the_rig_steers_by_odometry():
    result = run_square(TaskOptions(plant="kinematic"), laps=1)
    obj = result.to_json()
    assert obj["pose_source"] == "odometry"
    assert obj["mean_diff"] == obj["mean_diff_odometry"]
    assert "mocap" not in obj


def test_with_mocap_the_square_is_driven_on_the_fused_pose():
    faults = MocapFaults(dropout_every_s=4.0)
    result = run_square(TaskOptions(plant="kinematic", mocap=faults), laps=1)
    obj = result.to_json()
    assert obj["pose_source"] == "fused"
    assert result.laps == 1
    fused = [abs(v) for v in obj["mean_diff"].values()]
    assert max(fused[:2]) < 0.002 and fused[2] < 0.005
    assert obj["final_pose_error_m"] < 0.005
    odometry_final = math.hypot(*list(obj["final_error_odometry"].values())[:2])
    assert obj["final_pose_error_m"] < odometry_final / 3
    mocap = obj["mocap"]
    assert mocap["dropped"] > 0 and mocap["accepted"] > 100
    assert mocap["accepted"] + mocap["rejected"] + mocap["late"] <= mocap["captured"]


def test_fused_pose_starts_where_the_odometry_restarts():
    estimator = FusedPose()
    estimator.reset((1.0, 2.0, 0.5), t=3.0)
    rig = SimpleNamespace(t=3.01, odometry=SimpleNamespace(x=1.01, y=2.0, theta=0.5), truth=None)
    estimator.update(rig)
    assert estimator.pose == pytest.approx((1.01, 2.0, 0.5))
    assert estimator.source == "odometry"
