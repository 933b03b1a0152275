"""When the controller replans (controller/mission/replan.py): on invalidation, after an
interruption, on straying with hysteresis; throttled; one at a time; logged."""

from __future__ import annotations

import itertools

from balancebot.controller.mission.replan import ReplanParams, ReplanPolicy

DT = 0.01


def _run(policy: ReplanPolicy, errors, t0: float = 0.0) -> list[tuple[float, str]]:
    """Step the policy over cross-track ``errors`` (one per period), answering each replan at
    once; the replans asked, with their times."""
    asked = []
    for k, e in enumerate(errors):
        t = t0 + k * DT
        reason = policy.due(t, e, 0.0)
        if reason is not None:
            policy.sent(t, reason)
            policy.answered(t + DT, used=True)
            asked.append((t, reason))
    return asked


def test_a_robot_on_its_trajectory_never_replans():
    assert _run(ReplanPolicy(), [0.01] * 500) == []


def test_straying_replans_once_until_the_robot_comes_back():
    policy = ReplanPolicy()
    # Far off for 3 s (the replan's trajectory would bring it back; here it stays off).
    asked = _run(policy, [0.3] * 300)
    assert len(asked) == 1 and "strayed 0.30 m" in asked[0][1]
    # Back on, then off again: a second replan.
    asked = _run(policy, [0.02] * 50 + [0.3] * 50, t0=3.0)
    assert len(asked) == 1


def test_events_are_throttled_to_two_a_second():
    policy = ReplanPolicy(ReplanParams(min_interval_s=0.5))
    asked = []
    for k in range(200):  # the world changes every period for 2 s
        t = k * DT
        policy.invalidate("world changed")
        reason = policy.due(t, 0.0, 0.0)
        if reason is not None:
            policy.sent(t, reason)
            policy.answered(t, used=True)
            asked.append(t)
    assert len(asked) == 4
    assert all(b - a >= 0.5 - 1e-9 for a, b in itertools.pairwise(asked))


def test_no_second_replan_while_one_is_out():
    policy = ReplanPolicy()
    policy.after_interruption("hold")
    reason = policy.due(0.0, 0.0, 0.0)
    assert reason == "after hold"
    policy.sent(0.0, reason)
    policy.invalidate("world changed")
    assert policy.due(2.0, 0.5, 0.0) is None  # still out
    policy.answered(2.5, used=False)
    assert policy.due(2.5, 0.0, 0.0) == "world changed"
    summary = policy.log.summary()
    assert summary["replans"] == 1 and summary["replans_used"] == 0
    assert summary["replan_took_s"] == [2.5]


def test_time_behind_counts_as_straying():
    policy = ReplanPolicy()
    assert policy.due(0.0, 0.0, 1.5) == "1.5 s behind the trajectory"


from balancebot.controller.mission.options import task_robot  # noqa: E402
from balancebot.model.limits import derive_limits  # noqa: E402


class _Rig:
    def __init__(self) -> None:
        self.t, self.pose, self.speed, self.ready = 0.0, (0.1, 0.2, 0.3), 0.4, True


class _Tracker:
    tau, cross_track_m = 0.0, 0.0


class _Runner:
    """What a Replanner reads of a MissionRunner."""

    def __init__(self) -> None:
        self.rig, self.state, self.tracker = _Rig(), "holding", _Tracker()
        self.gates_passed, self.started_at, self.adopted = 5, 0.0, []
        self.limits = derive_limits(task_robot())

    def adopt_plan(self, waypoints, rows, tau) -> None:
        self.adopted.append((len(waypoints), len(rows), tau))


class _Refused:
    def poll(self, _now):
        from balancebot.errors import BalanceBotError, ErrorCode

        raise BalanceBotError.of(ErrorCode.NO_VALID_PATH, "no way back")


def test_the_end_of_a_hold_asks_for_a_replan_from_where_the_robot_is():
    from balancebot.controller.mission.replan import Replanner

    runner, asked = _Runner(), []
    replanner = Replanner(
        runner, {"version": 1}, lambda req, now: asked.append(req) or _Refused(), 4, 3, say=str
    )
    replanner.step(0.0)  # holding: nothing
    runner.state = "driving"
    runner.rig.t = 0.01
    replanner.step(0.01)
    assert len(asked) == 1
    assert asked[0]["state"] == {"x": 0.1, "y": 0.2, "theta": 0.3, "v": 0.4}
    assert asked[0]["progress"] == {"next_gate": 1, "lap": 2}  # 5 gates of 4 a lap passed
    assert asked[0]["objective"] == "time"
    assert replanner.policy.log.records[0].reason == "after hold"
    replanner.step(0.02)  # the answer: refused; the robot drives on, nothing swapped
    assert runner.adopted == [] and "NO_VALID_PATH" in replanner.telemetry()["last_error"]
    assert replanner.policy.log.summary()["replans_used"] == 0


