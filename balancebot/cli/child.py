"""``python -m balancebot.cli.child PARENT SIGNAL ARGS...``: ``balancebot ARGS`` in a child
that dies with its parent (:func:`balancebot.processes.subcommand` builds this command line)."""

from __future__ import annotations

import sys

from balancebot.processes import die_with_parent


def _main() -> int:
    parent, sig, *args = sys.argv[1:]
    die_with_parent(int(parent), int(sig))
    from balancebot.cli.main import main

    sys.argv = ["balancebot", *args]
    return main(args)


if __name__ == "__main__":
    sys.exit(_main())
