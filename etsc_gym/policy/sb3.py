"""A stable-baselines3 policy as an :class:`~etsc_gym.policy.mlp.MlpPolicy` (the ``rl`` extra).

:func:`load_policy` is how the suite evaluates a trained policy (the benchmark, ``evaluate
--policy``, the experiments' curves and tests, the shipped policies' replays): it reads the
run's files with stable-baselines3 and copies the deterministic actor's weights, bit for bit,
into the float64 forward pass of :mod:`etsc_gym.policy.mlp`, whose actions are the same on
every x86-64 CPU. Training, and SB3's own evaluation callback, keep torch's forward pass.
"""

from __future__ import annotations

import pickle
from pathlib import Path
from typing import Any

import numpy as np

from etsc_gym.policy.files import checkpoint_files, run_config
from etsc_gym.policy.mlp import MlpPolicy

__all__ = ["load_policy", "load_sb3", "policy_from_sb3"]

_MISSING_RL = (
    "loading a trained policy needs the rl extra: pip install torch==2.13.0 && "
    "pip install -e '.[rl]'"
)


def load_sb3(path: Path, device: str = "cpu") -> tuple[Any, Any]:
    """The stable-baselines3 model and its frozen VecNormalize, from a run or checkpoint."""
    model_path, norm_path = checkpoint_files(Path(path))
    try:
        from stable_baselines3 import PPO, SAC
    except ImportError as exc:
        raise ImportError(_MISSING_RL) from exc
    algo = SAC if run_config(Path(path)).get("algo") == "sac" else PPO
    model = algo.load(str(model_path), device=device)
    # VecNormalize.load needs an env only to wrap it; the statistics alone normalize observations.
    with open(norm_path, "rb") as fh:
        norm = pickle.load(fh)
    norm.training = False
    norm.norm_reward = False
    return model, norm


def _layers(modules: list[Any], where: str) -> tuple[list[Any], str | None]:
    """The Linear layers of an SB3 MLP and its single activation's name."""
    import torch

    linears: list[Any] = []
    names = set()
    for m in modules:
        if isinstance(m, torch.nn.Linear):
            linears.append(m)
        elif isinstance(m, torch.nn.Tanh):
            names.add("tanh")
        elif isinstance(m, torch.nn.ReLU):
            names.add("relu")
        else:
            raise ValueError(f"{where}: layer {type(m).__name__} is not Linear, Tanh or ReLU")
    if len(names) > 1:
        raise ValueError(f"{where}: mixes activations {sorted(names)}")
    return linears, next(iter(names), None)


def policy_from_sb3(model: Any, norm: Any) -> MlpPolicy:
    """The deterministic actor of an SB3 PPO or SAC MlpPolicy, weights copied exactly.

    Raises:
        ValueError: a policy this forward pass does not implement (gSDE, a features extractor
            other than Flatten, an activation other than tanh or ReLU).
    """
    from stable_baselines3 import SAC
    from stable_baselines3.common.torch_layers import FlattenExtractor

    policy = model.policy
    if getattr(policy, "use_sde", False):
        raise ValueError("policy_from_sb3: gSDE policies are not supported")
    if isinstance(model, SAC):
        actor = policy.actor
        extractor, hidden, head, squash = actor.features_extractor, actor.latent_pi, actor.mu, True
    else:
        extractor = policy.pi_features_extractor
        hidden, head, squash = policy.mlp_extractor.policy_net, policy.action_net, False
    if not isinstance(extractor, FlattenExtractor):
        raise ValueError(
            f"policy_from_sb3: features extractor {type(extractor).__name__} is not supported "
            "(FlattenExtractor only)"
        )
    linears, activation = _layers([*hidden, head], type(model).__name__)
    space = model.action_space
    obs_rms = norm.obs_rms if getattr(norm, "norm_obs", False) else None
    return MlpPolicy(
        weights=tuple(lin.weight.detach().cpu().double().numpy() for lin in linears),
        biases=tuple(lin.bias.detach().cpu().double().numpy() for lin in linears),
        activation=activation or "tanh",
        squash=squash,
        action_low=np.asarray(space.low, dtype=np.float64),
        action_high=np.asarray(space.high, dtype=np.float64),
        obs_mean=None if obs_rms is None else np.asarray(obs_rms.mean, dtype=np.float64),
        obs_var=None if obs_rms is None else np.asarray(obs_rms.var, dtype=np.float64),
        obs_epsilon=float(norm.epsilon),
        obs_clip=float(norm.clip_obs),
    )


def load_policy(path: Path) -> MlpPolicy:
    """The deterministic policy of a run directory or policy file, CPU-independent (module docs).

    Raises:
        FileNotFoundError: naming the files a run or checkpoint should have.
        ImportError: the rl extra is not installed (one line naming it).
    """
    model, norm = load_sb3(Path(path))
    return policy_from_sb3(model, norm)
