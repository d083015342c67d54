"""The simulation: contact sensing against MuJoCo's own forces, tick records, pushes, layout."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from etsc_gym.control.config import ControllerConfig, Gains
from etsc_gym.control.march_config import MarchConfig
from etsc_gym.dynamics.layout import TASK_ROWS, X_E
from etsc_gym.sim.randomization import EpisodeDraw, Pushes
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


def test_record_sole_velocities_match_finite_differences() -> None:
    """Records' sole velocities agree with the difference quotient of their sole positions."""
    sim = MarchSimulation(ControllerConfig(kind="idc"), MarchConfig(duration=2.0), log=False)
    prev = None
    errors = []
    for _ in range(400):
        record = sim.control_step()
        assert record is not None and record.sole_positions is not None
        assert record.sole_velocities is not None
        if prev is not None and prev.sole_velocities is not None:
            dp = (record.sole_positions - prev.sole_positions) / sim.dt
            mean_v = 0.5 * (record.sole_velocities + prev.sole_velocities)
            errors.append(float(np.abs(dp - mean_v).max()))
        prev = record
    # The trapezoid rule holds to ~1e-6 m/s between impacts; the touchdowns' velocity jumps
    # (a few ticks) break it.
    assert len(errors) == 399
    assert np.quantile(errors, 0.95) < 1e-4


def test_pushes_act_in_their_windows_only() -> None:
    """Pushes.force_at is the force of the window containing t, None outside any window."""
    pushes = Pushes(np.array([0.5, 1.2]), np.array([[10.0, 0, 0], [0, -20.0, 0]]), 0.1)
    for t, expected in [(0.0, None), (0.5, 0), (0.598, 0), (0.6, None), (1.25, 1), (1.3, None)]:
        force = pushes.force_at(t)
        if expected is None:
            assert force is None, t
        else:
            assert force is not None and np.array_equal(force, pushes.forces[expected]), t
    with pytest.raises(ValueError, match="overlap"):
        Pushes(np.array([0.5, 0.55]), np.zeros((2, 3)), 0.1)


def test_push_applied_during_ticks_matches_the_draw() -> None:
    """control_step applies each push on the chest during its window and reports it."""
    pushes = Pushes(np.array([0.1]), np.array([[30.0, 0.0, 0.0]]), 0.02)
    sim = MarchSimulation(log=False)
    sim.reset(draw=EpisodeDraw(touchdown_velocity=-0.5, pushes=pushes))
    chest = sim.model.body("chest").id
    pushed = 0
    for _ in range(100):
        t = sim.time
        record = sim.control_step()
        assert record is not None
        in_window = 0.1 - 1e-9 <= t < 0.12 - 1e-9
        assert (record.push_force is not None) == in_window, t
        pushed += in_window
        now_in = 0.1 - 1e-9 <= sim.time < 0.12 - 1e-9
        assert sim.data.xfrc_applied[chest, 0] == (30.0 if now_in else 0.0)
    assert pushed == 10


def test_x_e_layout_tiles_the_rows_and_lays_out_the_gains() -> None:
    """The x_E blocks tile rows 0..27 in order and Gains.K_P follows their gain groups."""
    assert X_E.size == 28 and TASK_ROWS.size == 24
    assert [b.start for b in X_E] == [0, 3, 6, 9, 12, 15, 18, 21, 24]
    gains = Gains(kp_com=1.0, kp_base=2.0, kp_foot=3.0, kp_hand=4.0)
    kp = gains.K_P()
    for block in TASK_ROWS:
        assert np.all(kp[block.rows] == getattr(gains, f"kp_{block.gain}")), block.name
