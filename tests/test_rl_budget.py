"""Training under a CoM budget: the shaped reward, the multiplier's updates, a short PPO run."""

from __future__ import annotations

import csv
import dataclasses
import json
import math
import re
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

from stable_baselines3.common.logger import Logger
from stable_baselines3.common.monitor import Monitor
from stable_baselines3.common.vec_env import DummyVecEnv

import etsc_gym  # noqa: F401
from etsc_gym.cli import build_parser, main
from etsc_gym.rl.budget import (
    BUDGET_COLUMNS,
    BUDGET_FILE,
    BUDGET_METHODS,
    COST_CAP,
    CostBudget,
    CostShapingVecEnv,
    LagrangeMultiplier,
    read_budget_rows,
)
from etsc_gym.rl.experiment_config import ExperimentConfig
from etsc_gym.rl.train import TrainConfig, _config_json, config_from_dict, train

SHORT: dict[str, Any] = {"episode_duration": 1.5}
#: Two PPO rollouts of 256 steps on one env, under a budget below the baseline's error (λ rises).
TWO_ROLLOUTS: dict[str, Any] = {
    "env_id": "ETSCMarch-v0",
    "timesteps": 512,
    "n_envs": 1,
    "vec_env": "dummy",
    "n_steps": 256,
    "batch_size": 64,
    "n_epochs": 1,
    "env_kwargs": SHORT,
    "eval_every": 10**6,
    "com_budget": 1e-5,
}


class _CostEnv(gym.Env[np.ndarray, np.ndarray]):
    """Step k pays reward 1 + k / 2 and reports a CoM error of 0.01 k m (NaN at k = 3)."""

    observation_space = gym.spaces.Box(-1.0, 1.0, (1,), dtype=np.float32)
    action_space = gym.spaces.Box(-1.0, 1.0, (1,), dtype=np.float32)

    def __init__(self) -> None:
        self.k = 0

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        super().reset(seed=seed)
        self.k = 0
        return np.zeros(1, dtype=np.float32), {}

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        self.k += 1
        error = math.nan if self.k == 3 else 0.01 * self.k
        obs = np.zeros(1, dtype=np.float32)
        return obs, 1.0 + self.k / 2, False, self.k >= 5, {"com_error_rms": error}


def test_shaped_reward_is_r_minus_lambda_c() -> None:
    """The wrapper returns r - λ c exactly, c = info["com_error_rms"] (capped) in info["cost"]."""
    multiplier = LagrangeMultiplier(CostBudget(budget=0.01, initial_lambda=7.0))
    env = CostShapingVecEnv(DummyVecEnv([_CostEnv, _CostEnv]), multiplier)
    env.reset()
    costs = []
    for k in range(1, 5):
        lam = multiplier.value
        _, shaped, _, infos = env.step(np.zeros((2, 1), dtype=np.float32))
        c = COST_CAP if k == 3 else 0.01 * k  # a non-finite error counts as the cap
        expected = np.float32(np.float32(1.0 + k / 2) - lam * c)
        np.testing.assert_array_equal(shaped, [expected, expected])
        assert [info["cost"] for info in infos] == [c, c]
        costs += [c, c]
        multiplier.value = 7.0 + k  # the reward uses λ at the time of the step
    assert env.pop_mean_cost() == pytest.approx(np.mean(costs))
    assert env.pop_mean_cost() is None


def test_monitor_returns_are_the_env_reward() -> None:
    """On the march env, shaping changes the reward by -λ c but not the Monitor's episode return."""

    def make() -> gym.Env[Any, Any]:
        return Monitor(gym.make("ETSCMarch-v0", **SHORT))

    plain = DummyVecEnv([make])
    shaped = CostShapingVecEnv(
        DummyVecEnv([make]), LagrangeMultiplier(CostBudget(0.01, initial_lambda=50.0))
    )
    plain.seed(0)
    shaped.seed(0)
    plain.reset()
    shaped.reset()
    shape = plain.action_space.shape
    assert shape is not None
    action = np.zeros((1, *shape), dtype=np.float32)
    for _ in range(200):
        _, r, done, info = plain.step(action)
        _, r_shaped, done_s, info_s = shaped.step(action)
        c = info_s[0]["cost"]
        assert c == info[0]["com_error_rms"] > 0
        assert r_shaped[0] == np.float32(r[0] - 50.0 * c)
        assert done[0] == done_s[0]
        if done[0]:
            assert info_s[0]["episode"]["r"] == info[0]["episode"]["r"]
            break
    else:
        pytest.fail("the episode did not end")


