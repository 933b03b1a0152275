"""``balancebot mocap``: one rigid body of a motion-capture system, published on NS/robot/mocap.

The capture system is reached through the ``motioncapture`` library (libmotioncapture's Python
binding, the one Crazyswarm2 uses): OptiTrack (NatNet), Vicon, Qualisys, VRPN, NOKOV, Motion
Analysis, FZMotion, and a ``mock`` system whose bodies stand still where its ``rigid_bodies``
option puts them. Each frame, the body's pose is converted to the arena's frame
(:class:`~balancebot.mocap.frames.FrameConversion`), stamped with the frame's arrival time (UNIX
seconds) minus the configured latency, and published at most ``rate_hz`` times a second. A
frame without the body (occluded, or not tracked) publishes nothing: the controller's estimator
goes on by odometry and says so. Other bodies named as obstacles (``--obstacle``) become arena
updates on NS/arena/update, throttled and with hysteresis (:mod:`.obstacles`).

The library's ``waitForNextFrame`` blocks until the next frame (it releases the GIL), so the
loop is paced by the capture system; a signal sets ``stop`` and the loop ends after the frame
it waits for.
"""

from __future__ import annotations

import math
import os
import signal
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import zenoh

from balancebot.errors import BalanceBotError, ErrorCode
from balancebot.interface.keys import mocap_key
from balancebot.interface.mocap import MocapSample, encode_mocap
from balancebot.mocap.frames import FrameConversion
from balancebot.mocap.obstacles import ObstacleSetup, ObstacleTracker
from balancebot.scenario.arena_update import arena_key, encode_update
from balancebot.transport import zconfig

SYSTEMS: tuple[str, ...] = (
    "optitrack",
    "optitrack_closed_source",
    "vicon",
    "qualisys",
    "vrpn",
    "nokov",
    "motionanalysis",
    "fzmotion",
    "mock",
)
"""libmotioncapture's system types (its ``connect`` factory)."""
RAW_PERIOD_S = 0.5
"""Seconds between two raw poses printed for calibration."""


@dataclass(frozen=True)
class BridgeSetup:
    """What to bridge.

    system: a libmotioncapture type (:data:`SYSTEMS`). host: the capture server's address.
    body: the rigid body's name. conversion: capture frame to arena frame. rate_hz: at most this
    many poses a second. latency_s: capture to arrival, subtracted from the stamp, s.
    options: more ``connect`` settings (``interface_ip``, ``port_command``, ``rigid_bodies``).
    duration_s: stop after this long (None: until a signal). raw: print the mapped pose (no
    origin or offsets) twice a second instead of publishing, for calibration. obstacles: other
    bodies that are obstacles (arena updates on NS/arena/update), or None.
    """

    system: str
    host: str
    body: str
    conversion: FrameConversion = field(default_factory=FrameConversion)
    rate_hz: float = 120.0
    latency_s: float = 0.0
    options: tuple[tuple[str, str], ...] = ()
    duration_s: float | None = None
    raw: bool = False
    obstacles: ObstacleSetup | None = None
    """Rigid bodies tracked as obstacles, published as arena updates (:mod:`.obstacles`)."""


def connect(setup: BridgeSetup):
    """The capture system through ``motioncapture.connect`` (clear errors for what fails)."""
    if setup.system not in SYSTEMS:
        raise BalanceBotError.of(
            ErrorCode.INVALID_REQUEST,
            f"unknown capture system {setup.system!r}: use one of {', '.join(SYSTEMS)}",
            "--system",
        )
    try:
        import motioncapture
    except ImportError:
        raise BalanceBotError.of(
            ErrorCode.INVALID_REQUEST,
            "the motioncapture library is not installed: pip install 'balancebot[mocap]'",
            "--system",
        ) from None
    config = {"hostname": setup.host, **dict(setup.options)}
    try:
        return motioncapture.connect(setup.system, config)
    except (RuntimeError, ValueError) as exc:
        raise BalanceBotError.of(
            ErrorCode.INVALID_REQUEST,
            f"cannot connect to the {setup.system} system at {setup.host}: {exc}",
            "--host",
        ) from None


@dataclass
class BridgeStats:
    frames: int = 0
    published: int = 0
    missing: int = 0
    """Frames without the body (or with a non-finite pose)."""
    arena_updates: int = 0
    """Arena updates published for the bodies tracked as obstacles."""
    bodies: tuple[str, ...] = ()
    """The rigid bodies of the last frame."""


