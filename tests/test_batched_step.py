"""The batched vector step (one compiled call per vector step) is N single envs, bitwise."""

from __future__ import annotations

import warnings
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode

import etsc_gym  # noqa: F401
from etsc_gym.control.native import native_available
from etsc_gym.envs.vector import ETSCMarchVectorEnv
from etsc_gym.robots import has_example_robot_data
from tests.conftest import assert_identical
from tests.test_vector_env import _same, _same_value, assert_lockstep

pytestmark = pytest.mark.skipif(not native_available()[0], reason="needs etsc_gym._native")

#: Short episodes: several ends (falls, truncations) and resets in a few dozen steps.
SHORT: dict[str, Any] = {"episode_duration": 1.4}
PUSHED: dict[str, Any] = {**SHORT, "push_force": 300.0, "push_interval": (0.3, 0.3)}

#: (id, kwargs, action scale, steps): every action mode, the push envs (observation noise,
#: randomization), the reward and failure options, a TimeLimit and the described robots.
CASES: dict[str, tuple[str, dict[str, Any], float, int]] = {
    "residual": ("ETSCMarch-v0", SHORT, 0.5, 90),
    "gains": ("ETSCMarch-v0", SHORT, 1.0, 80),
    "select": ("ETSCMarch-v0", {**SHORT, "action_mode": "select"}, 1.0, 80),
    "push": ("ETSCMarchPush-v0", PUSHED, 0.5, 90),
    "push_hard_osc": ("ETSCMarchPushHard-v0", {**PUSHED, "controller": "osc"}, 0.5, 60),
    "options": (
        "ETSCMarch-v0",
        {
            **SHORT,
            "fall_penalty": 3.0,
            "penalty_form": "linear",
            "on_qp_failure": "terminate",
            "actuator_time_constant": 0.004,
            "reset_noise_scale": 0.05,
        },
        0.8,
        60,
    ),
    "time_limit": ("ETSCMarch-v0", {"max_episode_steps": 7, "controller": "kdc"}, 0.3, 30),
    "g1": ("ETSCMarchG1Push-v0", {**SHORT, "push_interval": (0.3, 0.3)}, 0.5, 40),
    "talos": ("ETSCMarchTalos-v0", {"max_episode_steps": 10}, 0.3, 25),
}
ROBOT_CASES = ("g1", "talos")


def _make_vec(env_id: str, kwargs: dict[str, Any], n: int, **vector: Any) -> Any:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # a described robot's notice
        return gym.make_vec(env_id, num_envs=n, **kwargs, **vector)


def _make(env_id: str, kwargs: dict[str, Any]) -> Any:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        return gym.make(env_id, **kwargs)


@pytest.mark.parametrize("case", list(CASES))
def test_batched_step_is_n_single_envs_bitwise(case: str) -> None:
    """At every step, across resets: obs, rewards, ends and every info value bitwise N envs."""
    if case in ROBOT_CASES and not has_example_robot_data():
        pytest.skip("G1 and Talos need the robots extra")
    env_id, kwargs, scale, n_steps = CASES[case]
    n = 3
    vec = _make_vec(env_id, kwargs, n, num_threads=2)
    assert isinstance(vec, ETSCMarchVectorEnv) and vec.batched, vec.batch_reason
    singles = [_make(env_id, kwargs) for _ in range(n)]
    rng = np.random.default_rng(5)
    dim = int(np.prod(vec.single_action_space.shape or (0,)))
    actions = (rng.uniform(-scale, scale, (n, dim)).astype(np.float32) for _ in range(n_steps))
    ends = assert_lockstep(vec, singles, 11, actions)
    assert ends >= 2, "the episodes must end and the envs reset"
    # The Python envs are brought up to the batch's state before they are read.
    assert vec.get_attr("_steps") == tuple(env.unwrapped._steps for env in singles)
    kinds = tuple(env.unwrapped.sim.controller_kind for env in singles)
    assert tuple(c.kind for c in vec.get_attr("active_controller")) == kinds
    vec.close()


@pytest.mark.parametrize("mode", [AutoresetMode.SAME_STEP, AutoresetMode.DISABLED])
def test_batched_autoreset_modes_equal_the_per_env_path(mode: AutoresetMode) -> None:
    """same_step and disabled autoreset: the batched step's outputs are the per-env path's."""
    kwargs = {**PUSHED, "push_force": 400.0}
    batched = ETSCMarchVectorEnv(2, autoreset_mode=mode, **kwargs)
    threads = ETSCMarchVectorEnv(2, autoreset_mode=mode, batched=False, **kwargs)
    assert batched.batched and not threads.batched and threads.batch_reason == "batched=False"
    assert_identical(batched.reset(seed=2), threads.reset(seed=2))
    rng = np.random.default_rng(0)
    ends = 0
    for _ in range(70):
        actions = rng.uniform(-0.5, 0.5, (2, 28)).astype(np.float32)
        out, ref = batched.step(actions), threads.step(actions)
        _same(out, ref)
        ended = np.logical_or(out[2], out[3])
        ends += int(ended.sum())
        if mode == AutoresetMode.DISABLED and ended.any():
            options = {"reset_mask": ended}
            _same(batched.reset(options=options), threads.reset(options=options))
    assert ends >= 2
    batched.close()
    threads.close()


