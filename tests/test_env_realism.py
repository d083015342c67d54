"""Hardware realism of the env: delays, observation history, actuator model, QP failure policy.

Each delay property is checked against an independent construction: the same env at one tick
per step, without delays, fed the actions at the ticks where the delayed env applies them.
"""

from __future__ import annotations

import copy
import itertools
import math
from typing import Any

import gymnasium
import mujoco
import numpy as np
import pytest

from etsc_gym.control.config import ControllerConfig
from etsc_gym.control.controller import WholeBodyController
from etsc_gym.control.native import NativeController
from etsc_gym.control.qp import ContactQP
from etsc_gym.control.qp.config import ContactQPConfig
from etsc_gym.envs.march import ETSCMarchEnv
from etsc_gym.envs.march.latency import DelayLine, StepSchedule
from etsc_gym.envs.march.spaces import OBSERVATION_STRUCTURE, RESIDUAL_SCALES
from etsc_gym.model import Robot
from etsc_gym.model.paths import mjcf_path
from etsc_gym.sim.actuators import hold_torque, load_model
from etsc_gym.sim.simulation import MarchSimulation, SimConfig
from tests.conftest import random_state

BACKENDS = ("python", "native")
HEALTH_KEYS = (
    "qp_status",
    "qp_failed",
    "qp_fallbacks",
    "qp_iterations",
    "qp_kkt_residual",
    "task_jacobian_sigma_min",
    "torque_saturation_frac",
    "torque_over_limit_max",
)
#: KKT residual of a solved contact QP (scaled units, force / 100 N): round-off only.
KKT_TOL = 1e-7


def _actions(env: ETSCMarchEnv, steps: int, seed: int, scale: float = 0.5) -> list[np.ndarray]:
    rng = np.random.default_rng(seed)
    dim = env._action_shape[0]
    return [(scale * rng.uniform(-1, 1, dim)).astype(np.float32) for _ in range(steps)]


def _tick_reference(
    mode: str, actions: list[np.ndarray], n: int, delay: int, ticks: int, obs_delay: int = 0
) -> tuple[list[np.ndarray], list[np.ndarray]]:
    """qpos after each tick and the observation at each tick of a 1-tick, undelayed env.

    The action of tick t is a_j with j the last step whose action is due, j n + delay <= t
    (the baseline action before the first).
    """
    ref = ETSCMarchEnv(action_mode=mode, control_ticks_per_step=1)
    obs0, _ = ref.reset(seed=0)
    base = ref.baseline_action()
    qpos, observations = [], [obs0]
    for t in range(ticks):
        due = [j for j in range(len(actions)) if j * n + delay <= t]
        obs, *_ = ref.step(actions[due[-1]] if due else base)
        qpos.append(ref.sim.data.qpos.copy())
        observations.append(obs)
    return qpos, observations


# --------------------------------------------------------------------------------------------
# The split of a step
# --------------------------------------------------------------------------------------------
@pytest.mark.parametrize("backend", BACKENDS)
def test_split_run_ticks_equals_one_call(backend: str) -> None:
    """run_ticks(d) then run_ticks(n - d) with one residual is bitwise one run_ticks(n)."""
    rng = np.random.default_rng(1)
    residual = 0.5 * RESIDUAL_SCALES * rng.uniform(-1, 1, RESIDUAL_SCALES.size)
    sims = [MarchSimulation(log=False, backend=backend) for _ in range(2)]
    n = 10
    for _ in range(3):
        d = int(rng.integers(1, n))
        one = sims[0].run_ticks(n, residual)
        parts = [sims[1].run_ticks(d, residual), sims[1].run_ticks(n - d, residual)]
        assert np.array_equal(one.rows, np.concatenate([p.rows for p in parts]))
        assert np.array_equal(sims[0].data.qpos, sims[1].data.qpos)
        assert np.array_equal(sims[0].data.qvel, sims[1].data.qvel)


