"""The bench's floor: one native env step against the compiled work it cannot avoid.

One step of ``ETSCMarch-v0`` (10 control ticks) has to run 20 ``mj_step`` and 10 control ticks
(the pinocchio passes, the extended maps and the contact QP); everything else (the Python
glue, the sensing and the copies) is overhead. :func:`bench_floor` times, in one process and
on one clock (CPU time, ``time.process_time_ns``), the native env step and that floor replayed
from the env's own states: the MuJoCo state at the start of each recorded step is restored
into a second MjData, then 10 times the compiled controller's tick (``_native.Controller.compute``,
the binding that runs one control tick) and the two MuJoCo steps of the native ``Stepper``
(``mj_step`` x 2 in C++) are timed. The ratio env step / floor is the figure to read.
"""

from __future__ import annotations

import statistics
import time
from typing import Any

#: Env steps per timed block, and blocks (the medians are over the blocks).
FLOOR_STEPS = 200
FLOOR_REPEATS = 5


def bench_floor(
    n_steps: int = FLOOR_STEPS, repeats: int = FLOOR_REPEATS, robot: str = "humanoid"
) -> dict[str, Any]:
    """CPU µs of one native env step, of its floor (20 mj_step + 10 ticks) and their ratio.

    Args:
        n_steps: env steps per timed block (>= 1); the floor replays the first block's states.
        repeats: timed blocks (>= 1); each figure is the median over the blocks.
        robot: the robot of ``ETSCMarch-v0`` (default the paper's).

    Returns ``floor_env_step_us``, ``floor_us``, ``floor_tick_us`` (10 ticks),
    ``floor_mujoco_us`` (20 mj_step) and ``floor_ratio``; each "unavailable: why" without the
    native backend.
    """
    if n_steps < 1 or repeats < 1:
        raise ValueError(f"n_steps and repeats must be >= 1, got {n_steps}, {repeats}")
    keys = ("floor_env_step_us", "floor_us", "floor_tick_us", "floor_mujoco_us", "floor_ratio")
    try:
        return _bench_floor(n_steps, repeats, robot)
    except ImportError as exc:  # the native module is not built
        return {key: f"unavailable: {exc}" for key in keys}


#: The compiled tick's contact mode of (left, right) in contact.
_MODES = {(False, False): 0, (True, False): 1, (False, True): 2, (True, True): 3}


def tick_inputs(sim: Any, stepper: Any, data: Any) -> tuple[Any, Any, Any, int]:
    """(q, v, flat reference, contact mode) of the compiled tick at ``data``'s state.

    The mode is that of the feet planned and measured in contact, else the planned ones.
    """
    from etsc_gym.control.reference import flat_reference

    q, v = stepper.pin_state()
    ref = sim.reference_at(float(data.time))
    planned, measured = ref.planned_contact, stepper.measure().in_contact
    mode = _MODES[(bool(planned[0] and measured[0]), bool(planned[1] and measured[1]))]
    if mode == 0:
        mode = _MODES[(bool(planned[0]), bool(planned[1]))]
    return q, v, flat_reference(ref), mode


def _bench_floor(n_steps: int, repeats: int, robot: str) -> dict[str, Any]:
    import mujoco
    import numpy as np

    from etsc_gym.bench.environment import make_march_env
    from etsc_gym.control.native import NativeController, native_module

    native_module()
    env = make_march_env("native", robot)
    sim = env.unwrapped.sim
    action = np.zeros(env.action_space.shape, dtype=env.action_space.dtype)
    spec = mujoco.mjtState.mjSTATE_INTEGRATION
    size = mujoco.mj_stateSize(sim.model, spec)
    clock = time.process_time_ns

    def block(record: list[np.ndarray] | None) -> float:
        """CPU ns per env step over n_steps steps (recording the states outside the clock)."""
        total = 0
        for _ in range(n_steps):
            if record is not None:
                state = np.empty(size)
                mujoco.mj_getState(sim.model, sim.data, state, spec)
                record.append(state)
            t0 = clock()
            _, _, terminated, truncated, _ = env.step(action)
            total += clock() - t0
            if terminated or truncated:
                env.reset()
        return total / n_steps

    env.reset(seed=0)
    env.step(action)  # the first step outside the timing
    states: list[np.ndarray] = []
    block(states)
    step_ns = [block(None) for _ in range(repeats)]

    # The floor, replayed from the recorded states on a second MjData.
    data = mujoco.MjData(sim.model)
    stepper = sim.stepper_on(data, native=True)
    controller = NativeController(sim.robot, sim.controller.config)
    core = controller._core
    small, big = np.empty(core.small_size), np.empty(core.big_size)
    ticks = env.unwrapped.control_ticks_per_step

    def replay() -> tuple[float, float]:
        """CPU ns per step of the 10 ticks and of the 20 mj_step."""
        tick_ns = mj_ns = 0
        for state in states:
            mujoco.mj_setState(sim.model, data, state, spec)
            mujoco.mj_forward(sim.model, data)
            for _ in range(ticks):
                q, v, flat, mode = tick_inputs(sim, stepper, data)
                t0 = clock()
                core.compute(q, v, flat, mode, None, small, big)
                t1 = clock()
                fell, _ = stepper.step(small[: sim.robot.n])
                t2 = clock()
                tick_ns += t1 - t0
                mj_ns += t2 - t1
                if fell:
                    break
        return tick_ns / len(states), mj_ns / len(states)

    replays = [replay() for _ in range(repeats)]
    env.close()
    tick = statistics.median(r[0] for r in replays) / 1e3
    mj = statistics.median(r[1] for r in replays) / 1e3
    step = statistics.median(step_ns) / 1e3
    return {
        "floor_env_step_us": step,
        "floor_us": tick + mj,
        "floor_tick_us": tick,
        "floor_mujoco_us": mj,
        "floor_ratio": step / (tick + mj),
    }
