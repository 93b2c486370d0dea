"""Finding robot descriptions: a path to a URDF file, or the short name of a robot of example-robot-data."""

from __future__ import annotations

import importlib.metadata
import site
import sys
from pathlib import Path

from ..errors import SpecError

ROBOTS: dict[str, str] = {
    "panda": "panda_description/urdf/panda.urdf",
    "ur3": "ur_description/urdf/ur3_robot.urdf",
    "ur5": "ur_description/urdf/ur5_robot.urdf",
    "ur10": "ur_description/urdf/ur10_robot.urdf",
    "baxter": "baxter_description/urdf/baxter.urdf",
    "pr2": "pr2_description/urdf/pr2.urdf",
    "tiago": "tiago_description/robots/tiago.urdf",
    "tiago_dual": "tiago_description/robots/tiago_dual.urdf",
    "tiago_no_hand": "tiago_description/robots/tiago_no_hand.urdf",
    "talos": "talos_data/robots/talos_reduced.urdf",
    "talos_full": "talos_data/robots/talos_full_v2.urdf",
    "talos_left_arm": "talos_data/robots/talos_left_arm.urdf",
    "kinova": "kinova_description/robots/kinova.urdf",
    "xarm7": "xarm_description/urdf/xarm7.urdf",
    "z1": "z1_description/urdf/z1.urdf",
    "so100": "so_arm_description/urdf/so100.urdf",
    "so101": "so_arm_description/urdf/so101.urdf",
    "double_pendulum": "double_pendulum_description/urdf/double_pendulum.urdf",
}
"""Short names of robots of example-robot-data, relative to its ``robots`` directory."""

_ROBOTS_SUBDIR = Path("cmeel.prefix/share/example-robot-data/robots")
_DISTRIBUTION = "example-robot-data"


def robots_directory() -> Path:
    """The ``robots`` directory of the installed example-robot-data package.

    Located through the package's installed file list first, then under the site-packages directories
    of this interpreter (the package ships data only, no Python module).
    """
    try:
        root = Path(str(importlib.metadata.distribution(_DISTRIBUTION).locate_file("")))
        candidates = [root / _ROBOTS_SUBDIR]
    except importlib.metadata.PackageNotFoundError:
        candidates = []
    candidates += [Path(p) / _ROBOTS_SUBDIR for p in (*site.getsitepackages(), *sys.path)]
    for candidate in candidates:
        if candidate.is_dir():
            return candidate
    raise SpecError(
        f"the robot descriptions of {_DISTRIBUTION} are not installed (looked for {_ROBOTS_SUBDIR} "
        "under site-packages); install the package or give a path to a .urdf file"
    )


def find_robot_urdf(name_or_path: str | Path) -> Path:
    """The URDF file of ``name_or_path``: an existing file, or a short robot name of :data:`ROBOTS`."""
    path = Path(name_or_path).expanduser()
    if path.is_file():
        return path
    name = str(name_or_path)
    if name in ROBOTS:
        found = robots_directory() / ROBOTS[name]
        if found.is_file():
            return found
        raise SpecError(f"robot '{name}': the file {found} of {_DISTRIBUTION} is missing")
    known = ", ".join(sorted(ROBOTS))
    if path.suffix or len(path.parts) > 1:
        raise SpecError(f"no URDF file '{name}'; give an existing file or one of the robot names: {known}")
    raise SpecError(f"unknown robot '{name}'; known robot names: {known} (or give a path to a .urdf file)")
