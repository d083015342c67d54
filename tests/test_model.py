"""The MJCF against Table 1, the joint numbering, the CLI summary and the shipped wheel."""

from __future__ import annotations

import json
import subprocess
import sys
import zipfile
from pathlib import Path

import mujoco
import numpy as np
import pytest

from etsc_gym.cli import main
from etsc_gym.model import JOINT_NAMES, PAPER_INDEX, Robot
from etsc_gym.model.paths import mjcf_path

REPO = Path(__file__).resolve().parents[1]


def _expand(link: dict) -> list[str]:
    body = link["body"]
    if "{side}" in body:
        return [body.format(side=side) for side in ("left", "right")]
    return [body]


def test_masses_and_inertias_follow_table_1(robot: Robot) -> None:
    """Every body's mass and principal inertias in the MJCF are Table 1's (up to the axis map)."""
    model = mujoco.MjModel.from_xml_path(str(mjcf_path()))
    for link in robot.params["links"]:
        if link["body_inertia"] is None:
            continue
        assert sorted(link["body_inertia"]) == sorted(link["table_inertia"]), link["symbol"]
        for body in _expand(link):
            b = model.body(body)
            assert b.mass[0] == pytest.approx(link["mass"]), body
            np.testing.assert_allclose(
                b.inertia, np.array(link["body_inertia"]) * 1e-4, rtol=1e-6, err_msg=body
            )


def test_total_mass_is_table_sum(robot: Robot) -> None:
    """Total mass is the sum of Table 1's masses (46 kg; the paper's text says 41 kg)."""
    table = sum(link["mass"] * link["count"] for link in robot.params["links"])
    assert robot.total_mass == pytest.approx(table)
    assert robot.total_mass == pytest.approx(46.0)


def test_link_lengths_follow_table_1(robot: Robot) -> None:
    """Joint-to-joint offsets of the leg and arm chains are Table 1's link lengths."""
    model = mujoco.MjModel.from_xml_path(str(mjcf_path()))
    length = {link["symbol"]: link["length"] for link in robot.params["links"]}
    chain = {
        "hip_roll_link": "L_l1",
        "thigh": "L_l2",
        "shank": "L_l3",
        "ankle_link": "L_l4",
        "foot": "L_l5",
        "shoulder_roll_link": "L_a3",
        "upper_arm": "L_a4",
        "forearm": "L_a5",
    }
    for side in ("left", "right"):
        for body, symbol in chain.items():
            offset = np.linalg.norm(model.body(f"{side}_{body}").pos)
            assert offset == pytest.approx(length[symbol]), (side, body)
        assert abs(model.body(f"{side}_hip_yaw_link").pos[1]) == pytest.approx(length["L_l0"])
        assert abs(model.body(f"{side}_shoulder_link").pos[1]) == pytest.approx(length["L_a2,y"])
        sole = model.site(f"{side}_sole").pos
        assert -sole[2] == pytest.approx(length["L_l6"])
        hand = model.site(f"{side}_hand").pos
        assert np.linalg.norm(hand) == pytest.approx(length["L_a6"])
    assert model.body("spine_link").pos[2] == pytest.approx(length["L_a0"])
    assert model.body("chest").pos[2] == pytest.approx(length["L_a1"])


def test_paper_numbering() -> None:
    """Paper joints 1-6 left leg, 7-12 right leg, 13-14 spine, 15-18 left arm, 19-22 right arm."""
    assert len(JOINT_NAMES) == 22
    assert [PAPER_INDEX[n] for n in JOINT_NAMES] == list(range(1, 23))
    assert JOINT_NAMES[12:14] == ("spine_yaw", "spine_pitch")
    assert JOINT_NAMES[15] == "left_shoulder_roll" and JOINT_NAMES[19] == "right_shoulder_roll"
    assert all(n.startswith("left_") for n in JOINT_NAMES[0:6] + JOINT_NAMES[14:18])


def test_standing_pose_touches_the_floor(robot: Robot) -> None:
    """In the standing pose all 8 sole points touch the floor and the CoM is over the feet."""
    model = mujoco.MjModel.from_xml_path(str(mjcf_path()))
    data = mujoco.MjData(model)
    from etsc_gym.dynamics.coordinates import pin_to_mj

    data.qpos[:], _ = pin_to_mj(robot.q_stand, np.zeros(robot.nv))
    mujoco.mj_forward(model, data)
    soles = [data.site(f"{s}_sole").xpos for s in ("left", "right")]
    for sole in soles:
        assert sole[2] == pytest.approx(0.0, abs=1e-9)
    com = data.subtree_com[0]
    assert min(s[1] for s in soles) < com[1] < max(s[1] for s in soles)
    foot = robot.params["foot"]
    assert abs(com[0] - soles[0][0]) < foot["length"] / 2


