"""``balancebot certs``: the certificates of a Zenoh network secured with mutual TLS.

Writes to --out a certificate authority (ca.pem, and ca.key to issue more later) and, for each
identity of configs/zenoh-secure/ (router, service, controller, teleop, operator, viewer,
mocap), NAME.key and NAME.pem signed by it, whose common name is the identity the router's
access control knows. Private keys are readable by their owner only (mode 0600). Only the
router's certificate may serve: it names every --host (the names and addresses the router is
reached by) and localhost and 127.0.0.1; the other identities' may only connect. A folder that
already holds ca.key and ca.pem keeps that CA, so certificates issued before stay valid; the
identities' keys and certificates are written anew. The configs refer to the files as
certs/NAME.pem from the working directory: run this with the default --out from the folder you
start the processes in.
"""

from __future__ import annotations

import datetime as dt
from pathlib import Path

from balancebot.cli.common import add_json_flag, bounded_int, emit_json, formatter
from balancebot.errors import BalanceBotError, ErrorCode
from balancebot.transport import certs

MAX_DAYS = 36500


def register(sub) -> None:
    parser = sub.add_parser(
        "certs",
        help="create the CA, keys and certificates of a network secured with mutual TLS",
        description=__doc__.replace("``", ""),
        formatter_class=formatter,
    )
    parser.add_argument("--out", default="certs", metavar="DIR", help="folder to write")
    parser.add_argument(
        "--host",
        action="append",
        default=[],
        metavar="NAME",
        help="a host name or IP address the router is reached by (the laptop's, the robot's), "
        "repeatable; localhost and 127.0.0.1 are always added%(default).0s",
    )
    parser.add_argument(
        "--identity",
        action="append",
        choices=certs.IDENTITIES,
        metavar="NAME",
        help=f"issue only this identity, repeatable (default: all of {', '.join(certs.IDENTITIES)})"
        "%(default).0s",
    )
    parser.add_argument(
        "--days",
        type=bounded_int(1, 36_500),
        default=certs.DEFAULT_DAYS,
        metavar="N",
        help=f"days the identities' certificates are valid (a new CA: {certs.CA_DAYS} days)",
    )
    add_json_flag(parser)
    parser.set_defaults(func=run)


def run(args) -> int:
    if not 1 <= args.days <= MAX_DAYS:
        raise BalanceBotError.of(
            ErrorCode.INVALID_REQUEST, f"--days must be in [1, {MAX_DAYS}]", "--days"
        )
    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise BalanceBotError.of(ErrorCode.INVALID_REQUEST, f"{out} is not a folder", "--out")
    identities = tuple(dict.fromkeys(args.identity or certs.IDENTITIES))
    try:
        written = certs.write_bundle(
            out, args.host, now=dt.datetime.now(dt.UTC), days=args.days, identities=identities
        )
    except OSError as exc:
        where = exc.filename or out
        raise BalanceBotError.of(
            ErrorCode.INVALID_REQUEST, f"cannot write {where}: {exc.strerror}", "--out"
        ) from None
    if args.json:
        emit_json({"ok": True, **written})
    else:
        print(text_summary(written))
    return 0


def text_summary(written: dict) -> str:
    ca = written["ca"]
    lines = [
        f"balancebot certs: {'kept the CA' if ca['kept'] else 'new CA'} {ca['certificate']} "
        f"(key {ca['key']}: keep it off the robot), valid until {ca['not_after'][:10]}",
        f"  hosts: {', '.join(written['hosts'])}",
    ]
    for identity in written["identities"]:
        lines.append(
            f"  {identity['name']:<10} {identity['certificate']}  {identity['key']}  "
            f"until {identity['not_after'][:10]}"
        )
    return "\n".join(lines)
