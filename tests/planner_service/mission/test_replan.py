"""Plans from a state (docs/interface.md, "Plan request": state, progress, obstacles): the rest
of the mission from where the robot is, at its speed, through the gates still due."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from balancebot.errors import BalanceBotError, ErrorCode
from balancebot.geometry.cspace import ConfigurationSpace
from balancebot.interface import plan_request as wire
from balancebot.interface.plan import PlanOptions
from balancebot.interface.trajectory import from_wire
from balancebot.planner_service.mission import course, replan, shaping
from balancebot.planner_service.mission.planner import plan_mission
from balancebot.planner_service.mission.replan import Progress, RobotState, plan_from_state
from balancebot.planner_service.trajectory.checks import check
from balancebot.scenario.loader import load_scenario
from balancebot.scenario.model import CircleObstacle

TIME = PlanOptions(objective="time")


@pytest.fixture(scope="module")
def task4():
    scenario = load_scenario("task4-gates-3laps")
    plan = plan_mission(scenario, TIME)
    return scenario, from_wire(plan.extra["trajectory"])


def _row_at(traj, t: float) -> np.ndarray:
    return traj.rows()[round(t / traj.dt_s)]


def _crossed(plan) -> list[str]:
    return [w.gate for w in plan.waypoints if w.kind == "cross"]


def test_a_replan_at_speed_starts_at_the_robot_at_its_speed_and_passes_the_gates_left(task4):
    scenario, traj = task4
    # Mid mission (the plan's own reference there), shoved 8 cm sideways.
    row = _row_at(traj, 0.5 * traj.duration_s)
    progress = _progress_at(scenario, traj, row[0])
    x, y, theta, v = row[1:5]
    assert v > 0.5
    side = np.array([-math.sin(theta), math.cos(theta)])
    state = RobotState(x + 0.08 * side[0], y + 0.08 * side[1], theta, v)
    plan = plan_from_state(scenario, TIME, state, progress)
    out = from_wire(plan.extra["trajectory"])
    first = out.rows()[0]
    assert math.dist(first[1:3], (state.x, state.y)) < 1e-3  # the wire's rounding
    # No stop to rejoin: at top speed the bend back costs the outer wheel a little speed.
    assert first[4] >= 0.95 * v
    assert first[4] == pytest.approx(plan.extra["replan"]["entry_v"], abs=2e-4)
    assert abs(math.remainder(first[3] - theta, math.tau)) < 0.05
    assert out.rows()[-1, 4] == 0.0
    names = [g.name for g in scenario.gates]
    due = (scenario.laps - progress.lap + 1) * len(names) - progress.next_gate
    assert _crossed(plan) == (names * scenario.laps)[-due:]
    # Within the limits; the kinematic residue at g2's hairpin is the course's own (the full
    # plan shows the same, a few mm), so only the limits are asserted here.
    assert [p for p in check(out, from_rest=False) if "follow" not in p] == []
    # Clear of every post and obstacle all along (gates open: the gate rule is the course's).
    space = ConfigurationSpace(scenario).with_closed_gates(())
    assert space.clearances(out.rows()[:, 1:3]).min() > 0.0


def test_a_robot_at_rest_may_turn_toward_the_course_first(task4):
    scenario, traj = task4
    row = _row_at(traj, 0.3 * traj.duration_s)
    state = RobotState(row[1], row[2], row[3] + 2.5, 0.0)  # facing almost backwards
    plan = plan_from_state(scenario, TIME, state, Progress(next_gate=0, lap=2))
    rows = from_wire(plan.extra["trajectory"]).rows()
    assert rows[0, 4] == 0.0 and plan.extra["replan"]["turned_in_place"]
    assert abs(rows[0, 3] - math.remainder(state.theta, math.tau)) < 1e-3  # wire rounding
    assert _crossed(plan)[:2] == ["g1", "g2"] and len(_crossed(plan)) == 8


def test_the_course_is_shaped_once_per_world(task4, monkeypatch):
    scenario, traj = task4
    rows = [_row_at(traj, t * traj.duration_s) for t in (0.2, 0.4, 0.6)]
    asks = [(RobotState(*r[1:5]), _progress_at(scenario, traj, r[0])) for r in rows]
    calls = []
    real = shaping.shape_route
    monkeypatch.setattr(shaping, "shape_route", lambda *a: calls.append(1) or real(*a))
    course._CACHE.clear()
    for state, progress in asks:
        plan_from_state(scenario, TIME, state, progress)
    assert len(calls) == 1


def _progress_at(scenario, traj, t: float) -> Progress:
    """The progress the full plan's crossings imply at time ``t``."""
    plan = plan_mission(scenario, TIME)
    from balancebot.controller.tracking.trajectory import waypoint_times

    cross = [w for w in plan.waypoints if w.kind == "cross"]
    times = waypoint_times(traj.rows(), [(w.x, w.y) for w in cross])
    passed = sum(1 for c in times if c <= t)
    lap, gate = divmod(passed, len(scenario.gates))
    return Progress(gate, lap + 1)


