"""The valid values of the training options, for `TrainConfig` and ``etsc-gym train`` alike.

Kept apart from :mod:`etsc_gym.rl.train` (which imports torch) so that the command line can
offer them as choices without importing the rl extra.
"""

from __future__ import annotations

__all__ = ["ALGORITHMS", "LR_SCHEDULES", "VEC_ENVS"]

#: The stable-baselines3 algorithms (`TrainConfig.algo`).
ALGORITHMS: tuple[str, ...] = ("ppo", "sac")
#: The learning-rate schedules (`TrainConfig.lr_schedule`).
LR_SCHEDULES: tuple[str, ...] = ("constant", "linear")
#: The SB3 VecEnv classes of `TrainConfig.vec_env` (with n_envs > 1; one env is a DummyVecEnv).
VEC_ENVS: tuple[str, ...] = ("subproc", "dummy", "threaded")
