"""The simulation's contact sensing against MuJoCo's own per-body constraint forces."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from etsc_gym.control.config import ControllerConfig
from etsc_gym.control.planner import MarchConfig
from etsc_gym.sim.simulation import MarchSimulation


def oracle_foot_wrenches(sim: MarchSimulation) -> np.ndarray:
    """Each foot's external wrench (force, moment about its sole origin) from cfrc_ext.

    mj_rnePostConstraint fills ``cfrc_ext`` (per body: moment, force, world axes, about the
    subtree CoM of the body's root); the moment is moved to the sole site origin.
    """
    model, data = sim.model, sim.data
    mujoco.mj_rnePostConstraint(model, data)
    out = np.zeros((2, 6))
    for k, side in enumerate(("left", "right")):
        body = model.body(f"{side}_foot").id
        torque, force = data.cfrc_ext[body, :3], data.cfrc_ext[body, 3:]
        c = data.subtree_com[model.body_rootid[body]]
        o = data.site_xpos[sim._sole_sites[k]]
        out[k, :3] = force
        out[k, 3:] = torque + np.cross(c - o, force)
    return out


@pytest.mark.parametrize("kind", ["kdc", "osc"])
def test_measured_wrenches_match_mujoco_body_forces(kind: str) -> None:
    """measure_contacts equals MuJoCo's cfrc_ext of the feet at every tick of a march (1e-9 N)."""
    sim = MarchSimulation(ControllerConfig(kind=kind), MarchConfig(duration=2.0), log=False)
    seen_single = seen_double = False
    for _ in range(600):
        assert sim.control_step() is not None
        measured = sim.measure_contacts()
        expected = oracle_foot_wrenches(sim)
        np.testing.assert_allclose(measured.wrenches, expected, atol=1e-9, rtol=0.0)
        for k in (0, 1):
            assert measured.in_contact[k] == (expected[k, 2] > 0.0)
        seen_single |= sum(measured.in_contact) == 1
        seen_double |= all(measured.in_contact)
    assert seen_single and seen_double


def test_standing_feet_carry_the_weight() -> None:
    """Standing still, the measured normal forces sum to m̄ g within 1 %."""
    sim = MarchSimulation(ControllerConfig(kind="idc"), MarchConfig(n_steps=0), log=False)
    for _ in range(250):
        sim.control_step()
    measured = sim.measure_contacts()
    weight = sim.robot.total_mass * 9.81
    assert measured.in_contact == (True, True)
    assert abs(measured.wrenches[:, 2].sum() - weight) < 0.01 * weight


def test_contact_measurement_is_cached_per_state() -> None:
    """measure_contacts is computed once per state: same object until a tick or a reset."""
    sim = MarchSimulation(ControllerConfig(kind="idc"), log=False)
    first = sim.measure_contacts()
    assert sim.measure_contacts() is first
    assert not first.wrenches.flags.writeable
    sim.control_step()
    second = sim.measure_contacts()
    assert second is not first
    sim.reset()
    assert sim.measure_contacts() is not second
    np.testing.assert_array_equal(sim.measure_contacts().wrenches, first.wrenches)
