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


def peer_config_from_args(args, *, zenoh_listen_default: bool):
    """The peer configuration of ``--connect`` (default ``tcp/127.0.0.1:7447``), ``--listen``
    and ``--zenoh-config``. Without ``--listen``, ``zenoh_listen_default`` keeps Zenoh's own
    listening endpoints (reachable by teleop and viewers) instead of none."""
    connect = args.connect or ([] if args.zenoh_config else [zconfig.DEFAULT_ENDPOINT])
    if args.zenoh_config:
        return zconfig.build_config(
            mode="peer", listen=args.listen, connect=connect, config_file=args.zenoh_config
        )
    listen = args.listen or (None if zenoh_listen_default else [])
    return zconfig.peer_config(connect, listen)
