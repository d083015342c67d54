"""Where the shipped data lives: ``assets/`` and ``envs/``.

In a source checkout they sit at the top of the repository; in an installed wheel they are the
packages ``etsc_gym.assets`` and ``etsc_gym.env_specs`` (see ``pyproject.toml``).
"""

from __future__ import annotations

from pathlib import Path

_PACKAGE_DIR = Path(__file__).resolve().parents[1]
_REPO_ROOT = _PACKAGE_DIR.parent


def _data_dir(repo_name: str, installed_name: str) -> Path:
    in_repo = _REPO_ROOT / repo_name
    if in_repo.is_dir() and (_REPO_ROOT / "pyproject.toml").is_file():
        return in_repo
    return _PACKAGE_DIR / installed_name


def assets_dir() -> Path:
    """Directory holding the MJCF and the parameter table."""
    return _data_dir("assets", "assets")


def env_specs_dir() -> Path:
    """Directory holding the registered environments' specs (JSON)."""
    return _data_dir("envs", "env_specs")


def mjcf_path() -> Path:
    """The humanoid's MJCF, the single source for MuJoCo and pinocchio."""
    return assets_dir() / "humanoid.xml"


def params_path() -> Path:
    """Table 1 of the paper as data."""
    return assets_dir() / "humanoid_params.json"
