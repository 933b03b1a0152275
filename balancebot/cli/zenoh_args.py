"""The Zenoh options every networked subcommand takes (the parsing only: no session here)."""

from __future__ import annotations

from balancebot.transport import zconfig


def add_zenoh_arguments(
    parser, *, listen_help: str | None, connect_help: str, default_mode: str | None
) -> None:
    """``--listen`` (unless ``listen_help`` is None), ``--connect``, ``--zenoh-config`` and
    ``--mode`` (unless ``default_mode`` is None), shared by the commands that use Zenoh."""
    # "%(default).0s" keeps argparse from printing the empty list as the default.
    if listen_help is not None:
        parser.add_argument(
            "--listen",
            action="append",
            default=[],
            metavar="EP",
            help=f"{listen_help}%(default).0s",
        )
    parser.add_argument(
        "--connect", action="append", default=[], metavar="EP", help=f"{connect_help}%(default).0s"
    )
    parser.add_argument(
        "--zenoh-config",
        metavar="FILE",
        help="a Zenoh json5 config file (TLS, authentication, access control); "
        "the endpoint and mode options are written over it%(default).0s",
    )
    if default_mode is not None:
        parser.add_argument(
            "--mode", choices=zconfig.MODES, default=default_mode, help="Zenoh mode of this process"
        )
