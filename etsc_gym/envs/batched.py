"""The batched vector step: N ``ETSCMarchEnv`` steps in one compiled call.

:class:`BatchedSteps` drives ``etsc_gym._native.BatchStepper``: the N envs' actions go in as one
(N, A) array and the observations, rewards, terminations, truncations and info values come back
as arrays, the GIL released once for the whole batch and the envs stepped on C++ threads. For
each env the compiled step is the twin of ``ETSCMarchEnv._step`` (the action's check and
mapping, the ticks, the step summary, the reward, the diagnostics and health values, the
observation), in the same floating-point operations, so its results are bitwise the env's.

What stays in Python: resets and the plan tables of the ticks ahead (the batch says which envs
need a new one, about every 25 steps), the infos of the rare steps that mix resets or final
infos (built per env and batched by Gymnasium's ``_add_info``), the diagnostics' norms of a step
without any measured contact (a first tick that diverged), and every env configuration that
:func:`batch_support` refuses: the vector env then steps the envs one by one and says why.

While the batch steps an env its Python objects fall behind (the tick count, the last output,
the measured contacts, the active controller, the gains); :meth:`BatchedSteps.sync` writes the
batch's state back before anything reads them (a reset, ``call``, ``get_attr``, ``render``).
"""

from __future__ import annotations

from typing import Any

import gymnasium
import numpy as np
from gymnasium.wrappers import TimeLimit

from etsc_gym.control.config import Gains
from etsc_gym.control.native import MODE_FEET, NativeController, native_module
from etsc_gym.envs.march.diagnostics import diagnostics
from etsc_gym.envs.march.env import ETSCMarchEnv
from etsc_gym.envs.march.spaces import GAIN_NAMES, SELECT_CONTROLLERS
from etsc_gym.frozen import fast_frozen
from etsc_gym.sim.records import Measured
from etsc_gym.sim.stepping import NativeStepper

__all__ = ["BatchedSteps", "batch_support"]

_ACTION_MODES = {"residual": 0, "gains": 1, "select": 2}
_REWARD_KEYS = ("reward_com", "reward_slip", "reward_null", "reward_torque", "reward_healthy")


def batch_support(env: gymnasium.Env[Any, Any]) -> str:
    """Why the batched step cannot step `env` ("" when it can).

    The batched step takes the native backend's ``ETSCMarchEnv`` (optionally in a
    ``TimeLimit``) in every action mode, on any robot, with pushes, the randomization, the motor
    lag, observation noise (drawn in Python from the env's generator before the call, as the
    env draws it at the step's end) and any ``on_qp_failure``; not the Python backend, action or
    observation delays, an observation history, CoM kernels other than the default or a CoM
    penalty (their per-tick terms and draws stay in the env's Python step).
    """
    base = env.env if isinstance(env, TimeLimit) else env
    if not isinstance(base, ETSCMarchEnv):
        return f"the env is a {type(base).__name__}, not an ETSCMarchEnv (or one in a TimeLimit)"
    reasons = []
    if base.backend != "native":
        reasons.append(f"backend={base.backend!r} (the batch runs the compiled tick)")
    if base.action_delay_ticks or base.observation_delay_ticks:
        reasons.append("action or observation delays (the step is split at the delays)")
    if base.observation_history != 1:
        reasons.append("observation_history > 1")
    if not base.reward_options.default_kernel or base.weights["com_penalty"] != 0.0:
        reasons.append("com_kernel_widths or com_penalty_weight away from the default")
    if base.render_mode == "human":
        reasons.append("render_mode='human'")
    if reasons:
        return "; ".join(reasons)
    if not hasattr(native_module(), "BatchStepper"):
        return "etsc_gym._native has no BatchStepper (rebuild it)"
    return ""


def _unwrapped(env: gymnasium.Env[Any, Any]) -> ETSCMarchEnv:
    base = env.env if isinstance(env, TimeLimit) else env
    assert isinstance(base, ETSCMarchEnv)
    return base


def _gain_rows() -> tuple[np.ndarray, np.ndarray]:
    """The gain field (index into GAIN_NAMES) of each of the 24 K_P and K_D rows."""
    probe = Gains(**{name: float(k + 1) for k, name in enumerate(GAIN_NAMES)})
    kp = np.asarray(probe.K_P(), dtype=np.float64) - 1.0
    kd = np.asarray(probe.K_D(), dtype=np.float64) - 1.0
    return kp.astype(np.int64), kd.astype(np.int64)


