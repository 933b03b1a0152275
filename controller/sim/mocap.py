"""The simulator's motion-capture system: the true pose, sampled with a real system's faults.

Captures happen every ``1 / rate_hz`` seconds of simulated time; the pose at a capture instant
is the truth interpolated between the two control periods around it. Each capture then gets
the faults of an optical tracker:

- noise: Gaussian, ``noise_xy_m`` on x and y, ``noise_theta_rad`` on the heading;
- latency: a capture at ``t_c`` is delivered at ``t_c + latency_s`` (stamped ``t_c``);
- dropouts: in every window of ``dropout_every_s`` the body is lost for ``dropout_s``, starting
  at a uniformly random moment of the window (the markers hidden behind a post);
- outliers: with probability ``outlier_probability`` a capture is a wrong solution (a marker
  swap): ``outlier_m`` off in a random direction, the heading off by 0.5 to pi rad.

Every random draw comes from one ``numpy`` Generator seeded by the caller.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

import numpy as np

from balancebot.geometry.angles import wrap_angle
from balancebot.interface.mocap import MocapSample

STREAM = 0x6D6F636170
"""Mixed into the seed so the stand-in's draws never repeat the sensors' ("mocap")."""


@dataclass(frozen=True)
class MocapFaults:
    """The stand-in's rate and faults.

    rate_hz: captures per second of simulated time.
    latency_s: delay from capture to delivery, s.
    noise_xy_m: standard deviation of the position noise, m.
    noise_theta_rad: standard deviation of the heading noise, rad.
    dropout_every_s: one dropout in every window this long, s (0: never).
    dropout_s: how long the body stays lost, s.
    outlier_probability: chance that a capture is an outlier.
    outlier_m: how far off an outlier is, m.
    """

    rate_hz: float = 120.0
    latency_s: float = 0.010
    noise_xy_m: float = 0.001
    noise_theta_rad: float = 0.005
    dropout_every_s: float = 10.0
    dropout_s: float = 1.0
    outlier_probability: float = 0.002
    outlier_m: float = 0.3

    def __post_init__(self) -> None:
        checks = {
            "rate_hz": self.rate_hz > 0.0,
            "latency_s": self.latency_s >= 0.0,
            "noise_xy_m": self.noise_xy_m >= 0.0,
            "noise_theta_rad": self.noise_theta_rad >= 0.0,
            "dropout_every_s": self.dropout_every_s == 0.0 or self.dropout_every_s > self.dropout_s,
            "dropout_s": self.dropout_s >= 0.0,
            "outlier_probability": 0.0 <= self.outlier_probability <= 1.0,
            "outlier_m": self.outlier_m >= 0.0,
        }
        for name, ok in checks.items():
            value = getattr(self, name)
            if not (math.isfinite(value) and ok):
                raise ValueError(f"mocap {name} out of range: {value!r}")


class MocapStandIn:
    """Samples the truth with :class:`MocapFaults`; :meth:`capture` once per control period."""

    def __init__(self, faults: MocapFaults | None = None, seed: int = 0):
        self.faults = faults if faults is not None else MocapFaults()
        # A stream of its own: the plant's sensors draw from default_rng(seed).
        self._rng = np.random.default_rng((seed, STREAM))
        self._period = 1.0 / self.faults.rate_hz
        self._next_index = 0
        self._previous: tuple[float, float, float, float] | None = None
        self._pending: deque[MocapSample] = deque()
        self._windows: dict[int, float] = {}
        self.captured = 0
        self.dropped = 0
        self.outliers = 0
        self.blackouts: list[tuple[float, float]] = []
        """Extra dropouts ``[start, end)`` in s (a world's ``mocap_dropout`` events)."""

    def black_out(self, t: float, duration_s: float) -> None:
        """Hide the body from ``t`` for ``duration_s`` seconds, on top of the drawn dropouts."""
        self.blackouts.append((float(t), float(t) + float(duration_s)))

    def capture(self, t: float, pose: tuple[float, float, float]) -> list[MocapSample]:
        """The true ``pose`` at time ``t`` (s); returns the samples delivered by ``t``."""
        now = (float(t), *(float(v) for v in pose))
        if self._previous is None:
            self._previous = now
            self._next_index = math.ceil(now[0] / self._period - 1e-9)
        while self._next_index * self._period <= now[0] + 1e-12:
            t_c = self._next_index * self._period
            self._next_index += 1
            self._take(t_c, _interpolate(self._previous, now, t_c))
        self._previous = now
        due = []
        while self._pending and self._pending[0].t + self.faults.latency_s <= now[0] + 1e-12:
            due.append(self._pending.popleft())
        return due

    def lost(self, t: float) -> bool:
        """Whether the body is hidden at time ``t`` (inside this window's dropout)."""
        if any(a <= t < b for a, b in self.blackouts):
            return True
        f = self.faults
        if f.dropout_every_s <= 0.0 or f.dropout_s <= 0.0:
            return False
        window = math.floor(t / f.dropout_every_s)
        if window not in self._windows:
            # Drawn when first needed: windows are met in time order, so runs are reproducible.
            start = self._rng.uniform(0.0, f.dropout_every_s - f.dropout_s)
            self._windows[window] = window * f.dropout_every_s + start
        start = self._windows[window]
        return start <= t < start + f.dropout_s

    def _take(self, t_c: float, pose: tuple[float, float, float]) -> None:
        f, rng = self.faults, self._rng
        if self.lost(t_c):
            self.dropped += 1
            return
        x = pose[0] + rng.normal(0.0, f.noise_xy_m)
        y = pose[1] + rng.normal(0.0, f.noise_xy_m)
        theta = pose[2] + rng.normal(0.0, f.noise_theta_rad)
        if rng.random() < f.outlier_probability:
            self.outliers += 1
            direction = rng.uniform(-math.pi, math.pi)
            x += f.outlier_m * math.cos(direction)
            y += f.outlier_m * math.sin(direction)
            theta += rng.choice((-1.0, 1.0)) * rng.uniform(0.5, math.pi)
        self.captured += 1
        self._pending.append(MocapSample(t_c, x, y, wrap_angle(theta)))

    def stats(self) -> dict:
        return {"captured": self.captured, "dropped": self.dropped, "outliers": self.outliers}


def _interpolate(a: tuple[float, ...], b: tuple[float, ...], t: float) -> tuple[float, ...]:
    """The pose at ``t`` on the straight line from (t, x, y, theta) ``a`` to ``b``."""
    span = b[0] - a[0]
    f = 0.0 if span <= 0.0 else (t - a[0]) / span
    return tuple(a[i] + f * (b[i] - a[i]) for i in (1, 2, 3))
