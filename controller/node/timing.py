"""The control loop's own timing: how long each period's work took and how late it began.

Each stepped pass of :class:`~balancebot.controller.node.loop.ControlLoop` is timed from its
start (inputs) to its end (telemetry and log written) in wall time. A plant that blocks for its
samples (the robot's IMU read, which waits for the next DMP sample) reports how long its last
read took (``read_wall_s``); that is waiting, not work, and is taken off, so ``compute`` is
what the period cost. Benchmarks also ask for the loop thread's CPU time per period
(``time.thread_time``, a system call of a few microseconds, so not on every robot's period),
less whatever ``excluded_cpu`` counts (the stand-in robot's model, which the robot lacks).

Lateness is measured against the loop's schedule: period *k* is due at
``anchor + (t_k - t_anchor) / rate`` of wall time (``rate`` 1 on the robot, whose DMP paces
it; the simulators' ``--rate``; none at ``--rate 0``). A period that begins a whole period or
more behind it counts the periods it missed, and the schedule starts afresh from there (a
robot that missed a DMP sample stays one sample behind; that is one miss, not one per period
after it).
"""

from __future__ import annotations

import time
from collections.abc import Callable


class LoopTiming:
    """Compute time, lateness and missed periods of a loop with period ``dt`` (robot time, s)
    run at ``rate`` robot seconds per wall second (0: unpaced, never late).

    ``record``: measure CPU time too and keep every period's (cpu_s, wall_s) in
    :attr:`samples` (for benchmarks); ``excluded_cpu``: a running total of CPU seconds spent
    inside the periods that are not the robot's work, taken off each period's CPU time.
    """

    def __init__(
        self,
        dt: float,
        rate: float,
        *,
        record: bool = False,
        excluded_cpu: Callable[[], float] | None = None,
    ) -> None:
        self.rate = rate
        self.period_s = dt / rate if rate > 0.0 else None
        """Wall seconds per period, or None when unpaced."""
        self.compute_s = 0.0
        """Wall time of the last complete period's work, s."""
        self.cpu_s = 0.0
        """The loop thread's CPU time in the last complete period, s (when recording)."""
        self.late_s = 0.0
        """How late the current period began, s (0 when on time or unpaced)."""
        self.max_late_s = 0.0
        self.max_compute_s = 0.0
        self.missed = 0
        """Periods missed so far."""
        self.samples: list[tuple[float, float]] | None = [] if record else None
        self._excluded = excluded_cpu if excluded_cpu is not None else (lambda: 0.0)
        self._anchor: tuple[float, float] | None = None
        self._begin = (0.0, 0.0)
        self._warned = False

    def reset(self) -> None:
        """Forget the schedule (the loop idles, as a simulator waiting for its plan does)."""
        self._anchor = None
        self.late_s = 0.0

    def begin(self, t: float) -> None:
        """A period begins at robot time ``t`` (s)."""
        now = time.perf_counter()
        self._begin = (now, self._cpu())
        if self.period_s is None:
            return
        if self._anchor is None:
            self._anchor = (now, t)
        late = now - (self._anchor[0] + (t - self._anchor[1]) / self.rate)
        self.late_s = max(0.0, late)
        self.max_late_s = max(self.max_late_s, self.late_s)
        if late >= self.period_s:
            self.missed += int(late // self.period_s)
            self._anchor = (now, t)

    def _cpu(self) -> float:
        if self.samples is None:
            return 0.0
        return time.thread_time() - self._excluded()

    def end(self, plant=None) -> None:
        """The period's work is done; ``plant`` may say how long its read waited."""
        wall0, cpu0 = self._begin
        wall = time.perf_counter() - wall0 - getattr(plant, "read_wall_s", 0.0)
        self.compute_s = max(0.0, wall)
        self.max_compute_s = max(self.max_compute_s, self.compute_s)
        if self.samples is not None:
            self.cpu_s = max(0.0, self._cpu() - cpu0)
            self.samples.append((self.cpu_s, self.compute_s))

    def warning(self) -> str | None:
        """A message the first time periods are missed, then None for ever."""
        if self._warned or not self.missed:
            return None
        self._warned = True
        return (
            f"warning: the control loop missed {self.missed} period(s) "
            f"({self.late_s * 1e3:.1f} ms late; the last period's work took "
            f"{self.compute_s * 1e3:.2f} ms); telemetry's loop.missed counts them"
        )

    def telemetry(self) -> dict:
        """The ``loop`` object of each telemetry message (milliseconds)."""
        return {
            "compute_ms": self.compute_s * 1e3,
            "late_ms": self.late_s * 1e3,
            "missed": self.missed,
        }

    def summary(self) -> dict:
        """The run's totals for the controller's summary."""
        return {
            "missed": self.missed,
            "max_late_ms": self.max_late_s * 1e3,
            "max_compute_ms": self.max_compute_s * 1e3,
        }
