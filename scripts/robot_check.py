"""``make robot-check``: the controller in a Debian 12 armhf root file system under QEMU.

Builds (once, then cached) a Debian 12 "bookworm" armhf root file system with debootstrap and
runs it with qemu-user-static through binfmt_misc; installs the robot's set in it exactly as
``docs/robot.md`` says (ROBOT_INSTALL below; a test checks that the document carries each
command); then, with a router and a planning service on the host (the chroot shares the host's
loopback), runs ``balancebot control --plant robot`` inside it against ``tests/fake_rcpy``. It
passes when the controller's telemetry, carrying the service's plan, arrives on the host and
SIGTERM ends the controller with exit status 0 and the motors free. Then ``balancebot bench
control`` runs inside it (under QEMU: not a timing of the real board).

Needs root (apt-get, binfmt_misc, mount, chroot) and the package registries. Cache:
``$ROBOT_ROOTFS`` (default /var/cache/balancebot/rootfs-armhf-bookworm), one marker file per
stage; ``rm -rf`` it to start afresh. Results: out/robot-check/result.json.
"""

from __future__ import annotations

import hashlib
import json
import os
import re
import shutil
import signal
import subprocess
import sys
import threading
import time
import uuid
from contextlib import ExitStack, contextmanager
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
OUT = REPO / "out" / "robot-check"
ROOTFS = Path(os.environ.get("ROBOT_ROOTFS", "/var/cache/balancebot/rootfs-armhf-bookworm"))
SUITE, ARCH = "bookworm", "armhf"
HOST_TOOLS = ("qemu-user-static", "debootstrap", "binfmt-support")
VENV = "/opt/balancebot"
ROBOT_INSTALL = (
    "apt-get install -y --no-install-recommends python3 python3-venv python3-pip "
    "python3-numpy python3-yaml python3-zstandard python3-lz4 ca-certificates",
    f"python3 -m venv --system-site-packages {VENV}",
    f"{VENV}/bin/pip install --no-deps -r requirements-robot.txt",
    f"{VENV}/bin/pip install --no-deps --force-reinstall balancebot-*-py3-none-any.whl",
)
"""The robot's install, as docs/robot.md gives it: Debian's packages, a venv that sees them,
pip's eclipse-zenoh and mcap, and the package's wheel (built on the laptop), all --no-deps."""
TELEMETRY_TIMEOUT_S = 600.0
EXIT_TIMEOUT_S = 180.0
BENCH_SECONDS = "10"


def log(message: str) -> None:
    print(f"robot-check: {message}", file=sys.stderr, flush=True)


def run(*command: str, check: bool = True, **kwargs) -> subprocess.CompletedProcess:
    """``command``, its output on stderr (stdout is for the result) unless captured."""
    log("$ " + " ".join(command))
    kwargs.setdefault("stdout", sys.stderr)
    return subprocess.run(command, check=check, **kwargs)


CLEAN_ENV = (
    "PATH=/usr/sbin:/usr/bin:/sbin:/bin",
    "HOME=/root",
    "LANG=C.UTF-8",
    "DEBIAN_FRONTEND=noninteractive",
)


def in_chroot(command: str) -> list[str]:
    """``command`` for the chroot's shell, in /root, with nothing of this process's environment
    (this runs from the laptop's venv: its PATH and Python variables must not leak in)."""
    return ["chroot", str(ROOTFS), "/usr/bin/env", "-i", *CLEAN_ENV, "/bin/sh", "-c", command]


def chroot(command: str, **kwargs) -> subprocess.CompletedProcess:
    return run(*in_chroot(f"cd /root && {command}"), **kwargs)


class Stages:
    """Timing of each stage, and the cache markers that let a later run skip it."""

    def __init__(self) -> None:
        self.seconds: dict[str, float] = {}

    @contextmanager
    def timed(self, name: str):
        began = time.monotonic()
        yield
        self.seconds[name] = round(time.monotonic() - began, 1)
        log(f"{name}: {self.seconds[name]} s")

    def cached(self, name: str, key: str, build) -> None:
        marker = ROOTFS / f".balancebot-{name}"
        if marker.exists() and marker.read_text() == key:
            self.seconds[name] = 0.0
            log(f"{name}: cached")
            return
        with self.timed(name):
            build()
        marker.write_text(key)


def debian_mirror() -> str:
    """The Debian mirror apt is configured with (``$ROBOT_MIRROR`` overrides it)."""
    if os.environ.get("ROBOT_MIRROR"):
        return os.environ["ROBOT_MIRROR"]
    sources = [Path("/etc/apt/sources.list"), *sorted(Path("/etc/apt/sources.list.d").glob("*"))]
    for path in sources:
        text = path.read_text(errors="replace") if path.is_file() else ""
        for uri in re.findall(r"(?:URIs:|^deb)\s+(\S+)", text, flags=re.MULTILINE):
            if uri.startswith("http") and uri.rstrip("/").endswith("/debian"):
                return uri
    return "http://deb.debian.org/debian"


