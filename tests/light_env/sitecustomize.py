"""The robot's install, imitated on the laptop: importing anything it lacks fails.

With this folder on PYTHONPATH, Python imports this ``sitecustomize`` at start-up. It puts a
finder first on ``sys.meta_path`` that raises ``ModuleNotFoundError`` for every top-level module
outside the standard library and the robot's install (``ROBOT_IMPORTS``: numpy, PyYAML, Zenoh,
mcap, zstandard, lz4, rcpy, balancebot), so numba, OMPL, FCL, shapely, SciPy, matplotlib, rich
and anything added later all fail as they would on the BeagleBone. Modules already loaded by
``site`` (the editable install's finder) and private ``_`` names are let through.
"""

from __future__ import annotations

import sys

from balancebot.controller.robot.install import LAPTOP_ONLY, ROBOT_IMPORTS


class RobotInstallOnly:
    """A meta-path finder that refuses what the robot's install would not have."""

    def __init__(self) -> None:
        self.preloaded = frozenset(name.partition(".")[0] for name in sys.modules)

    def allowed(self, top: str) -> bool:
        if top in LAPTOP_ONLY:
            return False
        return (
            top in ROBOT_IMPORTS
            or top in sys.stdlib_module_names
            or top in self.preloaded
            or top.startswith("_")
        )

    def find_spec(self, name, path=None, target=None):
        if not self.allowed(name.partition(".")[0]):
            raise ModuleNotFoundError(f"No module named {name!r} (not in the robot's install)")
        return None


sys.meta_path.insert(0, RobotInstallOnly())
