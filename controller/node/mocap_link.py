"""``NS/robot/mocap`` in the controller: external poses into the rig's estimator, and on a
simulated plant the simulator's capture system publishing them.

- The subscriber's callback (a Zenoh thread) only parses and queues, with the sample's arrival
  time; the control loop calls :meth:`MocapLink.deliver` once a period, which hands the queued
  samples to the rig's estimator in its own clock. On the robot the stamps are UNIX seconds of
  the capture host (``balancebot mocap``), mapped to the rig's clock through the wall time of
  the current period; on a simulated plant they are simulated seconds already.
- The two hosts' clocks need not agree: :class:`ClockOffset` estimates this host's clock minus
  the capture host's from the arrivals (a running minimum of arrival - stamp), and the stamps
  are moved by it when latency alone cannot explain it. The estimate is in the telemetry
  (``mocap_clock_offset_s``, docs/interface.md).
- When most of the last :data:`JUDGED` samples are rejected (late, outliers, from the future),
  the link warns and stops feeding the estimator, so the controller visibly steers by odometry
  (``pose_source`` ``odometry``) instead of a fusion that takes nothing in; it judges the
  samples' timing meanwhile and fuses again once most arrive in time.
- On a simulated plant with ``--mocap``, :meth:`MocapLink.capture` samples the rig's truth
  with the stand-in's faults (:class:`~balancebot.controller.sim.mocap.MocapStandIn`) after
  each period and publishes what it delivers on the same key, so the controller fuses the
  stand-in's poses through the same subscriber as a real system's, and viewers and logs see
  them.
"""

from __future__ import annotations

import logging
import threading
import time
from collections import deque

import zenoh

from balancebot.controller.control.pose_fusion import FusionParams
from balancebot.controller.sim.mocap import MocapStandIn
from balancebot.interface.keys import mocap_key
from balancebot.interface.mocap import MocapSample, encode_mocap, parse_mocap

QUEUE = 256
"""Samples kept between two periods (a second of a fast capture system); older ones drop."""
CLOCK_WINDOW_S = 10.0
"""Seconds of arrivals the clock offset's running minimum looks back over."""
MAX_LATENCY_S = 0.1
"""Stamps are taken as they are while arrival - stamp stays within [0, this] s: latency alone
explains it, the clocks agree."""
JUDGED = 50
"""Samples over which the share rejected is judged; more than half rejected: fall back."""
HISTORY_S = FusionParams().history_s
"""How old a sample may be and still be fused (the estimator's history), s."""
logger = logging.getLogger(__name__)


class ClockOffset:
    """This host's clock minus the capture host's, from arrivals: the running minimum of
    arrival - stamp over the last ``window_s`` of arrivals (the sample that met the least
    latency), so the offset plus the smallest latency seen. O(1) per sample (a monotone
    queue of minima)."""

    def __init__(self, window_s: float = CLOCK_WINDOW_S) -> None:
        self.window_s = window_s
        self._minima: deque[tuple[float, float]] = deque()  # (arrival, arrival - stamp)

    def observe(self, arrival: float, stamp: float) -> None:
        difference = arrival - stamp
        minima = self._minima
        while minima and minima[-1][1] >= difference:
            minima.pop()
        minima.append((arrival, difference))
        while minima[0][0] < arrival - self.window_s:
            minima.popleft()

    @property
    def estimate_s(self) -> float | None:
        """The offset estimate, s (None before the first sample)."""
        return self._minima[0][1] if self._minima else None

    def correction_s(self) -> float:
        """What to add to a stamp to put it on this host's clock: 0 while latency alone
        explains the estimate (within [0, :data:`MAX_LATENCY_S`]), else the estimate."""
        estimate = self.estimate_s
        if estimate is None or 0.0 <= estimate <= MAX_LATENCY_S:
            return 0.0
        return estimate


