"""``NS/robot/mocap`` in the controller: external poses into the rig's estimator, and on a
simulated plant the simulator's capture system publishing them.

- The subscriber's callback (a Zenoh thread) only parses and queues; the control loop calls
  :meth:`MocapLink.deliver` once a period, which hands the queued samples to the rig's
  estimator in its own clock. On the robot the stamps are UNIX seconds
  (``balancebot mocap``), mapped to the rig's clock through the wall time of the current
  period; on a simulated plant they are simulated seconds already.
- On a simulated plant with ``--mocap``, :meth:`MocapLink.capture` samples the rig's truth
  with the stand-in's faults (:class:`~balancebot.controller.sim.mocap.MocapStandIn`) after
  each period and publishes what it delivers on the same key, so the controller fuses the
  stand-in's poses through the same subscriber as a real system's, and viewers and logs see
  them.
"""

from __future__ import annotations

import threading
import time
from collections import deque

import zenoh

from balancebot.controller.sim.mocap import MocapStandIn
from balancebot.interface.keys import mocap_key
from balancebot.interface.mocap import MocapSample, encode_mocap, parse_mocap

QUEUE = 256
"""Samples kept between two periods (a second of a fast capture system); older ones drop."""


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
        self._queue: deque[MocapSample] = deque(maxlen=QUEUE)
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
                self._queue.append(pose)

    def deliver(self, rig) -> int:
        """Hand the samples that arrived to ``rig.estimator`` (if it has one); how many."""
        with self._lock:
            samples, self._queue = list(self._queue), deque(maxlen=QUEUE)
        estimator = getattr(rig, "estimator", None)
        if estimator is None or not samples:
            return 0
        # UNIX stamps to the rig's clock: now in both, from this period's wall time.
        offset = 0.0 if self.simulated else time.time() - rig.t
        for s in samples:
            estimator.add(MocapSample(s.t - offset, s.x, s.y, s.theta))
        return len(samples)

    def capture(self, rig) -> None:
        """The stand-in's captures of ``rig``'s truth, published as they are delivered."""
        truth = rig.truth
        if self.standin is None or truth is None:
            return
        for sample in self.standin.capture(rig.t, (truth.x, truth.y, truth.theta)):
            self._publisher.put(encode_mocap(sample))

    def stats(self) -> dict:
        stats = {"received": self.received, "invalid": self.invalid}
        if self.standin is not None:
            stats.update(self.standin.stats())
        return stats

    def close(self) -> None:
        for entity in reversed(self._entities):
            entity.undeclare()
        self._entities.clear()
