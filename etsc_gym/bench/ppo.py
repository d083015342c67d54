"""The bench's PPO section: SB3 PPO training throughput on ETSCMarch-v0 and on Humanoid-v5.

Both envs train stable-baselines3's PPO with the same network and settings (``MlpPolicy``,
its default [64, 64] networks, ``n_steps`` 2048, ``batch_size`` 64, ``n_epochs`` 10, one env
in a ``DummyVecEnv``, CPU, torch on one thread) for the same number of env steps in this
process, one after the other; the figures are env steps per second of ``model.learn`` (the
rollouts and the updates), wall and CPU time, and the ratio ETSCMarch-v0 / Humanoid-v5.
Needs the ``rl`` extra.

With more than one env (``bench_ppo``'s ``march_threads_2`` run) the envs are the batched
``ETSCMarchVectorEnv`` (one compiled call steps them all) behind SB3's ``VecMonitor`` and the
adapter :class:`etsc_gym.rl.vec_env.GymnasiumVecEnv`, with PPO's ``n_steps`` divided by the
number of envs so that a rollout has as many env steps as the one env's (the same updates per
env step): the ratio ``ppo_threads_vs_1`` is then the env steps/s gained by the threads.

Torch runs on one thread (``torch.set_num_threads(1)``, restored after): with its default of
one thread per core, the small networks' operations wait on each other's threads, and on a
shared machine the figures then swing by several times with the other jobs' load.
"""

from __future__ import annotations

import time
from typing import Any

#: The rl extra's install line (stable-baselines3 and torch).
RL_EXTRA = "pip install torch==2.13.0 && pip install -e '.[rl]'"
#: Env steps each env trains for by default (five rollouts of 2048).
PPO_STEPS = 10240
#: The figures of :func:`bench_ppo`, before their env's suffix.
PPO_KEYS = ("ppo_sps_wall", "ppo_sps_cpu")
#: The envs: (key suffix, Gymnasium id, make kwargs, number of envs).
PPO_ENVS: tuple[tuple[str, str, dict[str, Any], int], ...] = (
    ("march_native", "ETSCMarch-v0", {"backend": "native"}, 1),
    ("humanoid_v5", "Humanoid-v5", {}, 1),
    ("march_threads_2", "ETSCMarch-v0", {"backend": "native"}, 2),
)


def _train(
    env_id: str,
    kwargs: dict[str, Any],
    n_steps: int,
    rollout: int,
    batch: int,
    epochs: int,
    n_envs: int = 1,
) -> dict[str, float]:
    """Steps/s (wall, CPU) of PPO learning `n_steps` env steps on `n_envs` envs of `env_id`."""
    import gymnasium
    import torch
    from gymnasium.vector import AutoresetMode
    from stable_baselines3 import PPO
    from stable_baselines3.common.monitor import Monitor
    from stable_baselines3.common.vec_env import DummyVecEnv, VecEnv, VecMonitor

    from etsc_gym.envs.registration import register_envs
    from etsc_gym.envs.vector import ETSCMarchVectorEnv
    from etsc_gym.rl.vec_env import GymnasiumVecEnv

    register_envs()

    def make() -> Any:
        return Monitor(gymnasium.make(env_id, **kwargs))

    vec: VecEnv
    if n_envs == 1:
        vec = DummyVecEnv([make])
    else:
        spec_kwargs = {**gymnasium.spec(env_id).kwargs, **kwargs}
        envs = ETSCMarchVectorEnv(n_envs, autoreset_mode=AutoresetMode.SAME_STEP, **spec_kwargs)
        vec = VecMonitor(GymnasiumVecEnv(envs))
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        model = PPO(
            "MlpPolicy",
            vec,
            n_steps=max(1, rollout // n_envs),
            batch_size=batch,
            n_epochs=epochs,
            seed=0,
            device="cpu",
            verbose=0,
        )
        wall0, cpu0 = time.perf_counter_ns(), time.process_time_ns()
        model.learn(total_timesteps=n_steps)
        wall, cpu = time.perf_counter_ns() - wall0, time.process_time_ns() - cpu0
        steps = int(model.num_timesteps)
    finally:
        torch.set_num_threads(threads)
        vec.close()
    return {"ppo_sps_wall": steps / (wall * 1e-9), "ppo_sps_cpu": steps / (cpu * 1e-9)}


def bench_ppo(
    n_steps: int = PPO_STEPS, rollout: int = 2048, batch: int = 64, epochs: int = 10
) -> dict[str, Any]:
    """SB3 PPO training env steps/s on ETSCMarch-v0 (native, 1 and 2 envs) and Humanoid-v5.

    Keys ``ppo_sps_wall_<env>`` and ``ppo_sps_cpu_<env>`` for ``march_native``,
    ``humanoid_v5`` and ``march_threads_2`` (2 envs in the batched vector env, 2 threads),
    ``ppo_steps``, ``ppo_vs_humanoid`` (the wall ratio of the 1-env runs) and
    ``ppo_threads_vs_1`` (the wall ratio of the 2-env march run to the 1-env one). Without
    stable-baselines3 every figure says which extra to install; an env that cannot be made
    says why.

    Args:
        n_steps: env steps each env trains for (rounded up to whole rollouts by SB3).
        rollout: PPO's ``n_steps``, env steps per rollout (smaller ones are for tests).
        batch: PPO's ``batch_size``.
        epochs: PPO's ``n_epochs``.
    """
    for name, value in (("n_steps", n_steps), ("rollout", rollout), ("batch", batch)):
        if isinstance(value, bool) or not isinstance(value, int) or value < 1:
            raise ValueError(f"{name} must be an int >= 1, got {value!r}")
    if isinstance(epochs, bool) or not isinstance(epochs, int) or epochs < 1:
        raise ValueError(f"epochs must be an int >= 1, got {epochs!r}")
    keys = [f"{key}_{tag}" for tag, _, _, _ in PPO_ENVS for key in PPO_KEYS]
    keys += ["ppo_vs_humanoid", "ppo_threads_vs_1"]
    out: dict[str, Any] = {"ppo_steps": n_steps}
    try:
        import stable_baselines3  # noqa: F401
    except ImportError as exc:
        why = f"unavailable: needs the rl extra (no module {exc.name!r}): {RL_EXTRA}"
        out.update({key: why for key in keys})
        return out
    for tag, env_id, kwargs, n_envs in PPO_ENVS:
        try:
            figures: dict[str, Any] = _train(
                env_id, kwargs, n_steps, rollout, batch, epochs, n_envs
            )
        except Exception as exc:  # e.g. Humanoid-v5 without gymnasium[mujoco]
            figures = {key: f"unavailable: {env_id}: {exc}" for key in PPO_KEYS}
        out.update({f"{key}_{tag}": value for key, value in figures.items()})
    march, humanoid = out["ppo_sps_wall_march_native"], out["ppo_sps_wall_humanoid_v5"]
    if isinstance(march, float) and isinstance(humanoid, float):
        out["ppo_vs_humanoid"] = march / humanoid
    else:
        out["ppo_vs_humanoid"] = "unavailable: a PPO run above did not run"
    threads = out["ppo_sps_wall_march_threads_2"]
    if isinstance(march, float) and isinstance(threads, float):
        out["ppo_threads_vs_1"] = threads / march
    else:
        out["ppo_threads_vs_1"] = "unavailable: a PPO run above did not run"
    return out
