"""The paper's controllers and the march env on G1 and Talos (descriptions of etsc_gym.robots).

The paper robot's dynamics invariants (tests/test_dynamics.py) are collected here again with
the ``robot`` fixture parametrized by the described robots; the torque laws are checked in
forward dynamics against tests/pin_oracle.py; each controller marches 6 s with zero action;
the new env ids pass Gymnasium's checker and copy and repeat bitwise; ETSCMarch-v0 is bitwise
the committed version's.
"""

from __future__ import annotations

import copy
import json
import pickle
import warnings
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import pytest

import etsc_gym  # noqa: F401  (registers the ids)
from etsc_gym.control.config import CONTROLLERS, OSC_KINDS, robot_controller_config
from etsc_gym.control.march_config import MarchConfig
from etsc_gym.control.native import make_controller, resolve_robot_backend
from etsc_gym.control.planner import MarchPlanner
from etsc_gym.dynamics.layout import X_E, extended_layout
from etsc_gym.envs.march import ETSCMarchEnv
from etsc_gym.model.described import load_robot_for
from etsc_gym.model.robot import Robot, load_robot
from etsc_gym.robots import has_example_robot_data, robot_names
from tests.conftest import N_RANDOM, assert_identical, random_state
from tests.pin_oracle import N_TASK, Oracle

# The paper robot's invariants, run on each described robot (the `robot` fixture below).
from tests.test_dynamics import (  # noqa: F401
    test_coupling_inertia,
    test_equation_of_motion_in_xi,
    test_idc_null_jacobian_identity,
    test_null_basis,
    test_null_projector_factorizes,
    test_T_E_dot_xi_matches_finite_difference,
    test_T_E_inverse,
    test_task_jacobian_base_columns,
    test_torque_forms_agree,
)
from tests.test_env import _rollout
from tests.test_torque_laws import _T_sharp

pytestmark = pytest.mark.skipif(
    not has_example_robot_data(), reason="G1 and Talos need the robots extra"
)

ROBOTS = ("g1", "talos")
NEW_IDS = ("ETSCMarchG1-v0", "ETSCMarchG1Push-v0", "ETSCMarchTalos-v0", "ETSCMarchTalosPush-v0")
REPO = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module", params=ROBOTS)
def robot(request: pytest.FixtureRequest) -> Robot:
    return load_robot_for(str(request.param))


def _quiet_env(env_id: str, **kwargs: Any) -> gym.Env:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # the no-module notice
        return gym.make(env_id, **kwargs)


# ------------------------------------------------------------------------------ sizes
def test_sizes_follow_the_description(robot: Robot) -> None:
    """x_E, the posture joints, η, q_d and the env's spaces are sized nv, r, n of the robot."""
    desc = robot.description
    assert desc is not None and robot.nv == desc.nv and robot.r == desc.r == robot.nv - 24
    assert extended_layout(robot.r).size == robot.nv and extended_layout(4) == X_E
    assert [robot.joint_names[k] for k in robot.posture] == list(desc.posture_joints)
    config = robot_controller_config(robot, kind="idc")
    assert len(config.eta) == len(config.q_d) == robot.n
    assert np.count_nonzero(config.eta) == robot.r
    env = _quiet_env(f"ETSCMarch{'G1' if desc.name == 'g1' else 'Talos'}-v0").unwrapped
    assert env.action_space.shape == (robot.nv,)
    S = env.observation_structure  # type: ignore[attr-defined]
    assert S["null_error_rate"].stop - S["null_error_rate"].start == robot.r
    assert S["joint_positions"].stop - S["joint_positions"].start == robot.n
    assert env.observation_space.shape == (S["measured_contact"].stop,)


def test_joint_order_is_mapped_by_name() -> None:
    """Talos' MuJoCo order differs from pinocchio's; the sim's joint state is pinocchio's."""
    robot = load_robot_for("talos")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        env = ETSCMarchEnv(robot="talos")
    env.reset(seed=0)
    sim = env.sim
    smap = sim._state_map
    assert smap is not None and not np.array_equal(smap.mj_dof, np.arange(6, robot.nv))
    q_pin, _ = sim.pin_state()
    q, _, _, _, _ = sim.observe_views()
    assert np.array_equal(q, q_pin[7:]) and np.array_equal(q_pin, robot.q_stand)
    for k in (0, 12, 30):  # a leg, the torso, the head joint: MuJoCo's qpos by name
        name = robot.joint_names[k]
        assert q[k] == sim.data.qpos[sim.model.joint(name).qposadr[0]]


# ------------------------------------------------------------------------------ torque laws
def _null_torque(o: Oracle, eta: np.ndarray, q_d: np.ndarray, kappa: float) -> np.ndarray:
    return np.asarray(kappa * eta * (q_d - o.q[7:]) - kappa * o.M22 @ o.v[6:])


