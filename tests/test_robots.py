"""Robot descriptions (etsc_gym.robots): the paper humanoid, Unitree G1 and PAL Talos.

G1 and Talos need the ``robots`` extra (example-robot-data); without it their tests skip.
"""

from __future__ import annotations

import dataclasses
import re
import subprocess
import sys
import time
from pathlib import Path

import mujoco
import numpy as np
import pinocchio as pin
import pytest

from etsc_gym.dynamics.coordinates import base_rotation, mj_velocity_map
from etsc_gym.robots import (
    ROBOTS,
    DescriptionError,
    RobotDataMissingError,
    RobotDescription,
    RobotModels,
    build_robot,
    has_example_robot_data,
    load_description,
    posture_conditioning,
    robot_names,
)
from etsc_gym.robots.description import StandingPose, TaskFrame
from etsc_gym.robots.files import DATA_DIR, description_from_mapping, read_mapping

N_STATES = 8
#: nv, r and σ_min floor per shipped robot.
EXPECTED = {"humanoid": (28, 4), "g1": (35, 11), "talos": (38, 14)}
DOCS = Path(__file__).resolve().parents[1] / "docs" / "robots.md"


def _needs_data(name: str) -> None:
    if name != "humanoid" and not has_example_robot_data():
        pytest.skip("needs the robots extra (example-robot-data): pip install -e '.[robots]'")


_BUILT: dict[str, RobotModels] = {}


def _models(name: str) -> RobotModels:
    _needs_data(name)
    if name not in _BUILT:
        _BUILT[name] = build_robot(name)
    return _BUILT[name]


@pytest.fixture(params=ROBOTS)
def models(request: pytest.FixtureRequest) -> RobotModels:
    return _models(str(request.param))


