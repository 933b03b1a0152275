"""Child processes that die with the process that started them, whatever signal ends it.

Linux's ``PR_SET_PDEATHSIG`` has the kernel send a signal to a child when its parent dies, by
SIGKILL too (no handler of the parent's could). It is set by the child itself, first thing
(a ``preexec_fn`` would be unsafe in a parent with threads, as every Zenoh process is), and
the child then checks that its parent is still the one that started it: if the parent died
before the request was in place, the child quits at once.
"""

from __future__ import annotations

import contextlib
import os
import signal
import subprocess
import sys
from pathlib import Path

PR_SET_PDEATHSIG = 1
CHILD_MODULE = "balancebot.cli.child"
"""The entry point of such a child: it asks for the signal, then runs ``balancebot ARGS``."""


def die_with_parent(parent: int, sig: int = signal.SIGTERM) -> None:
    """Have the kernel send ``sig`` to this process when ``parent`` dies (exit 1 if it has)."""
    if sys.platform.startswith("linux"):
        import ctypes

        ctypes.CDLL(None, use_errno=True).prctl(PR_SET_PDEATHSIG, int(sig))
    if os.getppid() != parent:  # the parent died before the line above
        os._exit(1)


def subcommand(args: list[str], death_signal: int = signal.SIGTERM) -> list[str]:
    """The command line of ``balancebot ARGS`` in a child that gets ``death_signal`` when this
    process dies (SIGTERM: the child's own clean-up runs, a service stops its workers)."""
    return [sys.executable, "-m", CHILD_MODULE, str(os.getpid()), str(int(death_signal)), *args]


class Interrupted(Exception):
    """Raised by the signal handlers so that the clean-up in ``finally`` runs."""


class ChildGroup:
    """``balancebot`` subcommands as child processes in their own process groups, their stdout
    and stderr in ``logs/NAME.out`` and ``.err``; each dies with this process
    (:func:`subcommand`), and :meth:`stop_all` stops them in ``stop_order`` (SIGTERM, then
    SIGKILL to the whole group after ``grace_s`` seconds)."""

    def __init__(self, logs: Path, stop_order: tuple[str, ...], grace_s: float = 10.0) -> None:
        self.logs = logs
        self.stop_order = stop_order
        self.grace_s = grace_s
        self.procs: dict[str, subprocess.Popen] = {}
        self._signal: int | None = None
        self._starting = False
        self._deferred = False

    def on_signal(self, signum, _frame) -> None:
        """The first signal unwinds the demo (:class:`Interrupted`), once the child being
        started, if any, is registered; any later one, during the clean-up, kills them all."""
        if self._signal is not None:
            self.kill_all()
            return
        self._signal = signum
        if self._starting:
            self._deferred = True
            return
        raise Interrupted(signal.Signals(signum).name)

    def start(self, name: str, args: list[str]) -> subprocess.Popen:
        err_path, out_path = self.logs / f"{name}.err", self.logs / f"{name}.out"
        self._starting = True
        try:
            with open(err_path, "wb") as err, open(out_path, "wb") as out:
                self.procs[name] = subprocess.Popen(
                    subcommand(args),
                    stdin=subprocess.DEVNULL,
                    stdout=out,
                    stderr=err,
                    start_new_session=True,
                )
        finally:
            self._starting = False
        if self._deferred:
            raise Interrupted(signal.Signals(self._signal).name)
        return self.procs[name]

    def stop(self, name: str) -> None:
        proc = self.procs.get(name)
        if proc is None:
            return
        # SIGTERM to the child alone: the service stops its own workers in order.
        with contextlib.suppress(ProcessLookupError):
            proc.send_signal(signal.SIGTERM)
        try:
            proc.wait(self.grace_s)
        except subprocess.TimeoutExpired:
            _signal_group(proc, signal.SIGKILL)
            proc.wait()
        # The group may hold more than the child (the service's workers): none may outlive it.
        _signal_group(proc, signal.SIGKILL)

    def stop_all(self) -> None:
        for name in self.stop_order:
            self.stop(name)

    def kill_all(self) -> None:
        for proc in self.procs.values():
            _signal_group(proc, signal.SIGKILL)

    def tail(self, name: str, lines: int = 8) -> str:
        path = self.logs / f"{name}.err"
        text = path.read_text(errors="replace") if path.exists() else ""
        return "\n".join(text.strip().splitlines()[-lines:])

    def output(self, name: str) -> str:
        return (self.logs / f"{name}.out").read_text(errors="replace")


def _signal_group(proc: subprocess.Popen, sig: int) -> None:
    with contextlib.suppress(ProcessLookupError, PermissionError):
        os.killpg(proc.pid, sig)
