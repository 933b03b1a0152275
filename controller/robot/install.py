"""What the robot's install holds, and a check that a process kept to it.

The robot (a BeagleBone, 32-bit ARM, Debian 12) runs ``balancebot control --plant robot``,
``balancebot teleop`` and ``balancebot bench control`` from a light install: Debian's
python3-numpy, python3-yaml, python3-zstandard and python3-lz4, pip's eclipse-zenoh and mcap
(``requirements-robot.txt``), rcpy, and this package installed with ``--no-deps``
(``docs/robot.md``). None of the laptop's planning, simulation or plotting libraries (OMPL,
FCL, shapely, numba, SciPy, matplotlib, rich, toppra; the viewer's foxglove-sdk, the
certificates' cryptography) is in it, most have no 32-bit ARM wheel, so nothing the robot runs
may import them.
"""

from __future__ import annotations

import sys
from collections.abc import Mapping
from types import ModuleType

ROBOT_IMPORTS: frozenset[str] = frozenset(
    {"balancebot", "numpy", "yaml", "_yaml", "zenoh", "mcap", "zstandard", "lz4", "rcpy"}
)
"""Top-level modules beside the standard library that the robot's install provides."""
SITE_HOOKS = frozenset({"sitecustomize", "usercustomize"})
"""Modules ``site`` imports from the environment at start-up: not the program's imports."""

LAPTOP_ONLY: tuple[str, ...] = (
    "numba",
    "llvmlite",
    "ompl",
    "fcl",
    "shapely",
    "scipy",
    "matplotlib",
    "rich",
    "toppra",
    "foxglove",
    "cryptography",
)
"""The laptop's dependencies (with numba's llvmlite): never imported by what the robot runs."""


def foreign_modules(modules: Mapping[str, ModuleType] | None = None) -> list[str]:
    """Top-level modules loaded from files that the robot's install would not have.

    Private top-level names (``_distutils_hack`` and the editable-install finder, which
    ``site`` loads in a development venv) and modules without a file (Cython's runtime) are
    ignored.
    """
    modules = sys.modules if modules is None else modules
    found = set()
    for name, module in list(modules.items()):
        top = name.partition(".")[0]
        if top in ROBOT_IMPORTS or top in SITE_HOOKS or top.startswith("_"):
            continue
        if top in sys.stdlib_module_names:
            continue
        if getattr(module, "__file__", None) is not None:
            found.add(top)
    return sorted(found)
