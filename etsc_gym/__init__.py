"""etsc-gym: humanoid whole-body balance control in the extended task space, as Gymnasium envs.

Importing the package registers the environments; it does not import torch or
stable-baselines3 (those live in :mod:`etsc_gym.rl`, the ``rl`` extra).
"""

from __future__ import annotations

import os as _os

__version__ = "0.1.0"

__all__ = ["__version__"]


def _select_mujoco_gl() -> None:
    """Offscreen rendering on a machine without a display (before MuJoCo is imported).

    With no ``DISPLAY``/``WAYLAND_DISPLAY`` and no ``MUJOCO_GL`` set, choose OSMesa (software,
    Debian's ``libosmesa6``, what CI installs) if its library is found, else EGL if found. An
    explicit ``MUJOCO_GL`` is always respected; with a display MuJoCo's default (GLFW) is kept.
    """
    env = _os.environ
    if "MUJOCO_GL" in env or env.get("DISPLAY") or env.get("WAYLAND_DISPLAY"):
        return
    import ctypes.util

    if ctypes.util.find_library("OSMesa"):
        env["MUJOCO_GL"] = "osmesa"
        env.setdefault("PYOPENGL_PLATFORM", "osmesa")
    elif ctypes.util.find_library("EGL"):
        env["MUJOCO_GL"] = "egl"
        env.setdefault("PYOPENGL_PLATFORM", "egl")


_select_mujoco_gl()

from etsc_gym.envs.registration import register_envs as _register_envs  # noqa: E402

_register_envs()
