"""Where the robots' model files are: example-robot-data's robots folder (the ``robots`` extra).

The PyPI wheel ``example-robot-data`` is a cmeel package: it has no Python module, its files
sit under ``site-packages/cmeel.prefix/share/example-robot-data/robots/``. The folder is found
from the installed distribution's file list (``importlib.metadata``), so neither the cmeel
module nor a path guess is needed; nothing here runs on ``import etsc_gym``.
"""

from __future__ import annotations

import importlib.metadata
from functools import lru_cache
from pathlib import Path

__all__ = [
    "DISTRIBUTION",
    "ROBOTS_SUBDIR",
    "RobotDataMissingError",
    "example_robot_data_dir",
    "has_example_robot_data",
]

#: The distribution of the ``robots`` extra.
DISTRIBUTION = "example-robot-data"
#: The robots folder inside the distribution's files.
ROBOTS_SUBDIR = "cmeel.prefix/share/example-robot-data/robots"


def _install_hint() -> str:
    from etsc_gym.extras import EXTRA_INSTALL

    return EXTRA_INSTALL.get("robots", "pip install -e '.[robots]'")


class RobotDataMissingError(ImportError):
    """example-robot-data is not installed: the message is one line naming the extra."""

    def __init__(self, what: str = "this robot") -> None:
        super().__init__(
            f"{what} needs the robots extra ({DISTRIBUTION} is not installed): {_install_hint()}",
            name=DISTRIBUTION,
        )


@lru_cache(maxsize=1)
def _robots_dir() -> Path | None:
    try:
        dist = importlib.metadata.distribution(DISTRIBUTION)
    except importlib.metadata.PackageNotFoundError:
        return None
    for f in dist.files or ():
        parts = str(f).replace("\\", "/")
        head, sep, _ = parts.partition(ROBOTS_SUBDIR + "/")
        if sep and head == "":
            root = Path(str(dist.locate_file(ROBOTS_SUBDIR))).resolve()
            return root if root.is_dir() else None
    return None


def has_example_robot_data() -> bool:
    """True when example-robot-data's robots folder is installed."""
    return _robots_dir() is not None


def example_robot_data_dir(what: str = "this robot") -> Path:
    """example-robot-data's robots folder (``.../example-robot-data/robots``).

    Raises:
        RobotDataMissingError: the ``robots`` extra is not installed (one line naming it).
    """
    root = _robots_dir()
    if root is None:
        raise RobotDataMissingError(what)
    return root
