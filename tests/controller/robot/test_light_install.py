"""The robot's light install: what the controller on the robot runs imports nothing else.

Each test runs Python with ``tests/light_env`` on PYTHONPATH: its ``sitecustomize`` makes every
import outside the standard library and the robot's install (numpy, PyYAML, Zenoh, mcap,
zstandard, lz4, rcpy, balancebot) fail, as on the BeagleBone, where numba, OMPL, FCL, shapely,
SciPy and matplotlib have no wheels. The controller process then runs on the fake rcpy against
a real planning service and router on loopback.
"""

from __future__ import annotations

import importlib.util
import json
import os
import pkgutil
import signal
import subprocess
import sys
import threading
import tomllib
from importlib import import_module
from pathlib import Path
from types import ModuleType

import pytest
import zenoh
from repo_paths import FAKE_RCPY, REPO, TESTS_DIR
from zenoh_fixtures import loopback_endpoint

from balancebot.controller.robot.install import LAPTOP_ONLY, ROBOT_IMPORTS, foreign_modules
from balancebot.interface.keys import telemetry_key
from balancebot.transport import zconfig

LIGHT_ENV = TESTS_DIR / "light_env"

ROBOT_PACKAGES = (
    "balancebot.controller.control",
    "balancebot.controller.mission",
    "balancebot.controller.tracking",
    "balancebot.controller.robot",
    "balancebot.controller.node",
    "balancebot.transport",
    "balancebot.scenario",
)
"""Every module in these (and in ``balancebot.controller`` itself) runs on the robot, new ones
included, unless listed in LAPTOP_MODULES."""
ROBOT_MODULES = (
    "balancebot.errors",
    "balancebot.controller.sim.linear",
    "balancebot.model.motor",
    "balancebot.interface.trajectory",
    "balancebot.interface.plan",
    "balancebot.transport.planner_client",
    "balancebot.cli.main",
    "balancebot.cli.control",
    "balancebot.cli.teleop",
    "balancebot.cli.bench",
    "balancebot.cli.bench.control",
)
LAPTOP_MODULES = {
    "balancebot.evaluation.tuning": "SciPy's optimiser on the simulator (balancebot tune)",
    "balancebot.controller.control.lqr_design": "python-control: the LQR's gains are designed "
    "on the laptop",
    "balancebot.evaluation.pushes": "pushes and the hold test on the dynamic simulator",
    "balancebot.evaluation.balance_bench": "bench balance: the simulators' figures",
    "balancebot.evaluation.experiments": "the simulators' rig (numba)",
    "balancebot.evaluation.tasks": "the simulated tasks, scored with shapely",
    "balancebot.controller.mission.path_metrics": "the simulators' clearance, with shapely",
    "balancebot.evaluation.gates_task": "task gates: plans in-process (OMPL, shapely)",
    "balancebot.evaluation.plots": "plots of the simulators' runs (numba, matplotlib)",
    "balancebot.scenario.checks": "shapely: the planning service checks a scenario's geometry",
    "balancebot.transport.certs": "cryptography: certificates are made on the laptop (certs)",
}


def light_env(**extra: str) -> dict:
    path = [str(LIGHT_ENV), str(FAKE_RCPY), os.environ.get("PYTHONPATH", "")]
    return {**os.environ, "PYTHONPATH": os.pathsep.join(p for p in path if p), **extra}


def run_light(code: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-c", code],
        env=light_env(),
        capture_output=True,
        text=True,
        timeout=120,
        cwd=REPO,
    )


def robot_modules() -> list[str]:
    names = list(ROBOT_MODULES)
    top = import_module("balancebot.controller")
    names += [f"{top.__name__}.{m.name}" for m in pkgutil.iter_modules(top.__path__) if not m.ispkg]
    for package in ROBOT_PACKAGES:
        module = import_module(package)
        names += [m.name for m in pkgutil.walk_packages(module.__path__, f"{package}.")]
    return sorted(set(names) - set(LAPTOP_MODULES))


