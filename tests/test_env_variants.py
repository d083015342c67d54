"""ETSCMarchPush-v0 and the randomization kwargs of ETSCMarchEnv (pushes, masses, friction...)."""

from __future__ import annotations

import copy
import math
import warnings
from typing import Any

import gymnasium as gym
import mujoco
import numpy as np
import pytest

import etsc_gym  # noqa: F401  (registers the environments)
from etsc_gym.envs.march import ETSCMarchEnv
from etsc_gym.sim.randomization import Randomization
from etsc_gym.sim.simulation import MarchSimulation
from tests.conftest import assert_identical

SHORT = 1.4  # [s] the shortest plan
ZERO = np.zeros(28, np.float32)
#: The variant kwargs of ETSCMarchPush-v0 (read from its spec).
PUSH_KWARGS = {
    k: v
    for k, v in gym.spec("ETSCMarchPush-v0").kwargs.items()
    if k
    in (
        "push_force",
        "push_duration",
        "push_interval",
        "touchdown_velocity_range",
        "mass_randomization",
        "friction_range",
        "observation_noise",
    )
}


def _rollout(env: gym.Env, n: int, seed: int) -> list[Any]:
    out: list[Any] = [env.reset(seed=seed)]
    for _ in range(n):
        step = env.step(ZERO)
        out.append(step)
        if step[2] or step[3]:
            break
    return out


def _com_velocity(env: ETSCMarchEnv) -> np.ndarray:
    """The robot's CoM velocity in MuJoCo (computed on a copy of its data)."""
    data = copy.copy(env.sim.data)
    mujoco.mj_subtreeVel(env.sim.model, data)
    return data.subtree_linvel[env.sim.model.body("pelvis").id].copy()


# ------------------------------------------------------------------------------ nominal
def test_defaults_reproduce_nominal_bitwise() -> None:
    """The variant kwargs at their zero setting reproduce ETSCMarch-v0 bitwise."""
    common: dict[str, Any] = {"episode_duration": 2.0, "reset_noise_scale": 0.02}
    nominal = gym.make("ETSCMarch-v0", **common)
    explicit = gym.make(
        "ETSCMarch-v0",
        **common,
        push_force=0.0,
        push_duration=0.1,
        push_interval=(1.0, 2.0),
        touchdown_velocity_range=None,
        mass_randomization=0.0,
        friction_range=None,
        observation_noise=0.0,
    )
    # Degenerate ranges at the nominal values draw, but the episode is still the nominal one.
    degenerate = gym.make(
        "ETSCMarch-v0", **common, touchdown_velocity_range=(-0.5, -0.5), friction_range=[1.0, 1.0]
    )
    first = _rollout(nominal, 60, seed=4)  # through the first swing and touchdown (0.9-1.0 s)
    assert len(first) == 61
    for other in (explicit, degenerate):
        run = _rollout(other, 60, seed=4)
        assert_identical(first, run)
    fresh = MarchSimulation(log=False).model
    for env in (nominal, explicit, degenerate):
        model = env.unwrapped.sim.model  # type: ignore[attr-defined]
        assert np.array_equal(model.body_mass, fresh.body_mass)
        assert np.array_equal(model.geom_friction, fresh.geom_friction)
        assert not env.unwrapped.sim.data.xfrc_applied.any()  # type: ignore[attr-defined]
    params = first[0][1]["episode_params"]
    assert params["touchdown_velocity"] == -0.5 and params["friction"] == 1.0
    assert not (params["mass_scale"] != 1.0).any() and params["push_start_times"] == ()


# ------------------------------------------------------------------------------ checkers
def test_push_env_gymnasium_check_env() -> None:
    """ETSCMarchPush-v0 passes gymnasium's env checker without any warning."""
    from gymnasium.utils.env_checker import check_env

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(
            gym.make("ETSCMarchPush-v0", episode_duration=SHORT).unwrapped, skip_render_check=True
        )
    assert [str(w.message) for w in caught] == []


def test_push_env_sb3_check_env() -> None:
    """ETSCMarchPush-v0 passes stable-baselines3's check_env without any warning."""
    pytest.importorskip("stable_baselines3")
    from stable_baselines3.common.env_checker import check_env

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(gym.make("ETSCMarchPush-v0", episode_duration=SHORT))
    assert [str(w.message) for w in caught] == []