def host_tools() -> Path:
    """Install debootstrap and QEMU if missing, register ARM in binfmt_misc; the interpreter."""
    if not (shutil.which("debootstrap") and shutil.which("qemu-arm-static")):
        run("apt-get", "update", "-q")
        run(
            "apt-get",
            "install",
            "-y",
            "-q",
            *HOST_TOOLS,
            env={**os.environ, "DEBIAN_FRONTEND": "noninteractive"},
        )
    binfmt = Path("/proc/sys/fs/binfmt_misc")
    if not (binfmt / "register").exists():
        run("mount", "-t", "binfmt_misc", "binfmt_misc", str(binfmt))
    entry = binfmt / "qemu-arm"
    if not entry.exists():
        run("update-binfmts", "--enable", "qemu-arm")
    text = entry.read_text()
    if not text.startswith("enabled"):
        raise SystemExit("robot-check: binfmt_misc's qemu-arm entry is disabled")
    return Path(re.search(r"interpreter (\S+)", text).group(1))


def debootstrap(interpreter: Path) -> None:
    if ROOTFS.exists():
        # A run killed mid-way leaves /proc and the host's /dev mounted inside: removing the
        # tree through them would delete the host's device nodes.
        unmount_all()
        if mounts_inside():
            raise SystemExit(f"robot-check: {ROOTFS} still has mounts inside; unmount them first")
        shutil.rmtree(ROOTFS)
    ROOTFS.parent.mkdir(parents=True, exist_ok=True)
    run(
        "debootstrap",
        "--arch",
        ARCH,
        "--variant=minbase",
        "--foreign",
        SUITE,
        str(ROOTFS),
        debian_mirror(),
    )
    put_interpreter(interpreter)
    run("chroot", str(ROOTFS), "/debootstrap/debootstrap", "--second-stage")
    unmount_all()


def put_interpreter(interpreter: Path) -> None:
    """QEMU where binfmt_misc looks for it (inside the chroot, without the F flag)."""
    target = ROOTFS / interpreter.relative_to("/")
    target.parent.mkdir(parents=True, exist_ok=True)
    shutil.copy2(interpreter.resolve(), target)


def mounts_inside() -> list[str]:
    """Mount points under the root file system, deepest first."""
    mounts = [line.split()[1] for line in Path("/proc/mounts").read_text().splitlines()]
    return sorted((m for m in mounts if m.startswith(str(ROOTFS) + "/")), reverse=True)


def unmount_all() -> None:
    for point in mounts_inside():
        subprocess.run(["umount", "-l", point], check=False)


def trust_host_cas() -> None:
    """The host's CA bundle for the chroot's pip (a machine behind a TLS-inspecting proxy
    trusts the proxy's CA, which Debian's bundle in the chroot lacks)."""
    bundle = Path("/etc/ssl/certs/ca-certificates.crt")
    if bundle.exists():
        shutil.copy2(bundle, ROOTFS / bundle.relative_to("/"))


@contextmanager
def mounted():
    """/proc, /dev and the host's resolver inside the chroot for the time of a block."""
    shutil.copy2("/etc/resolv.conf", ROOTFS / "etc" / "resolv.conf")
    try:
        run("mount", "-t", "proc", "proc", str(ROOTFS / "proc"))
        run("mount", "--bind", "/dev", str(ROOTFS / "dev"))
        yield
    finally:
        unmount_all()


def build_wheel() -> Path:
    wheels = OUT / "wheel"
    shutil.rmtree(wheels, ignore_errors=True)
    run(sys.executable, "-m", "pip", "wheel", "--no-deps", "-q", "-w", str(wheels), str(REPO))
    (wheel,) = wheels.glob("balancebot-*.whl")
    return wheel


def install(stages: Stages) -> None:
    apt, venv, pip_requirements, pip_wheel = ROBOT_INSTALL
    stages.cached("apt", apt, lambda: chroot(f"apt-get update -q && {apt}"))
    trust_host_cas()
    requirements = (REPO / "requirements-robot.txt").read_text()
    shutil.copy2(REPO / "requirements-robot.txt", ROOTFS / "root" / "requirements-robot.txt")
    key = hashlib.sha256((venv + pip_requirements + requirements).encode()).hexdigest()
    stages.cached("pip", key, lambda: (chroot(venv), chroot(pip_requirements)))
    with stages.timed("package"):
        wheel = build_wheel()
        for old in (ROOTFS / "root").glob("balancebot-*.whl"):
            old.unlink()
        shutil.copy2(wheel, ROOTFS / "root" / wheel.name)
        chroot(pip_wheel)
        fake = ROOTFS / "opt" / "fake_rcpy"
        shutil.rmtree(fake, ignore_errors=True)
        shutil.copytree(
            REPO / "tests" / "fake_rcpy", fake, ignore=shutil.ignore_patterns("__pycache__")
        )


def host_python() -> str:
    venv = REPO / ".venv" / "bin" / "python"
    return str(venv) if venv.exists() else sys.executable


def free_port() -> int:
    import socket

    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return sock.getsockname()[1]


