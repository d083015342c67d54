"""The threaded vector env: bitwise N single envs / SyncVectorEnv, registration, SB3 adapter."""

from __future__ import annotations

from collections.abc import Iterable
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode, SyncVectorEnv

import etsc_gym  # noqa: F401
from etsc_gym.envs.registration import env_specs
from etsc_gym.envs.thread_pool import EnvThreadPool
from etsc_gym.envs.vector import ETSCMarchVectorEnv
from tests.conftest import assert_identical

ENV_ID = "ETSCMarchPush-v0"
#: Short episodes and strong, regular pushes: several falls and truncations in ~100 steps, and
#: the same number of pushes in every episode (SyncVectorEnv cannot batch differing counts).
FAST: dict[str, Any] = {
    "episode_duration": 1.4,
    "push_force": 300.0,
    "push_interval": (0.3, 0.3),
}
N_ENVS = 3
N_STEPS = 90


def _actions(seed: int, n_envs: int, n_steps: int) -> list[np.ndarray]:
    rng = np.random.default_rng(seed)
    return [rng.uniform(-0.5, 0.5, (n_envs, 28)).astype(np.float32) for _ in range(n_steps)]


def _same(a: Any, b: Any) -> None:
    """assert_identical, also through object arrays (final_obs, strings, ragged arrays)."""
    if isinstance(a, np.ndarray) and a.dtype == object:
        assert isinstance(b, np.ndarray) and b.dtype == object and a.shape == b.shape
        for x, y in zip(a, b, strict=True):
            _same(x, y)
    elif isinstance(a, dict):
        assert list(a) == list(b)
        for key in a:
            _same(a[key], b[key])
    elif isinstance(a, (tuple, list)):
        assert type(a) is type(b) and len(a) == len(b)
        for x, y in zip(a, b, strict=True):
            _same(x, y)
    else:
        assert_identical(a, b)


def _info_of(infos: dict[str, Any], i: int) -> dict[str, Any]:
    """Env i's info back out of the vector layout (the keys whose mask is set for it)."""
    out: dict[str, Any] = {}
    for key, value in infos.items():
        if key.startswith("_") or not infos[f"_{key}"][i]:
            continue
        out[key] = _info_of(value, i) if isinstance(value, dict) else value[i]
    return out


def _same_value(vector_value: Any, single_value: Any) -> None:
    if isinstance(single_value, dict):
        assert vector_value.keys() == single_value.keys()
        for key in single_value:
            _same_value(vector_value[key], single_value[key])
    elif isinstance(single_value, np.ndarray):
        assert np.array_equal(vector_value, single_value)
        assert vector_value.dtype == single_value.dtype
    else:
        assert vector_value == single_value or (vector_value != vector_value)  # NaN


def assert_lockstep(vec: Any, singles: list[Any], seed: int, actions: Iterable[np.ndarray]) -> int:
    """Step `vec` and its `singles` in lockstep (next-step autoreset); the number of episode ends.

    `vec` is reset with `seed`, single env i with seed + i; at the reset and after every step
    of `actions` (rows: the envs) the observations, rewards, ends and infos must be identical.
    """
    obs, infos = vec.reset(seed=seed)
    for i, env in enumerate(singles):
        obs_i, info_i = env.reset(seed=seed + i)
        assert_identical(obs[i], obs_i)
        _same_value(_info_of(infos, i), info_i)
    pending = [False] * len(singles)
    reward_i: Any
    ends = 0
    for rows in actions:
        obs, rewards, terminated, truncated, infos = vec.step(rows)
        for i, env in enumerate(singles):
            if pending[i]:
                obs_i, info_i = env.reset()
                reward_i, term_i, trunc_i = 0.0, False, False
            else:
                obs_i, reward_i, term_i, trunc_i, info_i = env.step(rows[i])
            pending[i] = term_i or trunc_i
            ends += pending[i]
            assert_identical(obs[i], obs_i)
            assert (rewards[i], terminated[i], truncated[i]) == (reward_i, term_i, trunc_i)
            _same_value(_info_of(infos, i), info_i)
    return ends


