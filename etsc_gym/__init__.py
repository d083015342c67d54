"""etsc-gym: humanoid whole-body balance control in the extended task space, as Gymnasium envs.

Importing the package registers the environments; it does not import torch or
stable-baselines3 (those live in :mod:`etsc_gym.rl`, the ``rl`` extra).
"""

from __future__ import annotations

__version__ = "0.1.0"

__all__ = ["__version__"]