@contextmanager
def host_services(stack: ExitStack):
    """A router and a planning service on the host's loopback: (endpoint, namespace)."""
    endpoint, namespace = f"tcp/127.0.0.1:{free_port()}", f"robot-check-{uuid.uuid4().hex[:8]}"
    python = host_python()
    router = subprocess.Popen(
        [python, "-m", "balancebot.cli.main", "router", "--listen", endpoint],
        stderr=subprocess.PIPE,
        text=True,
    )
    stack.callback(stop, router)
    line = router.stderr.readline()
    if "routing on" not in line:
        raise SystemExit(f"robot-check: the router did not start: {line}")
    threading.Thread(target=router.stderr.read, daemon=True).start()  # keep its pipe drained
    service = subprocess.Popen(
        [
            python,
            "-m",
            "balancebot.cli.main",
            "serve",
            "--connect",
            endpoint,
            "--namespace",
            namespace,
            "--workers",
            "1",
        ],
        stdout=subprocess.DEVNULL,
    )
    stack.callback(stop, service)
    yield endpoint, namespace


def stop(proc: subprocess.Popen) -> None:
    if proc.poll() is None:
        proc.send_signal(signal.SIGINT)
        try:
            proc.wait(30)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()


def main() -> int:
    if os.geteuid() != 0:
        print("robot-check: needs root (apt-get, binfmt_misc, mount, chroot)", file=sys.stderr)
        return 2
    OUT.mkdir(parents=True, exist_ok=True)
    stages = Stages()
    began = time.monotonic()
    interpreter = host_tools()
    stages.cached("debootstrap", f"{SUITE} {ARCH} minbase", lambda: debootstrap(interpreter))
    put_interpreter(interpreter)
    result: dict = {"rootfs": str(ROOTFS), "suite": SUITE, "arch": ARCH}
    with mounted():
        install(stages)
        with (
            ExitStack() as stack,
            stages.timed("controller"),
            host_services(stack) as (endpoint, ns),
        ):
            result["controller"] = check_controller(endpoint, ns)
        with stages.timed("bench"):
            result["bench"] = bench()
    result["stages_s"] = stages.seconds
    result["total_s"] = round(time.monotonic() - began, 1)
    result["ok"] = result["controller"]["ok"] and result["bench"]["ok"]
    (OUT / "result.json").write_text(json.dumps(result, indent=2) + "\n")
    print(json.dumps(result, indent=2))
    return 0 if result["ok"] else 1


def check_controller(endpoint: str, namespace: str) -> dict:
    """The controller inside the chroot: telemetry with the plan on the host, SIGTERM, exit 0."""
    import zenoh

    from balancebot.transport import zconfig

    board = ROOTFS / "tmp" / "board.json"
    board.unlink(missing_ok=True)
    got, first = [], threading.Event()

    def on_telemetry(sample) -> None:
        message = json.loads(sample.payload.to_bytes())
        got.append(message)
        if message.get("waypoints", 0) > 0:
            first.set()

    command = (
        "exec env PYTHONPATH=/opt/fake_rcpy FAKE_RCPY_REPORT=/tmp/board.json "
        f"{VENV}/bin/balancebot control seed-gates-x10 --plant robot --connect {endpoint} "
        f"--namespace {namespace} --plan-timeout 300 --log /tmp/run.mcap --json"
    )
    began = time.monotonic()
    with zenoh.open(zconfig.build_config(mode="client", connect=[endpoint])) as session:
        subscriber = session.declare_subscriber(f"{namespace}/robot/telemetry", on_telemetry)
        log("$ " + " ".join(in_chroot(command)))
        proc = subprocess.Popen(
            in_chroot(command),
            stdout=subprocess.PIPE,
            text=True,
        )
        try:
            arrived = first.wait(TELEMETRY_TIMEOUT_S)
            telemetry_s = time.monotonic() - began
            proc.send_signal(signal.SIGTERM)
            out, _ = proc.communicate(timeout=EXIT_TIMEOUT_S)
        finally:
            if proc.poll() is None:
                proc.kill()
                proc.wait()
            subscriber.undeclare()
    motors = json.loads(board.read_text()) if board.exists() else None
    free = motors is not None and set(motors["mode"].values()) == {"free"}
    summary = json.loads(out) if out.strip().startswith("{") else None
    ok = arrived and proc.returncode == 0 and free and summary is not None
    return {
        "ok": bool(ok),
        "telemetry_messages": len(got),
        "first_plan_telemetry_s": round(telemetry_s, 1),
        "exit_status": proc.returncode,
        "motors_free": free,
        "plan_waypoints": None if summary is None else len(summary["plan"]["waypoints"]),
        "loop": got[-1].get("loop") if got else None,
    }


def bench() -> dict:
    """``balancebot bench control`` inside the chroot (QEMU's timing, not the board's)."""
    command = f"{VENV}/bin/balancebot bench control --seconds {BENCH_SECONDS} --json"
    done = chroot(command, stdout=subprocess.PIPE, text=True, check=False)
    try:
        return json.loads(done.stdout)
    except ValueError:
        return {"ok": False, "exit_status": done.returncode, "stdout": done.stdout[-2000:]}


if __name__ == "__main__":
    sys.exit(main())
