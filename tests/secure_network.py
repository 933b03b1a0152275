"""The secured Zenoh network of configs/zenoh-secure/ in a test's own folder.

``balancebot certs``' code writes a CA and every identity's key and certificate into
``HOME/certs`` (a temporary folder); the sample configs name them ``certs/...`` relative to the
working directory, so the router and every ``balancebot`` child run with ``cwd=HOME``, and the
sessions of the test process get the same files by absolute path. The router listens on a
``tls/`` loopback port chosen at run time. Helpers here also make the certificates a client must
not get in with: another CA's, an expired one.
"""

from __future__ import annotations

import datetime as dt
import itertools
import json
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import zenoh
from repo_paths import REPO
from zenoh_fixtures import _env, free_port

from balancebot.transport import certs, zconfig

SECURE = REPO / "configs" / "zenoh-secure"
NS = "balancebot"  # the namespace the sample access-control rules are written for
WAIT_S = 60.0
RETRY_S = 0.2
"""Seconds a positive control waits for one put before it sends the next."""
CMD_VEL, ESTOP, TELEMETRY, PLAN, MOCAP, RESUME = (
    f"{NS}/robot/{k}" for k in ("cmd_vel", "estop", "telemetry", "plan", "mocap", "resume")
)
TLS_KEYS = "transport/link/tls"


def line_scenario(home: Path, length_m: float) -> Path:
    """``home/line.yaml``: ``length_m`` straight ahead, then stop - a short mission."""
    path = home / "line.yaml"
    path.write_text(
        f"""version: 1
name: line-{length_m:g}
description: {length_m:g} m straight ahead, then stop.
arena: {{xmin: -0.5, xmax: {length_m + 1.0:g}, ymin: -1.0, ymax: 1.0}}
robot: {{max_width: 0.245}}
start: {{x: 0.0, y: 0.0, theta: 0.0}}
goal: {{x: {length_m:g}, y: 0.0}}
laps: 1
"""
    )
    return path


def make_home(home: Path) -> Path:
    """``home/certs``: the CA and every identity, as ``balancebot certs`` writes them."""
    certs.write_bundle(home / "certs", [], now=dt.datetime.now(dt.UTC))
    return home


def tls_endpoint() -> str:
    return f"tls/127.0.0.1:{free_port()}"


def identity_config(
    home: Path,
    who: str,
    endpoint: str,
    *,
    mode: str = "client",
    credential: Path | None = None,
    ca: Path | None = None,
) -> zenoh.Config:
    """The sample config of ``who`` pointed at ``endpoint``, with ``home``'s files (or the key
    and certificate ``credential``.key/.pem, or the CA certificate ``ca``)."""
    config = zconfig.build_config(
        mode=mode, connect=[endpoint], config_file=SECURE / f"{who}.json5"
    )
    credential = credential if credential is not None else home / "certs" / who
    point_at(config, ca if ca is not None else home / "certs" / "ca.pem", credential)
    return config


def point_at(config: zenoh.Config, ca: Path, credential: Path | None, side: str = "connect"):
    """Set the config's CA certificate and its ``side`` key and certificate (None: none)."""
    config.insert_json5(f"{TLS_KEYS}/root_ca_certificate", json.dumps(str(ca)))
    key, cert = (None, None) if credential is None else (f"{credential}.key", f"{credential}.pem")
    config.insert_json5(f"{TLS_KEYS}/{side}_private_key", json.dumps(key))
    config.insert_json5(f"{TLS_KEYS}/{side}_certificate", json.dumps(cert))


def foreign_credential(folder: Path, name: str) -> Path:
    """A key and certificate for ``name`` signed by a CA of their own (not the network's)."""
    now = dt.datetime.now(dt.UTC)
    authority = certs.make_authority(now, name="someone else's CA")
    issued = certs.issue(
        authority, name, serves=_serves(name), not_before=now, not_after=now + dt.timedelta(1)
    )
    return _write(folder, issued)


def network_credential(home: Path, folder: Path, name: str, *, days: tuple[int, int]) -> Path:
    """A key and certificate for ``name`` signed by ``home``'s CA, valid from ``days[0]`` to
    ``days[1]`` days from now."""
    now = dt.datetime.now(dt.UTC)
    authority = certs.load_authority(home / "certs")
    issued = certs.issue(
        authority,
        name,
        serves=_serves(name),
        not_before=now + dt.timedelta(days=days[0], minutes=-5),
        not_after=now + dt.timedelta(days=days[1]),
    )
    return _write(folder, issued)


