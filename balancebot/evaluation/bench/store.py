"""An append-only JSON Lines file of finished benchmark runs, one record per line.

Each record is written, flushed and ``fsync``'d as soon as its run finishes, so a bench killed at
any moment loses at most the run it was doing. A kill in the middle of a write leaves a torn last
line without its newline: :meth:`ResultsStore.load` ignores it and :meth:`ResultsStore.open`
cuts it off before appending, so the next record starts on a line of its own. A run is known by
its key ``(scenario, planner, seed)``; a resumed bench skips the keys already in the file.
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import IO

from balancebot.errors import BalanceBotError, ErrorCode
from balancebot.interface import strict_json

RunKey = tuple[str, str, int]


class ResultsStore:
    """The results file at ``path``. Use :meth:`open` (or ``with``) before :meth:`append`."""

    def __init__(self, path: Path) -> None:
        self.path = Path(path)
        self._file: IO[bytes] | None = None

    def load(self) -> list[dict]:
        """Every complete record in the file, in order; [] when there is no file."""
        try:
            data = self.path.read_bytes()
        except FileNotFoundError:
            return []
        complete = data[: data.rfind(b"\n") + 1]
        records = []
        for number, line in enumerate(complete.splitlines(), start=1):
            if not line.strip():
                continue
            try:
                records.append(json.loads(line))
            except json.JSONDecodeError as exc:
                raise BalanceBotError.of(
                    ErrorCode.INVALID_REQUEST,
                    f"{self.path}:{number}: not a results record ({exc.msg})",
                    "results",
                ) from None
        return records

    def open(self, *, resume: bool) -> ResultsStore:
        """Start appending: after the complete records when resuming, else to an empty file."""
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._file = open(self.path, "ab" if resume else "wb")  # noqa: SIM115 (closed by close)
        if resume:
            self._drop_torn_tail()
        return self

    def append(self, record: dict) -> None:
        """Write one record and make it durable before returning."""
        if self._file is None:
            raise RuntimeError("ResultsStore.append before open")
        line = strict_json.dumps(record) + "\n"  # an infinite clearance (no post) is null
        self._file.write(line.encode("utf-8"))
        self._file.flush()
        os.fsync(self._file.fileno())

    def close(self) -> None:
        if self._file is not None:
            self._file.close()
            self._file = None

    def __enter__(self) -> ResultsStore:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def _drop_torn_tail(self) -> None:
        assert self._file is not None
        data = self.path.read_bytes()
        keep = data.rfind(b"\n") + 1
        if keep < len(data):
            self._file.truncate(keep)
            os.fsync(self._file.fileno())
