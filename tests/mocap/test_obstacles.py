"""Tracked objects as arena updates (balancebot mocap --obstacle, docs/interface.md): on the
motioncapture library's mock system (bodies that stand still) and a scripted stand-in of the
same interface (bodies that move), through the bridge; the tracker's rules on their own."""

from __future__ import annotations

import itertools

import pytest

from balancebot.mocap.bridge import Bridge, BridgeSetup, connect
from balancebot.mocap.frames import FrameConversion
from balancebot.mocap.obstacles import ObstacleSetup, ObstacleTracker, TrackedObstacle
from balancebot.scenario.arena_update import ArenaState, decode_update

BOX = TrackedObstacle("box", 0.15)
SETUP = ObstacleSetup("task4-gates-3laps", (BOX,), min_period_s=0.5, move_m=0.03, lost_s=1.0)


def test_a_still_object_is_sent_once_however_its_capture_jitters():
    tracker = ObstacleTracker(SETUP)
    updates = []
    for k in range(500):  # 5 s at 100 Hz, 1 cm of jitter
        jitter = 0.01 if k % 2 else -0.01
        update = tracker.step({"box": (0.5 + jitter, 0.2)}, 1000.0 + 0.01 * k)
        if update is not None:
            updates.append(update)
    assert len(updates) == 1
    assert updates[0]["add"] == [
        {"id": "mocap-box", "circle": {"center": [0.49, 0.2], "radius": 0.15}}
    ]


def test_a_moving_object_is_throttled_and_its_latest_position_sent():
    tracker = ObstacleTracker(SETUP)
    updates = []
    for k in range(300):  # 3 s at 100 Hz, moving 0.2 m/s along x
        t = 1000.0 + 0.01 * k
        update = tracker.step({"box": (0.2 * (t - 1000.0), 0.0)}, t)
        if update is not None:
            updates.append((t, update))
    times = [t for t, _ in updates]
    assert len(updates) == 6  # every 0.5 s: the throttle, not every frame
    assert all(b - a >= 0.5 - 1e-9 for a, b in itertools.pairwise(times))
    for t, update in updates:
        (added,) = update["add"]
        assert added["circle"]["center"][0] == pytest.approx(0.2 * (t - 1000.0), abs=1e-4)
    seqs = [u["seq"] for _, u in updates]
    assert seqs == sorted(set(seqs)) and seqs[0] >= 1000 * 1000


def test_an_object_taken_away_is_removed_after_it_was_lost_a_second():
    tracker = ObstacleTracker(SETUP)
    assert tracker.step({"box": (0.5, 0.2)}, 1000.0) is not None
    assert tracker.step({}, 1000.6) is None  # occluded a moment: kept
    update = tracker.step({}, 1001.2)
    assert update["remove"] == ["mocap-box"] and update["add"] == []
    assert tracker.step({}, 1002.0) is None and tracker.sent == {}


class Scripted:
    """The motioncapture capture interface (``waitForNextFrame``, ``rigidBodies``) over a list
    of frames: each a mapping of body name to position (x, y, z), facing +x."""

    class Body:
        class Rotation:
            w, x, y, z = 1.0, 0.0, 0.0, 0.0

        def __init__(self, position) -> None:
            self.position, self.rotation = position, self.Rotation()

    def __init__(self, frames) -> None:
        self.frames, self.rigidBodies = iter(frames), {}

    def waitForNextFrame(self) -> None:
        self.rigidBodies = {name: self.Body(p) for name, p in next(self.frames).items()}


class Clock:
    def __init__(self, step: float) -> None:
        self.t, self.step = 2000.0, step

    def __call__(self) -> float:
        self.t += self.step
        return self.t


def bridge_setup(**fields) -> BridgeSetup:
    return BridgeSetup(system="mock", host="localhost", body="bot", obstacles=SETUP, **fields)