def test_unsupported_configurations_fall_back_and_say_why() -> None:
    """A configuration the batch cannot step runs the per-env path, batched False, with why."""
    for kwargs, reason in (
        ({"backend": "python"}, "backend"),
        ({"observation_history": 2}, "observation_history"),
        ({"action_delay_ticks": 2}, "delays"),
        ({"com_penalty_weight": 1.0}, "com_penalty_weight"),
    ):
        vec = ETSCMarchVectorEnv(2, **SHORT, **kwargs)
        assert not vec.batched and reason in vec.batch_reason
        with pytest.raises(ValueError, match=reason):
            ETSCMarchVectorEnv(2, batched=True, **SHORT, **kwargs)
        vec.close()
    with pytest.raises(ValueError, match="batched must be"):
        ETSCMarchVectorEnv(1, batched="yes")  # type: ignore[arg-type]
    # set_attr making a configuration unsupported switches to the per-env path, state intact.
    vec = ETSCMarchVectorEnv(2, **SHORT)
    single = ETSCMarchVectorEnv(2, batched=False, **SHORT)
    zero = np.zeros((2, 28), dtype=np.float32)
    for v in (vec, single):
        v.reset(seed=0)
        for _ in range(3):
            v.step(zero)
    with pytest.warns(UserWarning, match="not batched"):
        vec.set_attr("observation_history", 2)
    single.set_attr("observation_history", 2)
    assert not vec.batched and "observation_history" in vec.batch_reason
    vec.set_attr("observation_history", 1)
    single.set_attr("observation_history", 1)
    assert_identical(vec.step(zero)[:4], single.step(zero)[:4])
    vec.close()
    single.close()


def test_failed_env_step_is_reported_and_the_batch_goes_on() -> None:
    """A C++ failure in one env's step ends that env (counted, warned); the others step on."""
    vec = ETSCMarchVectorEnv(2, **SHORT)
    ref = ETSCMarchVectorEnv(2, batched=False, **SHORT)
    vec.reset(seed=0)
    ref.reset(seed=0)
    zero = np.zeros((2, 28), dtype=np.float32)
    assert vec._batched is not None
    batch = vec._batched._batch
    plan = vec._batched.bases[1].sim._plan
    assert plan is not None
    # A plan table whose rows are far ahead of the env's tick: its step raises in C++.
    batch.set_plan(
        1,
        plan.times,
        plan.flat,
        plan.planned,
        np.ascontiguousarray(plan.foot_positions),
        plan.push,
        plan.push_on,
        np.ascontiguousarray(plan.gait_phase),
        10**6,
    )
    with pytest.warns(UserWarning, match="env 1's batched step failed"):
        obs, rewards, terminated, truncated, _ = vec.step(zero)
    expected = ref.step(zero)
    assert batch.failures == 1
    assert terminated.tolist() == [False, True] and not truncated.any()
    assert_identical(obs[0], expected[0][0])
    assert rewards[0] == expected[1][0] and rewards[1] == 0.0
    obs, _, terminated, _, _ = vec.step(zero)  # env 1 is reset (next-step autoreset)
    assert not terminated.any() and np.isfinite(obs).all()
    vec.close()
    ref.close()


