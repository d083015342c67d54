"""Residual RL with stable-baselines3: zero start, train/save/reload, reproducible evaluation."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

import etsc_gym  # noqa: F401
from etsc_gym.cli import main
from etsc_gym.control.config import PAPER_CONTROLLERS, Gains
from etsc_gym.control.native import resolve_backend as resolve_compute_backend
from etsc_gym.envs.march.spaces import GAIN_NAMES, OBS_DIM, action_dim
from etsc_gym.policy.files import policy_files, run_config
from etsc_gym.policy.sb3 import load_policy, policy_from_sb3
from etsc_gym.rl.train import TrainConfig, build_model, train

SHORT: dict[str, Any] = {"episode_duration": 1.5}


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
        action = policy_from_sb3(model, vec)(noisy)
        assert np.array_equal(action, np.zeros_like(action))
        action, _ = model.predict(vec.normalize_obs(obs), deterministic=True)
        obs, r, *_ = policy_env.step(action)
        base_obs, base_r, *_ = base_env.step(np.zeros(28, np.float32))
        assert np.array_equal(obs, base_obs) and r == base_r
    policy_sim: Any = policy_env.unwrapped
    base_sim: Any = base_env.unwrapped
    assert np.array_equal(policy_sim.sim.data.qpos, base_sim.sim.data.qpos)


@pytest.mark.parametrize("algo", ["ppo", "sac"])
def test_initial_action_is_the_constant(algo: str) -> None:
    """With initial_action the untrained policy's action is that constant for any observation."""
    tuned = (-0.25, 0.0, 0.5, 0.5, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    kwargs: dict[str, Any] = {**SHORT, "action_mode": "gains"}
    config = TrainConfig(
        env_id="ETSCMarch-v0",
        algo=algo,
        action_mode="gains",
        env_kwargs=SHORT,
        initial_action=tuned,
    )
    vec = VecNormalize(DummyVecEnv([lambda: gym.make("ETSCMarch-v0", **kwargs)]))
    model = build_model(config, vec, log_dir=None)
    rng = np.random.default_rng(0)
    tol = 0.0 if algo == "ppo" else 1e-6  # SAC's tanh(atanh(a)) in float32
    for _ in range(10):
        obs = rng.normal(size=vec.observation_space.shape).astype(np.float32) * 10
        action = policy_from_sb3(model, vec)(obs)
        np.testing.assert_allclose(action, tuned, rtol=0, atol=tol)
    for bad, match in (((0.0,) * 3, "3 components"), ((2.0,) * 10, "in \\[-1, 1\\]")):
        with pytest.raises(ValueError, match=match):
            TrainConfig(env_id="ETSCMarch-v0", algo=algo, action_mode="gains", initial_action=bad)
    # The model checks it against the env it is built on, too (here: residual, 28 actions).
    residual = VecNormalize(DummyVecEnv([lambda: gym.make("ETSCMarch-v0", **SHORT)]))
    with pytest.raises(ValueError, match="10 components; the env's action space has 28"):
        build_model(config, residual, log_dir=None)


@pytest.mark.parametrize("algo", ["ppo", "sac"])
def test_initial_exploration_is_log_std_init(algo: str) -> None:
    """The untrained policy's log std (SAC: before tanh) is log_std_init for any observation."""
    import torch

    config = TrainConfig(
        env_id="ETSCMarch-v0", algo=algo, action_mode="gains", env_kwargs=SHORT, log_std_init=-1.6
    )
    kwargs: dict[str, Any] = {**SHORT, "action_mode": "gains"}
    vec = VecNormalize(DummyVecEnv([lambda: gym.make("ETSCMarch-v0", **kwargs)]))
    model: Any = build_model(config, vec, log_dir=None)
    rng = np.random.default_rng(1)
    obs = torch.as_tensor(rng.normal(size=(8, OBS_DIM)) * 10).float()
    with torch.no_grad():
        if algo == "ppo":
            log_std = model.policy.get_distribution(obs).distribution.stddev.log()
        else:
            _, log_std, _ = model.actor.get_action_dist_params(obs)
    np.testing.assert_allclose(log_std.numpy(), -1.6, rtol=0, atol=1e-6)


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
    policy, again = load_policy(out), load_policy(out)
    env = gym.make("ETSCMarch-v0", **SHORT)
    obs, _ = env.reset(seed=0)
    for _ in range(10):
        a1, a2 = policy(obs), again(obs)
        np.testing.assert_array_equal(a1, a2)
        obs, *_ = env.step(a1)
    # The saved model's torch forward pass gives the same action to float32 round-off.
    from stable_baselines3 import PPO

    trained = PPO.load(str(out / "model.zip"))
    from etsc_gym.policy.sb3 import load_sb3

    _, norm = load_sb3(out)
    np.testing.assert_allclose(
        trained.predict(norm.normalize_obs(obs), deterministic=True)[0],
        policy(obs),
        rtol=0,
        atol=1e-5,
    )
    # The evaluation's best model is saved with its normalization statistics and loads.
    assert (out / "best" / "vecnormalize.pkl").is_file()
    assert load_policy(out / "best" / "best_model.zip")(obs).shape == (28,)
    # Resume continues from the checkpoint with its normalization statistics.
    ckpt = sorted((out / "checkpoints").glob("model_*_steps.zip"))[0]
    resumed = train(config, tmp_path / "resumed", resume=ckpt, progress_bar=False)
    assert (resumed / "model.zip").is_file()
    # An exported policy (no optimizer state, deflated) acts the same and is smaller.
    from etsc_gym.rl.export import export_policy

    shipped = export_policy(ckpt, tmp_path / "shipped", note={"from": str(ckpt)})
    np.testing.assert_array_equal(load_policy(shipped)(obs), load_policy(ckpt)(obs))
    assert (shipped / "model.zip").stat().st_size < 0.5 * ckpt.stat().st_size
    assert json.loads((shipped / "run_info.json").read_text())["compute_backend"] in {
        "python",
        "native",
    }
    # Every policy file train writes is a valid --policy (the run dir, model.zip, best, ckpts).
    files = policy_files(out)
    assert out / "model.zip" in files and out / "best" / "best_model.zip" in files
    assert len(files) == 4  # 2 checkpoints, best, final
    for path in [out, *files]:
        assert load_policy(path)(obs).shape == (28,)
    # The final model.zip (the defect: its statistics are vecnormalize.pkl beside it).
    argv = ["evaluate", "--policy", str(out / "model.zip"), "--episodes", "2"]
    assert main([*argv, "--out", str(tmp_path / "eval")]) == 0
    report = json.loads((tmp_path / "eval" / "evaluation.json").read_text())
    assert set(report["summary"]) == {"policy", *PAPER_CONTROLLERS}
    assert set(report["paired_vs_policy"]) == set(PAPER_CONTROLLERS)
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
    """`import etsc_gym` (and the env) imports neither torch, stable-baselines3 nor Ray."""
    import subprocess
    import sys

    code = (
        "import sys, etsc_gym, gymnasium as gym; gym.make('ETSCMarch-v0');"
        "bad = [m for m in ('torch', 'stable_baselines3', 'ray') if m in sys.modules];"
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
    from etsc_gym.envs.march.rewards import LEGACY_REWARD_KWARGS

    shipped = load_policy(SHIPPED_POLICY)
    legacy = dict(LEGACY_REWARD_KWARGS)  # the reward it was trained and documented with
    assert run_config(SHIPPED_POLICY)["env_kwargs"] == legacy
    [policy] = evaluate_baseline(
        controller="idc",
        seed=1002,
        policy=shipped,
        env_id="ETSCMarchPush-v0",
        env_kwargs=legacy,
    )
    [idc] = evaluate_baseline(
        controller="idc", seed=1002, env_id="ETSCMarchPush-v0", env_kwargs=legacy
    )
    assert idc["fell"] and not policy["fell"]
    assert policy["return"] == pytest.approx(441.04, rel=0.01)  # docs/rl.md, episode 1002


POLICIES = Path(__file__).resolve().parents[1] / "examples" / "policies"
#: The shipped policies of the ETSCMarchPushHard-v0 experiments (docs/rl.md); each
#: directory's policy.json documents one test episode where OSC (20) falls and the policy stays
#: up: its seed, and the policy's return, length and fall on it (native backend).
HARD_EPISODES: tuple[str, ...] = tuple(
    f"hard_ppo_{kind}osc_seed{k}" for kind in ("", "gains_") for k in range(3)
)


@pytest.mark.parametrize("name", sorted(HARD_EPISODES))
def test_hard_policy_reproduces_its_documented_episode(
    name: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    """A shipped ETSCMarchPushHard-v0 policy replays its documented test episode (native).

    Episode 20005 (20003 for two gains policies), where OSC (20) falls and each policy stays up.
    The episode is a deterministic function of its seed, the policy and the compute backend: each
    experiment's build of the native module reproduced it bitwise; the faster C++ tick merged after
    the residual policies' experiment (the same math, other round-off) moves their returns by up to
    4.5e-4 relative. Length and fall are compared exactly, the return to 1 % relative: a
    float-level perturbation of the closed loop (the same episode on the python backend, whose
    tick agrees with the native one to about 1e-12) moved the residual policies' returns by
    1.9e-6, 2.2e-3 and 1.1e-10 and the gains policies' by 2.6e-10 at most, without changing length
    or fall, so 1 % leaves a margin for another compiler's build of the native module while any
    change of behaviour (a fall costs at least 2 per lost step, e.g. 48 steps = 6 %) fails. The
    policy's actions themselves are the same bits on every CPU (etsc_gym.policy.MlpPolicy;
    the documented values were measured with it). The episodes
    were checked for that robustness: on episode 20001 the residual seed 2's policy stays up with
    the native tick and falls with the python one (this push level is at the edge of what the
    controllers recover from).
    """
    pytest.importorskip("etsc_gym._native")
    from etsc_gym.envs.evaluate import evaluate_baseline

    monkeypatch.setenv("ETSC_GYM_BACKEND", "native")
    path = POLICIES / name
    note = json.loads((path / "policy.json").read_text())
    documented = note["documented_episode"]
    seed, expected = int(documented["seed"]), documented["policy"]
    assert note["compute_backend"] == "native"
    assert documented["baseline"]["fell"] and not expected["fell"]
    policy = load_policy(path)
    config = run_config(path)
    [episode] = evaluate_baseline(
        controller=config["controller"],
        seed=seed,
        policy=policy,
        env_id=config["env_id"],
        env_kwargs={**config["env_kwargs"], "action_mode": config["action_mode"]},
    )
    assert episode["length"] == expected["length"] and episode["fell"] == expected["fell"]
    assert episode["return"] == pytest.approx(expected["return"], rel=1e-2)


TINY_TRAIN: dict[str, Any] = {
    "env_id": "ETSCMarchPush-v0",
    "timesteps": 256,
    "n_envs": 1,
    "n_steps": 128,
    "batch_size": 64,
    "n_epochs": 1,
    "checkpoint_every": 128,
    "eval_every": 256,
    "eval_episodes": 1,
    "env_kwargs": {"episode_duration": 1.4},
}


@pytest.mark.slow
def test_experiment_end_to_end(tmp_path: Path) -> None:
    """rl-experiment trains 2 seeds, selects on validation, tests on held-out seeds, writes all."""
    from etsc_gym.rl.evaluate import Agent, evaluate_agents
    from etsc_gym.rl.selection import select_policy

    config = {
        "train": TINY_TRAIN,
        "seeds": [0, 1],
        "validation_seed": 10_000,
        "validation_episodes": 2,
        "test_seed": 20_000,
        "test_episodes": 3,
        "baselines": ["idc", "osc"],
        "references": {"osc_stiff": {**STIFF_OSC, "description": "stiffer base gains"}},
        "selection": "falls_com_held",
        "chunk": 2,
    }
    path = tmp_path / "experiment.json"
    path.write_text(json.dumps(config))
    out, docs = tmp_path / "runs", tmp_path / "docs"
    argv = ["rl-experiment", "--config", str(path), "--out", str(out)]
    assert main([*argv, "--summary-dir", str(docs), "--serial"]) == 0
    summary = json.loads((docs / "summary.json").read_text())
    assert summary["test_episodes"] == 3 and summary["test_seed"] == 20_000
    assert summary["parallel"] == "serial"
    assert summary["compute_backend"] == resolve_compute_backend()
    assert [s["seed"] for s in summary["seeds"]] == [0, 1]
    test = json.loads((out / "test_episodes.json").read_text())
    for row in summary["seeds"]:
        assert set(row["baselines"]) == {"idc", "osc"}
        assert row["best_baseline"] in {"idc", "osc"}
        lo, hi = row["paired_falls_vs_best"]
        assert lo <= hi
        assert row["policy"]["falls"] == sum(e["fell"] for e in test[f"seed{row['seed']}"])
        # Selected on validation among every policy file of its run (2 ckpts, best, final).
        assert len(row["validation"]) == 4
        assert row["selected"]["path"] in {v["path"] for v in row["validation"]}
        assert (out / f"seed{row['seed']}" / row["selected"]["path"]).is_file()
        # Selected among the checkpoints holding the validation CoM error of the best baseline.
        limit = summary["selection"]["com_limit_m"]
        assert row["selected"] == select_policy(row["validation"], limit)
        assert row["com_held_on_validation"] == (row["selected"]["com_error_rms_m"] <= limit)
    best_val = summary["selection"]["baseline"]
    assert best_val in {"idc", "osc"}
    assert summary["selection"]["baselines"][best_val]["com_error_rms_m"] == limit
    # The reference is tested on the same episodes and judged against, not chosen as best.
    ref = summary["references"]["osc_stiff"]
    assert ref["test"]["falls"] == sum(e["fell"] for e in test["osc_stiff"])
    assert set(summary["beats_references_every_seed"]) == {"osc_stiff"}
    for row in summary["seeds"]:
        verdict = row["vs_references"]["osc_stiff"]
        assert verdict["paired_falls"][0] <= verdict["paired_falls"][1]
    assert "osc_stiff" in (docs / "summary.md").read_text()
    assert (docs / "summary.md").read_text().count("|") > 30
    assert (docs / "summary_falls.png").is_file() and (docs / "validation_curve.png").is_file()
    # Chunks of 2 episodes give the per-episode numbers of one run over all 3.
    selected = summary["seeds"][0]["selected"]["path"]
    agents = {
        "seed0": Agent("idc", str(out / "seed0" / selected)),
        "osc": Agent("osc"),
    }
    serial = evaluate_agents(
        agents, 3, 20_000, "ETSCMarchPush-v0", TINY_TRAIN["env_kwargs"], chunk=3
    )
    assert serial == {key: test[key] for key in agents}
    # Run again: the trained seeds and the validation are reused, the numbers are the same.
    stamp = (out / "seed0" / "model.zip").stat().st_mtime_ns
    assert main([*argv, "--summary-dir", str(docs), "--serial"]) == 0
    again = json.loads((docs / "summary.json").read_text())
    assert [s["policy"] for s in again["seeds"]] == [s["policy"] for s in summary["seeds"]]
    assert (out / "seed0" / "model.zip").stat().st_mtime_ns == stamp


@pytest.mark.slow
def test_ray_tasks_match_serial() -> None:
    """Episode chunks as Ray tasks give bitwise the per-episode metrics of one serial run."""
    pytest.importorskip("ray")
    import ray

    from etsc_gym.rl.evaluate import Agent, evaluate_agents

    agents = {"osc": Agent("osc")}
    kwargs = TINY_TRAIN["env_kwargs"]
    try:
        parallel = evaluate_agents(
            agents, 2, 20_000, "ETSCMarchPush-v0", kwargs, chunk=1, backend="ray"
        )
    finally:
        ray.shutdown()
    serial = evaluate_agents(agents, 2, 20_000, "ETSCMarchPush-v0", kwargs, chunk=2)
    assert parallel == serial


STIFF_OSC: dict[str, Any] = {
    "controller": "osc",
    "action_mode": "gains",
    "action": [0.0, 0.0, 0.5, 0.5, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
}


def test_constant_action_agents() -> None:
    """A constant zero gains action is the baseline to the bit; another constant is other gains."""
    from etsc_gym.rl.evaluate import Agent, evaluate_agents

    kwargs: dict[str, Any] = {"episode_duration": 1.4}
    agents = {
        "baseline": Agent("osc"),
        "zero_gains": Agent("osc", action_mode="gains", action=(0.0,) * 10),
        "stiff": Agent("osc", action_mode="gains", action=tuple(STIFF_OSC["action"])),
    }
    out = evaluate_agents(agents, 2, 20_000, "ETSCMarchPush-v0", kwargs, chunk=2)
    assert out["zero_gains"] == out["baseline"]
    assert [e["com_error_rms_m"] for e in out["stiff"]] != [
        e["com_error_rms_m"] for e in out["baseline"]
    ]
    env = gym.make("ETSCMarchPush-v0", action_mode="gains", **kwargs)
    env.reset(seed=20_000)
    *_, info = env.step(np.asarray(STIFF_OSC["action"], dtype=np.float32))
    nominal = Gains()  # the constant's gains: kp_base and kd_base doubled (4 ** 0.5), no other
    assert info["gains"] == {
        name: getattr(nominal, name) * (2.0 if name in ("kp_base", "kd_base") else 1.0)
        for name in GAIN_NAMES
    }


def test_bad_constant_action_and_reference() -> None:
    """A policy with an action, non-finite or mistyped actions and references are clear errors."""
    from etsc_gym.rl.evaluate import Agent
    from etsc_gym.rl.experiment_config import ExperimentConfig, reference_agent

    with pytest.raises(ValueError, match="not both"):
        Agent("osc", policy="x.zip", action=(0.0,))
    with pytest.raises(ValueError, match="finite"):
        Agent("osc", action_mode="gains", action=(float("nan"),) * 10)
    with pytest.raises(ValueError, match="finite"):
        Agent("osc", action_mode="gains", action=("a",))  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="in \\[-1, 1\\]"):
        Agent("osc", action_mode="gains", action=(1.5,) * 10)
    with pytest.raises(ValueError, match="3 components; the action mode 'gains' has 10"):
        Agent("osc", action_mode="gains", action=(0.0,) * 3)
    for name, spec, match in (
        ("osc", STIFF_OSC, "neither a baseline"),
        ("seed0", STIFF_OSC, "starts with 'seed'"),
        ("r", {**STIFF_OSC, "gain": 1}, "unknown keys \\['gain'\\]"),
        ("r", {"controller": "osc", "action": [0.0]}, "missing keys \\['action_mode'\\]"),
        ("r", {**STIFF_OSC, "controller": "lqr"}, "controller must be one of"),
        ("r", {**STIFF_OSC, "action_mode": "torque"}, "action_mode must be one of"),
        ("r", {**STIFF_OSC, "action": 0.5}, "action must be a list"),
    ):
        with pytest.raises(ValueError, match=match):
            reference_agent(name, spec, ("kdc", "idc", "osc"))
    with pytest.raises(ValueError, match="neither a baseline"):
        ExperimentConfig(train=TINY_TRAIN, references={"idc": STIFF_OSC})
    agent = reference_agent("stiff", {**STIFF_OSC, "description": "x"})
    assert agent.action == tuple(STIFF_OSC["action"]) and agent.action_mode == "gains"


def test_experiment_statistics() -> None:
    """Best baseline, paired fall interval, exact McNemar and the target verdict, by hand."""
    from etsc_gym.rl.comparison import compare_to_baselines, mcnemar_exact, verdict
    from etsc_gym.rl.selection import select_policy

    def episodes(falls: list[int], com: float) -> list[dict[str, Any]]:
        return [
            {
                "fell": bool(f),
                "return": 1.0 - f,
                "com_error_rms_m": com + 0.001 * i,
                "null_error_rms": 0.0,
                "foot_slip_max_m": 0.0,
                "torque_rms_Nm": 0.0,
            }
            for i, f in enumerate(falls)
        ]

    n = 40
    policy = episodes([0] * n, 0.005)
    base = {"a": episodes([1] * 10 + [0] * 30, 0.005), "b": episodes([1] * 20 + [0] * 20, 0.004)}
    row = compare_to_baselines(policy, base)
    assert row["best_baseline"] == "a"  # fewest falls, though "b" tracks the CoM better
    lo, hi = row["paired_falls_vs_best"]
    assert lo < -0.25 < hi < 0  # mean -10/40
    assert row["mcnemar_vs_best"] == {
        "policy_only_fell": 0,
        "baseline_only_fell": 10,
        "p_value": pytest.approx(2 / 2**10),
    }
    assert row["target_met"] and row["com_not_resolvably_worse"]
    worse_com = compare_to_baselines(episodes([0] * n, 0.006), base)
    assert worse_com["fewer_falls_resolved"] and not worse_com["target_met"]
    v = verdict(policy, base["b"])  # the same test against any one agent: fewer falls, but
    assert v["fewer_falls_resolved"] and v["mcnemar"]["baseline_only_fell"] == 20
    assert not v["com_not_resolvably_worse"] and not v["met"]  # "b" tracks the CoM better
    assert v["paired_falls"][0] < -0.5 < v["paired_falls"][1] < 0.0  # mean -20/40
    assert mcnemar_exact(0, 0) == 1.0 and mcnemar_exact(3, 3) == 1.0
    rows = [
        {"falls": 1, "return": 9.0, "order": 0},
        {"falls": 0, "return": 5.0, "order": 1},
        {"falls": 0, "return": 5.0, "order": 2},
        {"falls": 0, "return": 4.0, "order": 3},
    ]
    assert select_policy(rows)["order"] == 1  # fewest falls, higher return, earlier


def test_selection_holding_the_com() -> None:
    """With a CoM limit: the fewest falls among rows within it, else the lowest CoM error."""
    from etsc_gym.rl.selection import select_policy

    rng = np.random.default_rng(4)
    for _ in range(200):
        rows = [
            {
                "falls": int(rng.integers(0, 5)),
                "return": float(rng.integers(0, 3)),
                "com_error_rms_m": float(rng.uniform(0.005, 0.010)),
                "order": i,
            }
            for i in range(int(rng.integers(1, 7)))
        ]
        limit = float(rng.uniform(0.004, 0.011))
        chosen = select_policy(rows, limit)
        held = [r for r in rows if r["com_error_rms_m"] <= limit]
        if held:
            assert chosen in held and chosen == select_policy(held)
            assert chosen["falls"] == min(r["falls"] for r in held)
        else:
            assert chosen["com_error_rms_m"] == min(r["com_error_rms_m"] for r in rows)
        assert select_policy(rows, 1.0) == select_policy(rows)  # a limit nobody exceeds


def test_bad_experiment_config() -> None:
    """Overlapping validation/test seeds, unknown baselines and keys are clear errors."""
    from etsc_gym.rl.experiment_config import ExperimentConfig

    with pytest.raises(ValueError, match="overlap"):
        ExperimentConfig(train=TINY_TRAIN, validation_seed=100, test_seed=110)
    with pytest.raises(ValueError, match="baselines"):
        ExperimentConfig(train=TINY_TRAIN, baselines=("lqr",))
    with pytest.raises(
        ValueError, match="selection must be one of \\('falls', 'falls_com_held'\\)"
    ):
        ExperimentConfig(train=TINY_TRAIN, selection="com")
    with pytest.raises(TypeError, match="unknown TrainConfig keys"):
        ExperimentConfig(train={**TINY_TRAIN, "lr": 1e-3})
    with pytest.raises(ValueError, match="lr_schedule"):
        TrainConfig(env_id="ETSCMarch-v0", lr_schedule="cosine")
    with pytest.raises(ValueError, match="compute_backend"):
        ExperimentConfig(train=TINY_TRAIN, compute_backend="cuda")
    with pytest.raises(ValueError, match="backend"):
        from etsc_gym.jobs import resolve_backend

        resolve_backend("dask")


@pytest.mark.parametrize(
    "path",
    sorted((POLICIES.parents[1] / "experiments").glob("rl_experiment*.json")),
    ids=lambda p: p.name,
)
def test_shipped_experiment_config_is_valid(path: Path) -> None:
    """Each shipped experiment config constructs, its references' actions fit their modes."""
    from etsc_gym.rl.experiment_config import ExperimentConfig, reference_agent

    config = ExperimentConfig.from_json(path)
    for name, spec in config.references.items():
        agent = reference_agent(name, spec, config.baselines)
        assert agent.action is not None and len(agent.action) == action_dim(agent.action_mode)
    assert ExperimentConfig(**config.to_json()) == config  # the JSON form round-trips


def test_cli_job_flags(capsys: pytest.CaptureFixture[str]) -> None:
    """train / rl-experiment take --serial / --address; the removed --backend is a clear error."""
    for argv in (
        ["train", "--seeds", "0", "1", "--backend", "serial"],
        ["rl-experiment", "--config", "x.json", "--backend", "ray"],
    ):
        with pytest.raises(SystemExit) as exc:
            main(argv)
        assert exc.value.code == 2
        assert "--backend was removed" in capsys.readouterr().err
    assert main(["train", "--serial", "--timesteps", "8"]) == 2
    assert "need --seeds" in capsys.readouterr().err
    assert main(["train", "--seeds", "0", "--serial", "--address", "auto"]) == 2
    assert "drop --address" in capsys.readouterr().err


def test_linear_schedule_reaches_zero() -> None:
    """lr_schedule="linear" gives SB3 a schedule from learning_rate at the start to 0 at the end."""
    config = TrainConfig(env_id="ETSCMarch-v0", env_kwargs=SHORT, lr_schedule="linear")
    vec = VecNormalize(DummyVecEnv([lambda: gym.make("ETSCMarch-v0", **SHORT)]))
    model = build_model(config, vec, log_dir=None)
    assert model.lr_schedule(1.0) == pytest.approx(3e-4)
    assert model.lr_schedule(0.5) == pytest.approx(1.5e-4)
    assert model.lr_schedule(0.0) == 0.0


@pytest.mark.parametrize("env_id", ["ETSCMarchG1Push-v0", "ETSCMarchTalosPush-v0"])
def test_training_works_on_a_real_robot(env_id: str, tmp_path: Path) -> None:
    """A short PPO run on a real robot's id saves a policy that replays deterministically."""
    from etsc_gym.robots import has_example_robot_data

    if not has_example_robot_data():
        pytest.skip("the robots extra (example-robot-data) is not installed")
    from etsc_gym.envs.evaluate import evaluate_baseline

    config = TrainConfig(
        **{**TINY_TRAIN, "env_id": env_id, "eval_every": 10_000, "checkpoint_every": 10_000}
    )
    out = train(config, tmp_path / "run", progress_bar=False)
    policy = load_policy(out)
    env = gym.make(env_id, episode_duration=1.4)
    obs_shape, action_shape = env.observation_space.shape, env.action_space.shape
    assert obs_shape is not None and action_shape is not None
    assert (policy.observation_size, policy.action_size) == (obs_shape[0], action_shape[0])
    runs = [
        evaluate_baseline(
            controller="idc",
            seed=3,
            policy=policy,
            env_id=env_id,
            env_kwargs={"episode_duration": 1.4},
        )[0]
        for _ in range(2)
    ]
    assert runs[0] == runs[1] and runs[0]["length"] > 0
