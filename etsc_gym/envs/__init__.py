"""Gymnasium environments (``ETSCMarch-v0``) and the baseline evaluation.

The heavy modules are imported on first use: ``from etsc_gym.envs import ETSCMarchEnv`` loads
MuJoCo and pinocchio, ``import etsc_gym.envs`` alone does not.
"""

from __future__ import annotations

from typing import Any

from etsc_gym.envs.registration import env_specs, register_envs

__all__ = ["ETSCMarchEnv", "env_specs", "evaluate_baseline", "register_envs"]

_LAZY = {
    "ETSCMarchEnv": "etsc_gym.envs.march",
    "evaluate_baseline": "etsc_gym.envs.evaluate",
}


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        import importlib

        return getattr(importlib.import_module(_LAZY[name]), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
