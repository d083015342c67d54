"""The actuator model of the simulated robot: torque limits and an optional first-order lag.

The MJCF's motors carry the torque limits (``ctrlrange``, ``ctrllimited``): MuJoCo clamps the
commanded torque to them, and the controllers clip their torque to the same limits
(``Robot.torque_limits``). With a time constant T > 0 each motor becomes a first-order filter
(MuJoCo's ``dyntype="filterexact"``, ``dynprm[0] = T``): the applied torque τ_a follows the
commanded τ_c as T dτ_a/dt = τ_c - τ_a, integrated exactly over each 1 ms MuJoCo step. The
filter's state lives in ``MjData.act`` (one per motor), so the compiled tick, the Python
tick, copies and pickles carry it unchanged. The model is edited with ``mujoco.MjSpec``
before compiling; with T = 0 it is the MJCF compiled as is (bitwise today's model).
"""

from __future__ import annotations

import math
from pathlib import Path

import mujoco
import numpy as np

__all__ = ["hold_torque", "load_model"]


def load_model(path: Path, actuator_time_constant: float = 0.0) -> mujoco.MjModel:
    """The MuJoCo model of the MJCF at `path`, its motors lagged by `actuator_time_constant` [s].

    Raises:
        ValueError: a negative or non-finite time constant.
    """
    T = float(actuator_time_constant)
    if not math.isfinite(T) or T < 0.0:
        raise ValueError(f"actuator_time_constant must be a finite number >= 0 [s], got {T!r}")
    if T == 0.0:
        return mujoco.MjModel.from_xml_path(str(path))
    spec = mujoco.MjSpec.from_file(str(path))
    for actuator in spec.actuators:
        actuator.dyntype = mujoco.mjtDyn.mjDYN_FILTEREXACT
        actuator.dynprm[0] = T
    return spec.compile()


def hold_torque(model: mujoco.MjModel, data: mujoco.MjData, tau: np.ndarray) -> None:
    """Set the lagged motors' state to the torque `tau` [N m] (clamped to ``ctrlrange``).

    At a reset the filters start at the torque the controller commands there, not at zero
    (a robot standing on motors at zero torque would sag for the first few ticks). Nothing to
    do without a lag (``model.na == 0``).
    """
    if model.na == 0:
        return
    lo, hi = model.actuator_ctrlrange[:, 0], model.actuator_ctrlrange[:, 1]
    data.act[:] = np.clip(np.asarray(tau, dtype=float), lo, hi)
