"""Trained policies: their files, and a forward pass that is the same on every CPU.

- :mod:`~etsc_gym.policy.files`: the files of a run of ``etsc-gym train`` (no torch);
- :mod:`~etsc_gym.policy.mlp`: :class:`MlpPolicy`, the deterministic actor in float64 from
  IEEE basic operations in a fixed order, so a policy's actions and every figure measured with
  them reproduce bit for bit on Intel and AMD CPUs alike (no torch);
- :mod:`~etsc_gym.policy.sb3`: :func:`load_policy` reads a stable-baselines3 run into an
  :class:`MlpPolicy` (the ``rl`` extra).

This layer sits below both the benchmark and ``etsc_gym.rl``, which read policies through it.
"""

from etsc_gym.policy.files import checkpoint_files, checkpoint_steps, policy_files, run_config
from etsc_gym.policy.mlp import MlpPolicy

__all__ = [
    "MlpPolicy",
    "checkpoint_files",
    "checkpoint_steps",
    "policy_files",
    "run_config",
]