def test_schedule_segments_cover_the_step() -> None:
    """The segments tile [0, n) and cut at the action and observation offsets."""
    rng = np.random.default_rng(2)
    for _ in range(200):
        n = int(rng.integers(1, 12))
        da, do = (int(x) for x in rng.integers(0, 40, 2))
        s = StepSchedule(n, da, do)
        segs = s.segments()
        assert segs[0][0] == 0 and segs[-1][1] == n
        assert all(a[1] == b[0] for a, b in itertools.pairwise(segs))
        starts = {lo for lo, _ in segs}
        stops = {hi for _, hi in segs}
        assert s.action_offset in starts and s.observation_offset in stops
        assert 0 < s.observation_offset <= n
        assert s.action_steps * n + s.action_offset == da
        assert (s.observation_steps + 1) * n - s.observation_offset == do


def test_delay_line_returns_the_item_k_pushes_back() -> None:
    """DelayLine(k) returns the initial value k times, then each item k pushes later."""
    for k in range(4):
        line = DelayLine(k, -1)
        got = [line.push(i) for i in range(10)]
        assert got == [-1] * k + list(range(10 - k))


# --------------------------------------------------------------------------------------------
# Zero settings: today's env
# --------------------------------------------------------------------------------------------
def test_zero_settings_are_the_plain_simulation() -> None:
    """With no delay, history 1 and no lag, each step is run_ticks(n) with its own action."""
    env = ETSCMarchEnv(
        action_delay_ticks=0,
        observation_delay_ticks=0,
        observation_history=1,
        actuator_time_constant=0.0,
        on_qp_failure="hold_last",
    )
    env.reset(seed=0)
    sim = MarchSimulation(log=False)
    assert env.sim.model.na == 0 and env.observation_space.shape == (112,)
    assert env.observation_structure == OBSERVATION_STRUCTURE
    for a in _actions(env, 6, seed=3):
        env.step(a)
        sim.run_ticks(10, RESIDUAL_SCALES * a.astype(np.float64))
        assert np.array_equal(env.sim.data.qpos, sim.data.qpos)
        assert np.array_equal(env.sim.data.qvel, sim.data.qvel)


def test_segmented_path_with_zero_delays_is_the_plain_path() -> None:
    """Forced through the segmented step, zero delays give bitwise the plain step."""
    plain = ETSCMarchEnv(observation_noise=0.01)
    forced = ETSCMarchEnv(observation_noise=0.01)
    forced._schedule = _AlwaysDelayed(10, 0, 0)
    for env in (plain, forced):
        env.reset(seed=4)
    for a in _actions(plain, 5, seed=4):
        o1, r1, *_ = plain.step(a)
        o2, r2, *_ = forced.step(a)
        assert np.array_equal(o1, o2) and r1 == r2


class _AlwaysDelayed(StepSchedule):
    @property
    def delayed(self) -> bool:
        return True


# --------------------------------------------------------------------------------------------
# Delays
# --------------------------------------------------------------------------------------------
@pytest.mark.parametrize(("mode", "seed"), [("residual", 0), ("residual", 1), ("gains", 2)])
def test_action_delay_is_the_actions_later(mode: str, seed: int) -> None:
    """A delay of d ticks gives bitwise the undelayed env fed each action d ticks later."""
    rng = np.random.default_rng(seed)
    n = int(rng.integers(2, 6))
    d = int(rng.integers(1, 3 * n))
    steps = 5
    env = ETSCMarchEnv(action_mode=mode, control_ticks_per_step=n, action_delay_ticks=d)
    env.reset(seed=0)
    actions = _actions(env, steps, seed)
    qpos_ref, _ = _tick_reference(mode, actions, n, d, steps * n)
    for k, a in enumerate(actions):
        env.step(a)
        assert np.array_equal(env.sim.data.qpos, qpos_ref[(k + 1) * n - 1]), (n, d, k)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_observation_delay_returns_the_past_tick(seed: int) -> None:
    """A delay of d ticks returns bitwise the observation of the tick d ticks before the end."""
    rng = np.random.default_rng(10 + seed)
    n = int(rng.integers(2, 6))
    do = int(rng.integers(1, 3 * n))
    steps = 5
    env = ETSCMarchEnv(control_ticks_per_step=n, observation_delay_ticks=do)
    obs0, _ = env.reset(seed=0)
    actions = _actions(env, steps, seed)
    _, obs_ref = _tick_reference("residual", actions, n, 0, steps * n)
    assert np.array_equal(obs0, obs_ref[0])
    for k, a in enumerate(actions):
        obs, *_ = env.step(a)
        tick = max((k + 1) * n - do, 0)
        assert np.array_equal(obs, obs_ref[tick]), (n, do, k)