def test_rcpo_ascends_above_budget_and_clips_at_zero() -> None:
    """RCPO: λ += lr (C̄ - D) while C̄ > D; below D it falls to 0 and stays (and caps at λ_max)."""
    m = LagrangeMultiplier(CostBudget(budget=0.01, lr=1000.0, lambda_max=25.0))
    assert m.value == 0.0
    assert m.update(0.02) == pytest.approx(10.0)
    assert m.update(0.02) == pytest.approx(20.0)
    assert m.update(0.02) == 25.0  # λ_max
    assert m.update(0.005) == pytest.approx(20.0)
    assert m.update(0.0) == 10.0
    assert m.update(0.0) == 0.0
    assert m.update(0.0) == 0.0
    below = LagrangeMultiplier(CostBudget(budget=0.01))
    assert [below.update(c) for c in (0.009, 0.0, 0.005)] == [0.0, 0.0, 0.0]


def test_pid_with_ki_kd_zero_is_proportional() -> None:
    """PID with K_I = K_D = 0: λ = clip(K_P (C̄ - D), 0, λ_max) after every rollout."""
    budget = CostBudget(budget=0.01, method="pid", kp=2000.0, ki=0.0, kd=0.0, lambda_max=30.0)
    m = LagrangeMultiplier(budget)
    for c in (0.02, 0.011, 0.005, 0.03, 0.012):
        assert m.update(c) == pytest.approx(min(max(2000.0 * (c - 0.01), 0.0), 30.0))


def test_pid_with_kp_kd_zero_is_rcpo() -> None:
    """PID with K_P = K_D = 0 and K_I = lr follows RCPO's λ exactly, clipping at 0 and λ_max."""
    rcpo = LagrangeMultiplier(CostBudget(0.01, lr=800.0, initial_lambda=3.0, lambda_max=12.0))
    pid = LagrangeMultiplier(
        CostBudget(0.01, initial_lambda=3.0, method="pid", kp=0, ki=800.0, kd=0, lambda_max=12.0)
    )
    for c in (0.02, 0.025, 0.02, 0.0, 0.0, 0.001, 0.014, 0.0):
        assert pid.update(c) == pytest.approx(rcpo.update(c), abs=1e-9)