def _serves(name: str) -> list:
    """The loopback names for a server identity's certificate, as ``balancebot certs`` gives
    them; none for the others (client only)."""
    return certs.host_names([]) if name in certs.SERVERS else []


def expired_credential(home: Path, folder: Path, name: str) -> Path:
    """A key and certificate for ``name`` signed by ``home``'s CA, expired yesterday."""
    return network_credential(home, folder, name, days=(-30, -1))


def _write(folder: Path, issued: certs.Credential) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    certs.write_credential(folder, issued.name, issued.key, issued.certificate)
    return folder / issued.name


def balancebot(*args: str) -> list[str]:
    return [sys.executable, "-m", "balancebot.cli.main", *args]


class SecureRouter:
    """``balancebot router`` with the sample router config, run in ``home``."""

    def __init__(self, home: Path, endpoint: str | None = None) -> None:
        self.home = home
        self.endpoint = endpoint or tls_endpoint()
        command = balancebot("router", "--zenoh-config", str(SECURE / "router.json5"))
        self.proc = subprocess.Popen(
            [*command, "--listen", self.endpoint],
            cwd=home,
            stdin=subprocess.DEVNULL,
            stderr=subprocess.PIPE,
            text=True,
        )
        line = self.proc.stderr.readline()
        assert "routing on" in line, line + self.proc.stderr.read()

    @property
    def port(self) -> int:
        return int(self.endpoint.rsplit(":", 1)[1])

    def stop(self) -> None:
        self.proc.send_signal(signal.SIGINT)
        assert self.proc.wait(30) == 0
        self.proc.stderr.close()


def start_child(home: Path, args: list[str], log: Path, **popen) -> subprocess.Popen:
    """A ``balancebot`` child run in ``home`` (so certs/ resolves), its stderr to ``log``."""
    with log.open("wb") as err:
        return subprocess.Popen(
            balancebot(*args),
            cwd=home,
            stdin=subprocess.DEVNULL,
            stderr=err,
            env=_env(),
            **popen,
        )


def send(session: zenoh.Session, key: str, tag: str) -> bytes:
    payload = json.dumps({"version": 1, "linear": 0.0, "angular": 0.0, "tag": tag}).encode()
    # BLOCK: a put's default congestion control drops it after 1 ms of a full queue, which a
    # loaded CI machine reached once - a positive control lost looks like a denial.
    session.put(key, payload, congestion_control=zenoh.CongestionControl.BLOCK)
    return payload


class Inbox:
    """What one subscriber received: payloads in order, and a condition to wait on."""

    def __init__(self, session: zenoh.Session, key: str):
        self.payloads: list[bytes] = []
        self._cond = threading.Condition()
        self._sub = session.declare_subscriber(key, self._on)

    def _on(self, sample: zenoh.Sample) -> None:
        with self._cond:
            self.payloads.append(sample.payload.to_bytes())
            self._cond.notify_all()

    def wait_until(self, predicate, timeout: float = WAIT_S) -> bool:
        """True once ``predicate(payloads)`` holds; False after ``timeout`` seconds."""
        with self._cond:
            return self._cond.wait_for(lambda: predicate(self.payloads), timeout)

    def deliver(self, session: zenoh.Session, key: str, tag: str) -> bytes:
        """Put from ``session`` until one arrives here (a put sent before the router knew of
        this subscriber is lost, and that is no denial); the payload that arrived."""
        deadline = time.monotonic() + WAIT_S
        for attempt in itertools.count():
            payload = send(session, key, f"{tag}-{attempt}")
            if self.wait_until(lambda payloads, p=payload: p in payloads, RETRY_S):
                return payload
            assert time.monotonic() < deadline, f"nothing from {tag} arrived on {key}"
        raise AssertionError("unreachable")

    def close(self) -> None:
        self._sub.undeclare()


def rss_bytes(pid: int) -> int:
    """The resident set size of process ``pid`` (Linux), bytes."""
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) * 1024
    raise AssertionError(f"no VmRSS for {pid}")


def stop_child(proc: subprocess.Popen, timeout: float = 30.0) -> int:
    """SIGTERM, then the exit status (SIGKILL after ``timeout``)."""
    if proc.poll() is None:
        proc.send_signal(signal.SIGTERM)
    try:
        return proc.wait(timeout)
    except subprocess.TimeoutExpired:
        os.kill(proc.pid, signal.SIGKILL)
        return proc.wait()