def test_info_json(capsys: pytest.CaptureFixture[str]) -> None:
    """`etsc-gym info --json` prints nq, nv, n_joints, total_mass, height and the joint table."""
    assert main(["info", "--json"]) == 0
    info = json.loads(capsys.readouterr().out)
    assert (info["nq"], info["nv"], info["n_joints"]) == (29, 28, 22)
    assert info["total_mass"] == pytest.approx(46.0)
    assert 1.0 < info["height"] < 1.3
    assert [j["paper_index"] for j in info["joints"]] == list(range(1, 23))
    assert [j["name"] for j in info["joints"]] == list(JOINT_NAMES)


def _build_requires() -> list[str]:
    """The ``[build-system] requires`` of pyproject.toml."""
    import tomllib

    return list(tomllib.loads((REPO / "pyproject.toml").read_text())["build-system"]["requires"])


@pytest.mark.skipif(sys.version_info < (3, 11), reason="tomllib is Python >= 3.11")
def test_build_requirements_file_matches_pyproject() -> None:
    """build-requirements.txt lists exactly pyproject.toml's build requirements, in order."""
    lines = (REPO / "build-requirements.txt").read_text().splitlines()
    listed = [line.strip() for line in lines if line.strip() and not line.startswith("#")]
    assert listed == _build_requires()


def _build_requirements_installed() -> bool:
    """Whether every pinned ``[build-system] requires`` of pyproject.toml is installed as pinned."""
    if sys.version_info < (3, 11):
        return False
    import importlib.metadata as md

    for requirement in _build_requires():
        name, sep, version = requirement.partition("==")
        try:
            if not sep or md.version(name.strip()) != version.strip():
                return False
        except md.PackageNotFoundError:
            return False
    return True


def test_wheel_ships_the_data(tmp_path: Path) -> None:
    """A built wheel ships the MJCF, Table 1, env specs and _native, and works outside the repo."""
    # With the pinned build requirements installed in this environment (the README's test
    # command installs build-requirements.txt and the package without build isolation), the
    # wheel is built here too and scikit-build-core's build tree (build/{wheel_tag}) is reused:
    # seconds. An isolated build would install the same pins into a fresh directory and
    # compile the C++ again from scratch (minutes).
    subprocess.run(
        [
            sys.executable,
            "-m",
            "pip",
            "wheel",
            "--no-deps",
            *(["--no-build-isolation"] if _build_requirements_installed() else []),
            "-q",
            "-w",
            str(tmp_path),
            str(REPO),
        ],
        check=True,
        capture_output=True,
    )
    wheel = next(tmp_path.glob("etsc_gym-*.whl"))
    names = zipfile.ZipFile(wheel).namelist()
    assert any(name.startswith("etsc_gym/_native") and name.endswith(".so") for name in names)
    assert "etsc_gym/assets/humanoid.xml" in names
    assert "etsc_gym/assets/humanoid_params.json" in names
    assert "etsc_gym/env_specs/ETSCMarch-v0.json" in names
    site = tmp_path / "site"
    zipfile.ZipFile(wheel).extractall(site)
    # An editable install of the package (scikit-build-core's redirecting import finder) would
    # shadow the extracted wheel on PYTHONPATH: drop it in the child.
    code = (
        "import sys; sys.meta_path[:] = [f for f in sys.meta_path "
        "if type(f).__name__ != 'ScikitBuildRedirectingFinder']; "
        "import etsc_gym, etsc_gym.model as m, gymnasium as gym; r = m.load_robot(); "
        f"assert str(r.mjcf).startswith({str(site)!r}), r.mjcf; "
        "gym.make('ETSCMarch-v0').reset(seed=0); print(r.nv)"
    )
    out = subprocess.run(
        [sys.executable, "-c", code],
        cwd=tmp_path,
        env={"PYTHONPATH": str(site), "PATH": ""},
        capture_output=True,
        text=True,
        check=True,
    )
    assert out.stdout.strip() == "28"
