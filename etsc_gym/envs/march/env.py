"""The ``ETSCMarch-v0`` environment class: its wiring and its documentation.

The spaces are in :mod:`etsc_gym.envs.march.spaces`, the rewards in
:mod:`etsc_gym.envs.march.rewards`, the per-episode randomization in
:mod:`etsc_gym.sim.randomization`; the simulation (:class:`MarchSimulation`) owns the tick.
"""

from __future__ import annotations

import math
import os
import sys
import time
from collections import deque
from dataclasses import replace
from numbers import Integral
from typing import Any

import gymnasium
import numpy as np
from gymnasium import spaces

from etsc_gym.control.config import CONTROLLERS, Gains, robot_controller_config, robot_gains
from etsc_gym.control.controller import ControlOutput
from etsc_gym.control.march_config import MarchConfig
from etsc_gym.control.native import Controller, resolve_robot_backend
from etsc_gym.control.qp.config import ContactQPConfig
from etsc_gym.envs.march.diagnostics import diagnostics, reset_health, start_health, step_health
from etsc_gym.envs.march.latency import DelayLine, StepSchedule, join_records
from etsc_gym.envs.march.rewards import (
    COM_ERROR_SCALE,
    COM_PENALTY_FORMS,
    PENALTY_FORMS,
    RewardOptions,
    com_sums,
    get_reward,
    step_summary,
)
from etsc_gym.envs.march.spaces import (
    ACTION_MODES,
    OBSERVATION_STRUCTURE,
    SELECT_CONTROLLERS,
    action_dim,
    check_action,
    gains_from_action,
    history_bounds,
    history_structure,
    observation_layout,
    observation_vector,
    residual_scales,
    select_action_value,
    select_controller,
    stack_history,
)
from etsc_gym.model.described import PAPER_ROBOT, load_robot_for
from etsc_gym.sim.randomization import EpisodeDraw, Randomization, draw_reset_state
from etsc_gym.sim.records import Measured
from etsc_gym.sim.simulation import MarchSimulation, SimConfig
from etsc_gym.validation import finite_pair, finite_real

__all__ = ["ON_QP_FAILURE", "RENDER_MODES", "ETSCMarchEnv"]

#: Render modes.
RENDER_MODES: tuple[str | None, ...] = (None, "human", "rgb_array")
#: The policies after a failed contact QP (`on_qp_failure`).
ON_QP_FAILURE: tuple[str, ...] = ("hold_last", "terminate", "zero_force")
_MAX_DELAY = 1000  # [ticks] longest action / observation delay accepted (2 s)
_MAX_HISTORY = 64  # longest observation history accepted
_MAX_IMAGE = 4096  # [px] largest render width / height accepted
_MAX_KERNELS = 16  # most CoM reward kernels accepted (com_kernel_widths)
_REMOVED: Any = object()  # default of the removed arguments (TypeError naming the new name)


# --------------------------------------------------------------------------------------------
# kwarg validation
# --------------------------------------------------------------------------------------------
def _choice(name: str, value: Any, choices: tuple[Any, ...]) -> Any:
    if not any(value is c or (isinstance(value, str) and value == c) for c in choices):
        raise ValueError(f"{name} must be one of {choices}, got {value!r}")
    return value


def _widths(name: str, value: Any) -> tuple[float, ...]:
    """A tuple (or list: JSON) of 1 to _MAX_KERNELS finite widths in [1e-4, 1] m."""
    ok = isinstance(value, (tuple, list)) and 1 <= len(value) <= _MAX_KERNELS
    widths: list[float] = []
    for x in value if ok else ():
        try:
            widths.append(finite_real(name, x, 1e-4, 1.0))
        except ValueError:
            ok = False
    if not ok:
        raise ValueError(
            f"{name} must be a non-empty tuple of at most {_MAX_KERNELS} widths, each a finite "
            f"number in [0.0001, 1] m, got {value!r}"
        )
    return tuple(widths)


def _int(name: str, value: Any, lo: int, hi: int) -> int:
    if isinstance(value, bool) or not isinstance(value, Integral) or not lo <= int(value) <= hi:
        raise ValueError(f"{name} must be an int in [{lo}, {hi}], got {value!r}")
    return int(value)