# ------------------------------------------------------------------------------ determinism
def test_seed_determines_episode() -> None:
    """Same seed: identical episode params, observations, rewards; other seed: other params."""
    kwargs = {**PUSH_KWARGS, "push_interval": (0.3, 0.5), "episode_duration": SHORT}
    env = ETSCMarchEnv(**kwargs)
    first = _rollout(env, 40, seed=11)
    assert_identical(first, _rollout(ETSCMarchEnv(**kwargs), 40, seed=11))
    assert_identical(first, _rollout(env, 40, seed=11))  # the same env reset again
    params = first[0][1]["episode_params"]
    assert any(step[4]["push_active"] for step in first[1:])
    # The draws are in effect.
    assert env.sim.march_config.touchdown_velocity == params["touchdown_velocity"]
    assert -0.8 <= params["touchdown_velocity"] <= -0.3
    assert 0.5 <= params["friction"] <= 1.0
    assert env.sim.model.geom_friction[env.sim.model.geom("floor").id, 0] == params["friction"]
    assert_identical(params, env.episode_params)
    other = env.reset(seed=12)[1]["episode_params"]
    for key in ("touchdown_velocity", "friction", "total_mass"):
        assert other[key] != params[key], key
    assert not np.array_equal(other["mass_scale"], params["mass_scale"])
    assert not np.array_equal(other["push_start_times"], params["push_start_times"])


def test_observation_noise() -> None:
    """Observation noise has the given std, spares the plan fields and follows the seed."""
    clean = ETSCMarchEnv()
    noisy = ETSCMarchEnv(observation_noise=0.01)
    obs_clean, _ = clean.reset(seed=3)
    obs_noisy, _ = noisy.reset(seed=3)
    S = ETSCMarchEnv.observation_structure
    diff = (obs_noisy - obs_clean).astype(np.float64)
    plan = np.r_[S["gait_phase"], S["planned_contact"]]
    assert not diff[plan].any()
    free = np.r_[S["task_error"], S["joint_positions"], S["joint_velocities"]]
    assert 0.005 < float(np.std(diff[free])) < 0.02
    # The physics does not see it: same state after a step, other observations.
    a, b = clean.step(ZERO), noisy.step(ZERO)
    assert np.array_equal(clean.sim.data.qpos, noisy.sim.data.qpos) and a[1] == b[1]
    assert not np.array_equal(a[0], b[0])
    assert np.array_equal(obs_noisy, noisy.reset(seed=3)[0])


# ------------------------------------------------------------------------------ masses
def test_masses_restored_at_reset() -> None:
    """Masses are nominal * this episode's factors (never compounded) and nominal again at 0."""
    x = 0.3
    env = ETSCMarchEnv(mass_randomization=x, friction_range=(0.2, 0.4), episode_duration=SHORT)
    fresh = MarchSimulation(log=False).model
    m0 = float(fresh.body_mass.sum())
    model = env.sim.model
    for seed in (0, 1, 2):
        params = env.reset(seed=seed)[1]["episode_params"]
        scale = params["mass_scale"]
        assert scale[0] == 1.0 and np.all((scale >= 1 - x) & (scale <= 1 + x))
        assert np.array_equal(model.body_mass, fresh.body_mass * scale)
        assert np.array_equal(model.body_inertia, fresh.body_inertia * scale[:, None])
        total = float(model.body_mass.sum())
        assert total == params["total_mass"] and (1 - x) * m0 <= total <= (1 + x) * m0
        assert total != pytest.approx(m0, abs=1e-9)
        assert model.body_subtreemass[0] == pytest.approx(total)  # mj_setConst ran
        for _ in range(5):
            env.step(ZERO)
    env.randomization = Randomization()  # the nominal task from the next reset on
    params = env.reset(seed=3)[1]["episode_params"]
    for name in ("body_mass", "body_inertia", "body_subtreemass", "dof_invweight0"):
        assert np.array_equal(getattr(model, name), getattr(fresh, name)), name
    assert np.array_equal(model.geom_friction, fresh.geom_friction)
    assert params["total_mass"] == m0 and params["friction"] == 1.0