def test_an_obstacle_on_the_course_is_avoided(task4):
    scenario, traj = task4
    row = _row_at(traj, 0.3 * traj.duration_s)
    progress = _progress_at(scenario, traj, row[0])
    ahead = _row_at(traj, 0.3 * traj.duration_s + 1.0)  # where the plan is a second later
    box = CircleObstacle((float(ahead[1]), float(ahead[2])), 0.08)
    plan = plan_from_state(scenario, TIME, RobotState(*row[1:5]), progress, (box,))
    xy = from_wire(plan.extra["trajectory"]).rows()[:, 1:3]
    gap = np.hypot(xy[:, 0] - box.center[0], xy[:, 1] - box.center[1]).min()
    assert gap > box.radius + scenario.robot.radius
    assert len(_crossed(plan)) == len(
        _crossed(plan_from_state(scenario, TIME, RobotState(*row[1:5]), progress))
    )


@pytest.mark.parametrize(
    ("state", "progress", "code"),
    [
        (RobotState(0.62, -0.01, 0.0, 0.5), Progress(0, 1), ErrorCode.START_OCCUPIED),  # a post
        (RobotState(3.0, 0.0, 0.0, 0.5), Progress(0, 1), ErrorCode.START_OUT_OF_BOUNDS),
        (RobotState(0.0, 0.0, 0.0, 0.0), Progress(0, 4), ErrorCode.INVALID_REQUEST),
        (RobotState(0.0, 0.0, 0.0, 0.0), Progress(5, 1), ErrorCode.INVALID_REQUEST),
    ],
)
def test_bad_states_are_refused_with_their_codes(task4, state, progress, code):
    scenario, _ = task4
    with pytest.raises(BalanceBotError) as caught:
        plan_from_state(scenario, TIME, state, progress)
    assert caught.value.code == code


def test_the_wire_carries_state_progress_and_obstacles():
    request = wire.build_request(
        "task4-gates-3laps",
        objective="time",
        state={"x": 0.1, "y": 0.2, "theta": 0.3, "v": 0.4},
        progress={"next_gate": 2, "lap": 3},
        obstacles=[{"circle": {"center": [0.5, 0.5], "radius": 0.1}}],
    )
    decoded = wire.decode_request(json.dumps(request).encode())
    assert decoded.replan
    args = decoded.replan_args()
    assert args["state"] == RobotState(0.1, 0.2, 0.3, 0.4, 0.0)
    assert args["progress"] == Progress(2, 3)
    assert args["obstacles"] == (CircleObstacle((0.5, 0.5), 0.1),)


@pytest.mark.parametrize(
    ("extra", "field"),
    [
        ({"state": {"x": 0, "y": 0}}, "state.theta"),
        ({"state": {"x": 0, "y": 0, "theta": 0, "vx": 1}}, "state.vx"),
        ({"state": {"x": 0, "y": 0, "theta": 0, "v": -1}}, "state.v"),
        ({"state": {"x": 0, "y": 0, "theta": 0}, "progress": {"lap": 0}}, "progress.lap"),
        ({"progress": {"lap": 1}}, "progress"),
        ({"state": {"x": 0, "y": 0, "theta": 0}, "obstacles": {}}, "obstacles"),
        ({"gates": []}, "gates"),
        ({"state": {"x": 0, "y": 0, "theta": 0}, "gates": [{"name": "g1"}]}, "gates[0].left"),
    ],
)
def test_bad_replan_fields_are_named(extra, field):
    request = {**wire.build_request("task4-gates-3laps", objective="time"), **extra}
    with pytest.raises(BalanceBotError) as caught:
        wire.decode_request(json.dumps(request).encode())
    assert caught.value.code == ErrorCode.INVALID_REQUEST
    assert caught.value.problems[0].field == field


def test_a_bad_extra_obstacle_is_named():
    request = wire.build_request(
        "task4-gates-3laps",
        objective="time",
        state={"x": 0.0, "y": 0.0, "theta": 0.0},
        obstacles=[{"circle": {"center": [0.5, 0.5], "radius": -1}}],
    )
    decoded = wire.decode_request(json.dumps(request).encode())
    with pytest.raises(BalanceBotError) as caught:
        decoded.replan_args()
    assert caught.value.problems[0].field == "obstacles[0].circle.radius"


