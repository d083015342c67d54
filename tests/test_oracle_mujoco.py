"""pinocchio against MuJoCo on the same MJCF: the controller's model is the simulated robot."""

from __future__ import annotations

import mujoco
import numpy as np
import pinocchio as pin
import pytest

from etsc_gym.dynamics.coordinates import base_rotation, mj_to_pin, mj_velocity_map, pin_to_mj
from etsc_gym.model import FOOT_FRAMES, HAND_FRAMES, Robot
from etsc_gym.model.paths import mjcf_path
from tests.conftest import N_RANDOM, random_state


@pytest.fixture(scope="module")
def mj() -> tuple[mujoco.MjModel, mujoco.MjData]:
    model = mujoco.MjModel.from_xml_path(str(mjcf_path()))
    return model, mujoco.MjData(model)


def _load(mj: tuple[mujoco.MjModel, mujoco.MjData], q: np.ndarray, v: np.ndarray) -> mujoco.MjData:
    model, data = mj
    data.qpos[:], data.qvel[:] = pin_to_mj(q, v)
    mujoco.mj_forward(model, data)
    return data


def test_total_mass(robot: Robot, mj: tuple[mujoco.MjModel, mujoco.MjData]) -> None:
    """Total mass m̄ agrees between pinocchio and MuJoCo."""
    assert robot.total_mass == pytest.approx(float(mj[0].body_mass.sum()), abs=1e-12)


def test_joint_order(robot: Robot, mj: tuple[mujoco.MjModel, mujoco.MjData]) -> None:
    """MuJoCo's joints and actuators follow the same paper order as pinocchio's."""
    model = mj[0]
    mj_joints = tuple(model.joint(i).name for i in range(1, model.njnt))
    mj_actuators = tuple(model.actuator(i).name for i in range(model.nu))
    assert mj_joints == robot.joint_names
    assert mj_actuators == robot.joint_names


def test_center_of_mass(robot: Robot, mj: tuple[mujoco.MjModel, mujoco.MjData]) -> None:
    """CoM position from pinocchio equals MuJoCo's subtree_com at random configurations."""
    pdata = robot.model.createData()
    for seed in range(N_RANDOM):
        q, v = random_state(robot, seed)
        d = _load(mj, q, v)
        np.testing.assert_allclose(
            pin.centerOfMass(robot.model, pdata, q), d.subtree_com[0], atol=1e-12
        )


def test_mass_matrix(robot: Robot, mj: tuple[mujoco.MjModel, mujoco.MjData]) -> None:
    """MuJoCo's mj_fullM equals Y^-T M Y^-1: pinocchio's M in MuJoCo's velocity coordinates."""
    model = mj[0]
    pdata = robot.model.createData()
    for seed in range(N_RANDOM):
        q, v = random_state(robot, seed)
        d = _load(mj, q, v)
        M_mj = np.zeros((model.nv, model.nv))
        mujoco.mj_fullM(model, d, M_mj)
        M = pin.crba(robot.model, pdata, q)
        M = np.triu(M) + np.triu(M, 1).T
        Y_inv = np.linalg.inv(mj_velocity_map(base_rotation(q), robot.nv))
        np.testing.assert_allclose(Y_inv.T @ M @ Y_inv, M_mj, atol=1e-10)


def test_bias_forces(robot: Robot, mj: tuple[mujoco.MjModel, mujoco.MjData]) -> None:
    """MuJoCo's qfrc_bias equals pinocchio's C v + g after the velocity-frame change."""
    pdata = robot.model.createData()
    for seed in range(N_RANDOM):
        q, v = random_state(robot, seed)
        d = _load(mj, q, v)
        M = pin.crba(robot.model, pdata, q)
        M = np.triu(M) + np.triu(M, 1).T
        h = pin.nonLinearEffects(robot.model, pdata, q, v)
        # qvel = Y v with Y = diag(R, E, E); d/dt(Y^-1) qvel = (-ω × v_lin, 0, 0) in body axes.
        drift = np.zeros(robot.nv)
        drift[0:3] = -np.cross(v[3:6], v[0:3])
        Y_inv = np.linalg.inv(mj_velocity_map(base_rotation(q), robot.nv))
        np.testing.assert_allclose(Y_inv.T @ (h + M @ drift), d.qfrc_bias, atol=1e-9)


def test_task_jacobians(robot: Robot, mj: tuple[mujoco.MjModel, mujoco.MjData]) -> None:
    """Foot and hand Jacobians (world axes, at the site) agree with MuJoCo's mj_jacSite."""
    model = mj[0]
    pdata = robot.model.createData()
    lwa = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
    for seed in range(N_RANDOM):
        q, v = random_state(robot, seed)
        d = _load(mj, q, v)
        pin.computeJointJacobians(robot.model, pdata, q)
        pin.updateFramePlacements(robot.model, pdata)
        Y_inv = np.linalg.inv(mj_velocity_map(base_rotation(q), robot.nv))
        for name in FOOT_FRAMES + HAND_FRAMES:
            jacp = np.zeros((3, model.nv))
            jacr = np.zeros((3, model.nv))
            mujoco.mj_jacSite(model, d, jacp, jacr, model.site(name).id)
            J = pin.getFrameJacobian(robot.model, pdata, robot.model.getFrameId(name), lwa) @ Y_inv
            np.testing.assert_allclose(J[:3], jacp, atol=1e-10, err_msg=name)
            np.testing.assert_allclose(J[3:], jacr, atol=1e-10, err_msg=name)
            np.testing.assert_allclose(
                pdata.oMf[robot.model.getFrameId(name)].translation, d.site(name).xpos, atol=1e-12
            )


def test_com_velocity_against_mujoco(
    robot: Robot, mj: tuple[mujoco.MjModel, mujoco.MjData]
) -> None:
    """ξ's CoM velocity from the conversion equals MuJoCo's subtree linear velocity."""
    from etsc_gym.dynamics.state import compute_state

    model = mj[0]
    pdata = robot.model.createData()
    for seed in range(N_RANDOM):
        q, v = random_state(robot, seed)
        d = _load(mj, q, v)
        mujoco.mj_subtreeVel(model, d)
        qp, vp = mj_to_pin(d.qpos, d.qvel)
        xi = compute_state(robot, pdata, qp, vp).xi
        np.testing.assert_allclose(xi[0:3], d.subtree_linvel[0], atol=1e-10)