# ------------------------------------------------------------------------------ pushes
def test_push_pushes_and_is_cleared() -> None:
    """A push sets the chest's xfrc_applied in its window only, and moves the CoM its way."""
    kwargs: dict[str, Any] = {"episode_duration": SHORT, "control_ticks_per_step": 5}
    env = ETSCMarchEnv(push_force=100.0, push_duration=0.1, push_interval=(0.6, 0.6), **kwargs)
    ref = ETSCMarchEnv(**kwargs)
    params = env.reset(seed=0)[1]["episode_params"]
    ref.reset(seed=0)
    assert np.allclose(params["push_start_times"], [0.6, 1.2])
    force = params["push_forces"][0]
    assert force[2] == 0.0 and 50.0 <= np.linalg.norm(force) <= 100.0
    chest = env.sim.model.body("chest").id
    xfrc = env.sim.data.xfrc_applied

    def in_window(t: float) -> bool:
        return 0.6 - 1e-9 <= t < 0.7 - 1e-9

    seen = 0
    while env.sim.time < 0.9:
        t0 = env.sim.time
        _, _, terminated, _, info = env.step(ZERO)
        ref.step(ZERO)
        assert not terminated
        t = env.sim.time
        # Pushed in the step iff one of its 5 ticks starts in the window.
        assert info["push_active"] == any(in_window(t0 + 0.002 * j) for j in range(5))
        if info["push_active"]:
            assert np.array_equal(info["push_force_vector"], force)
        else:
            assert not info["push_force_vector"].any()
        # Between steps the applied force is that of the current time, cleared after.
        if in_window(t):
            seen += 1
            assert np.array_equal(xfrc[chest], np.r_[force, 0.0, 0.0, 0.0])
        else:
            assert not xfrc.any()
        if abs(t - 0.7) < 1e-6:
            # Impulse F T on 46 kg: ≈ 0.1-0.2 m/s; the controller only partly resists it.
            dv = _com_velocity(env) - _com_velocity(ref)
            along = float(dv @ force) / float(np.linalg.norm(force))
            expected = float(np.linalg.norm(force)) * 0.1 / params["total_mass"]
            assert 0.3 * expected < along < 1.5 * expected, (along, expected)
    assert seen == 10  # the steps ending at 0.60, 0.61, ..., 0.69 s
    assert not ref.sim.data.xfrc_applied.any()


# ------------------------------------------------------------------------------ bad values
@pytest.mark.parametrize(
    ("kwargs", "name"),
    [
        ({"push_force": -1.0}, "push_force"),
        ({"push_force": math.inf}, "push_force"),
        ({"push_force": "80"}, "push_force"),
        ({"push_duration": 0.0}, "push_duration"),
        ({"push_duration": 20.0}, "push_duration"),
        ({"push_interval": (2.0, 1.0)}, "push_interval"),
        ({"push_interval": (0.05, 1.0)}, "push_interval"),  # shorter than push_duration
        ({"push_interval": (1.0,)}, "push_interval"),
        ({"push_interval": "1,2"}, "push_interval"),
        ({"push_interval": (1.0, math.nan)}, "push_interval"),
        ({"touchdown_velocity_range": (-0.3, -0.8)}, "touchdown_velocity_range"),
        ({"touchdown_velocity_range": (-0.5, 0.0)}, "touchdown_velocity_range"),
        ({"touchdown_velocity_range": -0.5}, "touchdown_velocity_range"),
        ({"mass_randomization": 0.5}, "mass_randomization"),
        ({"mass_randomization": -0.1}, "mass_randomization"),
        ({"friction_range": (1.0, 0.5)}, "friction_range"),
        ({"friction_range": (0.0, 1.0)}, "friction_range"),
        ({"friction_range": [0.5, 20.0]}, "friction_range"),
        ({"observation_noise": -0.01}, "observation_noise"),
        ({"observation_noise": math.nan}, "observation_noise"),
    ],
)
def test_bad_variant_kwarg(kwargs: dict[str, Any], name: str) -> None:
    """A bad variant kwarg raises ValueError naming the kwarg, the value and the valid range."""
    with pytest.raises(ValueError, match=name) as exc:
        ETSCMarchEnv(**kwargs)
    msg = str(exc.value)
    assert repr(kwargs[name]) in msg and "must be" in msg and "[" in msg


def test_push_hard_is_push_with_stronger_pushes_on_osc() -> None:
    """ETSCMarchPushHard-v0 is ETSCMarchPush-v0 with pushes up to 105 N and OSC as base."""
    push = dict(gym.spec("ETSCMarchPush-v0").kwargs)
    hard = dict(gym.spec("ETSCMarchPushHard-v0").kwargs)
    assert hard.pop("push_force") == 105.0 and push.pop("push_force") == 80.0
    assert hard.pop("controller") == "osc" and push.pop("controller") == "idc"
    assert hard == push
    env = gym.make("ETSCMarchPushHard-v0")
    _, info = env.reset(seed=0)
    forces = np.linalg.norm(info["episode_params"]["push_forces"], axis=1)
    assert forces.size >= 2  # 6 s of pushes every 1-2 s
    assert np.all((forces >= 52.5 - 1e-9) & (forces <= 105.0 + 1e-9))
    env.close()
