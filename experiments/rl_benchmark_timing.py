"""Time the RL experiment on the benchmark at a small budget and project the full run.

    python experiments/rl_benchmark_timing.py --config experiments/rl_benchmark.json --steps 20480

Measures, in this process and on one core: env-only steps/s of the config's training env
(the zero action, i.e. the analytic start); PPO's steps/s on the same env for ``--steps``
steps, with the time spent inside the env's ``step`` counted during that run (so the learner's
share, everything but the env: SB3's per-step inference, normalization, buffers and the
gradient updates, is measured under the same load); and the per-episode time of a benchmark
episode of the analytic agent and of a policy. Each also in CPU seconds (this process and its
children), which other jobs on the machine change much less than the wall time. Projects the
full run's stages from the config: training (seeds x timesteps on ``--cores`` cores), the curve
(checkpoints x validation episodes plus the candidates), the test (policies + 1 agent x test
episodes). Prints the
machine load (os.getloadavg); the projection is made twice, from the wall times (at this
load) and from the CPU times (the 2 cores to the run alone).
"""

from __future__ import annotations

import argparse
import os
import shutil
import tempfile
import time
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np


class _Timed(gym.Wrapper):
    """Adds the wall time of every step() to spent[0]."""

    def __init__(self, env: Any, spent: list[float]) -> None:
        super().__init__(env)
        self.spent = spent

    def step(self, action: Any) -> Any:
        """The env's step, timed."""
        t0 = time.perf_counter()
        out = self.env.step(action)
        self.spent[0] += time.perf_counter() - t0
        return out


def _cpu() -> float:
    """CPU seconds of this process and its finished children (user + system)."""
    t = os.times()
    return t.user + t.system + t.children_user + t.children_system


def main() -> None:
    """Measure and print (module docs)."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--config", default="experiments/rl_benchmark.json")
    parser.add_argument("--steps", type=int, default=20480, help="PPO steps timed")
    parser.add_argument("--env-steps", type=int, default=5000, help="env-only steps timed")
    parser.add_argument("--episodes", type=int, default=8, help="benchmark episodes timed")
    parser.add_argument("--cores", type=int, default=2, help="cores of the full run")
    parser.add_argument("--n-envs", type=int, default=None, help="override the config's n_envs")
    args = parser.parse_args()

    os.environ.setdefault("ETSC_GYM_BACKEND", "native")
    from etsc_gym.benchmark.agents import Agent, AnalyticAgent, PolicyAgent
    from etsc_gym.benchmark.protocol import get_protocol
    from etsc_gym.benchmark.runner import run_agents
    from etsc_gym.envs.march.spaces import action_dim
    from etsc_gym.rl.experiment_config import ExperimentConfig
    from etsc_gym.rl.train import TrainConfig, config_from_dict, make_vec_env, train

    config = ExperimentConfig.from_json(Path(args.config))
    tc = config_from_dict(config.train)
    protocol = get_protocol(str(config.protocol))
    print("load before:", os.getloadavg())

    env = make_vec_env(tc, 1, 0)
    env.reset()
    zero = np.zeros((1, action_dim(tc.action_mode)), dtype=np.float32)
    t0 = time.perf_counter()
    for _ in range(args.env_steps):
        env.step(zero)
    env_rate = args.env_steps / (time.perf_counter() - t0)
    env.close()
    print(f"env only: {env_rate:.0f} steps/s ({args.env_steps} steps)")

    tmp = Path(tempfile.mkdtemp(prefix="rl_timing_"))
    try:
        import dataclasses

        short = dataclasses.replace(
            tc,
            timesteps=args.steps,
            checkpoint_every=args.steps,
            eval_every=10**9,
            n_envs=args.n_envs or tc.n_envs,
        )
        spent = [0.0]
        make_env = TrainConfig.make_env

        def timed_env(self: TrainConfig) -> Any:
            return _Timed(make_env(self), spent)

        TrainConfig.make_env = timed_env  # type: ignore[method-assign]
        t0, c0 = time.perf_counter(), _cpu()
        try:
            train(short, tmp / "run", progress_bar=False)
        finally:
            TrainConfig.make_env = make_env  # type: ignore[method-assign]
        ppo_s, ppo_cpu = time.perf_counter() - t0, _cpu() - c0
        ppo_rate = args.steps / ppo_s
        inside = (
            f"{spent[0]:.0f} s in env.step ({args.steps / spent[0]:.0f} env steps/s), learner "
            f"share {1.0 - spent[0] / ppo_s:.0%}"
            if spent[0] > 0
            else "env.step in subprocesses, not timed"
        )
        print(
            f"PPO, {short.n_envs} env(s): {ppo_rate:.0f} steps/s ({args.steps} steps in "
            f"{ppo_s:.0f} s wall, {ppo_cpu:.0f} s CPU: {1e3 * ppo_cpu / args.steps:.2f} ms CPU "
            f"per step; {inside})"
        )

        agents: dict[str, Agent] = {
            "analytic": AnalyticAgent(tc.controller),
            "policy": PolicyAgent(str(tmp / "run")),
        }
        times = {}
        cpu_times = {}
        for name, agent in agents.items():
            t0, c0 = time.perf_counter(), _cpu()
            run_agents(
                {name: agent},
                protocol,
                "validation",
                limit=args.episodes,
                serial=True,
                progress=False,
            )
            times[name] = (time.perf_counter() - t0) / args.episodes
            cpu_times[name] = (_cpu() - c0) / args.episodes
            print(
                f"benchmark episode, {name}: {times[name]:.2f} s wall, {cpu_times[name]:.2f} s CPU"
            )
    finally:
        shutil.rmtree(tmp, ignore_errors=True)

    seeds = len(config.seeds)
    ckpts = tc.timesteps // tc.checkpoint_every
    val = config.validation_limit or protocol.n_episodes("validation")
    test = config.test_limit or protocol.n_episodes("test")
    candidates = len(config.baselines) + len(config.references)
    cores = args.cores
    budget = 2.5 * 3600

    def project(per_step: float, ep: dict[str, float]) -> dict[str, float]:
        # 3 seeds on 2 cores: the seeds share the cores (cpus_per_seed 0.66), so the total is
        # the work over the cores; a 2-then-1 schedule would take 2 / 1.5 as long.
        out = {
            "train": seeds * tc.timesteps * per_step / cores,
            "curve": (seeds * ckpts * ep["policy"] + candidates * ep["analytic"]) * val / cores,
            "test": (seeds * ep["policy"] + ep["analytic"]) * test / cores,
        }
        out["total"] = sum(out.values())
        return out

    print("load after:", os.getloadavg())
    for label, stages in (
        ("wall time at this load", project(1.0 / ppo_rate, times)),
        ("CPU time (the cores to themselves)", project(ppo_cpu / args.steps, cpu_times)),
    ):
        minutes = {k: round(v / 60, 1) for k, v in stages.items()}
        print(
            f"projection from the {label} [min]: {minutes}; fits 2.5 h: {stages['total'] <= budget}"
        )


if __name__ == "__main__":
    main()