@pytest.mark.parametrize("num_threads", [1, 2])
def test_vector_env_is_n_single_envs_bitwise(num_threads: int) -> None:
    """Observations, rewards, ends and infos are bitwise N separate envs with next-step resets."""
    vec = gym.make_vec(ENV_ID, num_envs=N_ENVS, num_threads=num_threads, **FAST)
    assert isinstance(vec, ETSCMarchVectorEnv) and vec.num_threads == num_threads
    singles = [gym.make(ENV_ID, **FAST) for _ in range(N_ENVS)]
    ends = assert_lockstep(vec, singles, 7, _actions(0, N_ENVS, N_STEPS))
    assert ends >= 3  # the episodes ended and the envs were reset
    vec.close()


@pytest.mark.parametrize(
    ("mode", "num_threads"),
    [(AutoresetMode.NEXT_STEP, 3), (AutoresetMode.SAME_STEP, 2)],
)
def test_vector_env_equals_sync_vector_env(mode: AutoresetMode, num_threads: int) -> None:
    """The same outputs as gymnasium's SyncVectorEnv, arrays, dtypes and info layout bitwise."""
    vec = ETSCMarchVectorEnv(
        N_ENVS,
        num_threads=num_threads,
        autoreset_mode=mode,
        **{**gym.spec(ENV_ID).kwargs, **FAST},
    )
    sync = SyncVectorEnv([lambda: gym.make(ENV_ID, **FAST)] * N_ENVS, autoreset_mode=mode)
    assert vec.metadata["autoreset_mode"] == sync.metadata["autoreset_mode"] == mode
    assert vec.observation_space == sync.observation_space
    assert vec.action_space == sync.action_space
    _same(vec.reset(seed=[3, 1, 4]), sync.reset(seed=[3, 1, 4]))
    ends = 0
    for actions in _actions(1, N_ENVS, 60):
        out, ref = vec.step(actions), sync.step(actions)
        _same(out, ref)
        ends += int(out[2].sum() + out[3].sum())
    assert ends >= 2
    vec.close()
    sync.close()


def test_differing_push_counts_are_batched() -> None:
    """Episodes drawing different numbers of pushes batch (object arrays), as in SyncVectorEnv."""
    vec = gym.make_vec(ENV_ID, num_envs=4)
    sync = gym.make_vec(ENV_ID, num_envs=4, vectorization_mode="sync")
    singles = [gym.make(ENV_ID) for _ in range(4)]
    _, infos = vec.reset(seed=0)
    _, sync_infos = sync.reset(seed=0)
    for key in ("push_start_times", "push_forces"):
        batch = infos["episode_params"][key]
        assert batch.dtype == object
        for i, env in enumerate(singles):
            _, info = env.reset(seed=i)
            _same_value(batch[i], info["episode_params"][key])
            _same_value(sync_infos["episode_params"][key][i], batch[i])
    assert len({len(s) for s in infos["episode_params"]["push_start_times"]}) > 1  # they differ
    vec.close()
    sync.close()


def test_reset_mask_seeds_and_time_limit() -> None:
    """reset_mask resets only its envs; a seed list seeds env i; max_episode_steps truncates."""
    vec: Any = gym.make_vec("ETSCMarch-v0", num_envs=2, max_episode_steps=3, reset_noise_scale=0.05)
    single = gym.make("ETSCMarch-v0", max_episode_steps=3, reset_noise_scale=0.05)
    obs, _ = vec.reset(seed=[5, 9])
    assert_identical(obs[1], single.reset(seed=9)[0])
    zero = np.zeros((2, 28), dtype=np.float32)
    for _ in range(2):
        vec.step(zero)
    last, _, _, truncated, _ = vec.step(zero)
    assert truncated.tolist() == [True, True]
    obs2, infos = vec.reset(seed=[11, 12], options={"reset_mask": np.array([False, True])})
    assert infos["_fell"].tolist() == [False, True]
    assert_identical(obs2[1], single.reset(seed=12)[0])
    assert_identical(obs2[0], last[0])  # env 0 not reset: its last observation
    with pytest.raises(ValueError, match="2 entries"):
        vec.reset(seed=[1, 2, 3])
    with pytest.raises(ValueError, match="reset_mask"):
        vec.reset(options={"reset_mask": np.array([False, False])})
    with pytest.raises(ValueError, match="rows"):
        vec.step(np.zeros((3, 28), dtype=np.float32))
    vec.close()