# --------------------------------------------------------------------------------------------
# The environment
# --------------------------------------------------------------------------------------------
class ETSCMarchEnv(gymnasium.Env[np.ndarray, np.ndarray]):
    r"""Marching in place under an analytic whole-body controller that the agent acts on.

    ## Description

    The 28-DoF humanoid of the paper (6 floating + 22 joints, MuJoCo at 1 kHz) marches in place
    under one of the analytic whole-body controllers of the extended task space (KDC, IDC or
    OSC, 500 Hz, contact forces from a QP), as in `etsc_gym.sim.MarchSimulation`. The plan
    (Sec. 4.1): 0.5 s standing, then alternating steps (0.4 s double support, 0.1 s swing
    landing at `touchdown_velocity`), then standing until `episode_duration`. The agent does not
    replace the controller; it acts on it, in one of three modes:

    - `"residual"`: add a residual δẍ_E to the controller's reference acceleration ẍ_E^ref;
    - `"gains"`: rescale the controller's ten gains;
    - `"select"`: choose the controller (KDC / IDC / OSC) and its gains.

    One env step is `control_ticks_per_step` control ticks (default 10: a 50 Hz policy), the
    action held over them; `env.unwrapped.dt = control_ticks_per_step * 0.002 s`. The **zero
    action is exactly the analytic baseline** in the residual and gains modes (bitwise the
    trajectory of `MarchSimulation` run alone with the same config); in select mode the action
    `env.unwrapped.baseline_action()` is (component 0 in the controller's third, gains zero).

    `import etsc_gym` registers the env. Where worker processes are started by spawn or
    forkserver and do not import etsc_gym themselves (stable-baselines3's `SubprocVecEnv`), make
    it as `"etsc_gym:ETSCMarch-v0"`, which imports the package in each worker.

    ## Action Space

    Always `Box(-1, 1, (d,), float32)`. An action outside the box is clipped to [-1, 1]; an
    action with NaN/inf, of a non-numeric dtype (bool, object, str) or of the wrong shape
    raises `ValueError` (naming the expected shape).

    **residual** (d = 28): δẍ_E = `residual_scale` * scale * action, added to ẍ_E^ref at each
    tick, in the rows of x_E (an all-zero action passes no residual at all):

    | action rows  | block                       | scale per unit action    |
    |--------------|-----------------------------|--------------------------|
    | 0:3          | CoM                         | 2 m/s²                   |
    | 3:6          | base orientation            | 5 rad/s²                 |
    | 6:9, 9:12    | left foot linear, angular   | 10 m/s², 10 rad/s²       |
    | 12:15, 15:18 | right foot linear, angular  | 10 m/s², 10 rad/s²       |
    | 18:21, 21:24 | left hand, right hand       | 5 m/s²                   |
    | 24:28        | null space x_N              | 5 1/s² (x_N is unitless) |

    **gains** (d = 10): gain_i = nominal_i * `gain_range` ** action_i for, in order, `kp_com`,
    `kd_com`, `kp_base`, `kd_base`, `kp_foot`, `kd_foot`, `kp_hand`, `kd_hand`, `kd_null`,
    `ki_null` (nominal: `etsc_gym.control.config.Gains()`; with `gain_range` = 4 each gain
    spans [nominal / 4, 4 nominal]). Zero is exactly the nominal gains.

    **select** (d = 11): component 0 picks the controller by thirds of [-1, 1]: [-1, -1/3)
    KDC, [-1/3, 1/3) IDC, [1/3, 1] OSC; components 1..10 are the gain multipliers as in gains
    mode. One `WholeBodyController` per kind is kept (same `Robot`). When the choice changes,
    the simulation's controller is swapped and the newly active controller is reset before its
    first tick: its null-space integrator ∫ė_N, its ẍ_N,d history (so ẍ_N,d = 0 on that tick)
    and its QP warm starts are forgotten. At reset, the `controller` argument is active.

    **Other robots** (`robot="g1"`, `"talos"` or a description file; (a) is
    `etsc_gym.robots.robot_names()`; docs/robots.md): the residual has nv = n + 6 rows (G1
    35, Talos 38; null block 24:nv of r = nv - 24 rows),
    the observation's `null_error_*` fields r and `joint_*` fields n entries (pinocchio joint
    order, `robot.joint_names`); `observation_structure` (an instance attribute) names them.
    `touchdown_velocity` defaults to the description's plan, the gains to its `[gains]`; the
    controllers and the simulation step run on either backend, the compiled one by default
    (docs/native.md, "Described robots").

    ## Observation Space

    `Box(float32)` of 112 values; `ETSCMarchEnv.observation_structure` maps each field name to
    its slice. Each field is value / scale, clipped to ±100 (the unit fields to their range):

    | slice   | name                    | value                                   | scale     |
    |---------|-------------------------|-----------------------------------------|-----------|
    | 0:24    | `task_error`            | e = x_d - x (24 task rows, see below)   | (a)       |
    | 24:48   | `task_error_rate`       | ė, same rows                            | (b)       |
    | 48:52   | `null_error_rate`       | ė_N = ẋ_N,d - ẋ_N (controller's x_N)    | 0.1 1/s   |
    | 52:56   | `null_error_integral`   | ∫ė_N dt, the integrator (bounded ±0.5)  | 0.01      |
    | 56:78   | `joint_positions`       | q, paper joint order                    | 1 rad     |
    | 78:100  | `joint_velocities`      | q̇                                       | 2 rad/s   |
    | 100:103 | `gravity_in_base`       | R_B^T (0, 0, -1): the base orientation  | 1         |
    | 103:106 | `base_angular_velocity` | ω_B in the base frame (an IMU's)        | 0.5 rad/s |
    | 106:108 | `gait_phase`            | (sin 2πφ, cos 2πφ), φ the plan's phase  | 1         |
    | 108:110 | `planned_contact`       | (left, right) planned in contact, 0 / 1 | 1         |
    | 110:112 | `measured_contact`      | (left, right) touching in MuJoCo, 0 / 1 | 1         |

    Task rows (world axes): CoM 0:3, base orientation 3:6, left foot position 6:9 and
    orientation 9:12, right foot 12:15 and 15:18, left hand 18:21, right hand 21:24. (a): 0.01 m
    for positions, 0.05 rad for orientations. (b): CoM 0.1 m/s, base 0.5 rad/s, feet 0.5 m/s
    and 0.5 rad/s, hands 0.1 m/s. φ is 0 while standing (settle and final phases).

    e, ė and ė_N are the controller's errors of the last control tick of the step, i.e. of the
    state one tick (2 ms) before the returned state (computing them again at the new state would
    cost a controller evaluation per step); ∫ė_N is the active controller's integrator now. The
    joint, base and contact fields are those of the current state, the gait phase and planned
    contacts those of the plan at the current time (the next tick's). At reset, before any
    tick, e, ė and ė_N come from an evaluation of the active controller's law at the reset state
    by a separate probe controller (the active one and the simulation are untouched), ∫ė_N = 0.
    Non-finite values (a diverged simulation) are replaced by 0 or the bounds.

    ## Rewards

    Each term is computed from the step mean of its per-tick quantity over the control ticks
    of the step, reported in `info["reward_<term>"]`, and the reward is their sum in this
    order (exactly, `==`):

    | term             | per tick quantity q (x: its step mean)                | weight (default) |
    |------------------|-------------------------------------------------------|------------------|
    | `reward_com`     | mean_j exp(-(‖e_G‖ / w_j)²) (b); term `com_weight` * x | 1.0              |
    | `reward_slip`    | Σ_k min((‖v_xy,k‖ / 0.05 m/s)², 100); -`slip_weight` * f(x) | 1.0        |
    | `reward_null`    | min(‖ė_N / 0.1 1/s‖², 100); -`null_weight` * f(x)      | 1.0              |
    | `reward_torque`  | mean_i((τ_i / τ_max,i)²); -`torque_weight` * f(x)      | 1.0              |
    | `reward_healthy` | `healthy_reward` if the step did not terminate        | 5.0              |
    | `reward_com_penalty` (c) | min(P(‖e_G‖), 100); -`com_penalty_weight` * x  | 0.0              |
    | `reward_fall` (c) | -`fall_penalty` on a terminating step, else 0        | 0.0              |

    f(x) = x / (1 + x) with `penalty_form="saturated"` (the default), f(x) = x with
    `"linear"`. e_G is the CoM error; v_xy,k the horizontal velocity of the sole of foot k,
    summed over the feet measured in contact after the tick; τ the applied (clipped) torques,
    τ_max the motor limits. The caps (100 per foot and per tick) bound the quantities of a
    falling robot, like Humanoid-v5's `contact_cost_range`.

    (b): w_j the `com_kernel_widths` [m], each kernel weighted `com_weight` / len(widths); the
    default (0.01,) is the single 1 cm kernel, flat beyond about 2 cm. Several widths, e.g.
    (0.005, 0.02, 0.08), keep a gradient at every error scale. (c): reported, and summed after
    the five above in this order, only when the weight is not 0 (the default reward and info
    are bitwise those without these options). P is the non-saturating CoM penalty of
    `com_penalty_form`, with x = ‖e_G‖ / 0.01 m and d = `com_huber_delta` / 0.01 m: "huber"
    (the default) x² / (2 d) for x <= d, x - d / 2 beyond (slope 1 per cm of error beyond
    `com_huber_delta`), "l2" x², "l1" x; capped at 100 per tick like the penalties above (10
    cm of error for "l2"). Keep `com_penalty_weight` times the penalty of the errors met while
    standing well below `healthy_reward` (a standing step should stay worth more than 0), or
    ending the episode early pays; `fall_penalty` makes a fall cost that much more.
    The alive bonus `healthy_reward` and the fall penalty are the two weights of the episode's
    end: `reward_healthy` is withheld and `reward_fall` = -`fall_penalty` paid on the same
    steps, those that terminate (a fall, a divergence, or a QP failure with
    `on_qp_failure="terminate"`: a divergence or QP stop exempt from it would be a cheaper way
    to end an episode), never on a truncation. These terms need the step's per-tick CoM errors:
    they are computed from its tick rows (exactly, on both backends), and only when the
    options are not at their defaults.

    The defaults follow Humanoid-v5's `healthy_reward` convention and rank staying up first:
    each saturated penalty is below its weight (half of it at one unit: 5 cm/s of slip, 0.1 1/s
    of ė_N, all joints at their limits), so a standing step earns at least `healthy_reward` -
    (`slip_weight` + `null_weight` + `torque_weight`) = 2 > 0 and at most 6, and the step of a
    fall at most `com_weight` = 1: every step survived is worth more than falling, for any
    action (docs/rl.md, "The reward", has the analysis). The baseline earns about 6 per step.
    The reward before these defaults is `healthy_reward=1, slip_weight=null_weight=
    torque_weight=0.1, penalty_form="linear"` (the baseline then earns about 2 per step; its
    first step pays about -0.5 of slip for MuJoCo's contact settling after the reset).

    Diagnostics in `info` (of the last tick of the step unless said): `delta_G_norm` ‖δ_G‖ (the
    base wrench the QP could not realize), `delta_C_norm` [N] ‖planned - measured foot contact
    forces‖ (the force rows of λ̃^opt vs. MuJoCo, both feet), `Lambda_N_norm` ‖Λ̃_N‖_F
    (Frobenius norm of the null rows x task columns of Λ_E; 0 for IDC), `qp_status`,
    `qp_failures` (this episode, all controllers), `foot_slip` [m] (max over the step's ticks
    of the horizontal distance of a foot from its reference while planned and measured in
    contact: the study's slip), `foot_slip_speed` [m/s] (max horizontal sole speed in
    contact), `com_error_rms` [m], `null_error_rms` [1/s], `torque_rms` [N m] (RMS over the
    step's ticks), `ticks` (control ticks run in the step), `controller` (active kind), `gains`
    (dict), `fell`, `diverged`, `time` [s]. `reset()` returns the diagnostics too.

    Controller health, every step (from the controllers' own counters, no recomputation):
    `qp_failed` (a QP of the step used its fallback), `qp_fallbacks` (fallbacks this episode,
    = `qp_failures`), `qp_iterations` (active-set iterations of the last tick's QP, 0 without
    contact), `qp_kkt_residual` (the KKT residual of the last tick's QP (15) at its returned
    forces: the natural residual ‖x - Π_C(x - ∇)‖_∞ in the QP's scaled units, force / 100 N;
    round-off (about 1e-13) at a solution, large for a fallback's forces, 0 without contact),
    `task_jacobian_sigma_min` (σ_min of Ĵ_T, the task Jacobian's 18 x 22 joint
    block, at the last tick's state: the distance from a singular posture such as straight
    knees; about 0.06 standing), `torque_saturation_frac` (fraction of the step's ticks on
    which a commanded joint torque exceeded its motor limit and was clipped) and
    `torque_over_limit_max` [N m] (the largest excess |τ_i| - τ_max,i of a commanded torque in
    the step, 0 if none). At reset they are 0 (σ_min: that of the reset state). A vector env
    returns each as an array of shape (num_envs,).

    ## Starting State

    Standing still in the model's standing pose (`Robot.q_stand`), both soles on the floor; the
    march is planned from the measured poses. With `reset_noise_scale` = s > 0 each of the 22
    joint angles gets uniform noise U(-s, s) [rad] and each joint velocity U(-s, s) [rad/s]
    (from the env's seeded `np_random`), the base velocity stays zero and the base height is
    shifted so that the lower sole origin is on the floor. When the angle noise would leave the
    soles laterally overlapping or crossed (hip and ankle roll, hip yaw), the 12 leg joints'
    angle noise is shrunk by the largest factor that keeps them apart
    (`etsc_gym.sim.randomization.draw_reset_state`), so every `reset_noise_scale` up to 0.5
    gives a valid plan. The default s = 0 keeps the nominal task deterministic, and the zero
    action the analytic baseline, whatever the seed.

    ## Episode End

    - **Terminated** on a fall, the simulation's fall detection (`SimConfig`): CoM below
      0.55 m or base tilt from upright above 0.7 rad; or on a divergence (non-finite state,
      MuJoCo's bad-acceleration warning, a failed controller evaluation), which also sets
      `info["diverged"] = True` (never an exception). `reward_healthy` is 0 on that step
      (and `reward_fall`, when `fall_penalty` > 0, is -`fall_penalty`).
      Calling `step()` again before `reset()` raises `RuntimeError` (so does `step()` before
      the first `reset()`).
    - **Truncated** when the plan's duration is reached: after ceil(`episode_duration` / dt)
      steps (300 at the defaults, `env.unwrapped.n_steps`), by the env itself. The registered
      specs have `max_episode_steps=None` (no `TimeLimit`), so another `episode_duration` or
      `control_ticks_per_step` runs its whole plan; `gymnasium.make(...,
      max_episode_steps=k)` still adds a `TimeLimit` of k steps. Stepping on after a
      truncation holds the final standing reference.

    ## Copies

    `pickle` and `copy.deepcopy` work at any time (Gymnasium's pickle check passes). A copy
    holds the whole state: MuJoCo's data, the plan, each controller's integrator and the QP
    solvers' warm starts (the daqp backend rebuilds its model with the last active set), and
    the env's generator, so a copy made mid-episode and the original, stepped with the same
    actions, give bitwise the same observations, rewards and infos. The renderer and viewer
    are not copied (a copy opens its own on the next `render()`); a pickled env is about 4.5 MB.

    ## Arguments

    | kwarg                      | default      | valid                            | meaning     |
    |----------------------------|--------------|----------------------------------|-------------|
    | `action_mode`              | `"residual"` | "residual", "gains", "select"    | the action  |
    | `controller`               | `"idc"`      | `"kdc"`, `"idc"`, `"osc"`        | base        |
    | `control_ticks_per_step`   | 10           | int in [1, 500]                  | ticks/step  |
    | `episode_duration`         | 6.0          | [1.4, 600] s                     | plan length |
    | `touchdown_velocity`       | -0.5         | [-5, 0) m/s                      | touchdown   |
    | `reset_noise_scale`        | 0.0          | [0, 0.5] rad, rad/s              | reset noise |
    | `render_mode`              | None         | None, `"human"`, `"rgb_array"`   |             |
    | `width`, `height`          | 640, 480     | int in [1, 4096] px              | image size  |
    | `com_weight`               | 1.0          | [0, 1e6]                         | reward_com  |
    | `slip_weight`              | 1.0          | [0, 1e6]                         | reward_slip |
    | `null_weight`              | 1.0          | [0, 1e6]                         | reward_null |
    | `torque_weight`            | 1.0          | [0, 1e6]                         | torque      |
    | `healthy_reward`           | 5.0          | [0, 1e6]                         | alive bonus |
    | `residual_scale`           | 1.0          | [0, 100]                         | residual x  |
    | `gain_range`               | 4.0          | [1, 100]                         | gains range |
    | `push_force`               | 0.0          | [0, 1e4] N                       | push size   |
    | `push_duration`            | 0.1          | [0.002, 10] s                    | push length |
    | `push_interval`            | (1.0, 2.0)   | [push_duration, 600] s, lo <= hi | push period |
    | `touchdown_velocity_range` | None         | None or lo <= hi in [-5, 0) m/s  | touchdown   |
    | `mass_randomization`       | 0.0          | [0, 0.5)                         | mass scale  |
    | `robot`                    | `"humanoid"` | a shipped name (a) or a description file | robot |
    | `friction_range`           | None         | None or lo <= hi in [0.01, 10]   | friction    |
    | `observation_noise`        | 0.0          | [0, 10] (scaled units)           | obs noise   |
    | `penalty_form`             | "saturated"  | "saturated", "linear"            | penalties   |
    | `backend`                  | None         | None, "python", "native"         | compute     |
    | `action_delay_ticks`       | 0            | int in [0, 1000] ticks of 2 ms   | act. delay  |
    | `observation_delay_ticks`  | 0            | int in [0, 1000] ticks of 2 ms   | obs. delay  |
    | `observation_history`      | 1            | int in [1, 64]                   | obs. stack  |
    | `actuator_time_constant`   | 0.0          | [0, 1] s                         | motor lag   |
    | `on_qp_failure`            | "hold_last"  | "hold_last", "terminate", "zero_force" (a) |   |
    | `gains_preset`             | None         | None or a registered preset name | base gains  |
    | `com_kernel_widths`        | (0.01,)      | 1 to 16 widths in [1e-4, 1] m    | reward_com  |
    | `com_penalty_weight`       | 0.0          | [0, 1e6]                         | CoM penalty |
    | `com_penalty_form`         | "huber"      | "huber", "l2", "l1"              | its shape   |
    | `com_huber_delta`          | 0.02         | [1e-4, 1] m                      | Huber's δ   |
    | `fall_penalty`             | 0.0          | [0, 1e6] (subtracted)            | reward_fall |

    (a): the contact-QP failure policy. The five from `action_delay_ticks` to `on_qp_failure` are
    the Hardware realism section's. The five from `com_kernel_widths` to `fall_penalty` shape
    the reward (Rewards, (b) and (c)); their defaults are the reward above, bitwise.
    `residual_scale` multiplies every residual scale above; `gain_range` is the base of the
    gain multipliers (gain = nominal * gain_range ** a). The seven from `push_force` to
    `observation_noise` make the task harder (see Randomization); their defaults are the
    nominal task, bitwise. Pairs and `com_kernel_widths` may be given as tuples or lists
    (JSON).
    `backend` selects the implementation of the controllers and the simulation step
    (docs/native.md): "native" (the compiled module: an env step's ticks in one C++ call) or
    "python" (the readable reference); None reads `ETSC_GYM_BACKEND`, else native (Python,
    with a warning, when the compiled module cannot be loaded).
    `gains_preset` names a registered gains preset (`etsc_gym.control.presets`) of the
    `controller` and the `robot`: its constant gains replace the nominal ones as the gains of
    the zero action (residual mode: the zero residual is bitwise the preset; gains mode: the
    multipliers scale the preset's gains); not with the select mode.
    A bad value raises `ValueError` naming the argument, the value and the valid values; an
    unknown argument is a `TypeError` (the former names `impact_velocity` and
    `impact_velocity_range` too, naming `touchdown_velocity` and `touchdown_velocity_range`).

    ## Randomization (`ETSCMarchPush-v0`)

    Every draw comes from the env's `np_random`, seeded by `reset(seed=...)`: the same seed
    and actions give bitwise the same episode. The arguments make the env's `randomization`
    (an `etsc_gym.sim.randomization.Randomization`), whose draw the simulation applies at
    reset; assigning another `Randomization` to `env.unwrapped.randomization` takes effect at
    the next reset. At reset, after the `reset_noise_scale` draws,
    in this order (each only when its argument is not at its nominal setting):

    - **touchdown speed**: with `touchdown_velocity_range` = (lo, hi) the swing foot lands at
      U(lo, hi) m/s this episode (for every step) instead of `touchdown_velocity`.
    - **masses**: with `mass_randomization` = x > 0 each MuJoCo body's mass and inertia are
      scaled by one factor U(1 - x, 1 + x) per body (`mujoco.mj_setConst` then updates the
      derived constants). The nominal values are restored at every reset before the draw.
      The controller keeps its nominal pinocchio model: the mismatch is part of the task.
    - **friction**: with `friction_range` = (lo, hi) the sliding friction of the floor and of
      the 8 sole contact points (MuJoCo's `geom_friction[:, 0]`, nominal 1.0) is U(lo, hi).
      The controller's QP still assumes μ = 0.7.
    - **pushes**: with `push_force` = F > 0, pushes start at the times t_1 < t_2 < ... before
      `episode_duration`, t_1 and each t_(i+1) - t_i drawn U(`push_interval`); push i is a
      horizontal force of magnitude U(0.5, 1) F in a uniform random direction, applied on the
      chest body (MuJoCo `xfrc_applied`, at its centre of mass, no torque) during
      [t_i, t_i + `push_duration`). It is set before each control tick and cleared as soon as
      the window is over. `push_interval[0] >= push_duration`, so pushes never overlap.

    `info["episode_params"]` of `reset()` holds the draws: `touchdown_velocity` [m/s],
    `mass_scale` (per MuJoCo body, 1 for the world body), `total_mass` [kg], `friction`,
    `push_start_times` [s] (a tuple of the k start times) and `push_forces` [N] (a tuple of k
    (x, y, z) tuples; tuples, as k differs between episodes, so that Gymnasium's vector envs
    batch them as object arrays) (the nominal values when not drawn;
    `env.unwrapped.episode_params` is the same). Each step's info has `push_active` (a
    push acted during one of the step's ticks) and `push_force_vector` [N] (the force of the
    last pushed tick of the step, zeros if none); `reset()` reports False and zeros.

    **observation noise**: with `observation_noise` = σ > 0, N(0, σ²) noise is added to
    every scaled observation (so σ = 0.01 is 0.1 mm of CoM error, 0.01 rad of joint angle)
    before the clipping, at every step and at reset too (a sensor's noise), except to
    `gait_phase` and `planned_contact` (the plan is known exactly). It only affects what the
    agent sees: the controller and the rewards use the true state.

    ## Hardware realism

    Five arguments model what a policy meets on hardware; each default is the task above,
    bitwise (docs/realism.md has the variant `ETSCMarchPushLatency-v0` and what latency costs
    the baselines).

    - `action_delay_ticks` = d_a: the action sent at a step takes effect d_a control ticks
      (2 ms each) after the step's first tick; until then the previous action stays in effect
      (the baseline action before the first). A step is split at that tick, so a delay need
      not be a multiple of `control_ticks_per_step`; longer delays queue the actions.
    - `observation_delay_ticks` = d_o: the observation returned at a step's end is the one of
      the tick d_o ticks before it (all its fields, the plan's and the errors of the tick
      before it included; at reset and while the delay reaches before the episode: the reset
      observation). Observation noise is drawn when the observation is taken.
    - `observation_history` = k: the observation holds the last k observations and the k - 1
      actions between them, oldest first (o_{t-k+1}, a_{t-k+1}, ..., a_{t-1}, o_t; a_{t-j}
      the action sent with o_{t-j} seen); `env.unwrapped.observation_structure` names every
      slice (`"<field>"` for o_t, `"<field>@-j"` and `"action@-j"` for the older ones). At
      reset the history is the reset observation and the baseline action repeated.
    - `actuator_time_constant` = T > 0: each motor is a first-order lag, T dτ_a/dt = τ_c -
      τ_a (MuJoCo's `filterexact` actuator dynamics, the state in `MjData.act`, started at the
      reset's commanded torque). The torque limits are the MJCF's `ctrlrange` in any case:
      the controllers clip to them and MuJoCo clamps to them.
    - `on_qp_failure`: what a failed contact QP gives: "hold_last" (the last successful
      forces of the same contact mode, else a static distribution: the fallback of
      `etsc_gym.control.qp.ContactQP`), "zero_force" (no contact forces in the torque), or
      "terminate" (as hold_last, and the episode terminates after the step with
      `info["qp_failed"]`).

    With a delay the env is not Markov in its observation (the actions in flight and the age
    of the observation matter); an `observation_history` k >= ceil(d_a /
    `control_ticks_per_step`) + 1 puts the actions in flight in the observation.

    ## Rendering

    `"rgb_array"` returns a (height, width, 3) uint8 image from the MJCF's `"track"` camera
    (it follows the CoM) through `mujoco.Renderer`; `"human"` opens `mujoco.viewer` (passive,
    the same camera, paced to real time), which needs a display (`RuntimeError` otherwise).
    Without a display, `import etsc_gym` sets `MUJOCO_GL=osmesa` (or `egl`) before MuJoCo is
    imported, for offscreen rendering. `close()` releases the renderer and the viewer.
    """

    metadata = {  # noqa: RUF012 (Gymnasium's convention; render_fps is set per instance)
        "render_modes": ["human", "rgb_array"],
        "render_fps": 50,
    }
    #: Field name -> slice of the observation (see the class docstring); an instance with
    #: `observation_history` > 1 has its own (`spaces.history_structure`).
    observation_structure: dict[str, slice] = OBSERVATION_STRUCTURE

    def __init__(
        self,
        action_mode: str = "residual",
        controller: str = "idc",
        control_ticks_per_step: int = 10,
        episode_duration: float = 6.0,
        touchdown_velocity: float | None = None,
        reset_noise_scale: float = 0.0,
        render_mode: str | None = None,
        width: int = 640,
        height: int = 480,
        com_weight: float = 1.0,
        slip_weight: float = 1.0,
        null_weight: float = 1.0,
        torque_weight: float = 1.0,
        healthy_reward: float = 5.0,
        residual_scale: float = 1.0,
        gain_range: float = 4.0,
        push_force: float = 0.0,
        push_duration: float = 0.1,
        push_interval: tuple[float, float] = (1.0, 2.0),
        touchdown_velocity_range: tuple[float, float] | None = None,
        mass_randomization: float = 0.0,
        friction_range: tuple[float, float] | None = None,
        observation_noise: float = 0.0,
        penalty_form: str = "saturated",
        backend: str | None = None,
        action_delay_ticks: int = 0,
        observation_delay_ticks: int = 0,
        observation_history: int = 1,
        actuator_time_constant: float = 0.0,
        on_qp_failure: str = "hold_last",
        gains_preset: str | None = None,
        com_kernel_widths: tuple[float, ...] | list[float] = (COM_ERROR_SCALE,),
        com_penalty_weight: float = 0.0,
        com_penalty_form: str = "huber",
        com_huber_delta: float = 0.02,
        fall_penalty: float = 0.0,
        robot: str = PAPER_ROBOT,
        *,
        impact_velocity: object = _REMOVED,
        impact_velocity_range: object = _REMOVED,
    ) -> None:
        for old, value in (
            ("impact_velocity", impact_velocity),
            ("impact_velocity_range", impact_velocity_range),
        ):
            if value is not _REMOVED:
                raise TypeError(
                    f"ETSCMarchEnv: the argument {old!r} is now "
                    f"{old.replace('impact', 'touchdown')!r}"
                )
        self.action_mode: str = _choice("action_mode", action_mode, ACTION_MODES)
        self.controller_kind: str = _choice("controller", controller, CONTROLLERS)
        if self.action_mode == "select" and self.controller_kind not in SELECT_CONTROLLERS:
            raise ValueError(
                f"controller={controller!r} cannot be selected by the select action; with "
                f"action_mode='select' the controller must be one of {SELECT_CONTROLLERS}"
            )
        self.control_ticks_per_step = _int("control_ticks_per_step", control_ticks_per_step, 1, 500)
        # The robot first: the plan's defaults, the sizes and the backend follow from it.
        self.robot_name = robot if isinstance(robot, str) else str(robot)
        self.robot = load_robot_for(robot)  # ValueError naming the shipped robots
        plan = None if self.robot.description is None else self.robot.description.plan
        if touchdown_velocity is None:
            touchdown_velocity = -0.5 if plan is None else plan.touchdown_velocity
        defaults = MarchConfig()
        min_duration = defaults.t_settle + defaults.T_D + defaults.t_final
        self.episode_duration = finite_real(
            "episode_duration", episode_duration, min_duration, 600.0
        )
        self.touchdown_velocity = finite_real(
            "touchdown_velocity", touchdown_velocity, -5.0, 0.0, hi_open=True
        )
        self.reset_noise_scale = finite_real("reset_noise_scale", reset_noise_scale, 0.0, 0.5)
        self.render_mode = _choice("render_mode", render_mode, RENDER_MODES)
        self.width = _int("width", width, 1, _MAX_IMAGE)
        self.height = _int("height", height, 1, _MAX_IMAGE)
        self.weights = {
            "com": finite_real("com_weight", com_weight, 0.0, 1e6),
            "slip": finite_real("slip_weight", slip_weight, 0.0, 1e6),
            "null": finite_real("null_weight", null_weight, 0.0, 1e6),
            "torque": finite_real("torque_weight", torque_weight, 0.0, 1e6),
            "healthy": finite_real("healthy_reward", healthy_reward, 0.0, 1e6),
            "com_penalty": finite_real("com_penalty_weight", com_penalty_weight, 0.0, 1e6),
            "fall": finite_real("fall_penalty", fall_penalty, 0.0, 1e6),
        }
        self.reward_options = RewardOptions(
            com_kernel_widths=_widths("com_kernel_widths", com_kernel_widths),
            com_penalty_form=_choice("com_penalty_form", com_penalty_form, COM_PENALTY_FORMS),
            com_huber_delta=finite_real("com_huber_delta", com_huber_delta, 1e-4, 1.0),
        )
        self.residual_scale = finite_real("residual_scale", residual_scale, 0.0, 100.0)
        self.gain_range = finite_real("gain_range", gain_range, 1.0, 100.0)
        # The harder variants (ETSCMarchPush-v0); each zero setting is the nominal task.
        self.push_force = finite_real("push_force", push_force, 0.0, 1e4)
        self.push_duration = finite_real("push_duration", push_duration, 0.002, 10.0)
        self.push_interval = finite_pair("push_interval", push_interval, self.push_duration, 600.0)
        self.touchdown_velocity_range = (
            None
            if touchdown_velocity_range is None
            else finite_pair(
                "touchdown_velocity_range", touchdown_velocity_range, -5.0, 0.0, hi_open=True
            )
        )
        self.mass_randomization = finite_real(
            "mass_randomization", mass_randomization, 0.0, 0.5, hi_open=True
        )
        self.friction_range = (
            None
            if friction_range is None
            else finite_pair("friction_range", friction_range, 0.01, 10.0)
        )
        self.observation_noise = finite_real("observation_noise", observation_noise, 0.0, 10.0)
        self.penalty_form: str = _choice("penalty_form", penalty_form, PENALTY_FORMS)
        self.backend: str = resolve_robot_backend(self.robot, backend)
        # Hardware realism (etsc_gym.envs.march.latency); each default is today's env, bitwise.
        self.action_delay_ticks = _int("action_delay_ticks", action_delay_ticks, 0, _MAX_DELAY)
        self.observation_delay_ticks = _int(
            "observation_delay_ticks", observation_delay_ticks, 0, _MAX_DELAY
        )
        self.observation_history = _int("observation_history", observation_history, 1, _MAX_HISTORY)
        self.actuator_time_constant = finite_real(
            "actuator_time_constant", actuator_time_constant, 0.0, 1.0
        )
        self.on_qp_failure: str = _choice("on_qp_failure", on_qp_failure, ON_QP_FAILURE)
        self._schedule = StepSchedule(
            self.control_ticks_per_step, self.action_delay_ticks, self.observation_delay_ticks
        )

        self.gains_preset = gains_preset
        self.nominal_gains = self._base_gains(gains_preset)
        march = MarchConfig(
            duration=self.episode_duration, touchdown_velocity=self.touchdown_velocity
        )
        if plan is not None:  # the description's plan timing (the paper robot's: the defaults)
            march = replace(march, T_D=plan.T_D, T_S=plan.T_S, lift_height=plan.lift_height)
        qp = ContactQPConfig(
            on_failure="zero_force" if self.on_qp_failure == "zero_force" else "hold_last"
        )
        self.sim = MarchSimulation(
            robot_controller_config(
                self.robot, kind=self.controller_kind, gains=self.nominal_gains, qp=qp
            ),
            march,
            SimConfig.for_robot(self.robot, actuator_time_constant=self.actuator_time_constant),
            robot=self.robot,
            log=False,
            backend=self.backend,
        )
        if self.action_mode == "select":  # one controller per kind, made now
            for kind in SELECT_CONTROLLERS:
                self.sim.set_controller(kind)
            self.sim.set_controller(self.controller_kind)
        self.randomization = Randomization(
            push_force=self.push_force,
            push_duration=self.push_duration,
            push_interval=self.push_interval,
            touchdown_velocity_range=self.touchdown_velocity_range,
            mass_randomization=self.mass_randomization,
            friction_range=self.friction_range,
            push_body=self._push_body(),
        )
        self.episode_params: dict[str, Any] = {}
        self._obs_layout = observation_layout(self.robot.n, self.robot.r)
        self._residual_scales = residual_scales(self.robot.r) * self.residual_scale
        self._tau_max = np.asarray(self.robot.torque_limits, dtype=np.float64)
        self._pin_data = self.robot.model.createData()

        self.n_steps = math.ceil(self.episode_duration / self.dt - 1e-9)
        self.metadata = {**type(self).metadata, "render_fps": round(1.0 / self.dt)}
        dim = action_dim(self.action_mode, self.robot.nv)
        self._action_shape: tuple[int] = (dim,)
        self.action_space = spaces.Box(-1.0, 1.0, shape=(dim,), dtype=np.float32)
        k = self.observation_history
        lay = self._obs_layout
        if k == 1:
            self.observation_space = spaces.Box(
                lay.low.astype(np.float32), lay.high.astype(np.float32), dtype=np.float32
            )
            if not self.robot.is_paper:
                self.observation_structure = dict(lay.structure)
        else:
            low, high = history_bounds(k, dim, lay)
            self.observation_space = spaces.Box(low, high, dtype=np.float32)
            self.observation_structure = history_structure(k, dim, lay)
        self._obs_line: DelayLine[np.ndarray] | None = None  # the delayed observations
        self._obs_history: deque[np.ndarray] = deque(maxlen=k)
        self._action_history: deque[np.ndarray] = deque(maxlen=k - 1)
        self._pending: deque[np.ndarray] = deque()  # actions sent, not yet in effect
        self._residual: np.ndarray | None = None  # the residual in effect

        self._viewer: Any = None
        self._last_frame_wall: float | None = None
        self._needs_reset = True
        self._terminated = False
        self._steps = 0
        self._obs_out: ControlOutput | None = None
        self._measured: Measured | None = None

    def _push_body(self) -> str:
        """The body pushed: the paper robot's chest, another robot's description's push_body."""
        desc = self.robot.description
        if desc is None:
            return "chest"
        if desc.push_body is not None:
            return desc.push_body
        model = self.sim.model
        return str(model.body(int(model.jnt_bodyid[0])).name)  # the root body

    def _base_gains(self, preset: str | None) -> Gains:
        """The gains of the zero action: the robot's (`Gains()`), or a preset's of the robot."""
        if preset is None:
            return robot_gains(self.robot)
        from etsc_gym.control.presets import load_preset

        found = load_preset(preset)  # ValueError naming the registered presets
        if self.action_mode == "select" or found.controller != self.controller_kind:
            raise ValueError(
                f"gains_preset={preset!r} holds gains of controller {found.controller!r}: it "
                f"needs controller={found.controller!r} and action_mode 'residual' or 'gains', "
                f"got controller={self.controller_kind!r}, action_mode={self.action_mode!r}"
            )
        found.check_robot(self.robot.name)  # ValueError naming the preset's robot
        return found.gains(robot_gains(self.robot))

    # ------------------------------------------------------------------ properties
    @property
    def dt(self) -> float:
        """Simulated duration of one env step [s]."""
        return self.control_ticks_per_step * self.sim.dt

    @property
    def active_controller(self) -> Controller:
        """The controller the simulation runs now."""
        return self.sim.controller

    @property
    def controllers(self) -> dict[str, Controller]:
        """The simulation's controllers by kind (three in select mode, else one)."""
        return {kind: self.sim.controller_by_kind(kind) for kind in self.sim.controller_kinds}

    def baseline_action(self) -> np.ndarray:
        """The action that reproduces the analytic baseline of the `controller` argument."""
        action = np.zeros(self._action_shape, dtype=np.float32)
        if self.action_mode == "select":
            action[0] = select_action_value(self.controller_kind)
        return action

    # ------------------------------------------------------------------ reset
    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """Stand the robot still (plus `reset_noise_scale` noise) and plan the march.

        `options` is accepted for the Gymnasium API and must be None or empty.
        """
        super().reset(seed=seed)
        if options:
            raise ValueError(f"reset() takes no options, got {sorted(options)}")
        obs, info = self._start_episode()
        if self.render_mode == "human":
            self.render()
        return obs, info

    def _start_episode(self) -> tuple[np.ndarray, dict[str, Any]]:
        q, v = self._initial_state()
        draw = self.randomization.draw(
            self.np_random,
            self.episode_duration,
            self.touchdown_velocity,
            n_bodies=self.sim.n_bodies,
        )
        sim = self.sim
        sim.set_controller(self.controller_kind)
        for kind in sim.controller_kinds:
            sim.set_gains(self.nominal_gains, kind)
        sim.reset(q, v, draw=draw)
        self.episode_params = self._episode_params(draw)
        self._needs_reset = False
        self._terminated = False
        self._steps = 0
        self._measured = sim.measure_contacts()
        self._obs_out = sim.probe()
        if self._obs_out is not None:  # lagged motors start at the commanded torque
            sim.hold_torque(self._obs_out.tau)
        self._pending.clear()
        self._residual = None
        info = diagnostics(self.sim, self._obs_out, self._measured)
        info.update(push_active=False, push_force_vector=np.zeros(3))
        info.update(reset_health(self._obs_out))
        info["episode_params"] = {
            k: (x.copy() if isinstance(x, np.ndarray) else x)
            for k, x in self.episode_params.items()
        }
        obs = self._observation()
        self._obs_line = DelayLine(self._schedule.observation_steps, obs)
        self._obs_history.clear()
        self._obs_history.extend([obs] * self.observation_history)
        self._action_history.clear()
        self._action_history.extend([self.baseline_action()] * (self.observation_history - 1))
        return self._history_observation(), info

    def _episode_params(self, draw: EpisodeDraw) -> dict[str, Any]:
        """``info["episode_params"]``: the draws, the nominal values where nothing is drawn."""
        sim = self.sim
        n_bodies = sim.n_bodies
        return {
            "touchdown_velocity": draw.touchdown_velocity,
            "mass_scale": np.ones(n_bodies) if draw.mass_scale is None else draw.mass_scale.copy(),
            "total_mass": sim.total_mass,
            "friction": sim.nominal_friction if draw.friction is None else draw.friction,
            # Tuples, not arrays: their length is the episode's number of pushes, and
            # Gymnasium's vector envs batch an info array only when every env's has one shape.
            "push_start_times": tuple(float(t) for t in draw.pushes.start_times),
            "push_forces": tuple(tuple(float(x) for x in f) for f in draw.pushes.forces),
        }

    def _initial_state(self) -> tuple[np.ndarray | None, np.ndarray | None]:
        if self.reset_noise_scale == 0.0:
            return None, None
        return draw_reset_state(self.robot, self.np_random, self.reset_noise_scale, self._pin_data)

    # ------------------------------------------------------------------ step
    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        """Hold the action over `control_ticks_per_step` control ticks (see the class docs)."""
        if self._needs_reset:
            raise RuntimeError("ETSCMarchEnv: call reset() before step()")
        if self._terminated:
            raise RuntimeError(
                "ETSCMarchEnv: step() called after the episode terminated (fall or divergence); "
                "call reset() first"
            )
        a = check_action(action, self._action_shape, self.action_mode)
        result = self._step(a)
        if self.render_mode == "human":
            self.render()
        return result

    def _apply(self, a: np.ndarray) -> None:
        """Put the action `a` in effect from the next tick on."""
        sim = self.sim
        self._residual = None
        if self.action_mode == "residual":
            if a.any():
                self._residual = self._residual_scales * a
        elif self.action_mode == "gains":
            sim.set_gains(gains_from_action(a, self.nominal_gains, self.gain_range))
        else:
            sim.set_controller(select_controller(float(a[0])))
            sim.set_gains(gains_from_action(a[1:], self.nominal_gains, self.gain_range))

    def _run_step(self, a: np.ndarray) -> tuple[Any, np.ndarray | None]:
        """The step's ticks (with the delays) and the observation taken in it (None: at the end)."""
        sim = self.sim
        schedule = self._schedule
        if not schedule.delayed:
            self._apply(a)
            return sim.run_ticks(self.control_ticks_per_step, self._residual, self._tau_max), None
        self._pending.append(a)
        records = []
        observed: np.ndarray | None = None
        for lo, hi in schedule.segments():
            if lo == schedule.action_offset and len(self._pending) > schedule.action_steps:
                self._apply(self._pending.popleft())
            run = sim.run_ticks(hi - lo, self._residual, self._tau_max)
            records.append(run)
            if run.last_output is not None:
                self._obs_out = run.last_output
            if run.last_measured is not None:
                self._measured = run.last_measured
            if hi == schedule.observation_offset:
                observed = self._observation()
        return join_records(records), observed

    def _step(self, a: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        sim = self.sim
        failures0 = sim.qp_failures
        saturations0 = start_health(self.controllers.values())
        run, observed = self._run_step(a)
        summary = step_summary(run, self._tau_max)
        self._steps += 1
        if summary.last_output is not None:
            self._obs_out = summary.last_output
        if summary.last_measured is not None:
            self._measured = summary.last_measured
        failures = sim.qp_failures
        qp_failed = failures > failures0
        terminated = bool(sim.fell or sim.diverged) or (
            qp_failed and self.on_qp_failure == "terminate"
        )
        self._terminated = terminated
        truncated = (not terminated) and self._steps >= self.n_steps

        options = self.reward_options
        penalized = self.weights["com_penalty"] != 0.0
        com = None
        if penalized or not options.default_kernel:  # the defaults: no per-tick pass at all
            com = com_sums(run, options, penalized, default_com=summary.com)
        reward, terms = get_reward(summary, terminated, self.weights, self.penalty_form, com)
        info: dict[str, Any] = dict(terms)
        norms = summary.norms if summary.last_measured is not None else None
        info.update(diagnostics(sim, summary.last_output, self._measured, norms, failures))
        info.update(
            step_health(
                self.controllers.values(),
                self.active_controller,
                saturations0,
                summary.ticks,
                qp_failed,
                failures,
                summary.sigma_min,
            )
        )
        n = max(summary.ticks, 1)
        info.update(
            foot_slip=summary.foot_slip,
            foot_slip_speed=summary.foot_slip_speed,
            com_error_rms=math.sqrt(summary.com_sq / n),
            null_error_rms=math.sqrt(summary.null_sq / n),
            torque_rms=math.sqrt(summary.tau_sq / n),
            ticks=summary.ticks,
            push_active=summary.push_active,
            push_force_vector=summary.push_force,
        )
        if observed is None:
            observed = self._observation()
        assert self._obs_line is not None
        self._obs_history.append(self._obs_line.push(observed))
        if self.observation_history > 1:
            self._action_history.append(a.astype(np.float32))
        return self._history_observation(), reward, terminated, truncated, info

    # ------------------------------------------------------------------ pickle, deepcopy
    def __getstate__(self) -> dict[str, Any]:
        """Everything but the viewer; a copy steps on bitwise like the original.

        The simulation pickles its whole state (MuJoCo's data, the controllers' integrators and
        QP warm starts). A copy starts without a viewer (render() opens one again).
        """
        state = self.__dict__.copy()
        state["_viewer"] = None
        state["_last_frame_wall"] = None
        return state

    # ------------------------------------------------------------------ observation, info
    def _history_observation(self) -> np.ndarray:
        """The returned observation: the last `observation_history` ones and the actions."""
        if self.observation_history == 1:
            return self._obs_history[-1]
        return stack_history(self._obs_history, self._action_history)

    def _observation(self) -> np.ndarray:
        """:func:`build_observation` of the current state (from the simulation's views)."""
        sim = self.sim
        return observation_vector(
            self._obs_out,
            sim.observe_views(),
            sim.plan_now(),
            self._measured,
            self.observation_noise,
            self.np_random,
            self._obs_layout,
        )

    # ------------------------------------------------------------------ rendering
    def render(self) -> np.ndarray | None:
        """An RGB image ("rgb_array"), or show the viewer ("human"); None without a mode."""
        if self.render_mode is None:
            gymnasium.logger.warn(
                "ETSCMarchEnv.render() called without a render_mode; pass "
                "render_mode='rgb_array' or 'human' at construction"
            )
            return None
        if self.render_mode == "rgb_array":
            return self._render_rgb()
        self._render_human()
        return None

    def _render_rgb(self) -> np.ndarray:
        return self.sim.render(self.width, self.height, camera="track")

    def _render_human(self) -> None:
        if self._viewer is None:
            if sys.platform.startswith("linux") and not (
                os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")
            ):
                # mujoco.viewer would exit the process (GLFW cannot start without a display).
                raise RuntimeError(
                    "render_mode='human' needs a display (DISPLAY or WAYLAND_DISPLAY is not "
                    "set); use render_mode='rgb_array' for offscreen rendering"
                )
            self._viewer = self.sim.launch_viewer(camera="track")
        self._viewer.sync()
        now = time.perf_counter()
        if self._last_frame_wall is not None:
            wait = self.dt - (now - self._last_frame_wall)
            if wait > 0:
                time.sleep(wait)
        self._last_frame_wall = time.perf_counter()

    def close(self) -> None:
        """Release the renderer and the viewer."""
        self.sim.close()
        if self._viewer is not None:
            self._viewer.close()
            self._viewer = None
        self._last_frame_wall = None
