"""``ETSCMarch-v0``: the marching-in-place scenario of the paper as a Gymnasium environment.

``ETSCMarchPush-v0`` is the same environment made harder (pushes, randomized touchdown speed,
masses and friction, observation noise; see the class docs' Randomization section).

See :class:`ETSCMarchEnv` for the full documentation (action and observation spaces, rewards,
episode end, arguments). The package: :mod:`.env` (the class), :mod:`.spaces` (action and
observation tables and builders), :mod:`.rewards` (the reward as a pure function).
"""

from __future__ import annotations

from etsc_gym.envs.march.env import RENDER_MODES, ETSCMarchEnv
from etsc_gym.envs.march.rewards import PENALTY_CAP, REWARD_TERMS
from etsc_gym.envs.march.spaces import (
    ACTION_MODES,
    GAIN_NAMES,
    OBSERVATION_FIELDS,
    RESIDUAL_BLOCKS,
    SELECT_CONTROLLERS,
)

__all__ = [
    "ACTION_MODES",
    "GAIN_NAMES",
    "OBSERVATION_FIELDS",
    "PENALTY_CAP",
    "RENDER_MODES",
    "RESIDUAL_BLOCKS",
    "REWARD_TERMS",
    "SELECT_CONTROLLERS",
    "ETSCMarchEnv",
]