def test_a_stop_on_the_path_brakes_along_it_then_stands():
    import numpy as np

    from balancebot.controller.mission.replan import STOP_HOLD_S, stop_on_path

    rows = np.array([[k * 0.02, k * 0.02, 0.0, 0.0, 1.0, 0.0] for k in range(200)])
    stop = stop_on_path(rows, 1.0, 1.0, 0.5, 0.01)
    assert stop[0, 1] == 1.0 and stop[0, 4] == 1.0  # from where the reference is, at its speed
    assert np.all(np.diff(stop[:, 4]) <= 1e-12)  # braking only
    assert np.max(-np.diff(stop[:, 4]) / 0.01) <= 0.5 + 1e-9
    moving = stop[stop[:, 4] > 0.0]
    assert moving[-1, 1] - 1.0 <= 1.0**2 / (2 * 0.5) + 1e-9  # stopped within v^2 / 2a, on the path
    assert np.all(stop[:, 2] == 0.0)
    assert stop[-1, 0] - moving[-1, 0] >= STOP_HOLD_S - 0.02


def test_a_blocked_way_ahead_stops_the_robot_until_the_replan_comes():
    import numpy as np

    from balancebot.controller.mission.replan import Replanner

    class Guard:
        scorer = None  # no scoring: the plan's count

        def path_clear(self, points):
            return False  # a box was put down on the path

    class Tracker(_Tracker):
        tau = 0.5

        def ahead(self, pose, seconds):
            return np.zeros((3, 2))

    runner = _Runner()
    runner.state, runner.tracker, runner.guard = "driving", Tracker(), Guard()
    runner.trajectory = np.array([[k * 0.02, k * 0.02, 0.0, 0.0, 1.0, 0.0] for k in range(200)])
    runner.rig.dt = 0.01
    asked = []
    replanner = Replanner(
        runner, {}, lambda req, now: asked.append(req) or _Refused(), 4, 3, say=str
    )
    replanner.world_changed("the arena changed (update 1)")
    assert len(runner.adopted) == 1 and runner.adopted[0][2] == 0.0
    replanner.step(0.0)
    assert asked[0]["state"]["v"] == 0.0  # asked from where the stop ends, at rest
    assert asked[0]["state"]["x"] > 0.5
    assert replanner.policy.log.records[0].reason == "the arena changed (update 1)"


def test_replans_that_pass_no_gate_stop_after_three():
    from balancebot.controller.mission.replan import MAX_FRUITLESS, Replanner

    class Answered:
        def poll(self, _now):
            return None

    runner, asked = _Runner(), []
    runner.state, runner.tracker = "driving", _Tracker()
    replanner = Replanner(runner, {}, lambda req, now: asked.append(req) or Answered(), 4, 3)
    for k in range(3000):  # 30 s stuck (the reference never advances), no gate passed
        runner.rig.t = k * 0.01
        before = len(asked)
        replanner.step(runner.rig.t)
        if len(asked) > before:  # answered and swapped in at once: a new tracker, as stuck
            replanner._fetch, replanner.policy._out = None, None
            runner.tracker = _Tracker()
    assert len(asked) == MAX_FRUITLESS
    assert all("behind" in r.reason for r in replanner.policy.log.records)


def test_a_stop_brakes_hard_enough_to_end_short_of_what_blocks_it():
    """A box 1.1 m ahead at 1.3 m/s: the gentle 0.6 m/s^2 needs 1.4 m; the stop brakes harder,
    within the drive limits, so that lag, braking and margin fit in the room there is."""
    from balancebot.controller.mission.replan import (
        STOP_DECEL_MPS2,
        STOP_LAG_S,
        STOP_SHORT_M,
        stop_decel,
    )

    most = derive_limits(task_robot()).decel_mps2
    assert stop_decel(0.5, 3.0, most) == STOP_DECEL_MPS2  # room: gentle
    decel = stop_decel(1.3, 1.1, most)
    assert STOP_DECEL_MPS2 < decel <= most
    assert 1.3 * STOP_LAG_S + 1.3**2 / (2 * decel) + STOP_SHORT_M <= 1.1 + 1e-9
    assert stop_decel(1.3, 0.3, most) == most  # no room: the most the limits allow