@pytest.mark.parametrize(
    ("kwargs", "error", "match"),
    [
        ({"num_envs": 0}, ValueError, "num_envs"),
        ({"num_envs": 2.0}, ValueError, "num_envs"),
        ({"num_envs": True}, ValueError, "num_envs"),
        ({"num_envs": 2, "num_threads": 0}, ValueError, "num_threads"),
        ({"num_envs": 2, "num_threads": "2"}, ValueError, "num_threads"),
        ({"num_envs": 1, "autoreset_mode": "later"}, ValueError, "autoreset_mode"),
        ({"num_envs": 1, "max_episode_steps": 0}, ValueError, "max_episode_steps"),
        ({"num_envs": 1, "contrller": "osc"}, TypeError, "contrller"),
        ({"num_envs": 1, "render_mode": "human"}, ValueError, "render_mode"),
        ({"num_envs": 1, "controller": "pid"}, ValueError, "controller"),
    ],
)
def test_bad_arguments_raise(kwargs: dict[str, Any], error: type, match: str) -> None:
    """A bad constructor argument raises an error naming it."""
    with pytest.raises(error, match=match):
        ETSCMarchVectorEnv(**kwargs)


def test_env_error_propagates_and_env_recovers() -> None:
    """A bad action in one env raises the env's ValueError; after a reset the envs step again."""
    vec = ETSCMarchVectorEnv(2, episode_duration=1.4)
    vec.reset(seed=0)
    actions = np.zeros((2, 28), dtype=np.float32)
    actions[1, 3] = np.nan
    with pytest.raises(ValueError, match=r"NaN|finite"):
        vec.step(actions)
    obs, _ = vec.reset(seed=0)
    out = vec.step(np.zeros((2, 28), dtype=np.float32))
    assert_identical(out[0][0], out[0][1])  # the same deterministic task in both envs
    assert np.all(np.isfinite(obs)) and not (out[2].any() or out[3].any())
    vec.close()
    assert vec.closed


def test_registration_and_vectorization_modes() -> None:
    """Every shipped id makes the threaded env by default; sync and async still work alike."""
    for spec in env_specs():
        assert gym.spec(spec["id"]).vector_entry_point == "etsc_gym.envs.vector:ETSCMarchVectorEnv"
    vec = gym.make_vec("ETSCMarch-v0", num_envs=2, vectorization_mode="vector_entry_point")
    assert isinstance(vec, ETSCMarchVectorEnv) and vec.num_envs == 2
    push = gym.make_vec(ENV_ID, num_envs=1)
    assert isinstance(push, ETSCMarchVectorEnv)
    assert push.get_attr("randomization")[0] == gym.make(ENV_ID).get_wrapper_attr("randomization")
    reference = vec.reset(seed=0)[0]
    for mode in ("sync", "async"):
        other = gym.make_vec("ETSCMarch-v0", num_envs=2, vectorization_mode=mode)
        assert not isinstance(other, ETSCMarchVectorEnv)
        assert_identical(other.reset(seed=0)[0], reference)
        other.close()
    push.close()
    vec.close()


