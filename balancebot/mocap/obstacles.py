"""Tracked objects as obstacles: rigid bodies of the capture system that are boxes, cones or
people put in the arena become arena updates (docs/interface.md, "Arena updates").

Each body named with ``balancebot mocap --obstacle BODY RADIUS`` is a disk of that radius at
the body's position (in the arena's frame, as the robot's pose is converted), under the id
``mocap-BODY``. :class:`ObstacleTracker` turns the frames into updates of the scenario given
by ``--arena-scenario``:

- a body seen for the first time, or moved more than ``move_m`` from where it was last sent
  (hysteresis: a still object whose capture jitters by millimetres sends nothing more), is put
  down where it is now;
- a body sent and then not seen for ``lost_s`` seconds (taken away, or occluded that long) is
  removed;
- at most one update every ``min_period_s`` seconds (throttled: what changed meanwhile goes in
  the next one, at its latest position), each with a ``seq`` above the last and at least the
  time in milliseconds (so a restarted bridge's updates are newer).

Pure: positions and times in, update objects out; the bridge publishes them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from balancebot.scenario.arena_update import VERSION

ID_PREFIX = "mocap-"


@dataclass(frozen=True)
class TrackedObstacle:
    """A rigid body tracked as a disk obstacle: its name in the capture system and the disk's
    radius, m."""

    body: str
    radius_m: float

    @property
    def id(self) -> str:
        return ID_PREFIX + self.body


@dataclass(frozen=True)
class ObstacleSetup:
    """Which bodies are obstacles of which scenario, and how often they are sent.

    scenario: the scenario whose arena they change. min_period_s: at most one update this often,
    s. move_m: a body is sent again once it moved farther than this from where it was sent, m.
    lost_s: a body sent and not seen for this long is removed, s."""

    scenario: str
    obstacles: tuple[TrackedObstacle, ...]
    min_period_s: float = 0.5
    move_m: float = 0.03
    lost_s: float = 1.0


class ObstacleTracker:
    """The updates the tracked bodies' positions make (module docstring)."""

    def __init__(self, setup: ObstacleSetup) -> None:
        self.setup = setup
        self.sent: dict[str, tuple[float, float]] = {}
        """Where each body was last sent (the obstacle down now), by body name."""
        self._seen: dict[str, float] = {}
        self._last_update = -math.inf
        self.seq = -1
        self.updates = 0

    def step(self, positions: dict[str, tuple[float, float]], now: float) -> dict | None:
        """The update to publish after a frame at time ``now`` (s, UNIX) whose tracked bodies
        are at ``positions`` (arena frame, m; a body not in it was not seen), or None."""
        for body in positions:
            self._seen[body] = now
        if now - self._last_update < self.setup.min_period_s:
            return None
        add, remove = [], []
        for tracked in self.setup.obstacles:
            where = positions.get(tracked.body)
            last = self.sent.get(tracked.body)
            if where is not None:
                if last is None or math.dist(where, last) > self.setup.move_m:
                    add.append((tracked, where))
            elif last is not None and now - self._seen.get(tracked.body, -math.inf) > (
                self.setup.lost_s
            ):
                remove.append(tracked)
        if not (add or remove):
            return None
        for tracked, where in add:
            self.sent[tracked.body] = where
        for tracked in remove:
            del self.sent[tracked.body]
        self._last_update = now
        self.seq = max(int(now * 1000), self.seq + 1)
        self.updates += 1
        return {
            "version": VERSION,
            "scenario": self.setup.scenario,
            "seq": self.seq,
            "add": [
                {"id": t.id, "circle": {"center": [round(x, 4), round(y, 4)], "radius": t.radius_m}}
                for t, (x, y) in add
            ],
            "remove": [t.id for t in remove],
        }