def test_the_light_environment_refuses_the_laptop_libraries():
    probe = run_light(
        "import importlib, json\n"
        "def ok(name):\n"
        "    try:\n"
        "        importlib.import_module(name)\n"
        "    except ImportError:\n"
        "        return False\n"
        "    return True\n"
        f"print(json.dumps({{n: ok(n) for n in {sorted(ROBOT_IMPORTS - {'rcpy'})!r} + "
        f"{list(LAPTOP_ONLY)!r} + ['pytest']}}))"
    )
    assert probe.returncode == 0, probe.stderr
    found = json.loads(probe.stdout)
    assert not any(found[name] for name in [*LAPTOP_ONLY, "pytest"]), found
    # _yaml is PyYAML's optional C extension: Debian ships it, a pip wheel may not.
    assert all(found[name] for name in ROBOT_IMPORTS - {"rcpy", "_yaml"}), found


def test_every_robot_module_imports_in_the_robot_install():
    names = robot_modules()
    assert "balancebot.controller.node.loop" in names and "balancebot.controller.sensors" in names
    probe = run_light(
        "import importlib, json\n"
        "failed = {}\n"
        f"for name in {names!r}:\n"
        "    try:\n"
        "        importlib.import_module(name)\n"
        "    except ImportError as exc:\n"
        "        failed[name] = str(exc)\n"
        "print(json.dumps(failed))"
    )
    assert probe.returncode == 0, probe.stderr
    assert json.loads(probe.stdout) == {}


def test_the_laptop_modules_really_need_the_laptop():
    """LAPTOP_MODULES lists only modules that fail in the light install (no stale entries)."""
    for name in LAPTOP_MODULES:
        probe = run_light(f"import {name}")
        assert probe.returncode != 0 and "robot's install" in probe.stderr, name


class Telemetry:
    """A subscriber on the router that keeps every telemetry message of one namespace."""

    def __init__(self, router: str, namespace: str) -> None:
        self.session = zenoh.open(zconfig.build_config(mode="client", connect=[router]))
        self.messages: list[dict] = []
        self._cond = threading.Condition()
        self._sub = self.session.declare_subscriber(telemetry_key(namespace), self._on)

    def _on(self, sample: zenoh.Sample) -> None:
        with self._cond:
            self.messages.append(json.loads(sample.payload.to_bytes()))
            self._cond.notify_all()

    def wait_for(self, predicate, what, timeout: float = 60.0) -> dict:
        """The first message that satisfies ``predicate``; ``what()`` explains a time-out."""
        found: list[dict] = []

        def match() -> bool:
            found.extend(m for m in self.messages if predicate(m))
            return bool(found)

        with self._cond:
            if not self._cond.wait_for(match, timeout):
                raise AssertionError(f"no such telemetry: {self.messages[-1:]}\n{what()}")
        return found[0]

    def close(self) -> None:
        self._sub.undeclare()
        self.session.close()


def test_the_controller_runs_on_the_robot_install(router_endpoint, planning_service, tmp_path):
    namespace = planning_service.namespace
    report, log = tmp_path / "board.json", tmp_path / "run.mcap"
    telemetry = Telemetry(router_endpoint, namespace)
    command = [
        *(sys.executable, "-m", "balancebot.cli.main", "control", "seed-gates-x10"),
        *("--plant", "robot", "--connect", router_endpoint, "--namespace", namespace),
        *("--listen", loopback_endpoint(), "--log", str(log), "--json"),
    ]
    with open(tmp_path / "err", "wb") as err:
        proc = subprocess.Popen(
            command,
            env=light_env(FAKE_RCPY_REPORT=str(report)),
            stdin=subprocess.DEVNULL,
            stdout=subprocess.PIPE,
            stderr=err,
            cwd=REPO,
        )
    try:
        # The plan came from the service through the router (the fake robot is never armed).
        message = telemetry.wait_for(
            lambda m: m["waypoints"] > 0, what=lambda: (tmp_path / "err").read_text()
        )
        assert message["pose_true"] is None and message["duty_left"] == 0.0
        assert set(message["loop"]) >= {"compute_ms", "late_ms", "missed"}
        proc.send_signal(signal.SIGTERM)
        out, _ = proc.communicate(timeout=60)
    finally:
        telemetry.close()
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    stderr = (tmp_path / "err").read_text()
    assert proc.returncode == 0, stderr
    assert "Traceback" not in stderr and "robot's install" not in stderr
    summary = json.loads(out)
    assert summary["interrupted"] and summary["plan"]["waypoints"]
    assert summary["min_clearance_m"] is None  # no geometry library, no truth on the robot
    board = json.loads(report.read_text())
    assert set(board["mode"].values()) == {"free"} and not any(board["duty"].values())
    assert log.stat().st_size > 0