def test_the_bridge_sends_a_still_mock_object_once():
    motioncapture = pytest.importorskip("motioncapture")  # noqa: F841 (the mock system)
    options = (("rigid_bodies", "bot(0,0,0,1,0,0,0);box(1.5,-0.5,0,1,0,0,0)"), ("frequency", "200"))
    setup = bridge_setup(options=options, conversion=FrameConversion(origin=(1.0, 0.0)))
    poses, arena = [], []
    bridge = Bridge(
        connect(setup), poses.append, setup, clock=Clock(0.005), publish_arena=arena.append
    )
    for _ in range(400):  # 2 s of frames
        bridge.step()
    assert len(arena) == 1 and bridge.stats.arena_updates == 1 and len(poses) > 100
    update = decode_update(arena[0])
    (added,) = update.raw["add"]
    assert added["id"] == "mocap-box" and added["circle"]["center"] == pytest.approx([0.5, -0.5])


def test_the_bridge_follows_a_moved_object_and_its_updates_make_the_arena():
    # The box stands 1 s, is carried 0.4 m in 1 s, stands again, then is taken away.
    frames = []
    for k in range(500):
        t = 0.01 * k
        x = 1.0 + 0.4 * min(max(t - 1.0, 0.0), 1.0)
        bodies = {"bot": (0.0, 0.0, 0.0)}
        if t < 3.0:
            bodies["box"] = (x, 0.3, 0.0)
        frames.append(bodies)
    setup = bridge_setup()
    arena = []
    bridge = Bridge(
        Scripted(frames), lambda p: None, setup, clock=Clock(0.01), publish_arena=arena.append
    )
    for _ in frames:
        bridge.step()
    updates = [decode_update(p) for p in arena]
    state = ArenaState()
    centers = []
    for update in updates:
        assert state.apply(update)
        centers += [added["circle"]["center"][0] for added in update.raw["add"]]
    assert 3 <= len(updates) <= 6  # put down, a few while carried, removed
    assert centers[0] == pytest.approx(1.0) and centers[-1] == pytest.approx(1.4, abs=0.03)
    assert updates[-1].remove == ("mocap-box",) and state.obstacles == {}


def test_the_bridge_publishes_the_obstacle_on_zenoh():
    import threading

    import zenoh
    from zenoh_fixtures import loopback_endpoint, new_namespace

    from balancebot.mocap.bridge import run_bridge
    from balancebot.scenario.arena_update import arena_key
    from balancebot.transport import zconfig

    pytest.importorskip("motioncapture")
    ns, endpoint = new_namespace(), loopback_endpoint()
    heard, got = [], threading.Event()
    options = (("rigid_bodies", "bot(0,0,0,1,0,0,0);box(1.5,-0.5,0,1,0,0,0)"), ("frequency", "200"))
    with zenoh.open(zconfig.peer_config([], [endpoint])) as listener:
        subscriber = listener.declare_subscriber(
            arena_key(ns), lambda s: heard.append(decode_update(s.payload.to_bytes())) or got.set()
        )
        stop, done = threading.Event(), {}
        bridge = threading.Thread(
            target=lambda: done.update(
                stats=run_bridge(
                    bridge_setup(options=options), zconfig.peer_config([endpoint]), ns, stop
                )
            )
        )
        bridge.start()
        try:
            assert got.wait(30.0), "no arena update arrived"
        finally:
            stop.set()
            bridge.join(30.0)
        subscriber.undeclare()
    assert heard[0].scenario == "task4-gates-3laps" and heard[0].add[0][0] == "mocap-box"
    assert done["stats"].arena_updates >= 1


@pytest.mark.parametrize(
    ("extra", "field"),
    [
        (["--obstacle", "box", "0.1"], "--arena-scenario"),
        (["--obstacle", "box", "-1", "--arena-scenario", "slalom"], "--obstacle"),
        (["--obstacle", "bot", "0.1", "--arena-scenario", "slalom"], "--obstacle"),
    ],
)
def test_bad_obstacle_options_are_refused_naming_the_option(extra, field):
    from balancebot.cli.main import build_parser
    from balancebot.cli.mocap import setup_from_args
    from balancebot.errors import BalanceBotError

    argv = ["mocap", "--system", "mock", "--body", "bot", *extra]
    args = build_parser(argv).parse_args(argv)
    with pytest.raises(BalanceBotError) as caught:
        setup_from_args(args)
    assert caught.value.problems[0].field == field
