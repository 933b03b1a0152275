"""Meta-tests of the house: rooms by concern, small modules, imports that run one way.

A newcomer reads the packages from their folder names, so the two big packages keep at most
eight modules at their top; no module grows past 400 lines; the CLI only parses and prints (no
Zenoh session of its own); and the pure cores never import a transport.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest
from repo_paths import REPO

PACKAGES = ("balancebot", "planner_service", "controller", "geometry", "viz")
PURE_CORES = (
    "geometry",
    "planner_service/planners",
    "planner_service/mission",
    "planner_service/trajectory",
    "controller/sim",
    "controller/control",
    "controller/tracking",
    "controller/mission",
    "balancebot/scenario",
)
EDGES = ("balancebot.planner_service.service", "balancebot.controller.node", "balancebot.transport")
MAX_LINES = 400


def modules(folder: str) -> list[Path]:
    return sorted((REPO / folder).rglob("*.py"))


def imported(path: Path) -> set[str]:
    names = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            names.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module:
            names.add(node.module)
            names.update(f"{node.module}.{alias.name}" for alias in node.names)
    return names


@pytest.mark.parametrize("package", ["planner_service", "controller"])
def test_at_most_eight_modules_at_the_top(package):
    loose = [p.name for p in (REPO / package).glob("*.py")]
    assert len(loose) <= 8, loose


def test_no_module_is_over_400_lines():
    long = {
        str(p.relative_to(REPO)): n
        for package in PACKAGES
        for p in modules(package)
        if (n := len(p.read_text().splitlines())) > MAX_LINES
    }
    assert not long


def test_the_cli_opens_no_zenoh_session_of_its_own():
    offenders = [
        p.name
        for p in modules("balancebot/cli")
        if any(n.split(".")[0] == "zenoh" for n in imported(p))
    ]
    assert not offenders


@pytest.mark.parametrize("core", PURE_CORES)
def test_pure_cores_import_no_transport(core):
    for path in modules(core):
        names = imported(path)
        assert not any(n.split(".")[0] == "zenoh" for n in names), path
        assert not any(n.startswith(EDGES) for n in names), path


def test_a_planted_zenoh_import_is_seen(tmp_path):
    planted = tmp_path / "bad.py"
    planted.write_text("def f():\n    from zenoh import Config\n    return Config\n")
    assert "zenoh" in imported(planted)