def test_history_slices_are_the_past_observations_and_actions() -> None:
    """Each slice of a history observation is the past observation or action it names."""
    k = 3
    hist = ETSCMarchEnv(observation_history=k, action_delay_ticks=4, observation_delay_ticks=2)
    flat = ETSCMarchEnv(action_delay_ticks=4, observation_delay_ticks=2)
    o_h, _ = hist.reset(seed=0)
    o_f, _ = flat.reset(seed=0)
    structure = hist.observation_structure
    assert hist.observation_space.shape == (k * 112 + (k - 1) * 28,)
    assert hist.observation_space.contains(o_h)
    past_obs, past_act = [o_f] * k, [hist.baseline_action()] * (k - 1)
    for a in _actions(flat, 5, seed=5):
        o_h, *_ = hist.step(a)
        o_f, *_ = flat.step(a)
        past_obs, past_act = [*past_obs[1:], o_f], [*past_act[1:], a]
        for j in range(k):
            suffix = "" if j == 0 else f"@-{j}"
            for name, sl in OBSERVATION_STRUCTURE.items():
                assert np.array_equal(o_h[structure[name + suffix]], past_obs[-1 - j][sl])
            if j:
                assert np.array_equal(o_h[structure[f"action@-{j}"]], past_act[-j])
    covered = np.zeros(o_h.size, dtype=int)
    for sl in structure.values():
        covered[sl] += 1
    assert (covered == 1).all()


def test_delayed_env_passes_the_checkers_and_copies() -> None:
    """Gymnasium's checker passes and a mid-episode copy steps on bitwise like the original."""
    from gymnasium.utils.env_checker import check_env

    kwargs: dict[str, Any] = dict(
        action_delay_ticks=13, observation_delay_ticks=7, observation_history=2
    )
    check_env(ETSCMarchEnv(action_mode="gains", **kwargs), skip_render_check=True)
    env = ETSCMarchEnv(actuator_time_constant=0.004, observation_noise=0.01, **kwargs)
    env.reset(seed=1)
    actions = _actions(env, 6, seed=6)
    for a in actions[:3]:
        env.step(a)
    twin = copy.deepcopy(env)
    for a in actions[3:]:
        o1, r1, *_ = env.step(a)
        o2, r2, *_ = twin.step(a)
        assert np.array_equal(o1, o2) and r1 == r2


# --------------------------------------------------------------------------------------------
# Actuators
# --------------------------------------------------------------------------------------------
def test_actuator_lag_is_the_exact_first_order_filter() -> None:
    """With a lag T one MuJoCo step moves each motor's torque to τ_c + (τ_0 - τ_c) e^(-h/T)."""
    rng = np.random.default_rng(7)
    T = 0.004
    model = load_model(mjcf_path(), T)
    assert model.na == model.nu == 22
    data = mujoco.MjData(model)
    lim = model.actuator_ctrlrange[:, 1]
    for _ in range(5):
        act0 = rng.uniform(-0.5, 0.5, model.nu) * lim
        ctrl = rng.uniform(-0.5, 0.5, model.nu) * lim
        data.act[:] = act0
        data.ctrl[:] = ctrl
        mujoco.mj_step(model, data)
        h = model.opt.timestep
        np.testing.assert_allclose(data.act, ctrl + (act0 - ctrl) * math.exp(-h / T), rtol=1e-12)
    hold_torque(model, data, 10 * lim)
    assert np.array_equal(data.act, lim)
    with pytest.raises(ValueError, match="actuator_time_constant"):
        load_model(mjcf_path(), -1.0)


