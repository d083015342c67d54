"""The CPU-independent policy forward pass (etsc_gym.policy): its arithmetic and its fidelity."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from etsc_gym.policy import MlpPolicy
from etsc_gym.policy.mlp import exp, matvec, tanh, tree_sum

POLICIES = Path(__file__).resolve().parents[1] / "examples" / "policies"


def _py_tree_sum(xs: list[float]) -> float:
    """The same binary tree as tree_sum, in Python floats (IEEE double, one rounding per op)."""
    width = 1 << (len(xs) - 1).bit_length()
    t = xs + [0.0] * (width - len(xs))
    while width > 1:
        width //= 2
        t = [t[i] + t[i + width] for i in range(width)]
    return t[0]


def _py_exp(x: float) -> float:
    """exp's algorithm in Python floats."""
    from etsc_gym.policy import mlp

    x = min(max(x, mlp._EXP_MIN), mlp._EXP_MAX)
    k = float(round(x * mlp._INV_LN2))  # round half to even, like np.rint
    r = (x - k * mlp._LN2_HI) - k * mlp._LN2_LO
    p = mlp._TAYLOR[mlp._EXP_DEGREE]
    for c in mlp._TAYLOR[mlp._EXP_DEGREE - 1 :: -1]:
        p = p * r + c
    return math.ldexp(p, int(k))


def _py_tanh(x: float) -> float:
    t = _py_exp(-2.0 * abs(x))
    y = (1.0 - t) / (1.0 + t)
    return -y if x < 0.0 else y


def _py_forward(policy: MlpPolicy, obs: np.ndarray) -> list[float]:
    """MlpPolicy's forward pass (unsquashed) in scalar Python floats: the CPU-free oracle."""
    assert policy.obs_mean is not None and policy.obs_var is not None
    h = [
        min(
            max((float(o) - m) / math.sqrt(v + policy.obs_epsilon), -policy.obs_clip),
            policy.obs_clip,
        )
        for o, m, v in zip(obs, policy.obs_mean, policy.obs_var, strict=True)
    ]
    last = len(policy.weights) - 1
    for i, (w, b) in enumerate(zip(policy.weights, policy.biases, strict=True)):
        rows = w.tolist()
        h = [_py_tree_sum([wj * hj for wj, hj in zip(row, h, strict=True)]) for row in rows]
        h = [y + float(bi) for y, bi in zip(h, b, strict=True)]
        if i < last:
            h = (
                [_py_tanh(y) for y in h]
                if policy.activation == "tanh"
                else [max(y, 0.0) for y in h]
            )
    low, high = policy.action_low.tolist(), policy.action_high.tolist()
    return [min(max(y, lo), hi) for y, lo, hi in zip(h, low, high, strict=True)]


@pytest.mark.parametrize("n", [1, 2, 3, 7, 8, 112, 256, 300])
def test_tree_sum_is_the_fixed_tree(n: int) -> None:
    """tree_sum adds in the documented binary tree bit for bit, close to the exact sum."""
    rng = np.random.default_rng(n)
    t = rng.normal(size=(5, n)) * 10.0 ** rng.integers(-3, 4, size=(5, n))
    got = tree_sum(t)
    for row, value in zip(t, got, strict=True):
        assert value == _py_tree_sum(row.tolist())
        assert value == pytest.approx(math.fsum(row.tolist()), rel=1e-12, abs=1e-12)
    W, x = t, rng.normal(size=n)
    assert np.array_equal(matvec(W, x), tree_sum(W * x))


def test_exp_is_accurate_and_the_python_algorithm() -> None:
    """exp is within 3 ulp of math.exp on [-708, 709] and equals its scalar algorithm bitwise."""
    rng = np.random.default_rng(0)
    x = np.concatenate([rng.uniform(-708, 709, 2000), rng.uniform(-2, 2, 2000), [0.0, 1.0, -1.0]])
    got = exp(x)
    want = np.array([math.exp(v) for v in x])
    assert np.all(np.abs(got - want) <= 3 * np.spacing(want))
    assert exp(np.array([0.0]))[0] == 1.0
    assert all(g == _py_exp(float(v)) for g, v in zip(got[::37], x[::37], strict=True))


def test_tanh_is_accurate_odd_and_bounded() -> None:
    """tanh is within 1e-15 of math.tanh, odd exactly, and in [-1, 1] even for huge inputs."""
    rng = np.random.default_rng(1)
    x = np.concatenate([rng.normal(size=3000) * 3, [0.0, 1e-300, 40.0, 1e300, -1e300]])
    got = tanh(x)
    want = np.array([math.tanh(v) for v in x])
    assert np.max(np.abs(got - want)) < 1e-15
    assert np.array_equal(tanh(-x), -got)
    assert np.all(np.abs(got) <= 1.0)