def test_a_way_blocked_while_a_replan_is_out_brakes_and_asks_again_from_the_stop():
    """The trajectory is checked against the world known now while a replan is out: when it
    runs into something, the robot brakes along it, the replan out (asked from where the robot
    was) is dropped and one is asked from where the stop ends."""
    import numpy as np

    from balancebot.controller.mission.replan import Replanner

    class Guard:
        clear, scorer = True, None

        def path_clear(self, points):
            return self.clear

    class Tracker(_Tracker):
        tau = 0.5

        def ahead(self, pose, seconds):
            return np.column_stack([np.linspace(0.5, 2.0, 20), np.zeros(20)])

    class Out:
        def poll(self, _now):
            return None

    runner = _Runner()
    runner.state, runner.tracker, runner.guard = "driving", Tracker(), Guard()
    runner.trajectory = np.array([[k * 0.02, k * 0.02, 0.0, 0.0, 1.0, 0.0] for k in range(200)])
    runner.rig.dt = 0.01
    asked = []
    replanner = Replanner(runner, {}, lambda req, now: asked.append(req) or Out(), 4, 3, say=str)
    replanner.policy.invalidate("a test")
    replanner.step(0.0)
    assert len(asked) == 1 and runner.adopted == []
    runner.rig.t = 0.2
    replanner.step(0.2)  # still clear: drives on
    assert runner.adopted == []
    runner.guard.clear = False  # the world it knows now blocks the way
    runner.rig.t = 0.4
    replanner.step(0.4)
    assert len(runner.adopted) == 1  # braking along the path
    assert replanner.policy.log.records[0].used is False
    runner.rig.t = 1.0
    replanner.step(1.0)
    assert len(asked) == 2 and asked[1]["state"]["v"] == 0.0


def test_an_answer_is_swapped_in_no_sooner_in_robot_time_than_it_took():
    """Lockstep: an answer that took 0.3 s of the clock ``now`` runs on is driven once 0.3 s of
    robot time have passed since the ask, even if the simulator got it sooner."""
    import types

    import numpy as np

    from balancebot.controller.mission.plan_intake import PreparedPlan
    from balancebot.controller.mission.replan import Replanner

    prepared = PreparedPlan({"a": "plan"}, ("start", "end"), track=types.SimpleNamespace())

    class Answer:  # as the node's fetch gives it: prepared off the loop
        def poll(self, now):
            return prepared if now >= 0.3 else None

    runner = _Runner()
    runner.state, runner.tracker = "driving", _Tracker()
    replanner = Replanner(runner, {}, lambda req, now: Answer(), 4, 3, say=str)
    runner.adopt_plan = lambda w, r, tau, gates_done=0: runner.adopted.append(tau)
    replanner.policy.invalidate("a test")
    replanner.step(0.0)
    runner.rig.t = 0.05
    replanner.step(0.3)  # the answer is there at wall 0.3, robot time only 0.05 since the ask
    assert runner.adopted == [] and replanner.out_since is None
    runner.rig.t = 0.31
    replanner.step(0.31)
    assert runner.adopted == [0.31]  # driven from its age
    assert np.isclose(replanner.policy.log.records[0].took_s, 0.31)


def test_the_progress_asked_is_the_pose_scored_one_at_the_gates_where_they_are_now():
    """A gate moved before the robot got to it: the old plan's reference crossed it where it
    was (the plan counts it), the robot did not cross it where it is now. The replan must go
    through it: its progress is the guard's count, not the plan's."""
    import types

    from balancebot.controller.mission.replan import Replanner

    runner, asked = _Runner(), []
    runner.gates_passed = 5  # the plan's count
    runner.guard = types.SimpleNamespace(scorer=types.SimpleNamespace(gates_passed=4))
    replanner = Replanner(
        runner, {}, lambda req, now: asked.append(req) or _Refused(), 4, 3, say=str
    )
    runner.state = "driving"
    replanner.policy.invalidate("a gate moved")
    replanner.step(0.0)
    assert asked[0]["progress"] == {"next_gate": 0, "lap": 2}


def test_a_refusal_while_stopped_keeps_the_robot_standing_and_asks_again():
    """The way ahead was blocked and the robot stopped; the replan is refused (no way, or the
    service too slow): it does not drive on its stop to the stop's end (a mission 'done' short
    of its gates) but stands and asks again, from where it stands, every RETRY_S."""
    import numpy as np

    from balancebot.controller.mission.replan import RETRY_S, Replanner

    class Guard:
        scorer = None

        def path_clear(self, points):
            return False

    class Tracker(_Tracker):
        tau = 0.5

        def ahead(self, pose, seconds):
            return np.zeros((3, 2))

    runner = _Runner()
    runner.state, runner.tracker, runner.guard = "driving", Tracker(), Guard()
    runner.trajectory = np.array([[k * 0.02, k * 0.02, 0.0, 0.0, 1.0, 0.0] for k in range(200)])
    runner.rig.dt = 0.01
    asked = []
    replanner = Replanner(runner, {}, lambda req, now: asked.append(req) or _Refused(), 4, 3)
    replanner.world_changed("a box")
    replanner.step(0.0)  # asked from the stop's end
    runner.rig.t = 3.0  # at rest by now
    replanner.step(3.0)  # refused
    assert len(runner.adopted) == 2  # the stop, then a fresh stand where it ends
    assert replanner.telemetry()["outstanding"] is False
    for t in np.arange(3.01, 3.0 + RETRY_S, 0.1):
        runner.rig.t = float(t)
        replanner.step(float(t))
    assert len(asked) == 1
    runner.rig.t = 3.0 + RETRY_S + 0.01
    replanner.step(runner.rig.t)
    assert len(asked) == 2 and asked[1]["state"]["v"] == 0.0
    assert asked[1]["state"]["x"] == asked[0]["state"]["x"]
