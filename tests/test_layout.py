"""Meta-tests of the house: layers whose imports run one way, two services that never meet.

The layers are docs/architecture.md's table, read from it here, so the document and the test
cannot disagree. A module of a layer may import its own layer and the layers below; the two
services' cores and edges never import each other; nothing but the CLI imports the evaluation;
the pure layers never import Zenoh. Every import counts, at the top of a module or inside a
function: a lazy import is still a dependency.
"""

from __future__ import annotations

import ast
import re
from pathlib import Path

import pytest
from repo_paths import REPO

ARCHITECTURE = REPO / "docs" / "architecture.md"
# Where each package's files live (pyproject's package-dir).
FOLDERS = {
    "balancebot.geometry": "geometry",
    "balancebot.planner_service": "planner_service",
    "balancebot.controller": "controller",
    "balancebot.viz": "viz",
    "balancebot.scenarios": "scenarios",
    "balancebot": "balancebot",
}
SERVICES = ("balancebot.planner_service", "balancebot.controller")
PURE_LAYERS = ("ground", "cores")


def layer_table() -> dict[str, list[str]]:
    """docs/architecture.md's "Layers" table: layer name -> its packages, lowest layer first."""
    text = ARCHITECTURE.read_text()
    section = text.split("## Layers", 1)[1].split("\n## ", 1)[0]
    layers: dict[str, list[str]] = {}
    for line in section.splitlines():
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        if len(cells) < 2 or not cells[0].startswith("**"):
            continue
        layers[cells[0].strip("*")] = re.findall(r"`([\w.]+)`", cells[1])
    return layers


LAYERS = layer_table()
ORDER = list(LAYERS)


def folder_of(package: str) -> Path:
    for prefix, folder in sorted(FOLDERS.items(), key=lambda kv: -len(kv[0])):
        if package == prefix or package.startswith(prefix + "."):
            rest = package[len(prefix) :].lstrip(".").replace(".", "/")
            return REPO / folder / rest
    raise AssertionError(package)


def module_name(path: Path) -> str:
    for prefix, folder in sorted(FOLDERS.items(), key=lambda kv: -len(kv[1])):
        root = REPO / folder
        if path.is_relative_to(root):
            rest = path.relative_to(root).with_suffix("").parts
            rest = rest[:-1] if rest[-1] == "__init__" else rest
            return ".".join((prefix, *rest))
    raise AssertionError(path)


def layer_of(module: str) -> str | None:
    """The layer of ``module``: the one whose package is its longest prefix."""
    best, found = -1, None
    for layer, packages in LAYERS.items():
        for package in packages:
            if (module == package or module.startswith(package + ".")) and len(package) > best:
                best, found = len(package), layer
    return found


def service_of(module: str) -> str | None:
    return next((s for s in SERVICES if module == s or module.startswith(s + ".")), None)


def imported(path: Path) -> set[str]:
    names = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            names.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module:
            names.add(node.module)
    return names


def violations(path: Path, module: str) -> list[str]:
    """What ``path`` (module ``module``) imports against the layers."""
    own_layer = layer_of(module)
    own_service = service_of(module)
    found = []
    for name in imported(path):
        if own_layer in PURE_LAYERS and name.split(".")[0] == "zenoh":
            found.append(f"{module} ({own_layer}) imports zenoh")
        if not name.startswith("balancebot."):
            continue
        their_layer = layer_of(name)
        if their_layer is None:
            continue
        if ORDER.index(their_layer) > ORDER.index(own_layer):
            found.append(f"{module} ({own_layer}) imports {name} ({their_layer})")
        their_service = service_of(name)
        crossing = own_service and their_service and own_service != their_service
        if crossing and own_layer in ("cores", "edges"):
            found.append(f"{module} imports the other service's {name}")
    return found


def every_module() -> list[tuple[Path, str]]:
    found = []
    for folder in sorted(set(FOLDERS.values())):
        for path in sorted((REPO / folder).rglob("*.py")):
            found.append((path, module_name(path)))
    return found


def test_the_architecture_table_names_the_layers_in_order():
    assert ORDER == ["ground", "cores", "edges", "evaluation", "cli"]
    for packages in LAYERS.values():
        for package in packages:
            where = folder_of(package)
            assert where.is_dir() or where.with_suffix(".py").is_file(), package


def test_every_module_belongs_to_a_layer():
    roots = {"balancebot", "balancebot.planner_service", "balancebot.controller"}
    orphans = [m for _, m in every_module() if layer_of(m) is None and m not in roots]
    assert not orphans, orphans


def test_imports_run_one_way_and_the_services_never_meet():
    found = [v for path, module in every_module() for v in violations(path, module)]
    assert not found, "\n".join(found)


@pytest.mark.parametrize(
    ("module", "planted"),
    [
        ("balancebot.planner_service.trajectory.bad", "balancebot.controller.mission.runner"),
        ("balancebot.controller.mission.bad", "balancebot.planner_service.mission.planner"),
        ("balancebot.controller.node.bad", "balancebot.planner_service.service.intake"),
        ("balancebot.interface.bad", "balancebot.planner_service.trajectory.timing"),
        ("balancebot.controller.tracking.bad", "balancebot.evaluation.tasks"),
        ("balancebot.viz.bad", "balancebot.cli.common"),
        ("balancebot.geometry.bad", "zenoh"),
    ],
)
def test_a_planted_wrong_way_import_is_seen(tmp_path, module, planted):
    bad = tmp_path / "bad.py"
    bad.write_text(f"def f():\n    import {planted}\n")
    assert violations(bad, module)


def test_a_right_way_import_is_not_flagged(tmp_path):
    good = tmp_path / "good.py"
    good.write_text("from balancebot.interface.trajectory import from_wire\n")
    assert not violations(good, "balancebot.controller.mission.good")
    assert not violations(good, "balancebot.planner_service.mission.good")


def test_the_cli_opens_no_zenoh_session_of_its_own():
    offenders = [
        path.name
        for path, _ in every_module()
        if path.is_relative_to(REPO / "balancebot" / "cli")
        and any(n.split(".")[0] == "zenoh" for n in imported(path))
    ]
    assert not offenders