def test_batch_binding_rejects_misuse_with_clear_errors() -> None:
    """Bad shapes, dtypes, indices, NaN actions and unset envs raise errors naming the problem."""
    from etsc_gym.control.native import native_module

    mod = native_module()
    batch = mod.BatchStepper(2, 2)
    assert (batch.num_envs, batch.num_threads) == (2, 2)
    n_f, n_i, n_b = (len(mod.BATCH_INFO_FLOAT), len(mod.BATCH_INFO_INT), len(mod.BATCH_INFO_BOOL))

    def outputs(n: int = 2, dim: int = 112) -> list[np.ndarray]:
        return [
            np.zeros((n, dim), np.float32),
            np.zeros(n),
            np.zeros(n, bool),
            np.zeros(n, bool),
            np.zeros((n_f, n)),
            np.zeros((n_i, n), np.int64),
            np.zeros((n_b, n), bool),
            np.zeros((n, 3)),
            np.zeros((n, 10)),
            np.zeros(n, np.int32),
        ]

    with pytest.raises(ValueError, match="no configuration or plan"):
        batch.step(np.zeros((2, 28)), np.zeros(2, bool), *outputs(), None)
    with pytest.raises(ValueError, match="env index"):
        batch.state(5)
    vec = ETSCMarchVectorEnv(2, **SHORT)
    vec.reset(seed=0)
    assert vec._batched is not None
    batch = vec._batched._batch
    bad_obs = outputs()
    bad_obs[0] = np.zeros((2, 111), np.float32)
    with pytest.raises(ValueError, match="obs must have shape"):
        batch.step(np.zeros((2, 28)), np.zeros(2, bool), *bad_obs, None)
    wrong_dtype = outputs()
    wrong_dtype[0] = np.zeros((2, 112))  # float64 observations: not converted
    with pytest.raises(TypeError):
        batch.step(np.zeros((2, 28)), np.zeros(2, bool), *wrong_dtype, None)
    with pytest.raises(ValueError, match=r"actions must have shape \(2, 28\)"):
        batch.step(np.zeros((2, 27)), np.zeros(2, bool), *outputs(), None)
    with pytest.raises(ValueError, match="noise must be finite"):
        batch.step(np.zeros((2, 28)), np.zeros(2, bool), *outputs(), np.full((2, 112), np.nan))
    plan = vec._batched.bases[0].sim._plan
    assert plan is not None
    arrays = [plan.times, plan.flat, plan.planned, np.ascontiguousarray(plan.foot_positions)]
    arrays += [plan.push, plan.push_on, np.ascontiguousarray(plan.gait_phase)]
    for k, name in ((1, "refs"), (3, "feet"), (4, "push")):  # a value in the last row
        bad = list(arrays)
        bad[k] = arrays[k].copy()
        bad[k].reshape(len(plan.times), -1)[-1, -1] = np.inf
        with pytest.raises(ValueError, match=f"{name} must be finite"):
            batch.set_plan(0, *bad, plan.tick0)
    actions = np.zeros((2, 28), dtype=np.float32)
    actions[1, 4] = np.inf
    with pytest.raises(ValueError, match=r"env 1 has non-finite values .* \[4\]"):
        vec.step(actions)
    with pytest.raises(ValueError, match="num_envs=2 rows"):
        vec.step(np.zeros((3, 28), dtype=np.float32))
    with pytest.raises(ValueError, match="dtype"):
        vec.step(np.zeros((2, 28), dtype=bool))
    assert not vec.step(np.zeros((2, 28), dtype=np.float32))[2].any()  # nothing was changed
    vec.close()


def test_sb3_adapter_equals_dummy_vec_env_and_trains() -> None:
    """GymnasiumVecEnv over the batched env gives DummyVecEnv's results; PPO trains on it."""
    pytest.importorskip("stable_baselines3")
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import DummyVecEnv, VecMonitor

    from etsc_gym.rl.vec_env import GymnasiumVecEnv

    kwargs = {**PUSHED, "push_force": 400.0}
    with pytest.raises(ValueError, match="SAME_STEP"):
        GymnasiumVecEnv(ETSCMarchVectorEnv(2, **kwargs))
    spec = {**gym.spec("ETSCMarchPush-v0").kwargs, **kwargs}
    adapter = GymnasiumVecEnv(ETSCMarchVectorEnv(2, autoreset_mode=AutoresetMode.SAME_STEP, **spec))
    dummy = DummyVecEnv([lambda: _make("ETSCMarchPush-v0", kwargs)] * 2)
    for vec in (adapter, dummy):
        vec.seed(4)
    assert_identical(adapter.reset(), dummy.reset())
    rng = np.random.default_rng(1)
    dones_seen = 0
    for _ in range(60):
        actions = rng.uniform(-0.5, 0.5, (2, 28)).astype(np.float32)
        adapter.step_async(actions)
        obs, rewards, dones, infos = adapter.step_wait()
        obs_d, rewards_d, dones_d, infos_d = dummy.step(actions)
        assert_identical((obs, rewards, dones), (obs_d, rewards_d, dones_d))
        for info, info_d in zip(infos, infos_d, strict=True):
            assert info.keys() == info_d.keys()
            for key in info:
                _same_value(info[key], info_d[key])
        dones_seen += int(dones.sum())
    assert dones_seen >= 2
    assert adapter.get_attr("push_force") == [400.0, 400.0]
    adapter.close()
    dummy.close()
    monitored = VecMonitor(
        GymnasiumVecEnv(ETSCMarchVectorEnv(2, autoreset_mode=AutoresetMode.SAME_STEP, **SHORT))
    )
    model = PPO("MlpPolicy", monitored, n_steps=32, batch_size=32, n_epochs=1, seed=0, device="cpu")
    model.learn(128)
    assert model.num_timesteps >= 128
    monitored.close()