class Bridge:
    """Turns the frames of ``capture`` into payloads for ``publish`` (see the module doc)."""

    def __init__(
        self,
        capture,
        publish: Callable[[bytes], None],
        setup: BridgeSetup,
        clock: Callable[[], float] = time.time,
        show: Callable[[str], None] | None = None,
        publish_arena: Callable[[bytes], None] | None = None,
    ):
        self.capture = capture
        self.publish = publish
        self.publish_arena = publish_arena
        self.tracker = None if setup.obstacles is None else ObstacleTracker(setup.obstacles)
        self.setup = setup
        self.clock = clock
        self.show = show
        self.stats = BridgeStats()
        self._raw = FrameConversion(axes=setup.conversion.axes)
        self._last_sent = -math.inf

    def step(self) -> MocapSample | None:
        """Wait for one frame; the sample published (or printed with ``raw``), if any."""
        self.capture.waitForNextFrame()
        arrived = self.clock()
        self.stats.frames += 1
        bodies = self.capture.rigidBodies
        self.stats.bodies = tuple(bodies)
        if self.tracker is not None and not self.setup.raw:
            self._obstacles(bodies, arrived)
        sample = self._sample(bodies.get(self.setup.body), arrived - self.setup.latency_s)
        if sample is None:
            self.stats.missing += 1
            return None
        if self.setup.raw:
            if arrived - self._last_sent >= RAW_PERIOD_S and self.show is not None:
                self._last_sent = arrived
                self.show(f"raw x {sample.x:+.4f} m  y {sample.y:+.4f} m  h {sample.theta:+.4f}")
            return sample
        if arrived - self._last_sent < 1.0 / self.setup.rate_hz - 1e-6:
            return None
        self._last_sent = arrived
        self.publish(encode_mocap(sample))
        self.stats.published += 1
        return sample

    def _obstacles(self, bodies, arrived: float) -> None:
        """The tracked obstacles' positions to the tracker; its update, if any, out."""
        positions = {}
        for tracked in self.tracker.setup.obstacles:
            sample = self._sample(bodies.get(tracked.body), arrived, self.setup.conversion)
            if sample is not None:
                positions[tracked.body] = (sample.x, sample.y)
        update = self.tracker.step(positions, arrived)
        if update is not None and self.publish_arena is not None:
            self.publish_arena(encode_update(update))
            self.stats.arena_updates += 1

    def _sample(self, body, t: float, conversion=None) -> MocapSample | None:
        if body is None:
            return None
        q = body.rotation
        position = [float(v) for v in body.position]
        quaternion = (float(q.w), float(q.x), float(q.y), float(q.z))
        if not all(math.isfinite(v) for v in (*position, *quaternion)):
            return None
        if conversion is None:
            conversion = self._raw if self.setup.raw else self.setup.conversion
        try:
            x, y, theta = conversion.convert(position, quaternion)
        except ValueError:  # a zero quaternion, or a body pointing straight up
            return None
        return MocapSample(t, x, y, theta)

    def run(self, stop: threading.Event) -> BridgeStats:
        """Bridge frames until ``stop`` is set or ``duration_s`` has passed."""
        began = time.monotonic()
        duration = self.setup.duration_s
        while not stop.is_set():
            if duration is not None and time.monotonic() - began >= duration:
                break
            self.step()
        return self.stats


def run_bridge(
    setup: BridgeSetup, config, namespace: str, stop: threading.Event, show=None
) -> BridgeStats:
    """Connect to the capture system and to Zenoh, and bridge until stopped."""
    capture = connect(setup)
    session = zconfig.open_session(config, what="the mocap bridge's Zenoh session")
    try:
        try:
            publisher = session.declare_publisher(
                mocap_key(namespace), encoding=zenoh.Encoding.APPLICATION_JSON
            )
        except zenoh.ZError as exc:
            raise BalanceBotError.of(
                ErrorCode.INVALID_REQUEST, f"bad namespace {namespace!r}: {exc}", "--namespace"
            ) from None
        arena = None
        if setup.obstacles is not None:
            arena = session.declare_publisher(
                arena_key(namespace),
                encoding=zenoh.Encoding.APPLICATION_JSON,
                congestion_control=zenoh.CongestionControl.BLOCK,
            )
        try:
            bridge = Bridge(
                capture,
                publisher.put,
                setup,
                show=show,
                publish_arena=None if arena is None else arena.put,
            )
            return bridge.run(stop)
        finally:
            if arena is not None:
                arena.undeclare()
            publisher.undeclare()
    finally:
        session.close()


def stop_on_signals() -> threading.Event:
    """Set by the first SIGINT or SIGTERM (the loop ends after the frame it waits for); a
    second one ends the process at once (a capture system that stopped sending frames)."""
    stop = threading.Event()

    def handler(signum, _frame):
        if stop.is_set():
            os._exit(128 + signum)
        stop.set()

    signal.signal(signal.SIGINT, handler)
    signal.signal(signal.SIGTERM, handler)
    return stop