def test_a_worker_answers_a_replan_request(task4):
    from balancebot.planner_service.service.worker_process import run_job

    scenario, traj = task4
    row = _row_at(traj, 0.45 * traj.duration_s)
    progress = _progress_at(scenario, traj, row[0])
    request = wire.build_request(
        "task4-gates-3laps",
        objective="time",
        state=dict(zip(("x", "y", "theta", "v"), map(float, row[1:5]), strict=True)),
        progress={"next_gate": progress.next_gate, "lap": progress.lap},
    )
    status, body = run_job(plan_mission, wire.decode_request(json.dumps(request).encode()))
    assert status == "ok", body
    assert body["replan"]["lap"] == progress.lap
    assert from_wire(body["trajectory"]).rows()[0, 4] == pytest.approx(row[4], abs=0.05)


@pytest.mark.parametrize("v", [0.0, 0.8])
def test_with_no_curve_back_a_detour_is_led_by_the_leg_planner(v, monkeypatch):
    # Out of g1's passage round its right post (0.62, -0.01). Where no curve rejoins the
    # course from the robot (forced here: the first rejoin asked fails), the leg planner leads
    # it round the post to g1's enter point (a moving robot first brakes straight ahead) and
    # it rejoins from there.
    scenario = load_scenario("seed-gates-x10")
    state = RobotState(0.644, 0.151, 1.57, v)
    real, calls = replan._rejoin, []

    def first_fails(*args):
        calls.append(args[4])
        if len(calls) == 1:
            raise BalanceBotError.of(ErrorCode.NO_VALID_PATH, "no way back (forced)", "state")
        return real(*args)

    monkeypatch.setattr(replan, "_rejoin", first_fails)
    plan = plan_from_state(scenario, TIME, state, Progress(0, 1))
    assert plan.extra["replan"]["kind"] == "detour"
    assert calls[1].v == 0.0  # the rejoin after the detour starts at rest
    assert _crossed(plan) == ["g1", "g2", "g3", "g4"]
    rows = from_wire(plan.extra["trajectory"]).rows()
    assert rows[0, 4] == pytest.approx(v, abs=1e-3)
    space = ConfigurationSpace(scenario).with_closed_gates(())
    assert space.clearances(rows[:, 1:3]).min() > 0.0


def test_a_replan_passes_a_moved_gate_where_it_is_now():
    from balancebot.planner_service.service.worker_process import run_job

    state = {"x": 0.0, "y": 0.0, "theta": 0.0, "v": 0.0}
    moved = [{"name": "g3", "left": [-0.44, -0.61], "right": [-1.01, -0.63]}]  # 0.2 m in x
    request = wire.build_request("task4-gates-3laps", objective="time", state=state)
    status, body = run_job(
        plan_mission, wire.decode_request(json.dumps({**request, "gates": moved}).encode())
    )
    assert status == "ok", body
    g3 = [w for w in body["waypoints"] if w["kind"] == "cross" and w["gate"] == "g3"]
    assert len(g3) == 3
    assert all(-1.01 < w["x"] < -0.44 and abs(w["y"] + 0.62) < 0.02 for w in g3)


def test_the_entry_bound_is_the_whole_paths_backward_pass(task4):
    # Oracle: the bound a candidate gets from the connector and the course's kept braking
    # speeds is the timing's own max_start_speed over the whole remaining path.
    from balancebot.model.limits import derive_limits
    from balancebot.planner_service.trajectory.timing import max_start_speed

    scenario, traj = task4
    limits = derive_limits(voltage=TIME.battery_v)
    kept = course.shaped_course(scenario, TIME, limits)
    rng = np.random.default_rng(3)
    for t in rng.uniform(0.1, 0.9, 6) * traj.duration_s:
        x, y, theta = _row_at(traj, t)[1:4]
        near = replan._nearest(kept.xy, RobotState(x, y, theta), 0, len(kept.xy) - 1)
        j = near + 60
        side = 0.04 * np.array([-math.sin(theta), math.cos(theta)])
        p0 = np.array([x, y]) + side
        curve = course.bezier(
            p0, course.tangent_at(kept.xy, near), kept.xy[j], course.tangent_at(kept.xy, j), 0.2
        )
        whole = np.vstack([curve, kept.xy[j + 1 :]])
        assert replan._entry_bound(kept, curve, j, limits) == pytest.approx(
            max_start_speed(whole, limits), rel=2e-3, abs=2e-3
        )


