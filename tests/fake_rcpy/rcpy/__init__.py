"""A fake of ``rcpy`` (mcdeoliveira/rcpy 0.5, Python bindings of the Robotics Cape library).

Same public names and behaviour as the real package (its ``doc/modules.rst`` and
``rcpy/__init__.py``): importing it initialises the cape and leaves it ``PAUSED``;
``set_state``/``get_state`` with ``IDLE``, ``RUNNING``, ``PAUSED``, ``EXITING``; ``exit()``,
``cleanup()`` and ``add_cleanup(fun, pars)``. Differences, on purpose: the real import also
installs SIGINT/SIGTERM handlers (they run the cleanup functions and raise KeyboardInterrupt)
and writes its state to ``/tmp/robotics_cape/state``; the fake does neither, so that it can
live inside a pytest process. The hardware it drives is ``rcpy._board.BOARD``.

Not rcpy's: with ``FAKE_RCPY_REPORT=FILE`` in the environment, the board's last motor modes,
duties and rcpy state are written to FILE as JSON when the process exits, so a test can see
that a controller process left its motors free.
"""

import atexit
import json
import os

from rcpy import _board

IDLE = 0
RUNNING = 1
PAUSED = 2
EXITING = 3

cleanup_functions: dict = {}


def get_state() -> int:
    return _board.BOARD.state


def set_state(state: int) -> None:
    if state not in (IDLE, RUNNING, PAUSED, EXITING):
        raise ValueError(f"invalid rcpy state {state!r}")
    _board.BOARD.state = state


def idle() -> None:
    set_state(IDLE)


def run() -> None:
    set_state(RUNNING)


def pause() -> None:
    set_state(PAUSED)


def exit() -> None:
    set_state(EXITING)


def add_cleanup(fun, pars) -> None:
    cleanup_functions[fun] = pars


def cleanup() -> None:
    """What rcpy runs at exit: state EXITING, then the cape library's cleanup (motors off)."""
    for fun, pars in cleanup_functions.items():
        fun(*pars)
    exit()
    board = _board.BOARD
    for channel in _board.CHANNELS:
        board.mode[channel] = "free"
        board.duty[channel] = 0.0
    board.cleaned_up = True


def _report(path: str) -> None:
    board = _board.BOARD
    state = {"mode": board.mode, "duty": board.duty, "state": board.state}
    with open(path, "w") as out:
        json.dump(state, out)


set_state(PAUSED)
if os.environ.get("FAKE_RCPY_REPORT"):
    atexit.register(_report, os.environ["FAKE_RCPY_REPORT"])