def _sb3_model(algo: str, activation: str) -> tuple[Any, Any]:
    pytest.importorskip("stable_baselines3")
    import gymnasium as gym
    import torch
    from stable_baselines3 import PPO, SAC
    from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

    act = {"tanh": torch.nn.Tanh, "relu": torch.nn.ReLU}[activation]
    vec = VecNormalize(DummyVecEnv([lambda: gym.make("Pendulum-v1")]))
    rng = np.random.default_rng(2)
    obs_rms: Any = vec.obs_rms
    obs_rms.mean = rng.normal(size=3)
    obs_rms.var = rng.uniform(0.1, 4.0, size=3)
    cls = PPO if algo == "ppo" else SAC
    model = cls("MlpPolicy", vec, policy_kwargs={"activation_fn": act}, seed=0, device="cpu")
    with torch.no_grad():  # random non-zero weights everywhere, the output layer too
        for param in model.policy.parameters():
            param.copy_(torch.randn_like(param) * 0.3)
    vec.training = False
    return model, vec


@pytest.mark.parametrize(
    ("algo", "activation"), [("ppo", "tanh"), ("ppo", "relu"), ("sac", "relu")]
)
def test_forward_pass_agrees_with_torch(algo: str, activation: str) -> None:
    """policy_from_sb3's action equals SB3's deterministic predict to float32 round-off."""
    from etsc_gym.policy.sb3 import policy_from_sb3

    model, vec = _sb3_model(algo, activation)
    policy = policy_from_sb3(model, vec)
    assert policy.activation == activation and policy.squash == (algo == "sac")
    rng = np.random.default_rng(3)
    for _ in range(50):
        obs = (rng.normal(size=3) * 3).astype(np.float32)
        want, _ = model.predict(vec.normalize_obs(obs), deterministic=True)
        np.testing.assert_allclose(policy(obs), want, rtol=0, atol=1e-5)


@pytest.mark.parametrize("name", ["push_v1_ppo_gains_osc_seed1", "hard_ppo_osc_seed0"])
def test_shipped_policy_action_is_cpu_independent(name: str) -> None:
    """A shipped policy's action equals its forward pass in scalar Python floats, bit for bit.

    Python floats are IEEE doubles rounded once per operation on every CPU; agreement to the
    last bit shows that numpy's vector code changed no rounding (no BLAS, no fused
    multiply-add, no reordered sum), so the action is the same on every x86-64 CPU.
    """
    pytest.importorskip("stable_baselines3")
    from etsc_gym.policy.sb3 import load_policy

    policy = load_policy(POLICIES / name)
    rng = np.random.default_rng(4)
    for _ in range(3):
        obs = rng.normal(size=policy.observation_size).astype(np.float32)
        want = np.array(_py_forward(policy, obs)).astype(np.float32)
        assert np.array_equal(policy(obs), want)


def test_invalid_policies_are_clear_errors() -> None:
    """Mismatched layers, bounds, statistics or an unknown activation raise ValueError naming it."""
    w1, b1, w2, b2 = np.ones((4, 3)), np.zeros(4), np.ones((2, 4)), np.zeros(2)
    ok: dict[str, Any] = {
        "weights": (w1, w2),
        "biases": (b1, b2),
        "activation": "tanh",
        "squash": False,
        "action_low": -np.ones(2),
        "action_high": np.ones(2),
    }
    assert MlpPolicy(**ok)(np.zeros(3)).shape == (2,)
    for change, match in (
        ({"activation": "gelu"}, "activation must be one of"),
        ({"biases": (b1,)}, "one bias per weight"),
        ({"weights": (w1, np.ones((2, 5)))}, "layer 1 takes 5 inputs"),
        ({"action_low": np.ones(3)}, "action bounds"),
        ({"obs_mean": np.zeros(3)}, "both obs_mean and obs_var"),
        ({"obs_mean": np.zeros(2), "obs_var": np.ones(2)}, "observation statistics"),
    ):
        with pytest.raises(ValueError, match=match):
            MlpPolicy(**{**ok, **change})
    with pytest.raises(ValueError, match="observation of shape \\(3,\\)"):
        MlpPolicy(**ok)(np.zeros(4))


def test_torch_free() -> None:
    """etsc_gym.policy and its forward pass import neither torch nor stable-baselines3."""
    import subprocess
    import sys

    code = (
        "import sys, etsc_gym.policy, etsc_gym.policy.mlp; "
        "assert 'torch' not in sys.modules and 'stable_baselines3' not in sys.modules"
    )
    subprocess.run([sys.executable, "-c", code], check=True)