def test_lagged_env_starts_at_the_commanded_torque() -> None:
    """A lagged env's motors start at the probe's torque; a zero lag keeps the MJCF's model."""
    env = ETSCMarchEnv(actuator_time_constant=0.003)
    env.reset(seed=0)
    assert env.sim.model.na == 22
    out = env.sim.probe()
    assert out is not None and np.array_equal(env.sim.data.act, out.tau)
    plain = ETSCMarchEnv()
    assert plain.sim.model.na == 0 and np.array_equal(
        plain.sim.model.actuator_ctrlrange, env.sim.model.actuator_ctrlrange
    )


@pytest.mark.parametrize("backend", BACKENDS)
def test_saturation_counts_match_the_torques(backend: str) -> None:
    """torque_saturation_frac and torque_over_limit_max are those of the commanded torques."""
    env = ETSCMarchEnv(backend=backend, residual_scale=60.0)
    env.reset(seed=0)
    limits = env.robot.torque_limits
    rng = np.random.default_rng(8)
    saturated_any = False
    for _ in range(4):
        a = rng.uniform(-1, 1, 28).astype(np.float32)
        twin = copy.deepcopy(env)
        _, _, terminated, _, info = env.step(a)
        residual = env._residual_scales * a
        over = []
        for _ in range(10):
            record = twin.sim.control_step(residual)
            if record is None:
                break
            over.append(float(np.max(np.abs(record.output.tau_unclipped) - limits)))
            if record.fell:
                break
        assert info["ticks"] == len(over)
        count = sum(x > 0 for x in over)
        assert info["torque_saturation_frac"] == count / len(over)
        assert info["torque_over_limit_max"] == max(0.0, *over)
        saturated_any = saturated_any or count > 0
        if terminated:
            break
    assert saturated_any


# --------------------------------------------------------------------------------------------
# QP failures and controller health
# --------------------------------------------------------------------------------------------
def _point_forces(sim: MarchSimulation, recorded: list[np.ndarray]) -> np.ndarray:
    """The point forces of the last QP solve (native: the core's; Python: the recorded)."""
    core = getattr(sim.controller, "_core", None)
    if core is not None:
        return np.array(core.qp_point_forces())
    return recorded[-1]


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("policy", ["hold_last", "zero_force"])
def test_forced_qp_failure_follows_the_policy(backend: str, policy: str) -> None:
    """An injected QP failure gives the last forces (hold_last) or zero forces (zero_force)."""
    config = ControllerConfig(qp=ContactQPConfig(on_failure=policy))
    sim = MarchSimulation(config, log=False, backend=backend)
    recorded: list[np.ndarray] = []
    qp = sim.controller.qp
    if isinstance(qp, ContactQP):
        solve = qp.solve_stacked

        def recording(*args: Any) -> Any:
            result = solve(*args)
            recorded.append(result.point_forces.reshape(-1, 3))
            return result

        qp.solve_stacked = recording  # type: ignore[method-assign,assignment]
    for _ in range(3):
        sim.control_step()
    before = _point_forces(sim, recorded)
    sim.controller.qp.inject_failures = 2
    for _ in range(2):
        record = sim.control_step()
        assert record is not None and record.output.qp_status == "fallback:injected"
        assert not record.output.qp_solved
        forces = _point_forces(sim, recorded)
        if policy == "zero_force":
            assert not forces.any() and not record.output.lambda_tilde.any()
        else:
            assert np.array_equal(forces, before)
    assert sim.qp_failures == 2
    record = sim.control_step()
    assert record is not None and record.output.qp_solved