def test_a_replan_reuses_what_only_the_course_decides(task4, monkeypatch):
    # The stretches between crossings are simplified once per course; a later replan of the
    # same world simplifies only the stretch from its join.
    scenario, traj = task4
    row = _row_at(traj, 0.2 * traj.duration_s)
    progress = _progress_at(scenario, traj, row[0])
    first = plan_from_state(scenario, TIME, RobotState(*row[1:5]), progress)
    calls = []
    real = replan._simplified
    monkeypatch.setattr(replan, "_simplified", lambda xy: calls.append(len(xy)) or real(xy))
    again = plan_from_state(scenario, TIME, RobotState(*row[1:5]), progress)
    assert len(calls) == 1
    assert again.waypoints == first.waypoints


def test_a_robot_well_across_a_gate_it_has_not_passed_is_not_counted_through_it():
    """A gate moved past the robot leaves it on the exit side without a crossing: only a robot
    just across the line (its count lagged a period) passes it where it stands; one 0.14 m
    across (within two footprint radii, which counted before) must still drive through it."""
    scenario = load_scenario("task4-gates-3laps")
    g1 = scenario.gates[0]  # the line x = 0.62, driven through towards -x
    for across, passed in ((0.02, True), (0.14, False)):
        curve = np.array([[0.62 - across, -0.3], [0.62 - across - 0.2, -0.3]])
        assert (course.gate_passage(curve, scenario, g1) is not None) == passed, across


def test_a_robot_at_the_courses_end_gets_a_plan_or_a_refusal_never_a_crash():
    # seed-gates-x10 ends where it starts: a robot there with every gate passed is nearest the
    # course's last point, where no join lies ahead (an IndexError came back as INTERNAL).
    scenario = load_scenario("seed-gates-x10")
    n = len(scenario.gates)
    for v in (0.0, 0.4):
        try:
            plan = plan_from_state(scenario, TIME, RobotState(0.0, 0.0, 0.0, v), Progress(n, 1))
        except BalanceBotError as refused:
            assert refused.code == ErrorCode.NO_VALID_PATH
        else:
            assert _crossed(plan) == []


@pytest.mark.parametrize(("when", "detour"), [(0.3, False), (0.6, False), (0.3, True)])
def test_a_replan_from_a_stop_before_an_added_disk_keeps_the_courses_margin_from_it(
    task4, when, detour, monkeypatch
):
    # The controller stops 5 cm (along the path) short of the first point where an obstacle
    # put down on the path blocks it, and asks from rest. The connector from there was checked
    # against the bare footprint only and ran tangent to the disk: driven with the tracker's
    # error it touched. It keeps the course's clearance from the disk, or, from a robot
    # already nearer than that, comes no nearer than the robot is; so does a detour (forced
    # here: the first rejoin asked fails), whose legs were planned for the bare footprint.
    if detour:
        real, calls = replan._rejoin, []

        def first_fails(*args):
            calls.append(1)
            if len(calls) == 1:
                raise BalanceBotError.of(ErrorCode.NO_VALID_PATH, "forced", "state")
            return real(*args)

        monkeypatch.setattr(replan, "_rejoin", first_fails)
    scenario, traj = task4
    rows, r = traj.rows(), scenario.robot.radius
    k = round(when * traj.duration_s / traj.dt_s)
    ahead = rows[k + round(1.0 / traj.dt_s)]
    disk = CircleObstacle((float(ahead[1]), float(ahead[2])), 0.04)

    def gaps(xy):
        return np.hypot(xy[:, 0] - disk.center[0], xy[:, 1] - disk.center[1]) - disk.radius - r

    xy = rows[k:, 1:3]
    s = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(xy, axis=0).T))])
    blocked = s[int(np.argmax(gaps(xy) <= 0.0))]
    stop = rows[k + int(np.searchsorted(s, blocked - 0.05))]
    progress = _progress_at(scenario, traj, stop[0])
    state = RobotState(float(stop[1]), float(stop[2]), float(stop[3]), 0.0)
    plan = plan_from_state(scenario, TIME, state, progress, (disk,))
    assert plan.extra["replan"]["kind"] == ("detour" if detour else "rejoin")
    margin = plan_mission(scenario, TIME).extra["clearance_m"]
    assert margin > 0.0
    path = from_wire(plan.extra["trajectory"]).rows()[:, 1:3]
    kept = gaps(path)
    assert kept[0] > 0.0
    assert kept.min() >= min(margin, kept[0]) - 2e-3
