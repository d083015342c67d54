"""Residual RL with stable-baselines3: zero start, train/save/reload, reproducible evaluation."""

from __future__ import annotations

import json
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

import etsc_gym  # noqa: F401
from etsc_gym.cli import main
from etsc_gym.rl.train import (
    TrainConfig,
    build_model,
    load_policy,
    policy_action,
    train,
)

SHORT = {"episode_duration": 1.5}


@pytest.mark.parametrize("algo", ["ppo", "sac"])
def test_initial_policy_is_the_baseline(algo: str) -> None:
    """At initialization the mean action is exactly 0: a deterministic rollout is the baseline's."""
    config = TrainConfig(env_id="ETSCMarch-v0", algo=algo, env_kwargs=SHORT)
    vec = VecNormalize(DummyVecEnv([lambda: gym.make("ETSCMarch-v0", **SHORT)]))
    model = build_model(config, vec, log_dir=None)
    policy_env = gym.make("ETSCMarch-v0", **SHORT)
    base_env = gym.make("ETSCMarch-v0", **SHORT)
    obs, _ = policy_env.reset(seed=3)
    base_obs, _ = base_env.reset(seed=3)
    rng = np.random.default_rng(0)
    for _ in range(20):
        noisy = obs + rng.normal(size=obs.shape).astype(np.float32)  # any input: still zero
        action = policy_action(model, vec, noisy)
        assert np.array_equal(action, np.zeros_like(action))
        action, _ = model.predict(vec.normalize_obs(obs), deterministic=True)
        obs, r, *_ = policy_env.step(action)
        base_obs, base_r, *_ = base_env.step(np.zeros(28, np.float32))
        assert np.array_equal(obs, base_obs) and r == base_r
    qpos = policy_env.unwrapped.sim.data.qpos
    assert np.array_equal(qpos, base_env.unwrapped.sim.data.qpos)


@pytest.mark.slow
def test_train_save_reload_evaluate(tmp_path: Path) -> None:
    """A short PPO run on 2 envs saves a policy that reloads with the same actions and evaluates."""
    config = TrainConfig(
        env_id="ETSCMarch-v0",
        timesteps=1024,
        n_envs=2,
        n_steps=512,
        batch_size=128,
        env_kwargs=SHORT,
        checkpoint_every=512,
        eval_every=512,
        eval_episodes=1,
        n_epochs=2,
    )
    out = train(config, tmp_path / "run", progress_bar=False)
    assert (out / "model.zip").is_file() and (out / "vecnormalize.pkl").is_file()
    assert sorted(p.name for p in (out / "checkpoints").glob("*.pkl"))  # statistics saved too
    model, norm = load_policy(out)
    again, norm2 = load_policy(out)
    env = gym.make("ETSCMarch-v0", **SHORT)
    obs, _ = env.reset(seed=0)
    for _ in range(10):
        a1, a2 = policy_action(model, norm, obs), policy_action(again, norm2, obs)
        np.testing.assert_array_equal(a1, a2)
        obs, *_ = env.step(a1)
    # The trained model (in memory before saving) acts like the reloaded one.
    from stable_baselines3 import PPO

    trained = PPO.load(str(out / "model.zip"))
    np.testing.assert_array_equal(
        trained.predict(norm.normalize_obs(obs), deterministic=True)[0],
        policy_action(model, norm, obs),
    )
    # The evaluation's best model is saved with its normalization statistics and loads.
    assert (out / "best" / "vecnormalize.pkl").is_file()
    best, best_norm = load_policy(out / "best" / "best_model.zip")
    assert policy_action(best, best_norm, obs).shape == (28,)
    # Resume continues from the checkpoint with its normalization statistics.
    ckpt = sorted((out / "checkpoints").glob("model_*_steps.zip"))[0]
    resumed = train(config, tmp_path / "resumed", resume=ckpt, progress_bar=False)
    assert (resumed / "model.zip").is_file()
    assert (
        main(["evaluate", "--policy", str(out), "--episodes", "2", "--out", str(tmp_path / "eval")])
        == 0
    )
    report = json.loads((tmp_path / "eval" / "evaluation.json").read_text())
    assert set(report["summary"]) == {"policy", "kdc", "idc", "osc"}
    assert set(report["paired_vs_policy"]) == {"kdc", "idc", "osc"}
    assert report["seeds"] == [0, 1]
    assert (tmp_path / "eval" / "evaluation.md").read_text().count("|") > 20