def test_short_ppo_run_writes_lambda_trajectory(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """2 PPO rollouts of 256 steps with com_budget: budget.csv has 2 rows and the logs the keys."""
    logged: dict[str, list[float]] = {}
    record = Logger.record

    def spy(self: Logger, key: str, value: Any, exclude: Any = None) -> None:
        logged.setdefault(key, []).append(value)
        record(self, key, value, exclude)

    monkeypatch.setattr(Logger, "record", spy)
    config = TrainConfig(**TWO_ROLLOUTS, checkpoint_every=10**6, eval_episodes=1)
    out = train(config, tmp_path / "run", progress_bar=False)
    rows = read_budget_rows(out / BUDGET_FILE)
    with (out / BUDGET_FILE).open() as fh:
        assert tuple(next(csv.reader(fh))) == BUDGET_COLUMNS
    assert [row["steps"] for row in rows] == [256, 512]
    again = LagrangeMultiplier(CostBudget(budget=1e-5))
    for row in rows:
        assert row["cost"] > 1e-5 and row["violation"] == pytest.approx(row["cost"] - 1e-5)
        assert row["lambda"] == pytest.approx(again.update(row["cost"]))
    assert 0 < rows[0]["lambda"] < rows[1]["lambda"]
    assert logged["budget/lambda"] == pytest.approx([row["lambda"] for row in rows])
    assert logged["budget/cost"] == pytest.approx([row["cost"] for row in rows])
    assert len(logged["budget/violation"]) == 2
    saved = json.loads((out / "train_config.json").read_text())
    assert config_from_dict(saved) == config


def test_budget_run_evaluates_within_the_run(tmp_path: Path) -> None:
    """Under a budget the in-run evaluation syncs its normalization and records the env's reward."""
    config = TrainConfig(
        **{**TWO_ROLLOUTS, "eval_every": 256}, checkpoint_every=10**6, eval_episodes=1
    )
    out = train(config, tmp_path / "run", progress_bar=False)
    evals = np.load(out / "eval" / "evaluations.npz")
    assert list(evals["timesteps"]) == [256, 512]
    # The evaluation's returns are unshaped: a standing ETSCMarch-v0 step earns at least 2.
    assert np.all(evals["results"] >= 2.0 * evals["ep_lengths"])
    assert (out / "best" / "best_model.zip").is_file()


def test_invalid_budgets_raise_naming_the_field() -> None:
    """A bad budget setting raises a ValueError naming its field (CostBudget's, TrainConfig's)."""
    cases: list[tuple[dict[str, Any], str]] = [
        ({"budget": 0.0}, "CostBudget.budget"),
        ({"budget": -0.01}, "CostBudget.budget"),
        ({"budget": math.nan}, "CostBudget.budget"),
        ({"budget": math.inf}, "CostBudget.budget"),
        ({"budget": True}, "CostBudget.budget"),
        ({"budget": 0.01, "lr": 0.0}, "CostBudget.lr"),
        ({"budget": 0.01, "lambda_max": -1.0}, "CostBudget.lambda_max"),
        ({"budget": 0.01, "initial_lambda": 200.0}, "CostBudget.initial_lambda"),
        ({"budget": 0.01, "kd": -1.0}, "CostBudget.kd"),
        ({"budget": 0.01, "method": "sgd"}, "CostBudget.method"),
        ({"budget": 0.01, "method": "pid", "kp": 0, "ki": 0, "kd": 0}, "CostBudget.kp"),
    ]
    for kwargs, field in cases:
        with pytest.raises(ValueError, match=re.escape(field)):
            CostBudget(**kwargs)
    base: dict[str, Any] = {"env_id": "ETSCMarch-v0"}
    for kwargs, field in (
        ({"com_budget": 0.0}, "TrainConfig.com_budget"),
        ({"com_budget": math.nan}, "TrainConfig.com_budget"),
        ({"com_budget": "0.01"}, "TrainConfig.com_budget"),
        ({"budget_lr": 10.0}, "TrainConfig.budget_lr needs com_budget"),
        ({"com_budget": 0.01, "budget_lr": -1.0}, "TrainConfig.budget_lr"),
        ({"com_budget": 0.01, "budget_method": "sgd"}, "TrainConfig.budget_method"),
        ({"com_budget": 0.01, "budget_gains": (1.0, 0.0, 0.0)}, "TrainConfig.budget_gains"),
        (
            {"com_budget": 0.01, "budget_method": "pid", "budget_gains": (1.0, 2.0)},
            "TrainConfig.budget_gains",
        ),
        (
            {"com_budget": 0.01, "budget_method": "pid", "budget_gains": (0, 0, 0)},
            "TrainConfig.budget_gains",
        ),
        (
            {"com_budget": 0.01, "budget_method": "pid", "budget_lr": 5.0},
            "TrainConfig.budget_lr",
        ),
        ({"budget_lambda_max": 300.0}, "TrainConfig.budget_lambda_max needs com_budget"),
        ({"com_budget": 0.01, "budget_lambda_max": 0.0}, "TrainConfig.budget_lambda_max"),
        ({"com_budget": 0.01, "budget_lambda_max": math.inf}, "TrainConfig.budget_lambda_max"),
    ):
        with pytest.raises(ValueError, match=re.escape(field)):
            TrainConfig(**base, **kwargs)


def test_budget_config_round_trips_json() -> None:
    """A budget config survives JSON; one without the keys loads with no budget; λ_max caps λ."""
    config = TrainConfig(
        env_id="ETSCMarch-v0", com_budget=0.008, budget_method="pid", budget_gains=(100, 20, 0)
    )
    again = config_from_dict(json.loads(json.dumps(_config_json(config))))
    assert again == config and again.budget_gains == (100.0, 20.0, 0.0)
    budget = again.cost_budget()
    assert budget == CostBudget(budget=0.008, method="pid", kp=100.0, ki=20.0, kd=0.0)
    old = _config_json(TrainConfig(env_id="ETSCMarch-v0"))
    for key in ("com_budget", "budget_lr", "budget_method", "budget_gains", "budget_lambda_max"):
        del old[key]
    assert config_from_dict(old).cost_budget() is None
    # The ceiling reaches the multiplier: λ stops at it.
    capped = TrainConfig(env_id="ETSCMarch-v0", com_budget=0.005, budget_lambda_max=300)
    budget = capped.cost_budget()
    assert budget is not None and budget.lambda_max == 300.0
    multiplier = LagrangeMultiplier(budget)
    assert max(multiplier.update(0.05) for _ in range(100)) == 300.0
    # An rl-experiment config's "train" takes the key too.
    experiment = ExperimentConfig(train={"env_id": "ETSCMarch-v0", "com_budget": 0.01})
    assert config_from_dict(experiment.train).cost_budget() == CostBudget(budget=0.01)
    with pytest.raises(ValueError, match=r"TrainConfig\.com_budget"):
        ExperimentConfig(train={"env_id": "ETSCMarch-v0", "com_budget": -1})


def test_cli_budget_flags(capsys: pytest.CaptureFixture[str]) -> None:
    """--com-budget takes a number > 0 [m]; a bad value or a lone budget flag: a one-line error."""
    for value in ("0", "-0.01", "nan", "x"):
        with pytest.raises(SystemExit) as exc:
            main(["train", "--com-budget", value])
        assert exc.value.code == 2
        err = capsys.readouterr().err
        assert "argument --com-budget: expected a number > 0" in err.splitlines()[-1]
    assert main(["train", "--budget-lr", "5"]) == 2
    err = capsys.readouterr().err
    assert err.strip() == "etsc-gym train: error: --budget-lr needs --com-budget"
    assert main(["train", "--com-budget", "0.01", "--budget-gains", "1", "0", "0"]) == 2
    assert "--budget-method pid" in capsys.readouterr().err
    args = build_parser().parse_args(
        ["train", "--com-budget", "0.01", "--budget-method", "pid", "--budget-gains", "1", "2", "3"]
    )
    assert (args.com_budget, args.budget_method, args.budget_gains) == (0.01, "pid", [1, 2, 3])
    assert main(["train", "--budget-lambda-max", "300"]) == 2
    assert "--budget-lambda-max needs --com-budget" in capsys.readouterr().err
    args = build_parser().parse_args(
        ["train", "--com-budget", "0.01", "--budget-lambda-max", "300"]
    )
    assert args.budget_lambda_max == 300.0
    for method in BUDGET_METHODS:  # the CLI's choices are the budget module's methods
        assert build_parser().parse_args(["train", "--budget-method", method]).budget_method
    with pytest.raises(SystemExit):
        build_parser().parse_args(["train", "--budget-method", "sgd"])
    assert "invalid choice: 'sgd'" in capsys.readouterr().err


def test_resume_continues_the_multiplier(tmp_path: Path) -> None:
    """A resume from a checkpoint keeps the budget rows up to it and ascends from its λ."""
    config = TrainConfig(**TWO_ROLLOUTS, checkpoint_every=256)
    first = train(config, tmp_path / "run", progress_bar=False)
    rows = read_budget_rows(first / BUDGET_FILE)
    ckpt = first / "checkpoints" / "model_256_steps.zip"
    resumed = train(
        dataclasses.replace(config, timesteps=256), tmp_path / "resumed", ckpt, progress_bar=False
    )
    again = read_budget_rows(resumed / BUDGET_FILE)
    assert [row["steps"] for row in again] == [256, 512]
    assert again[0] == rows[0]
    assert again[1]["lambda"] == pytest.approx(rows[0]["lambda"] + 1000.0 * again[1]["violation"])


def test_sac_updates_every_n_steps(tmp_path: Path) -> None:
    """SAC (whose rollout is one step) updates λ every n_steps env steps: 512 / 128 = 4 rows."""
    config = TrainConfig(
        env_id="ETSCMarch-v0",
        algo="sac",
        timesteps=512,
        n_envs=1,
        vec_env="dummy",
        n_steps=128,
        batch_size=64,
        env_kwargs=SHORT,
        checkpoint_every=10**6,
        eval_every=10**6,
        com_budget=0.5,  # far above the error: λ stays 0
    )
    out = train(config, tmp_path / "sac", progress_bar=False)
    rows = read_budget_rows(out / BUDGET_FILE)
    assert [row["steps"] for row in rows] == [128, 256, 384, 512]
    assert all(row["lambda"] == 0.0 and row["violation"] < 0 for row in rows)
