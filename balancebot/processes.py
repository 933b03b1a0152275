"""Child processes that die with the process that started them, whatever signal ends it.

Linux's ``PR_SET_PDEATHSIG`` has the kernel send a signal to a child when its parent dies, by
SIGKILL too (no handler of the parent's could). It is set by the child itself, first thing
(a ``preexec_fn`` would be unsafe in a parent with threads, as every Zenoh process is), and
the child then checks that its parent is still the one that started it: if the parent died
before the request was in place, the child quits at once.
"""

from __future__ import annotations

import os
import signal
import sys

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
