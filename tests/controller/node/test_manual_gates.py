"""Task 3 over Zenoh: ``balancebot control --manual`` driven by a scripted ``cmd_vel`` driver,
scored from the pose, with the collision monitor between the commands and the cascade.

The driver is a rotate-translate-rotate tracker fed the controller's telemetry and publishing
its commands, as a careful person at the keyboard would drive.
"""

from __future__ import annotations

import math
import signal

import yaml
from test_control_e2e import control_args, namespace, summary_of

from balancebot.controller.control.gains import DEFAULT
from balancebot.controller.tracking.rtr import RtrParams, RtrTracker
from balancebot.evaluation.gates_task import plan_gates
from balancebot.scenario.loader import load_scenario

SCENARIO = "task3-manual-gates"
RATE = "4"
"""Simulated seconds per wall second: fast, yet slow enough for a driver in the loop."""


def drive_through(listener, waypoints, speed: float, timeout_s: float = 120.0) -> None:
    """Publish an RTR tracker's commands for each telemetry message until it is done."""
    tracker = RtrTracker(waypoints, RtrParams(max_speed=speed), DEFAULT)
    seen = listener.wait_for(lambda m: m["state"] == "manual")
    last_t = listener.messages[seen]["t"]
    while not tracker.done:
        seen = listener.wait_for(lambda m, t=last_t: m["t"] > t, timeout=timeout_s, since=seen)
        message = listener.messages[seen]
        pose = message["pose_odom"]
        v, omega = tracker.step(
            max(1e-3, message["t"] - last_t), (pose["x"], pose["y"], pose["theta"])
        )
        last_t = message["t"]
        listener.put("cmd_vel", {"version": 1, "linear": v, "angular": omega})
    listener.put("cmd_vel", {"version": 1, "linear": 0.0, "angular": 0.0})


def test_a_scripted_driver_passes_the_four_gates_and_a_wrong_way_pass_is_not_counted(
    procs, listeners
):
    scenario = load_scenario(SCENARIO)
    plan, _ = plan_gates(scenario, "astar", margin=0.06, objective="length")
    points = [(w.x, w.y) for w in plan.waypoints[1:]]
    g1 = next(i for i, w in enumerate(plan.waypoints[1:]) if (w.kind, w.gate) == ("exit", "g1"))
    # After g1: back through it against its direction (it is open, so the guard lets it), then
    # through it again the right way, and on to g2.
    enter = next((w.x, w.y) for w in plan.waypoints if (w.kind, w.gate) == ("enter", "g1"))
    points[g1 + 1 : g1 + 1] = [enter, points[g1]]
    ns = namespace()
    listener = listeners(ns)
    control = procs.start(
        *control_args(
            ns, SCENARIO, "--manual", "--plant", "kinematic", connect=(listener.endpoint,)
        ),
        *("--rate", RATE, "--json"),
    )
    drive_through(listener, points, speed=0.4)
    done = listener.wait_for(lambda m: m["laps"] == 1 and abs(m["v"]) < 0.02)
    final = listener.messages[done]
    assert (final["gates_passed"], final["next_gate"]) == (4, "g1")
    assert final["contact"] is False and final["guard"]["mode"] == "on"
    procs.signal(control, signal.SIGINT)
    assert procs.finish(control) == 0
    summary = summary_of(procs, control)
    crossings = [(c["gate"], c["result"]) for c in summary["crossings"]]
    assert [gate for gate, result in crossings if result == "counted"] == ["g1", "g2", "g3", "g4"]
    assert crossings[:3] == [("g1", "counted"), ("g1", "wrong_way"), ("g1", "out_of_order")]
    wrong_way = [c for c in summary["crossings"] if c["result"] == "wrong_way"]
    # The one pass back through g1 is the only wrong-way pass (the plan never makes one), and
    # it fails the mission though g1 was open (stopped by a signal, the exit status stays 0).
    assert summary["wrong_way"] == final["wrong_way"] == len(wrong_way) == 1
    assert all(c["open"] for c in wrong_way)
    assert summary["ok"] is False
    assert (summary["gates_passed"], summary["laps"], summary["laps_completed"]) == (4, 1, 1)
    assert summary["mission_time_s"] > 0 and len(summary["lap_times_s"]) == 1
    assert summary["contact"] is False and summary["min_clearance_m"] > 0.0


RANGE = {
    "version": 1,
    "name": "guard-range",
    "arena": {"xmin": -2.0, "xmax": 2.0, "ymin": -2.0, "ymax": 2.0},
    "robot": {"max_width": 0.245},
    "start": {"x": -1.7, "y": 1.0, "theta": 0.0},
    "gates": [{"name": "g1", "left": [1.0, 1.0], "right": [1.0, 0.4]}],
}
"""Straight ahead of the start, 2.56 m away, g1's left post."""


def test_cmd_vel_at_a_post_on_the_dynamic_simulator_stops_short_and_turns_away(
    procs, listeners, tmp_path
):
    path = tmp_path / "range.yaml"
    path.write_text(yaml.safe_dump(RANGE))
    ns = namespace()
    listener = listeners(ns)
    control = procs.start(
        *control_args(
            ns, str(path), "--manual", "--plant", "dynamic", connect=(listener.endpoint,)
        ),
        *("--rate", RATE, "--json"),
    )
    seen = listener.wait_for(lambda m: m["state"] == "manual")

    def command_until(linear, angular, predicate, timeout_s=60.0):
        nonlocal seen
        last_t = listener.messages[seen]["t"]
        while True:
            listener.put("cmd_vel", {"version": 1, "linear": linear, "angular": angular})
            seen = listener.wait_for(
                lambda m, t=last_t: m["t"] >= t + 0.1, timeout=timeout_s, since=seen
            )
            last_t = listener.messages[seen]["t"]
            if predicate(listener.messages[seen]):
                return listener.messages[seen]

    stopped = command_until(
        0.8, 0.0, lambda m: m["guard"]["state"] == "stop" and abs(m["v"]) < 0.01
    )
    assert stopped["guard"]["obstacle"] == "g1 left post"
    assert stopped["pose_true"]["x"] < 1.0 - 0.02 - 0.1225
    command_until(0.0, 2.0, lambda m: math.cos(m["pose_true"]["theta"]) < -0.98)
    away = command_until(0.5, 0.0, lambda m: m["pose_true"]["x"] < stopped["pose_true"]["x"] - 0.3)
    assert away["guard"]["state"] == "clear"
    procs.signal(control, signal.SIGINT)
    assert procs.finish(control) == 0
    summary = summary_of(procs, control)
    assert summary["contact"] is False and summary["min_clearance_m"] > 0.0
    assert summary["guard"]["stopped_s"] > 0.0
