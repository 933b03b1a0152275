"""Meta-tests that keep the packaging honest: what the repository holds is what a wheel ships."""

from __future__ import annotations

import tomllib
from pathlib import Path

from repo_paths import REPO

from balancebot.cli.bench import BENCHES
from balancebot.cli.main import COMMANDS
from balancebot.scenario import catalog

ROOT = REPO


def setuptools_config() -> dict:
    return tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]


def test_every_package_folder_is_listed_for_the_wheel():
    config = setuptools_config()
    mapped = {Path(folder): name for name, folder in config["package-dir"].items()}
    found = set()
    for init in ROOT.rglob("__init__.py"):
        folder = init.parent.relative_to(ROOT)
        if folder.parts[0] in {".venv", "tests", "build"} or "fake_rcpy" in folder.parts:
            continue
        base = next((mapped[p] for p in [folder, *folder.parents] if p in mapped), None)
        assert base is not None, f"{folder} is a package outside every mapped folder"
        top = next(p for p in [folder, *folder.parents] if p in mapped)
        rest = folder.relative_to(top).parts
        found.add(".".join([base, *rest]))
    assert found == set(config["packages"])


def test_shipped_scenarios_are_package_data():
    assert config_globs() == ["*.yaml"]
    assert {p.stem for p in (ROOT / "scenarios").glob("*.yaml")} == set(catalog.names())


def config_globs() -> list[str]:
    return setuptools_config()["package-data"]["balancebot.scenarios"]


def test_every_command_module_is_listed():
    cli = ROOT / "balancebot" / "cli"
    for name in COMMANDS:
        assert (cli / f"{name}.py").is_file() or (cli / name / "__init__.py").is_file(), name
    for name in BENCHES:
        assert (cli / "bench" / f"{name}.py").is_file(), name