@pytest.mark.parametrize("kind", CONTROLLERS)
def test_forward_dynamics_achieves_the_closed_loop(robot: Robot, kind: str) -> None:
    """Each law's τ and λ̃ give in forward dynamics the ẍ_E its closed loop predicts (1e-9)."""
    planner = MarchPlanner(MarchConfig(duration=3.0), _initial(robot))
    for seed in range(N_RANDOM):
        rng = np.random.default_rng(1000 + seed)
        q, v = random_state(robot, seed, joint_spread=0.2)
        ref = planner.reference(float(rng.uniform(0.0, planner.duration)))
        feet = ((0, 1), (0,), (1,))[seed % 3]
        config = robot_controller_config(robot, kind=kind)
        out = make_controller(robot, config, "python").compute(
            q, v, ref, feet, rng.normal(scale=2.0, size=robot.nv)
        )
        o = Oracle(robot, out.state.q, out.state.v, config.weighting)
        achieved = o.achieved(out.tau_unclipped, out.lambda_tilde)
        xdd_ref = out.xdd_E_ref
        if kind in OSC_KINDS:  # (20)-(25), as tests/test_torque_laws.py's _predicted_osc
            k = N_TASK
            L = o.Lambda_E
            assert np.abs(L[:k, k:]).max() < 1e-8 * max(1.0, np.abs(L).max())
            tau_q = _null_torque(
                o, np.asarray(config.eta), np.asarray(config.q_d), config.kappa_value
            )
            Ts = _T_sharp(o)
            h_J = (o.M_xi @ Ts @ (xdd_ref[:k] - o.T_E_dot_xi[:k]) + o.C_xi)[6:]
            Q_N = o.J_N[:, :6].T
            rhs = np.zeros(k)
            rhs[:6] = out.delta_G + Q_N @ (o.V_hat.T @ (tau_q - h_J))
            if kind == "osc":
                rhs += o.Gamma_E[:k, k:] @ o.xdot_E[k:]
            task = xdd_ref[:k] - np.linalg.solve(L[:k, :k], rhs)
            null_force = o.V_hat.T @ tau_q - (o.Gamma_E @ o.xdot_E)[k:]
            predicted = np.concatenate((task, np.linalg.solve(L[k:, k:], null_force)))
        else:  # (12): Λ_E (ẍ_E^ref - ẍ_E) = (δ_G, 0, 0)
            wrench = np.zeros(robot.nv)
            wrench[:6] = out.delta_G
            predicted = xdd_ref - np.linalg.solve(o.Lambda_E, wrench)
        scale = max(1.0, float(np.abs(predicted).max()))
        assert float(np.abs(achieved - predicted).max()) / scale < 1e-9


def _initial(robot: Robot) -> Any:
    from etsc_gym.control.march_config import InitialPoses
    from etsc_gym.dynamics.state import compute_state

    s = compute_state(robot, robot.model.createData(), robot.q_stand, np.zeros(robot.nv))
    return InitialPoses(
        com=s.p_G,
        base_rotation=s.R_B,
        foot_positions=(s.foot_poses[0].translation, s.foot_poses[1].translation),
        foot_rotations=(s.foot_poses[0].rotation, s.foot_poses[1].rotation),
        hand_positions=s.hand_positions,
    )


# ------------------------------------------------------------------------------ marching
@pytest.mark.slow
@pytest.mark.parametrize("kind", CONTROLLERS)
@pytest.mark.parametrize("env_id", ["ETSCMarchG1-v0", "ETSCMarchTalos-v0"])
def test_each_controller_marches_without_a_fall(env_id: str, kind: str) -> None:
    """With zero action every controller marches the whole 6 s plan on G1 and Talos."""
    env = _quiet_env(env_id, controller=kind)
    env.reset(seed=0)
    steps = 0
    while True:
        action = env.unwrapped.baseline_action()  # type: ignore[attr-defined]
        _, _, terminated, truncated, info = env.step(action)
        steps += 1
        if terminated or truncated:
            break
    assert not terminated and truncated and steps == 300 and not info["fell"]
    assert info["qp_fallbacks"] == 0
    env.close()


# ------------------------------------------------------------------------------ the ids
@pytest.mark.parametrize("env_id", NEW_IDS)
def test_gymnasium_check_env(env_id: str) -> None:
    """Gymnasium's env checker passes on every new id (render check skipped)."""
    from gymnasium.utils.env_checker import check_env

    env = _quiet_env(env_id, episode_duration=1.5)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        check_env(env.unwrapped, skip_render_check=True)
    env.close()