@pytest.mark.parametrize("policy", ["hold_last", "terminate", "zero_force"])
def test_env_qp_failure_policy(policy: str) -> None:
    """A step with a failed QP reports it; "terminate" ends the episode, the others go on."""
    env = ETSCMarchEnv(on_qp_failure=policy)
    env.reset(seed=0)
    _, _, terminated, _, info = env.step(env.baseline_action())
    assert not info["qp_failed"] and info["qp_fallbacks"] == 0 and not terminated
    env.active_controller.qp.inject_failures = 3
    _, _, terminated, _, info = env.step(env.baseline_action())
    assert info["qp_failed"] and info["qp_fallbacks"] == 3
    assert terminated == (policy == "terminate")
    if terminated:
        assert info["reward_healthy"] == 0.0
        with pytest.raises(RuntimeError):
            env.step(env.baseline_action())
    else:
        _, _, _, _, info = env.step(env.baseline_action())
        assert not info["qp_failed"] and info["qp_fallbacks"] == 3


def test_health_agrees_between_backends_and_with_an_oracle(robot: Robot) -> None:
    """At random states both backends give one σ_min(Ĵ_T) (λ_min(Ĵ_T Ĵ_T^T)^½) and peak."""
    sim = MarchSimulation(log=False, backend="python")
    ref = sim.reference_at(0.0)
    config = ControllerConfig()
    py, nat = WholeBodyController(robot, config), NativeController(robot, config)
    assert py.task_jacobian_sigma_min() == nat.task_jacobian_sigma_min() == 0.0
    rng = np.random.default_rng(9)
    for seed in range(5):
        q, v = random_state(robot, seed, joint_spread=0.2)
        residual = 30.0 * RESIDUAL_SCALES * rng.uniform(-1, 1, RESIDUAL_SCALES.size)
        py.torque_over_limit_peak = nat.torque_over_limit_peak = 0.0
        out = py.compute(q, v, ref, (0, 1), residual)
        nat.compute(q, v, ref, (0, 1), residual)
        s_py, s_nat = py.task_jacobian_sigma_min(), nat.task_jacobian_sigma_min()
        J = out.state.J_hat_T
        assert J.shape == (18, 22)
        assert s_py > 0 and math.isclose(s_py, s_nat, rel_tol=1e-9)
        assert math.isclose(s_py**2, np.linalg.eigvalsh(J @ J.T)[0], rel_tol=1e-8)
        excess = float(np.max(np.abs(out.tau_unclipped) - robot.torque_limits))
        assert py.torque_over_limit_peak == max(0.0, excess)
        assert math.isclose(py.torque_over_limit_peak, nat.torque_over_limit_peak, abs_tol=1e-6)
        assert py.qp_iterations >= 1 and nat.qp_iterations >= 1
        # Both solve the same QP (15), by daqp and by the C++ active set: both at its optimum.
        assert 0.0 <= py.qp_kkt_residual() <= KKT_TOL
        assert 0.0 <= nat.qp_kkt_residual() <= KKT_TOL


@pytest.mark.parametrize("backend", BACKENDS)
def test_kkt_residual_in_info_is_small_when_solved_and_large_on_a_fallback(backend: str) -> None:
    """info's qp_kkt_residual: ~0 after solved QPs, large when the step's last QP fell back."""
    env = ETSCMarchEnv(on_qp_failure="zero_force", backend=backend)
    _, info = env.reset(seed=0)
    assert info["qp_kkt_residual"] == 0.0
    for _ in range(3):
        _, _, _, _, info = env.step(env.baseline_action())
        assert not info["qp_failed"] and 0.0 <= info["qp_kkt_residual"] <= KKT_TOL
    env.active_controller.qp.inject_failures = env.control_ticks_per_step
    _, _, _, _, info = env.step(env.baseline_action())
    assert info["qp_failed"] and info["qp_kkt_residual"] > 1e3 * KKT_TOL
    _, _, _, _, info = env.step(env.baseline_action())
    assert not info["qp_failed"] and info["qp_kkt_residual"] <= KKT_TOL
    env.close()