def _random_state(m: RobotModels, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """pinocchio (q, v): joints uniform within limits, random base pose and velocities."""
    rng = np.random.default_rng(seed)
    P = m.pin
    q = pin.neutral(P.model)
    q[0:3] = rng.normal(scale=0.3, size=3) + np.array([0.0, 0.0, 1.0])
    q[3:7] = pin.Quaternion(pin.exp3(rng.normal(scale=0.5, size=3))).coeffs()
    q[P.idx_q] = rng.uniform(P.lower, P.upper)
    v = rng.normal(scale=1.0, size=P.nv)
    return q, v


def _load(m: RobotModels, q: np.ndarray, v: np.ndarray) -> mujoco.MjData:
    d = mujoco.MjData(m.mj.model)
    d.qpos[:], d.qvel[:] = m.state_map.pin_to_mj(q, v)
    mujoco.mj_forward(m.mj.model, d)
    return d


def _sym(M: np.ndarray) -> np.ndarray:
    return np.triu(M) + np.triu(M, 1).T


# -- the shipped descriptions ------------------------------------------------------------------


def test_shipped_robots_listed_and_parse() -> None:
    """robot_names() lists humanoid, g1, talos, and each file parses (structure, no model)."""
    assert robot_names() == ROBOTS == ("humanoid", "g1", "talos")
    for name in ROBOTS:
        desc = load_description(name, check=False)
        assert isinstance(desc, RobotDescription) and desc.name == name
        assert (DATA_DIR / f"{name}.toml").is_file()


@pytest.mark.parametrize("name", ROBOTS)
def test_sizes_and_posture_count(name: str) -> None:
    """r = nv - 24 equals the posture joint count (humanoid 4, G1 11, Talos 14) in both models."""
    desc = load_description(name, check=False)
    nv, r = EXPECTED[name]
    assert (desc.nv, desc.r, len(desc.posture_joints)) == (nv, r, r)
    m = _models(name)
    assert m.pin.nv == m.mj.model.nv == nv
    assert m.pin.nq == m.mj.model.nq == nv + 1
    assert m.mj.model.nu == desc.n


# -- MuJoCo against pinocchio, by joint name ---------------------------------------------------


def test_total_mass_and_com(models: RobotModels) -> None:
    """Total mass and CoM position agree between MuJoCo and pinocchio at random states."""
    assert models.pin.total_mass == pytest.approx(models.mj.model.body_mass.sum(), abs=1e-9)
    data = models.pin.model.createData()
    for seed in range(N_STATES):
        q, v = _random_state(models, seed)
        d = _load(models, q, v)
        com = pin.centerOfMass(models.pin.model, data, q)
        np.testing.assert_allclose(com, d.subtree_com[0], atol=1e-12)


def test_mass_matrix(models: RobotModels) -> None:
    """MuJoCo's mj_fullM, permuted to pinocchio's v order, equals Y^-T M Y^-1 at random states."""
    model, perm = models.mj.model, models.state_map.mj_of_pin_v
    data = models.pin.model.createData()
    worst = 0.0
    for seed in range(N_STATES):
        q, v = _random_state(models, seed)
        d = _load(models, q, v)
        M_mj = np.zeros((model.nv, model.nv))
        mujoco.mj_fullM(model, d, M_mj)
        Y_inv = np.linalg.inv(mj_velocity_map(base_rotation(q), models.pin.nv))
        M = Y_inv.T @ _sym(pin.crba(models.pin.model, data, q)) @ Y_inv
        worst = max(worst, float(np.abs(M - M_mj[np.ix_(perm, perm)]).max()))
    assert worst < 1e-10


def test_bias_forces(models: RobotModels) -> None:
    """MuJoCo's qfrc_bias equals pinocchio's rnea(q, v, 0) after the free-flyer conversion."""
    data = models.pin.model.createData()
    worst = 0.0
    for seed in range(N_STATES):
        q, v = _random_state(models, seed)
        d = _load(models, q, v)
        M = _sym(pin.crba(models.pin.model, data, q))
        h = pin.rnea(models.pin.model, data, q, v, np.zeros(models.pin.nv))
        # qvel = Y v with Y = diag(R, E, E): d/dt(Y^-1) qvel = (-ω × v_lin, 0, 0) in body axes.
        drift = np.zeros(models.pin.nv)
        drift[0:3] = -np.cross(v[3:6], v[0:3])
        Y_inv = np.linalg.inv(mj_velocity_map(base_rotation(q), models.pin.nv))
        expected = Y_inv.T @ (h + M @ drift)
        got = models.state_map.mj_vector_to_pin(d.qfrc_bias)
        worst = max(worst, float(np.abs(expected - got).max() / max(1.0, np.abs(got).max())))
    assert worst < 1e-11


def test_foot_and_hand_jacobians(models: RobotModels) -> None:
    """Sole and hand frame Jacobians and positions agree with MuJoCo's sites at random states."""
    P, mj, S = models.pin, models.mj, models.state_map
    data = P.model.createData()
    lwa = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
    for seed in range(N_STATES):
        q, v = _random_state(models, seed)
        d = _load(models, q, v)
        pin.computeJointJacobians(P.model, data, q)
        pin.updateFramePlacements(P.model, data)
        Y_inv = np.linalg.inv(mj_velocity_map(base_rotation(q), P.nv))
        for fid, sid in zip(
            P.foot_frames + P.hand_frames, mj.foot_sites + mj.hand_sites, strict=True
        ):
            jacp = np.zeros((3, mj.model.nv))
            jacr = np.zeros((3, mj.model.nv))
            mujoco.mj_jacSite(mj.model, d, jacp, jacr, sid)
            J = pin.getFrameJacobian(P.model, data, fid, lwa) @ Y_inv
            np.testing.assert_allclose(J[:3], S.mj_vector_to_pin(jacp), atol=1e-10)
            np.testing.assert_allclose(J[3:], S.mj_vector_to_pin(jacr), atol=1e-10)
            np.testing.assert_allclose(data.oMf[fid].translation, d.site_xpos[sid], atol=1e-12)
            np.testing.assert_allclose(
                data.oMf[fid].rotation, d.site_xmat[sid].reshape(3, 3), atol=1e-12
            )


def test_state_map_round_trip(models: RobotModels) -> None:
    """mj_to_pin inverts pin_to_mj, and each description joint lands at its named index."""
    S, mj = models.state_map, models.mj
    q, v = _random_state(models, 0)
    qpos, qvel = S.pin_to_mj(q, v)
    q2, v2 = S.mj_to_pin(qpos, qvel)
    np.testing.assert_allclose(q2, q, atol=1e-15)
    np.testing.assert_allclose(v2, v, atol=1e-14)
    for k, name in enumerate(models.description.joints):
        joint = mj.model.joint(name)
        assert qpos[joint.qposadr[0]] == q[models.pin.idx_q[k]]
        assert models.pin.model.names[models.pin.model.getJointId(name)] == name
        assert mj.model.actuator(k).name == name
        assert mj.model.actuator_trnid[k, 0] == joint.id


# -- the standing pose and the null space ------------------------------------------------------


def test_standing_pose_on_the_floor(models: RobotModels) -> None:
    """The standing pose puts every sole contact point on the floor, in pinocchio and MuJoCo."""
    P, mj = models.pin, models.mj
    tol = models.description.standing.floor_tolerance  # 1 mm
    data = P.model.createData()
    pin.framesForwardKinematics(P.model, data, P.q_stand)
    z = []
    for fid, pts in zip(P.foot_frames, P.contact_points, strict=True):
        z.append((pts @ data.oMf[fid].rotation.T + data.oMf[fid].translation)[:, 2])
        # Soles level: Talos' half_sitting rolls them 1.7 mrad (0.22 mm across the sole).
        assert data.oMf[fid].rotation[2, 2] > np.cos(2e-3)
    z_all = np.concatenate(z)
    assert abs(z_all.min()) < 1e-12 and z_all.max() < 0.25 * tol
    qpos, _ = models.state_map.pin_to_mj(P.q_stand, np.zeros(P.nv))
    np.testing.assert_allclose(mj.qpos_stand, qpos, atol=1e-12)
    d = mj.data()
    ids = np.concatenate(mj.contact_geoms)
    bottoms = d.geom_xpos[ids, 2] - mj.model.geom_size[ids, 0]
    np.testing.assert_allclose(bottoms, z_all, atol=1e-12)


def test_posture_columns_span_the_null_space(models: RobotModels) -> None:
    """σ_min of the posture columns projected onto null(task Jacobian) is well above 0 at stand."""
    sigma, s_task = posture_conditioning(models.pin, models.pin.q_stand)
    report = models.check()
    print(f"{models.description.name}: posture σ_min {sigma:.3f}, Ĵ_T σ_min {s_task:.3f}")
    assert report.posture_sigma_min == sigma
    assert sigma > 0.2
    assert s_task > 0.03


def test_humanoid_sigma_equals_extended_space() -> None:
    """For the paper robot the σ_min equals dynamics.extended.null_basis_conditioning's."""
    from etsc_gym.dynamics.extended import null_basis_conditioning
    from etsc_gym.dynamics.state import task_jacobian_xi
    from etsc_gym.model import load_robot

    robot = load_robot()
    J_xi, _ = task_jacobian_xi(robot, robot.model.createData(), robot.q_stand, False)
    expected = null_basis_conditioning(J_xi[:, 6:], robot.posture_joint_indices())
    m = _models("humanoid")
    assert posture_conditioning(m.pin, m.pin.q_stand)[0] == pytest.approx(expected, abs=1e-12)


# -- the paper robot: the description equals the existing constants ----------------------------


def test_humanoid_description_equals_model_constants() -> None:
    """humanoid.toml equals etsc_gym.model.robot's constants, Robot and assets/humanoid.xml."""
    from etsc_gym.control.march_config import MarchConfig
    from etsc_gym.model import robot as paper

    desc = load_description("humanoid")
    assert desc.joints == paper.JOINT_NAMES
    assert desc.posture_joints == tuple(
        paper.JOINT_NAMES[k - 1] for k in paper.POSTURE_JOINTS_PAPER
    )
    assert desc.foot_frames == paper.FOOT_FRAMES
    assert desc.hand_frames == paper.HAND_FRAMES
    assert desc.standing.angles == paper.STANDING_JOINT_ANGLES
    robot = paper.load_robot()
    m = _models("humanoid")
    np.testing.assert_array_equal(m.pin.torque_limits, robot.torque_limits)
    for pts in m.pin.contact_points:
        np.testing.assert_array_equal(np.sort(pts, axis=0), np.sort(robot.contact_points, axis=0))
    np.testing.assert_allclose(m.pin.q_stand, robot.q_stand, atol=1e-15)
    assert m.pin.total_mass == robot.total_mass
    assert np.all(m.pin.idx_q == np.arange(7, 7 + robot.n))
    cfg = MarchConfig()
    plan = desc.plan
    assert (plan.T_D, plan.T_S, plan.touchdown_velocity, plan.lift_height) == (
        cfg.T_D,
        cfg.T_S,
        cfg.touchdown_velocity,
        cfg.lift_height,
    )
    shipped = mujoco.MjModel.from_xml_path(str(robot.mjcf))
    built = m.mj.model
    for attr in ("timestep", "integrator", "cone"):
        assert getattr(built.opt, attr) == getattr(shipped.opt, attr)
    np.testing.assert_array_equal(built.opt.gravity, shipped.opt.gravity)
    for a, b in (
        (built, m.mj.contact_geoms[0][0]),
        (shipped, shipped.geom("left_foot_front_left").id),
    ):
        assert a.geom_friction[b].tolist() == list(desc.contact.friction)
        assert a.geom_solref[b].tolist() == list(desc.contact.solref)
        assert a.geom_solimp[b].tolist() == list(desc.contact.solimp)
        assert a.geom_condim[b] == desc.contact.condim
        assert a.geom_size[b, 0] == desc.contact.sphere_radius


def test_humanoid_build_simulates_like_the_shipped_mjcf() -> None:
    """build_mujoco(humanoid) steps as assets/humanoid.xml does (300 steps, same torques)."""
    from etsc_gym.model.paths import mjcf_path

    m = _models("humanoid")
    a, b = m.mj.model, mujoco.MjModel.from_xml_path(str(mjcf_path()))
    da, db = m.mj.data(), mujoco.MjData(b)
    db.qpos[:] = m.mj.qpos_stand
    rng = np.random.default_rng(3)
    for _ in range(300):
        da.ctrl[:] = db.ctrl[:] = rng.uniform(-5.0, 5.0, a.nu)
        mujoco.mj_step(a, da)
        mujoco.mj_step(b, db)
    assert da.ncon == db.ncon > 0
    np.testing.assert_allclose(da.qpos, db.qpos, atol=1e-9)


# -- G1 and Talos against their sources --------------------------------------------------------


def test_talos_standing_pose_is_srdf_half_sitting() -> None:
    """Talos' standing angles are the SRDF's half_sitting; its base height within 0.2 mm."""
    m = _models("talos")
    model = m.pin.model
    srdf = m.description.model.resolve_srdf()
    assert srdf is not None
    pin.loadReferenceConfigurations(model, str(srdf), False)
    ref = model.referenceConfigurations["half_sitting"]
    np.testing.assert_allclose(m.pin.joint_angles(m.pin.q_stand), ref[m.pin.idx_q], atol=1e-12)
    assert m.pin.q_stand[2] == pytest.approx(ref[2], abs=2e-4)


def test_g1_contact_points_are_the_urdf_spheres() -> None:
    """G1's sole contact points are the URDF's foot collision spheres, resting on the sole."""
    import xml.etree.ElementTree as ET

    m = _models("g1")
    root = ET.parse(m.pin.source).getroot()
    for foot, link in zip(m.description.feet, ("left", "right"), strict=True):
        el = next(x for x in root.iter("link") if x.attrib["name"] == f"{link}_ankle_roll_link")
        centres = sorted(
            tuple(float(c) for c in col.find("origin").attrib["xyz"].split())  # type: ignore[union-attr]
            for col in el.iter("collision")
        )
        r = float(next(el.iter("sphere")).attrib["radius"])
        ours = sorted(
            tuple(np.round(np.array(p) + foot.frame.offset + [0, 0, r], 12))
            for p in foot.contact_points
        )
        np.testing.assert_allclose(ours, centres, atol=1e-12)


def test_armature_is_on_both_sides() -> None:
    """With armature set (Talos' SRDF rotors, 0.1 kg m²) the two mass matrices still agree."""
    _needs_data("talos")
    desc = load_description("talos", check=False)
    desc = dataclasses.replace(desc, simulation=dataclasses.replace(desc.simulation, armature=0.1))
    m = build_robot(desc, check=False)
    q, v = _random_state(m, 1)
    d = _load(m, q, v)
    M_mj = np.zeros((m.mj.model.nv, m.mj.model.nv))
    mujoco.mj_fullM(m.mj.model, d, M_mj)
    Y_inv = np.linalg.inv(mj_velocity_map(base_rotation(q), m.pin.nv))
    M = Y_inv.T @ _sym(pin.crba(m.pin.model, m.pin.model.createData(), q)) @ Y_inv
    perm = m.state_map.mj_of_pin_v
    np.testing.assert_allclose(M, M_mj[np.ix_(perm, perm)], atol=1e-10)
    assert np.all(m.mj.model.dof_armature[m.mj.dof_adr] == 0.1)


@pytest.mark.parametrize("name", ["g1", "talos"])
def test_stands_one_second_on_sole_spheres(name: str) -> None:
    """A gravity-compensating joint PD (implicit damping) keeps the robot up for 1 s in MuJoCo."""
    m = _models(name)
    model = build_robot(m.description, check=False).mj.model  # a copy: damping is edited
    mj = m.mj
    tau_max = model.actuator_ctrlrange[:, 1]
    kp = tau_max / 0.1  # [N m/rad]: full torque at 0.1 rad
    model.dof_damping[mj.dof_adr] = 0.05 * kp  # implicit in MuJoCo's Euler step
    d = mujoco.MjData(model)
    d.qpos[:] = mj.qpos_stand
    mujoco.mj_forward(model, d)
    q0 = mj.qpos_stand[mj.qpos_adr]
    z0 = float(d.subtree_com[0][2])
    soles = set(np.concatenate(mj.contact_geoms).tolist())
    for _ in range(1000):
        tau = d.qfrc_bias[mj.dof_adr] + kp * (q0 - d.qpos[mj.qpos_adr])
        d.ctrl[:] = np.clip(tau, -tau_max, tau_max)
        mujoco.mj_step(model, d)
    geoms = {int(g) for c in d.contact[: d.ncon] for g in (c.geom1, c.geom2)}
    assert geoms - soles == {mj.floor}
    touching = [bool(set(g.tolist()) & geoms) for g in mj.contact_geoms]
    assert touching == [True, True]
    assert d.subtree_com[0][2] > 0.97 * z0
    assert np.linalg.norm(d.qpos[0:2] - mj.qpos_stand[0:2]) < 0.05


# -- invalid descriptions ----------------------------------------------------------------------


def _humanoid_data() -> dict:
    return read_mapping(DATA_DIR / "humanoid.toml")


def _raises(data: dict, match: str, check: bool = True) -> str:
    from etsc_gym.robots.checks import check_description

    with pytest.raises(ValueError, match=match) as info:
        desc = description_from_mapping(data)
        if check:
            check_description(desc)
    assert isinstance(info.value, DescriptionError)
    return str(info.value)


def test_missing_frame_is_named() -> None:
    """A hand or foot frame the model lacks raises ValueError naming the field and near names."""
    data = _humanoid_data()
    data["hands"]["left"]["frame"] = "left_hnd"
    msg = _raises(data, r"hands\.left\.frame: 'left_hnd' is not a frame")
    assert "left_hand" in msg
    data = _humanoid_data()
    data["feet"]["right"] |= {"frame": "right_toe", "parent": "no_such_link", "offset": [0, 0, 0]}
    _raises(data, r"feet\.right\.parent: 'no_such_link' is not a link")


def test_unknown_joint_is_named() -> None:
    """A joint not in the model, or a pose/posture joint not listed, raises naming it."""
    data = _humanoid_data()
    data["joints"][0] = "left_hip_yw"
    msg = _raises(data, r"joints: \['left_hip_yw'\] are not joints of the model")
    assert "closest: ['left_hip_yaw'" in msg
    data = _humanoid_data()
    data["standing"]["joints"]["left_elbw"] = -1.0
    _raises(data, r"standing\.joints: \['left_elbw'\] not among", check=False)
    data = _humanoid_data()
    data["joints"].remove("right_shoulder_yaw")
    data["posture_joints"] = data["posture_joints"][:3]
    _raises(data, r"the model's joints \['right_shoulder_yaw'\] are not listed")


def test_pose_off_the_floor_is_named() -> None:
    """A base height off the floor, a tilted sole or an angle out of range raises naming it."""
    data = _humanoid_data()
    data["standing"]["base_height"] = 0.75
    msg = _raises(data, r"standing\.base_height: 0\.75 m puts the contact points")
    assert "0.72968" in msg  # the height that would stand
    data = _humanoid_data()
    data["standing"]["joints"]["left_ankle_pitch"] = -0.30
    _raises(data, r"standing: with the feet placed on the floor the contact points' heights span")
    data = _humanoid_data()
    data["standing"]["joints"]["left_knee"] = -0.5
    _raises(data, r"standing\.joints: left_knee = -0\.5 rad is outside the joint's limits \[0")


def test_wrong_posture_count_is_named() -> None:
    """Posture joints that miscount r, or that the tasks fix, raise ValueError saying why."""
    data = _humanoid_data()
    data["posture_joints"] = data["posture_joints"][:3]
    _raises(data, r"posture_joints: 3 joints .* r = nv - 24 = 28 - 24 = 4", check=False)
    data = _humanoid_data()
    data["posture_joints"] = ["spine_yaw", "spine_pitch", "left_shoulder_roll", "left_knee"]
    _raises(data, r"posture_joints: .* do not span the null space .* σ_min")


def test_file_errors_are_named(tmp_path: Path) -> None:
    """Unknown keys and bad values in a user's file raise naming the file and the field."""
    text = (DATA_DIR / "humanoid.toml").read_text()
    bad = tmp_path / "bad.toml"
    bad.write_text(text.replace("[contact]\n", "[contact]\nfriciton = 1.0\n"))
    with pytest.raises(ValueError, match=r"bad\.toml: contact: unknown keys \['friciton'\]"):
        load_description(bad)
    bad.write_text(text.replace("condim = 3", "condim = 2"))
    with pytest.raises(ValueError, match=r"contact\.condim: must be one of \(1, 3, 4, 6\), got 2"):
        load_description(bad)
    with pytest.raises(ValueError, match="not a shipped robot"):
        load_description("atlas")


def test_user_file_adds_a_robot(tmp_path: Path) -> None:
    """A user's TOML file (here: the paper robot renamed, its MJCF by path) loads and builds."""
    from etsc_gym.model.paths import mjcf_path

    text = (DATA_DIR / "humanoid.toml").read_text()
    text = text.replace('name = "humanoid"', 'name = "my_humanoid"')
    text = text.replace('source = "assets"', 'source = "file"')
    text = text.replace('path = "humanoid.xml"', f'path = "{mjcf_path().as_posix()}"')
    path = tmp_path / "my_humanoid.toml"
    path.write_text(text)
    desc = load_description(path)
    assert desc.name == "my_humanoid" and desc.origin == str(path)
    assert desc == dataclasses.replace(
        load_description("humanoid", check=False), name="my_humanoid", model=desc.model
    )
    assert build_robot(path).pin.total_mass == 46.0


def test_docs_example_loads(tmp_path: Path) -> None:
    """The complete example description in docs/robots.md loads and passes every check."""
    _needs_data("g1")
    blocks = re.findall(r"```toml\n(.*?)```", DOCS.read_text(), flags=re.S)
    example = next(b for b in blocks if b.lstrip().startswith("name = "))
    path = tmp_path / "example.toml"
    path.write_text(example)
    report = build_robot(path).check()
    assert report.r == len(load_description(path, check=False).posture_joints)


def test_structure_errors() -> None:
    """Frames need a parent for an offset; contact points lie on the sole plane inside it."""
    with pytest.raises(ValueError, match=r"hands\.left: offset .* need a parent link"):
        desc = load_description("humanoid", check=False)
        dataclasses.replace(desc, hands=(TaskFrame("left_hand", None, (0.1, 0, 0)), desc.hands[1]))
    data = _humanoid_data()
    data["feet"]["left"]["contact_points"][0] = [0.2, 0.04, 0.0]
    _raises(
        data,
        r"feet\.left\.contact_points\[0\] = \[0\.2, 0\.04, 0\.0\]: outside the sole",
        check=False,
    )
    with pytest.raises(ValueError, match=r"standing\.floor_tolerance: must be > 0"):
        StandingPose((), None, 0.0).check()


# -- packaging ---------------------------------------------------------------------------------


def test_missing_extra_is_one_line(monkeypatch: pytest.MonkeyPatch) -> None:
    """Without example-robot-data, G1 fails with one line naming the robots extra."""
    from etsc_gym.robots import sources

    monkeypatch.setattr(sources, "_robots_dir", lambda: None)
    with pytest.raises(RobotDataMissingError) as info:
        load_description("g1")
    msg = str(info.value)
    assert "\n" not in msg and "robots extra" in msg and ".[robots]" in msg
    assert load_description("humanoid").name == "humanoid"  # the paper robot needs nothing


def test_import_is_lazy() -> None:
    """import etsc_gym (and etsc_gym.robots) loads no robot model and no example-robot-data."""
    code = (
        "import sys, etsc_gym, etsc_gym.robots\n"
        "bad = [m for m in sys.modules if m.startswith('etsc_gym.robots.') and m not in "
        "('etsc_gym.robots.description', 'etsc_gym.robots.files')]\n"
        "assert not bad, bad\n"
        "assert etsc_gym.robots.robot_names() == ('humanoid', 'g1', 'talos')\n"
        "assert 'etsc_gym.robots.sources' not in sys.modules\n"
    )
    subprocess.run([sys.executable, "-c", code], check=True, timeout=60)


def test_build_cost_is_small() -> None:
    """Building and checking a shipped robot takes well under a second (no meshes)."""
    for name in ROBOTS:
        if name != "humanoid" and not has_example_robot_data():
            continue
        t0 = time.perf_counter()
        build_robot(name)
        assert time.perf_counter() - t0 < 3.0