def test_thread_pool_maps_in_order() -> None:
    """The pool gives fn(i) in index order for any env and thread count; raises the first error."""
    for num_envs, num_threads in [(1, 1), (5, 2), (4, 4), (3, 8)]:
        pool = EnvThreadPool(num_envs, num_threads)
        assert [i for chunk in pool.chunks for i in chunk] == list(range(num_envs))
        assert pool.map(lambda i: i * i) == [i * i for i in range(num_envs)]

        def fail(i: int) -> int:
            if i >= 1:
                raise KeyError(i)
            return i

        if num_envs > 1:
            with pytest.raises(KeyError) as info:
                pool.map(fail)
            assert info.value.args[0] == 1  # the lowest failing index
        pool.shutdown()
        assert pool.map(lambda i: -i) == [-i for i in range(num_envs)]


# ------------------------------------------------------------------------------ SB3 adapter
def _monitored(kwargs: dict[str, Any], seed: int) -> Any:
    from stable_baselines3.common.monitor import Monitor

    def make() -> gym.Env[Any, Any]:
        env = Monitor(gym.make(ENV_ID, **kwargs))
        env.action_space.seed(seed)
        return env

    return make


def test_threaded_vec_env_equals_dummy_vec_env() -> None:
    """ThreadedVecEnv gives DummyVecEnv's obs, rewards, dones and infos bitwise (SB3 resets)."""
    pytest.importorskip("stable_baselines3")
    from stable_baselines3.common.monitor import Monitor
    from stable_baselines3.common.vec_env import DummyVecEnv

    from etsc_gym.rl.vec_env import ThreadedVecEnv

    fns = [_monitored(FAST, i) for i in range(N_ENVS)]
    with pytest.raises(ValueError, match="num_threads"):
        ThreadedVecEnv(fns, num_threads=0)
    threaded, dummy = ThreadedVecEnv(fns, num_threads=2), DummyVecEnv(fns)
    assert threaded.num_threads == 2
    for vec in (threaded, dummy):
        vec.seed(21)
    assert_identical(threaded.reset(), dummy.reset())
    episodes = 0
    for actions in _actions(2, N_ENVS, N_STEPS):
        obs, rewards, dones, infos = threaded.step(actions)
        obs_d, rewards_d, dones_d, infos_d = dummy.step(actions)
        assert_identical((obs, rewards, dones), (obs_d, rewards_d, dones_d))
        for i, (info, info_d) in enumerate(zip(infos, infos_d, strict=True)):
            assert info.keys() == info_d.keys()
            for key in info:
                if key == "episode":  # Monitor's: its wall-clock "t" differs
                    episodes += 1
                    assert (info[key]["r"], info[key]["l"]) == (info_d[key]["r"], info_d[key]["l"])
                else:
                    _same_value(info[key], info_d[key])
            assert ("terminal_observation" in info) == bool(dones[i])
    assert episodes >= 3
    assert threaded.env_is_wrapped(Monitor) == [True] * N_ENVS
    assert threaded.get_attr("push_force") == [300.0] * N_ENVS
    threaded.set_attr("tag", 2.0, indices=[1])
    assert threaded.get_attr("tag", indices=[1]) == [2.0] and not threaded.has_attr("other")
    assert threaded.env_method("baseline_action", indices=0)[0].shape == (28,)
    threaded.close()
    dummy.close()


def test_train_config_vec_env_and_ppo_on_threads() -> None:
    """TrainConfig.vec_env='threaded' gives a ThreadedVecEnv that PPO trains on; bad names raise."""
    pytest.importorskip("stable_baselines3")
    from stable_baselines3 import PPO

    from etsc_gym.rl.train import TrainConfig, make_vec_env
    from etsc_gym.rl.vec_env import ThreadedVecEnv

    with pytest.raises(ValueError, match="vec_env"):
        TrainConfig(env_id="ETSCMarch-v0", vec_env="threads")
    config = TrainConfig(
        env_id="ETSCMarch-v0", n_envs=2, vec_env="threaded", env_kwargs={"episode_duration": 1.4}
    )
    vec = make_vec_env(config, config.n_envs, seed=0)
    assert isinstance(vec, ThreadedVecEnv)
    model = PPO("MlpPolicy", vec, n_steps=64, batch_size=64, n_epochs=1, seed=0, device="cpu")
    model.learn(256)
    assert model.num_timesteps >= 256
    vec.close()