def test_health_in_info_and_vector_env() -> None:
    """Every step's info has the health keys; a vector env returns them as (num_envs,) arrays."""
    env = ETSCMarchEnv()
    _, info = env.reset(seed=0)
    assert all(key in info for key in HEALTH_KEYS)
    _, _, _, _, info = env.step(env.baseline_action())
    assert all(key in info for key in HEALTH_KEYS)
    assert info["qp_iterations"] >= 1 and info["task_jacobian_sigma_min"] > 0
    vec = gymnasium.vector.SyncVectorEnv(
        [lambda: ETSCMarchEnv(action_delay_ticks=4) for _ in range(2)]
    )
    vec.reset(seed=0)
    _, _, _, _, infos = vec.step(np.zeros((2, 28), dtype=np.float32))
    for key in HEALTH_KEYS[1:]:
        assert np.asarray(infos[key]).shape == (2,), key
    vec.close()


@pytest.mark.parametrize(
    ("kwargs", "name"),
    [
        ({"action_delay_ticks": -1}, "action_delay_ticks"),
        ({"action_delay_ticks": 1.5}, "action_delay_ticks"),
        ({"observation_delay_ticks": True}, "observation_delay_ticks"),
        ({"observation_history": 0}, "observation_history"),
        ({"actuator_time_constant": -0.001}, "actuator_time_constant"),
        ({"actuator_time_constant": float("nan")}, "actuator_time_constant"),
        ({"on_qp_failure": "retry"}, "on_qp_failure"),
    ],
)
def test_bad_realism_kwargs(kwargs: dict[str, Any], name: str) -> None:
    """A bad realism argument raises ValueError naming it."""
    with pytest.raises(ValueError, match=name):
        ETSCMarchEnv(**kwargs)
    with pytest.raises(ValueError, match="on_failure"):
        ContactQPConfig(on_failure="retry")
    with pytest.raises(ValueError, match="actuator_time_constant"):
        SimConfig(actuator_time_constant=-1.0)


def test_evaluate_health_columns_aggregate_the_step_infos() -> None:
    """run_episode's health columns are the tick-weighted mean, max, min and mean of the infos."""
    from etsc_gym.envs.evaluate import run_episode

    env = ETSCMarchEnv(episode_duration=1.4, push_force=150.0, push_interval=(0.3, 0.6))
    rng = np.random.default_rng(5)
    actions = rng.uniform(-1.0, 1.0, size=(200, 28)).astype(np.float32)
    env.reset(seed=3)
    infos: list[dict[str, Any]] = []
    for a in actions:
        _, _, terminated, truncated, info = env.step(a)
        infos.append(info)
        if terminated or truncated:
            break
    steps = iter(actions)
    metrics = run_episode(env, lambda _obs: next(steps), seed=3)
    ticks = np.array([i["ticks"] for i in infos], dtype=float)
    assert metrics["length"] == len(infos)
    assert metrics["torque_saturation_frac"] == pytest.approx(
        float(np.dot(ticks, [i["torque_saturation_frac"] for i in infos]) / ticks.sum())
    )
    assert metrics["torque_over_limit_max_Nm"] == max(i["torque_over_limit_max"] for i in infos)
    assert metrics["task_jacobian_sigma_min"] == min(i["task_jacobian_sigma_min"] for i in infos)
    assert metrics["qp_iterations_mean"] == pytest.approx(
        float(np.mean([i["qp_iterations"] for i in infos]))
    )
    assert metrics["qp_kkt_residual_max"] == max(i["qp_kkt_residual"] for i in infos)
    env.close()