def test_bench_control_runs_on_the_robot_install():
    command = ["bench", "control", "--seconds", "1", "--json"]
    bench = subprocess.run(
        [sys.executable, "-m", "balancebot.cli.main", *command],
        env=light_env(),
        capture_output=True,
        text=True,
        timeout=180,
        cwd=REPO,
    )
    assert bench.returncode == 0, bench.stderr
    result = json.loads(bench.stdout)
    assert result["ok"] and result["laptop_imports"] == []
    assert result["periods"] >= 100 and result["state"] == "driving"
    assert result["telemetry"]["received"] > 0
    stats = result["period_cpu_ms"]
    assert 0.0 < stats["median"] <= stats["p99"] <= stats["max"]


def test_docs_robot_gives_the_install_that_robot_check_runs():
    script = REPO / "scripts" / "robot_check.py"
    spec = importlib.util.spec_from_file_location("robot_check", script)
    robot_check = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(robot_check)
    doc = (REPO / "docs" / "robot.md").read_text()
    assert len(robot_check.ROBOT_INSTALL) == 4
    for command in robot_check.ROBOT_INSTALL:
        assert command in doc, command


def requirement_names(lines) -> dict[str, str]:
    specs = {}
    for line in lines:
        line = line.split("#", 1)[0].strip()
        if line:
            name = line.split(">", 1)[0].split("<", 1)[0].split("=", 1)[0].strip().lower()
            specs[name] = line.replace(" ", "")
    return specs


def test_the_robot_requirements_agree_with_pyproject():
    robot = requirement_names((REPO / "requirements-robot.txt").read_text().splitlines())
    project = tomllib.loads((REPO / "pyproject.toml").read_text())["project"]
    laptop = requirement_names(project["dependencies"])
    assert set(robot) == {"eclipse-zenoh", "mcap"}
    for name, spec in robot.items():
        assert laptop[name] == spec, name


@pytest.mark.parametrize("name", LAPTOP_ONLY)
def test_the_laptop_only_libraries_are_laptop_dependencies(name):
    """Everything the robot lacks is still installed on the laptop by plain `pip install .`."""
    distributions = {"fcl": "python-fcl", "llvmlite": "numba", "foxglove": "foxglove-sdk"}
    project = tomllib.loads(Path(REPO / "pyproject.toml").read_text())["project"]
    assert distributions.get(name, name) in requirement_names(project["dependencies"])


def test_foreign_modules_names_what_the_robot_lacks():
    def module(name: str, file: str | None = "/x.py") -> ModuleType:
        m = ModuleType(name)
        m.__file__ = file
        return m

    loaded = {
        name: module(name)
        for name in ("json", "numpy", "numpy.linalg", "shapely.geometry", "_distutils_hack")
    }
    loaded["cython_runtime"] = module("cython_runtime", None)
    loaded["sitecustomize"] = module("sitecustomize")
    assert foreign_modules(loaded) == ["shapely"]


def test_the_lqr_balances_in_the_robot_install_without_python_control():
    """The robot loads the shipped LQR gains with json alone: no python-control, no SciPy."""
    probe = run_light(
        "import json, sys\n"
        "from balancebot.controller.control.lqr import LqrController\n"
        "from balancebot.controller.sensors import Sensors\n"
        "c = LqrController()\n"
        "for k in range(150):\n"
        "    d = c.step(Sensors(k * 0.01, 0, 0, 3.1, 0.0, 0.0, 0.0, 0.0, 9.81))\n"
        "print(json.dumps({'state': str(c.state), 'duty': [d.left, d.right],\n"
        "                  'control': 'control' in sys.modules, 'scipy': 'scipy' in sys.modules}))"
    )
    assert probe.returncode == 0, probe.stderr
    found = json.loads(probe.stdout)
    assert found["state"] == "armed" and not found["control"] and not found["scipy"], found