class BatchedSteps:
    """The N envs' steps in one compiled call; the glue between the envs and the C++ batch.

    Args:
        envs: the vector env's envs (each accepted by :func:`batch_support`), of one robot,
            action mode and observation size.
        num_threads: the C++ threads (the calling thread runs the last chunk of envs).
    """

    def __init__(self, envs: list[gymnasium.Env[Any, Any]], num_threads: int) -> None:
        self.envs = envs
        self.bases = [_unwrapped(env) for env in envs]
        n = len(envs)
        self.num_envs = n
        mod = native_module()
        self._batch: Any = mod.BatchStepper(n, num_threads)
        self.num_threads: int = int(self._batch.num_threads)
        self._float_keys: tuple[str, ...] = tuple(mod.BATCH_INFO_FLOAT)
        self._int_keys: tuple[str, ...] = tuple(mod.BATCH_INFO_INT)
        self._bool_keys: tuple[str, ...] = tuple(mod.BATCH_INFO_BOOL)
        self._controllers: list[list[NativeController]] = []
        self._kinds: list[tuple[str, ...]] = []
        for i in range(n):
            self.attach(i)
        first = self.bases[0]
        self.action_dim = int(first._action_shape[0])
        self.obs_dim = int(first._obs_layout.dim)
        self._fall = first.weights["fall"] != 0.0
        self._noise = [float(b.observation_noise) for b in self.bases]
        self._noiseless = [b._obs_layout.noiseless for b in self.bases]
        self._stale = [False] * n
        self.started = [False] * n  # an episode was handed to the batch (after a reset)
        self._failed: dict[int, str] = {}  # env -> the C++ error of its last step
        self._terminated = np.zeros(n, dtype=np.bool_)
        self._obs = np.zeros((n, self.obs_dim), dtype=np.float32)
        self._layout = self._info_layout()
        # The batched infos' keys in order (each followed by its mask) and where each value
        # comes from in the list [float rows..., int rows..., bool rows..., the others]:
        nf, ni, nb = len(self._float_keys), len(self._int_keys), len(self._bool_keys)
        base_of = {"f": 0, "i": nf, "b": nf + ni}
        other = {"status": 0, "controller": 1, "gains": 2, "push": 3}
        self._info_keys = [k for key, _, _ in self._layout for k in (key, f"_{key}")]
        self._info_source = [
            base_of[src] + row if src in base_of else nf + ni + nb + other[src]
            for _, src, row in self._layout
        ]
        self._gain_keys = [k for name in GAIN_NAMES for k in (name, f"_{name}")]

    # ------------------------------------------------------------------ configuration
    def attach(self, i: int) -> None:
        """Give the batch env i's configuration (again after its attributes changed)."""
        env, base = self.envs[i], self.bases[i]
        sim = base.sim
        kinds = SELECT_CONTROLLERS if base.action_mode == "select" else (sim.controller_kind,)
        held = [sim.controller_by_kind(kind) for kind in kinds]
        if not all(isinstance(c, NativeController) for c in held):  # pragma: no cover
            raise TypeError("the batched step needs the native controllers")
        backend = sim._backend
        if not isinstance(backend, NativeStepper):  # pragma: no cover - made by the backend
            raise TypeError("the batched step needs the native stepper")
        kp, kd = _gain_rows()
        lay = base._obs_layout
        S = lay.structure
        joints = sim._joint_qpos
        if joints is None:
            qpos = np.arange(7, 7 + base.robot.n, dtype=np.int64)
            qvel = np.arange(6, 6 + base.robot.n, dtype=np.int64)
        else:
            assert sim._state_map is not None
            qpos = np.asarray(joints, dtype=np.int64)
            qvel = np.asarray(sim._state_map.mj_of_pin_v[6:], dtype=np.int64)
        w = base.weights
        nominal = base.nominal_gains
        self._batch.attach(
            i,
            [c._core for c in held],  # type: ignore[union-attr]
            backend._stepper,
            _ACTION_MODES[base.action_mode],
            np.ascontiguousarray(base._residual_scales, dtype=np.float64),
            np.array([getattr(nominal, name) for name in GAIN_NAMES], dtype=np.float64),
            float(base.gain_range),
            kp,
            kd,
            np.ascontiguousarray(base._tau_max, dtype=np.float64),
            int(base.control_ticks_per_step),
            int(base.n_steps),
            int(env._max_episode_steps) if isinstance(env, TimeLimit) else 0,
            base.on_qp_failure == "terminate",
            np.array(
                [w["com"], w["slip"], w["null"], w["torque"], w["healthy"], w["fall"]],
                dtype=np.float64,
            ),
            base.penalty_form == "saturated",
            sim._push_body if len(sim._pushes) else -1,
            np.ascontiguousarray(lay.scale_divisors, dtype=np.float64),
            np.ascontiguousarray(lay.low, dtype=np.float64),
            np.ascontiguousarray(lay.high, dtype=np.float64),
            S["gait_phase"].start,
            S["planned_contact"].start,
            S["measured_contact"].start,
            qpos,
            qvel,
            int(sim._pelvis),
        )
        if i < len(self._controllers):
            self._controllers[i], self._kinds[i] = held, kinds  # type: ignore[assignment]
        else:
            self._controllers.append(held)  # type: ignore[arg-type]
            self._kinds.append(kinds)

    def start_episode(self, i: int, obs: np.ndarray) -> None:
        """Hand env i's new episode (just reset, `obs` its observation) to the batch."""
        env, base = self.envs[i], self.bases[i]
        self.attach(i)  # the push body and the attributes may have changed
        sim = base.sim
        held = self._controllers[i]
        self._set_plan(i)
        at_reset = sim._controllers._qp_failures_at_reset
        out = base._obs_out
        measured = base._measured
        wrenches = np.zeros(12) if measured is None else measured.wrenches.reshape(12)
        self._batch.set_episode(
            i,
            int(sim._tick),
            int(base._steps),
            bool(sim.fell),
            bool(sim.diverged),
            held.index(sim._controllers.active),  # type: ignore[arg-type]
            np.array([[getattr(c.gains, g) for g in GAIN_NAMES] for c in held], dtype=float),
            np.array([at_reset.get(c.kind, 0) for c in held], dtype=np.int64),
            None if out is None else np.concatenate((out.e, out.e_dot, out.e_N_dot)),
            measured is not None,
            False if measured is None else bool(measured.in_contact[0]),
            False if measured is None else bool(measured.in_contact[1]),
            np.ascontiguousarray(wrenches, dtype=np.float64),
        )
        self._stale[i] = False
        self._terminated[i] = False
        self._obs[i] = obs
        self.started[i] = True
        del env

    def _set_plan(self, i: int) -> None:
        """A new table of the ticks ahead for env i, made by its simulation (synced tick)."""
        base = self.bases[i]
        sim = base.sim
        plan = sim._tick_plan(base.control_ticks_per_step)
        self._batch.set_plan(
            i,
            plan.times,
            plan.flat,
            np.ascontiguousarray(plan.planned, dtype=np.uint8),
            np.ascontiguousarray(plan.foot_positions, dtype=np.float64),
            plan.push,
            np.ascontiguousarray(plan.push_on, dtype=np.uint8),
            np.ascontiguousarray(plan.gait_phase, dtype=np.float64),
            int(plan.tick0),
        )

    # ------------------------------------------------------------------ the Python side
    def sync(self, i: int) -> None:
        """Write the batch's state of env i back into its Python objects (if they are behind)."""
        if not self._stale[i]:
            return
        env, base = self.envs[i], self.bases[i]
        sim = base.sim
        (
            tick,
            steps,
            fell,
            diverged,
            active,
            has_output,
            output_controller,
            last_mode,
            has_measured,
            contact,
            wrenches,
            gains,
        ) = self._batch.state(i)
        held = self._controllers[i]
        sim._tick = int(tick)
        sim.fell, sim.diverged = bool(fell), bool(diverged)
        sim._controllers.active = held[active]
        if base.action_mode != "residual":
            for c, values in zip(held, gains, strict=True):
                c.gains = Gains(**dict(zip(GAIN_NAMES, values, strict=True)))
        if has_output:
            out = held[output_controller].last_tick_output(MODE_FEET[last_mode])
            sim.last_output = out
            base._obs_out = out
        if has_measured:
            w = np.array(wrenches).reshape(2, 6)
            w.flags.writeable = False
            measured = fast_frozen(
                Measured, {"in_contact": (bool(contact[0]), bool(contact[1])), "wrenches": w}
            )
            base._measured = measured
            if not sim.diverged:
                sim._measured, sim._measured_key = measured, (sim._tick, sim.time)
        base._steps = int(steps)
        base._terminated = bool(self._terminated[i])
        base._obs_history.append(self._obs[i].copy())
        if isinstance(env, TimeLimit):
            env._elapsed_steps = int(steps)  # type: ignore[assignment]
        self._stale[i] = False

    def sync_all(self) -> None:
        """:meth:`sync` every env."""
        for i in range(self.num_envs):
            self.sync(i)

    # ------------------------------------------------------------------ the step
    def step(
        self, actions: np.ndarray, skip: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict[str, Any] | None]:
        """Step every env not in `skip` with its row of `actions` (float64 (N, A), C order).

        Returns (observations, rewards, terminations, truncations, infos): the arrays of all
        envs (a skipped env's rows are left as they were), and the batched infos when no env
        was skipped, else None (then :meth:`env_info` gives each stepped env's info dict).
        """
        n = self.num_envs
        obs = self._obs
        rewards = np.zeros(n)
        terminated = np.zeros(n, dtype=np.bool_)
        truncated = np.zeros(n, dtype=np.bool_)
        info_f = np.zeros((len(self._float_keys), n))
        info_i = np.zeros((len(self._int_keys), n), dtype=np.int64)
        info_b = np.zeros((len(self._bool_keys), n), dtype=np.bool_)
        push = np.zeros((n, 3))
        gains = np.empty((n, len(GAIN_NAMES)))
        controller = np.empty(n, dtype=np.int32)
        noise: np.ndarray | None = None
        if any(self._noise):  # spaces.observation_vector's draws, from each env's generator
            noise = np.zeros((n, self.obs_dim))
            for i in np.flatnonzero(~skip).tolist():
                sigma = self._noise[i]
                if sigma > 0.0:
                    draws = self.bases[i].np_random.normal(0.0, sigma, size=self.obs_dim)
                    draws[self._noiseless[i]] = 0.0
                    noise[i] = draws
        status, plan_needed, python_norms, errors = self._batch.step(
            actions,
            skip,
            obs,
            rewards,
            terminated,
            truncated,
            info_f,
            info_i,
            info_b,
            push,
            gains,
            controller,
            noise,
        )
        skipped = True in skip.tolist()  # (ndarray.any costs 10x more on a few envs)
        if skipped:
            stepped = ~skip
            self._terminated[stepped] = terminated[stepped]
            for i in np.flatnonzero(stepped).tolist():
                self._stale[i] = True
        else:
            self._terminated[:] = terminated
            self._stale = [True] * n
        self._last = (info_f, info_i, info_b, push, gains, controller, status)
        self._failed = dict(errors)
        for i, message in errors:
            self._failed_step(i, message, obs, rewards)
        for i in python_norms:
            self._python_norms(i)
        for i in plan_needed:
            if not self._terminated[i] and not truncated[i]:
                self.sync(i)
                self._set_plan(i)
        infos = None if skipped or errors else self._batched_infos()
        return obs.copy(), rewards, terminated, truncated, infos

    def _failed_step(self, i: int, message: str, obs: np.ndarray, rewards: np.ndarray) -> None:
        """Env i's compiled step raised: it ended as diverged; a warning names the error."""
        gymnasium.logger.warn(f"ETSCMarchVectorEnv: env {i}'s batched step failed: {message}")
        self._stale[i] = True
        self._terminated[i] = True
        self.sync(i)
        rewards[i] = 0.0
        obs[i] = self.bases[i]._observation()

    def _python_norms(self, i: int) -> None:
        """The norms of a step whose ticks measured no contact, by the env's diagnostics."""
        self.sync(i)
        base = self.bases[i]
        info_f = self._last[0]
        info = diagnostics(base.sim, base.sim.last_output, base._measured)
        for key in ("delta_G_norm", "delta_C_norm", "Lambda_N_norm"):
            info_f[self._float_keys.index(key), i] = info[key]

    # ------------------------------------------------------------------ the infos
    def _info_layout(self) -> list[tuple[str, str, int]]:
        """(key, source, row) of each step info key, in the env's info order."""
        f = {k: j for j, k in enumerate(self._float_keys)}
        i = {k: j for j, k in enumerate(self._int_keys)}
        b = {k: j for j, k in enumerate(self._bool_keys)}
        rewards = _REWARD_KEYS + (("reward_fall",) if self._fall else ())
        layout = [(k, "f", f[k]) for k in rewards]
        layout += [(k, "f", f[k]) for k in ("delta_G_norm", "delta_C_norm", "Lambda_N_norm")]
        layout += [("qp_status", "status", 0), ("qp_failures", "i", i["qp_failures"])]
        layout += [("controller", "controller", 0), ("gains", "gains", 0)]
        layout += [("fell", "b", b["fell"]), ("diverged", "b", b["diverged"])]
        layout += [("time", "f", f["time"]), ("qp_failed", "b", b["qp_failed"])]
        layout += [("qp_fallbacks", "i", i["qp_failures"])]
        layout += [("qp_iterations", "i", i["qp_iterations"])]
        layout += [
            (k, "f", f[k])
            for k in (
                "qp_kkt_residual",
                "task_jacobian_sigma_min",
                "torque_saturation_frac",
                "torque_over_limit_max",
                "foot_slip",
                "foot_slip_speed",
                "com_error_rms",
                "null_error_rms",
                "torque_rms",
            )
        ]
        layout += [("ticks", "i", i["ticks"]), ("push_active", "b", b["push_active"])]
        layout += [("push_force_vector", "push", 0)]
        return layout

    def _batched_infos(self) -> dict[str, Any]:
        """The last step's infos in Gymnasium's vector layout (every env stepped).

        What ``_add_info`` of the envs' info dicts gives (the same keys in the same order, each
        value an array over the envs of the value's type, all masks True), made directly: the
        rows of the compiled step's info arrays, and fresh arrays for the rest.
        """
        info_f, info_i, info_b, push, gains, controller, status = self._last
        n_keys, n_gains = len(self._layout), len(GAIN_NAMES)
        masks = list(np.ones((n_keys + n_gains, self.num_envs), dtype=np.bool_))
        kinds = self._kinds
        names = [kinds[i][c] for i, c in enumerate(controller.tolist())]
        gain_items: list[Any] = [None] * (2 * n_gains)  # value, mask, value, mask, ...
        gain_items[0::2] = list(gains.T)  # a column of the fresh (N, 10) array per gain
        gain_items[1::2] = masks[n_keys:]
        rows = [
            *info_f,
            *info_i,
            *info_b,
            np.array(status, dtype=object),
            np.array(names, dtype=object),
            dict(zip(self._gain_keys, gain_items, strict=True)),
            push,
        ]
        items: list[Any] = [None] * (2 * n_keys)
        items[0::2] = [rows[j] for j in self._info_source]
        items[1::2] = masks[:n_keys]
        return dict(zip(self._info_keys, items, strict=True))

    def env_info(self, i: int) -> dict[str, Any]:
        """Env i's info dict of the last step, as the env's own step returns it."""
        info_f, info_i, info_b, push, gains, controller, status = self._last
        info: dict[str, Any] = {}
        for key, source, row in self._layout:
            if source == "f":
                info[key] = float(info_f[row, i])
            elif source == "i":
                info[key] = int(info_i[row, i])
            elif source == "b":
                info[key] = bool(info_b[row, i])
            elif source == "status":
                info[key] = status[i]
            elif source == "controller":
                info[key] = self._kinds[i][int(controller[i])]
            elif source == "gains":
                info[key] = dict(zip(GAIN_NAMES, gains[i].tolist(), strict=True))
            else:
                info[key] = push[i].copy()
        if i in self._failed:  # the step raised in C++: the env ended as diverged
            info.update(fell=True, diverged=True, batch_error=self._failed[i])
        return info

    def observations(self) -> np.ndarray:
        """A copy of the envs' last observations (num_envs, obs_dim)."""
        return self._obs.copy()

    def close(self) -> None:
        """Write the state back and stop the C++ threads."""
        self.sync_all()
        self._batch = None