class MocapLink:
    """The ``NS/robot/mocap`` subscriber (and the stand-in's publisher) of one controller."""

    def __init__(
        self,
        session: zenoh.Session,
        namespace: str,
        *,
        simulated: bool,
        standin: MocapStandIn | None = None,
    ) -> None:
        self.simulated = simulated
        self.standin = standin
        self.received = 0
        self.invalid = 0
        self.clock = ClockOffset()
        self.fallen_back = False
        """Most recent samples were rejected: the estimator is not fed (odometry steers)."""
        self.fallbacks = 0
        self._judged: deque[bool] = deque()
        self._rejected = 0
        self._queue: deque[tuple[MocapSample, float]] = deque(maxlen=QUEUE)
        self._lock = threading.Lock()
        key = mocap_key(namespace)
        self._entities = [session.declare_subscriber(key, self._on_sample)]
        self._publisher = None
        if standin is not None:
            self._publisher = session.declare_publisher(
                key, encoding=zenoh.Encoding.APPLICATION_JSON
            )
            self._entities.append(self._publisher)

    def _on_sample(self, sample: zenoh.Sample) -> None:
        pose = parse_mocap(sample.payload.to_bytes())
        with self._lock:
            if pose is None:
                self.invalid += 1
            else:
                self.received += 1
                self._queue.append((pose, time.time()))

    def deliver(self, rig) -> int:
        """Hand the samples that arrived to ``rig.estimator`` (if it has one); how many."""
        with self._lock:
            arrived, self._queue = list(self._queue), deque(maxlen=QUEUE)
        estimator = getattr(rig, "estimator", None)
        if estimator is None or not arrived:
            return 0
        shift = 0.0
        if not self.simulated:
            for sample, at in arrived:
                self.clock.observe(at, sample.t)
            # UNIX stamps onto this host's clock, then to the rig's: now in both, from this
            # period's wall time.
            shift = self.clock.correction_s() - (time.time() - rig.t)
        for s, _ in arrived:
            mapped = MocapSample(s.t + shift, s.x, s.y, s.theta)
            if self.fallen_back:  # judged by its timing only, not fused
                self._judge(rig.t - HISTORY_S <= mapped.t <= rig.t + MAX_LATENCY_S)
            else:
                self._judge(bool(estimator.add(mapped)))
        return len(arrived)

    def _judge(self, taken: bool) -> None:
        """One sample's fate; falls back (or back in) once most of :data:`JUDGED` agree."""
        self._judged.append(taken)
        self._rejected += not taken
        if len(self._judged) > JUDGED:
            self._rejected -= not self._judged.popleft()
        if len(self._judged) < JUDGED:
            return
        most_rejected = self._rejected > JUDGED // 2
        if most_rejected == self.fallen_back:
            return
        self.fallen_back = most_rejected
        self._judged.clear()
        self._rejected = 0
        offset = self.clock.estimate_s
        said = "unknown" if offset is None or self.simulated else f"{offset:+.3f} s"
        if most_rejected:
            self.fallbacks += 1
            logger.warning(
                "most motion-capture poses are rejected (late, outliers or from the future; "
                "clock offset estimate %s): steering by odometry until they fit again",
                said,
            )
        else:
            logger.warning("motion-capture poses arrive in time again: fusing them")

    def telemetry(self) -> dict:
        """The telemetry's ``mocap_clock_offset_s``: this host's clock minus the capture
        host's, s (null before a sample, and on a simulated plant)."""
        return {"mocap_clock_offset_s": None if self.simulated else self.clock.estimate_s}

    def capture(self, rig) -> None:
        """The stand-in's captures of ``rig``'s truth, published as they are delivered."""
        truth = rig.truth
        if self.standin is None or truth is None:
            return
        for sample in self.standin.capture(rig.t, (truth.x, truth.y, truth.theta)):
            self._publisher.put(encode_mocap(sample))

    def stats(self) -> dict:
        stats = {
            "received": self.received,
            "invalid": self.invalid,
            "fallbacks": self.fallbacks,
            "clock_offset_s": self.telemetry()["mocap_clock_offset_s"],
        }
        if self.standin is not None:
            stats.update(self.standin.stats())
        return stats

    def close(self) -> None:
        for entity in reversed(self._entities):
            entity.undeclare()
        self._entities.clear()
