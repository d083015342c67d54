"""Closed-loop behaviour in MuJoCo: the predicted error dynamics (16) and the study's scenario."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from etsc_gym.control.config import PAPER_CONTROLLERS, ControllerConfig
from etsc_gym.control.march_config import MarchConfig
from etsc_gym.sim.simulation import MarchSimulation

CONTROLLERS = PAPER_CONTROLLERS


def critically_damped(e0: float, omega: float, t: np.ndarray) -> np.ndarray:
    """Solution of ë + 2ω ė + ω² e = 0 with e(0) = e0, ė(0) = 0."""
    return np.asarray(e0 * (1.0 + omega * t) * np.exp(-omega * t))


@pytest.mark.parametrize("kind", CONTROLLERS)
@pytest.mark.parametrize(("row", "block"), [(0, "com"), (1, "com"), (18, "hand")])
def test_task_error_follows_error_dynamics(kind: str, row: int, block: str) -> None:
    """Standing, a step in a task reference decays as ë + K_D ė + K_P e = 0 predicts (16)."""
    sim = MarchSimulation(
        ControllerConfig(kind=kind), MarchConfig(duration=3.0, t_settle=2.0, t_final=0.5, n_steps=0)
    )
    for _ in range(100):  # let the contact settle first
        sim.control_step()
    offset = 0.01
    e, t = [], []
    t0 = sim.time
    for _ in range(250):
        ref = sim.planner.reference(sim.time)
        if block == "com":
            com = np.array(ref.com)
            com[row] += offset
            ref = dataclasses.replace(ref, com=com)
        else:
            hands = [np.array(h) for h in ref.hand_positions]
            hands[0][row - 18] += offset
            ref = dataclasses.replace(ref, hand_positions=(hands[0], hands[1]))
        record = sim.control_step(reference=ref)
        assert record is not None
        e.append(record.output.e[row])
        t.append(sim.time - sim.dt - t0)
    gains = sim.controller.gains
    omega = np.sqrt(getattr(gains, f"kp_{block}"))
    assert getattr(gains, f"kd_{block}") == pytest.approx(2 * omega)
    predicted = critically_damped(offset, omega, np.asarray(t))
    # The first error is the step itself; after it the measured decay must match (16).
    assert e[0] == pytest.approx(offset, abs=1e-3)
    assert np.max(np.abs(np.asarray(e) - predicted)) < 0.05 * offset


@pytest.mark.parametrize("kind", CONTROLLERS)
def test_marches_six_seconds_without_falling(kind: str) -> None:
    """Each controller marches 6 s (impacts at -0.5 m/s) without falling and without QP failures."""
    march = MarchConfig(duration=6.5)
    sim = MarchSimulation(ControllerConfig(kind=kind), march)
    log = sim.run()
    a = log.arrays()
    assert not sim.fell and not sim.diverged
    assert sim.time == pytest.approx(6.5, abs=0.01)
    assert sim.planner.n_steps >= 6
    assert sim.controller.qp.failures == 0
    # The feet really lifted and landed: each foot's measured contact dropped out several times.
    for k in (0, 1):
        lifts = np.sum(np.diff(a["measured_contact"][:, k]) < 0)
        assert lifts >= 3
    assert np.sqrt(np.mean(np.sum(a["com_error"] ** 2, axis=1))) < 0.01
