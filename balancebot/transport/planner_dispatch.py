"""Client-side choice of a service instance: least outstanding requests, ties taken in turn.

Zenoh sends a query on a shared key to one complete queryable, the nearest, so identical
instances do not share load by themselves. A client that knows the live instances (from their
liveliness tokens) sends each request to one instance's own key, picking the instance with the
fewest of this client's requests still waiting; among equals it takes them in turn, so a lone
client spreads sequential requests too. Pure bookkeeping, thread-safe, no Zenoh.
"""

from __future__ import annotations

import threading
from collections.abc import Callable, Iterable


class InstanceSelector:
    """The live instances and this client's outstanding requests on each."""

    def __init__(self) -> None:
        self._outstanding: dict[str, int] = {}
        self._turn = 0
        self._changed = threading.Condition()

    def add(self, instance: str) -> None:
        with self._changed:
            self._outstanding.setdefault(instance, 0)
            self._changed.notify_all()

    def remove(self, instance: str) -> None:
        with self._changed:
            self._outstanding.pop(instance, None)
            self._changed.notify_all()

    def instances(self) -> list[str]:
        with self._changed:
            return sorted(self._outstanding)

    def outstanding(self, instance: str) -> int:
        with self._changed:
            return self._outstanding.get(instance, 0)

    def acquire(self, exclude: Iterable[str] = ()) -> str | None:
        """The instance for the next request (its count goes up), or None if there is none."""
        skip = set(exclude)
        with self._changed:
            counts = {i: n for i, n in self._outstanding.items() if i not in skip}
            if not counts:
                return None
            least = min(counts.values())
            tied = sorted(i for i, n in counts.items() if n == least)
            chosen = tied[self._turn % len(tied)]
            self._turn += 1
            self._outstanding[chosen] += 1
            return chosen

    def release(self, instance: str) -> None:
        """A request to ``instance`` has ended (an instance that has left is ignored)."""
        with self._changed:
            if self._outstanding.get(instance, 0) > 0:
                self._outstanding[instance] -= 1

    def wait_until(self, predicate: Callable[[list[str]], bool], timeout: float) -> bool:
        """Wait until ``predicate(instances)`` holds (checked on every change); False on
        timeout."""
        with self._changed:
            return self._changed.wait_for(lambda: predicate(sorted(self._outstanding)), timeout)
