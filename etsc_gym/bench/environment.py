"""The bench's environment sections: env steps/s and memory, raw MuJoCo, Humanoid-v5, import."""

from __future__ import annotations

import statistics
import time
from typing import Any

from etsc_gym.bench.timing import rss_mb, run_python, run_python_together


def make_march_env(backend: str | None = None, robot: str = "humanoid") -> Any:
    """``gymnasium.make("ETSCMarch-v0", backend=..., robot=...)``, registering the envs first.

    Picklable for worker processes (with ``functools.partial`` for the backend).
    """
    import gymnasium

    from etsc_gym.envs.registration import register_envs

    register_envs()
    return gymnasium.make("ETSCMarch-v0", backend=backend, robot=robot)


def env_probe(
    n_steps: int, n_timed: int, backend: str = "python", robot: str = "humanoid"
) -> dict[str, float]:
    """In this process: one env's steps/s over `n_timed` steps, RSS after `n_steps` steps."""
    import numpy as np

    env = make_march_env(backend, robot)
    env.reset(seed=0)
    action = np.zeros(env.action_space.shape, dtype=env.action_space.dtype)

    def step() -> None:
        _, _, terminated, truncated, _ = env.step(action)
        if terminated or truncated:
            env.reset()

    step()  # first step outside the timing
    t0 = time.perf_counter_ns()
    for _ in range(n_timed):
        step()
    wall = (time.perf_counter_ns() - t0) * 1e-9
    for _ in range(max(0, n_steps - n_timed - 1)):
        step()
    rss, peak = rss_mb()
    env.close()
    return {"env_sps_1": n_timed / wall, "env_rss_mb": rss, "env_rss_peak_mb": peak}


def bench_env(
    n_steps: int, n_timed: int, n_vec_steps: int, backend: str = "python"
) -> dict[str, Any]:
    """Env steps/s: 1 env, 2 in SubprocVecEnv, 2 env processes at once; ratios; RSS.

    Keys end in ``_native`` for the native backend (none for Python). The two independent
    processes (``env_sps_2proc``) show what the cores give without SubprocVecEnv's per-step
    round trip between processes.
    """
    import functools

    tag = "" if backend == "python" else f"_{backend}"
    keys = ("env_sps_1", "env_sps_subproc_2", "env_sps_ratio", "env_rss_mb", "env_rss_peak_mb")
    out: dict[str, Any] = {}
    try:
        probe = run_python(
            "import json; from etsc_gym.bench.environment import env_probe; "
            f"print(json.dumps(env_probe({n_steps}, {n_timed}, {backend!r})))"
        )
    except Exception as exc:  # the env module (or the native one) may not be importable
        return {f"{key}{tag}": f"unavailable: {exc}" for key in keys}
    out.update({f"{key}{tag}": value for key, value in probe.items()})
    try:
        code = (
            "import json; from etsc_gym.bench.environment import env_probe; "
            f"print(json.dumps(env_probe({n_timed + 1}, {n_timed}, {backend!r})))"
        )
        pair = run_python_together(code, 2)
        out[f"env_sps_2proc{tag}"] = sum(float(p["env_sps_1"]) for p in pair)
        out[f"env_sps_2proc_ratio{tag}"] = out[f"env_sps_2proc{tag}"] / out[f"env_sps_1{tag}"]
    except Exception as exc:
        out[f"env_sps_2proc{tag}"] = out[f"env_sps_2proc_ratio{tag}"] = f"unavailable: {exc}"
    try:
        import numpy as np
        from stable_baselines3.common.vec_env import SubprocVecEnv

        make = functools.partial(make_march_env, backend)
        vec = SubprocVecEnv([make, make])
        try:
            vec.reset()
            shape = tuple(vec.action_space.shape or ())
            actions = np.zeros((2, *shape), dtype=vec.action_space.dtype)
            vec.step(actions)
            t0 = time.perf_counter_ns()
            for _ in range(n_vec_steps):
                vec.step(actions)  # SubprocVecEnv resets finished envs itself
            wall = (time.perf_counter_ns() - t0) * 1e-9
        finally:
            vec.close()
        out[f"env_sps_subproc_2{tag}"] = 2 * n_vec_steps / wall
        out[f"env_sps_ratio{tag}"] = out[f"env_sps_subproc_2{tag}"] / out[f"env_sps_1{tag}"]
    except ImportError as exc:  # SubprocVecEnv is stable-baselines3's: the rl extra
        out[f"env_sps_subproc_2{tag}"] = out[f"env_sps_ratio{tag}"] = (
            f"unavailable: needs the rl extra (no module {exc.name!r}): "
            "pip install torch==2.13.0 && pip install -e '.[rl]'"
        )
    except Exception as exc:
        out[f"env_sps_subproc_2{tag}"] = out[f"env_sps_ratio{tag}"] = f"unavailable: {exc}"
    return out


def bench_mujoco_raw(n_steps: int) -> dict[str, float]:
    """Raw ``mj_step`` of the robot's MJCF [steps/s], zero control, reset to standing each 200."""
    import mujoco
    import numpy as np

    from etsc_gym.dynamics.coordinates import pin_to_mj
    from etsc_gym.model.paths import mjcf_path
    from etsc_gym.model.robot import load_robot

    robot = load_robot()
    model = mujoco.MjModel.from_xml_path(str(mjcf_path()))
    data = mujoco.MjData(model)
    qpos, qvel = pin_to_mj(robot.q_stand, np.zeros(robot.nv))
    total = 0
    for _ in range(max(1, n_steps // 200)):
        mujoco.mj_resetData(model, data)
        data.qpos[:], data.qvel[:] = qpos, qvel
        mujoco.mj_forward(model, data)
        t0 = time.perf_counter_ns()
        for _ in range(200):
            mujoco.mj_step(model, data)
        total += time.perf_counter_ns() - t0
    return {"mujoco_raw_sps": 200 * max(1, n_steps // 200) / (total * 1e-9)}


def bench_humanoid_v5(n_steps: int) -> dict[str, Any]:
    """Gymnasium's ``Humanoid-v5`` with random actions [env steps/s]."""
    try:
        import gymnasium

        env = gymnasium.make("Humanoid-v5")
        env.reset(seed=0)
        env.action_space.seed(0)
        actions = [env.action_space.sample() for _ in range(n_steps)]
        t0 = time.perf_counter_ns()
        for a in actions:
            _, _, terminated, truncated, _ = env.step(a)
            if terminated or truncated:
                env.reset()
        wall = (time.perf_counter_ns() - t0) * 1e-9
        env.close()
        return {"humanoid_v5_sps": n_steps / wall}
    except Exception as exc:
        return {"humanoid_v5_sps": f"unavailable: {exc}"}


def bench_import(repeats: int) -> dict[str, Any]:
    """``import etsc_gym`` in fresh interpreters: min and median time [s]; was torch imported."""
    code = (
        "import json, sys, time; t = time.perf_counter(); import etsc_gym; "
        "dt = time.perf_counter() - t; "
        "print(json.dumps({'t': dt, 'torch': 'torch' in sys.modules}))"
    )
    times: list[float] = []
    torch = False
    for _ in range(repeats):
        res = run_python(code, timeout=120.0)
        times.append(float(res["t"]))
        torch = torch or bool(res["torch"])
    return {
        "import_time_s": statistics.median(times),
        "import_time_min_s": min(times),
        "import_pulls_torch": torch,
    }