@pytest.mark.parametrize("env_id", NEW_IDS)
def test_pickle_copy_and_determinism(env_id: str) -> None:
    """A mid-episode pickle continues bitwise, and two envs with one seed repeat bitwise."""
    rng = np.random.default_rng(3)
    env = _quiet_env(env_id)
    actions = [rng.uniform(-0.3, 0.3, env.action_space.shape).astype(np.float32) for _ in range(6)]
    first = _rollout(env, actions, seed=5)
    again = _rollout(_quiet_env(env_id), actions, seed=5)
    assert_identical(first, again)
    for make_copy in (lambda e: pickle.loads(pickle.dumps(e)), copy.deepcopy):
        env.reset(seed=7)
        for a in actions[:3]:
            env.step(a)
        twin = make_copy(env)
        for a in actions[3:]:
            assert_identical(twin.step(a), env.step(a))


def test_push_forces_scale_with_mass() -> None:
    """The push variants' peak force is the paper's 80 N times mass / 46 kg."""
    for name, env_id in (("g1", "ETSCMarchG1Push-v0"), ("talos", "ETSCMarchTalosPush-v0")):
        force = gym.spec(env_id).kwargs["push_force"]
        assert force == round(80.0 * load_robot_for(name).total_mass / 46.0, 1)


# ------------------------------------------------------------------------------ errors
def test_a_bad_robot_is_a_clear_error() -> None:
    """An unknown robot names the shipped ones."""
    with pytest.raises(ValueError, match="shipped robots") as info:
        ETSCMarchEnv(robot="g2")
    for name in robot_names():
        assert repr(name) in str(info.value)


def test_the_native_backend_is_chosen_without_a_warning(monkeypatch: pytest.MonkeyPatch) -> None:
    """A non-paper robot defaults to the compiled tick, unwarned; Python stays selectable."""
    from etsc_gym.control import native

    robot = load_robot_for("g1")
    monkeypatch.delenv(native.BACKEND_ENV, raising=False)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        if native.native_available()[0]:
            assert resolve_robot_backend(robot) == "native"
        assert resolve_robot_backend(robot, "python") == "python"
        monkeypatch.setenv(native.BACKEND_ENV, "python")
        assert resolve_robot_backend(robot) == "python"
    assert resolve_robot_backend(load_robot()) == "python"


# ------------------------------------------------------------------------------ paper robot
#: ETSCMarch-v0 recorded before the robot descriptions reached the env (see its header).
GOLDEN = Path(__file__).parent / "data" / "etsc_march_v0_golden.json"


def _paper_rows(backend: str) -> list[Any]:
    """The golden file's episode on `backend`: hex floats of obs, reward and scalar info."""
    env = gym.make("ETSCMarch-v0", backend=backend)
    obs, _ = env.reset(seed=0)
    rows: list[Any] = [[float(x).hex() for x in obs]]
    rng = np.random.default_rng(0)
    for i in range(8):
        a = (rng.uniform(-0.5, 0.5, 28) if i % 2 else np.zeros(28)).astype(np.float32)
        obs, r, term, trunc, info = env.step(a)
        scalars = {
            k: float(v).hex() if isinstance(v, float) else v
            for k, v in info.items()
            if isinstance(v, (bool, int, float))
        }
        rows.append(
            {
                "obs": [float(x).hex() for x in obs],
                "reward": float(r).hex(),
                "terminated": term,
                "truncated": trunc,
                "info": {
                    k: float(v).hex() if isinstance(v, float) else v for k, v in scalars.items()
                },
            }
        )
    env.close()
    return rows


def test_paper_env_is_bitwise_the_recorded_one() -> None:
    """ETSCMarch-v0 on the compiled tick equals the episode recorded before robots came, bitwise.

    The compiled path depends on no BLAS, so its bits are the same on every x86-64 CPU; every
    info key of the recording is compared (keys added since then are not in it).
    """
    pytest.importorskip("etsc_gym._native")
    golden = json.loads(GOLDEN.read_text())["native"]
    now = _paper_rows("native")
    assert now[0] == golden[0]
    for g, n in zip(golden[1:], now[1:], strict=True):
        assert {k: n[k] for k in ("obs", "reward", "terminated", "truncated")} == {
            k: g[k] for k in ("obs", "reward", "terminated", "truncated")
        }
        assert {k: n["info"][k] for k in g["info"]} == g["info"]


def test_paper_env_python_backend_is_the_recorded_one() -> None:
    """ETSCMarch-v0 on the Python reference tick equals the recording to 1e-9.

    Its numpy products go through BLAS, whose kernels (and so the last bits) depend on the CPU.
    """
    golden = json.loads(GOLDEN.read_text())["python"]
    now = _paper_rows("python")

    def values(row: Any) -> np.ndarray:
        hexes = row if isinstance(row, list) else [*row["obs"], row["reward"]]
        return np.array([float.fromhex(h) for h in hexes])

    for g, n in zip(golden, now, strict=True):
        np.testing.assert_allclose(values(n), values(g), rtol=1e-9, atol=1e-12)
        if isinstance(g, dict):
            assert (n["terminated"], n["truncated"]) == (g["terminated"], g["truncated"])