def test_baseline_evaluation_is_reproducible(tmp_path: Path) -> None:
    """`etsc-gym evaluate` on a baseline with fixed seeds gives the same numbers twice."""
    paths = [tmp_path / "a.json", tmp_path / "b.json"]
    for path in paths:
        code = main(
            [
                "evaluate",
                "--controller",
                "kdc",
                "--episodes",
                "2",
                "--seed",
                "5",
                "--episode-duration",
                "1.5",
                "--reset-noise-scale",
                "0.01",
                "--json",
                str(path),
            ]
        )
        assert code == 0
    a, b = (json.loads(p.read_text()) for p in paths)
    assert a["episodes"] == b["episodes"]
    assert a["episodes"][0] != a["episodes"][1]  # different seeds, different noise


def test_import_does_not_pull_torch() -> None:
    """`import etsc_gym` (and the env) neither imports torch nor stable-baselines3."""
    import subprocess
    import sys

    code = (
        "import sys, etsc_gym, gymnasium as gym; gym.make('ETSCMarch-v0');"
        "bad = [m for m in ('torch', 'stable_baselines3') if m in sys.modules];"
        "assert not bad, bad"
    )
    subprocess.run([sys.executable, "-c", code], check=True)


def test_bad_train_config() -> None:
    """Bad training settings raise a ValueError naming the setting and what is valid."""
    with pytest.raises(ValueError, match="algo"):
        TrainConfig(env_id="ETSCMarch-v0", algo="dqn")
    with pytest.raises(ValueError, match="unknown env_id"):
        TrainConfig(env_id="NoSuchEnv-v0")
    with pytest.raises(ValueError, match="n_envs"):
        TrainConfig(env_id="ETSCMarch-v0", n_envs=0)


def test_missing_policy_path_is_a_clear_error(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """`evaluate --policy` on a missing path exits with 2 and names the path and what is valid."""
    missing = tmp_path / "no_such_run"
    assert main(["evaluate", "--policy", str(missing), "--episodes", "1"]) == 2
    err = capsys.readouterr().err
    assert str(missing) in err and "model.zip" in err and "model_<N>_steps.zip" in err


def test_paired_differences_are_per_episode() -> None:
    """Paired differences: mean of agent - baseline per episode, CI from their spread only."""
    from etsc_gym.rl.evaluate import METRICS, paired_differences

    def episodes(offset: float, spread: list[float]) -> list[dict[str, float]]:
        return [{key: offset + x for key, *_ in METRICS} for x in spread]

    spread = [0.0, 10.0, -3.0, 7.0]  # large scenario-to-scenario variance
    results = {"policy": episodes(1.0, spread), "idc": episodes(0.0, spread)}
    paired = paired_differences(results)
    assert set(paired) == {"idc"}
    for key, *_ in METRICS:
        assert paired["idc"][key]["mean"] == pytest.approx(1.0)
        assert paired["idc"][key]["ci95"] == pytest.approx(0.0, abs=1e-12)


SHIPPED_POLICY = Path(__file__).resolve().parents[1] / "examples" / "policies" / "push_ppo_idc"


def test_shipped_policy_reproduces_its_documented_episode() -> None:
    """The shipped policy stays up on Push seed 1002, where IDC falls, with docs/rl.md's return."""
    from etsc_gym.envs.evaluate import evaluate_baseline

    model, norm = load_policy(SHIPPED_POLICY)
    [policy] = evaluate_baseline(
        controller="idc",
        seed=1002,
        policy=lambda obs: policy_action(model, norm, obs),
        env_id="ETSCMarchPush-v0",
    )
    [idc] = evaluate_baseline(controller="idc", seed=1002, env_id="ETSCMarchPush-v0")
    assert idc["fell"] and not policy["fell"]
    assert policy["return"] == pytest.approx(441.04, rel=0.01)  # docs/rl.md, episode 1002
