"""Training under a CoM budget: constrained RL by a Lagrange multiplier on SB3 (the rl extra).

The constrained problem is: maximize the env's return subject to a budget D [m] on the mean
per-step CoM error cost c_t. Its Lagrangian relaxation trains on the shaped reward

    r'_t = r_t - λ c_t                                          (RCPO's penalized reward)

and moves the multiplier λ >= 0 by dual ascent at the end of each rollout k, from the
rollout's mean cost C̄_k (over its steps and envs) against D:

- ``"rcpo"`` (Reward Constrained Policy Optimization, Tessler et al. 2019):
  λ_k = clip(λ_{k-1} + lr (C̄_k - D), 0, λ_max);
- ``"pid"`` (PID Lagrangian, Stooke et al. 2020, Algorithm 2), with e_k = C̄_k - D:
  I_k = clip(I_{k-1} + e_k, 0, λ_max / K_I), ∂_k = max(0, C̄_k - C̄_{k-1}) (0 at k = 1),
  λ_k = clip(K_P e_k + K_I I_k + K_D ∂_k, 0, λ_max). I_0 = λ_0 / K_I, so that K_P = K_D = 0,
  K_I = lr is exactly RCPO (the integral's clip is the anti-windup that makes it so); with
  K_I = 0 the integral is unused and λ_0 only holds for the first rollout.

The cost c_t of a step is the env's ``info["com_error_rms"]`` [m]: the RMS of the CoM error
‖e_G‖ over the step's control ticks, sqrt(Σ‖e_G‖² / ticks) (the env reports no per-step mean
‖e_G‖; the RMS is the benchmark's CoM metric, ``com_error_rms_m``, over one step). A
non-finite error (a diverged step) and any error above :data:`COST_CAP` count as COST_CAP.
By Jensen's inequality C̄ (a mean of per-step RMS) is at most the RMS over the rollout.

Where it sits (see :func:`etsc_gym.rl.train.train`): ``VecNormalize(CostShapingVecEnv(
DummyVecEnv|SubprocVecEnv([Monitor(env), ...])))``. The wrapper runs in the main process (λ
needs no inter-process messages), VecNormalize normalizes the shaped reward r' and PPO / SAC
optimize it; each env's Monitor is below the wrapper, so the episode returns it reports (SB3's
``rollout/ep_rew_mean``, the ``episode`` info) and the evaluation env's (not wrapped) are the
env's own reward r.

Units: λ [reward / m]; lr, K_P, K_I, K_D [reward / m²] (λ per metre of violation).
"""

from __future__ import annotations

import csv
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.vec_env import VecEnv, VecEnvWrapper
from stable_baselines3.common.vec_env.base_vec_env import VecEnvObs, VecEnvStepReturn

from etsc_gym.policy.files import BUDGET_FILE

__all__ = [
    "BUDGET_COLUMNS",
    "BUDGET_FILE",
    "BUDGET_METHODS",
    "COST_CAP",
    "COST_INFO_KEY",
    "CostBudget",
    "CostBudgetCallback",
    "CostShapingVecEnv",
    "LagrangeMultiplier",
    "check_number",
    "read_budget_rows",
    "resumed_history",
]

#: The multiplier's update rules (`CostBudget.method`).
BUDGET_METHODS: tuple[str, ...] = ("rcpo", "pid")
#: The info key of the env's per-step CoM error [m] (RMS over the step's ticks).
COST_INFO_KEY = "com_error_rms"
#: A step's cost is at most this [m] (a non-finite error counts as this).
COST_CAP = 1.0
#: Its columns: env steps so far (summed over envs), λ after the update [reward / m], the mean
#: cost C̄ [m] and the violation C̄ - D [m] of the updating rollout, the PID integral I [m].
BUDGET_COLUMNS: tuple[str, ...] = ("steps", "lambda", "cost", "violation", "integral")


def check_number(name: str, value: object, low: float, low_open: bool) -> float:
    """`value` as a float if it is a finite real number > low (or >= low), else a ValueError."""
    if (
        isinstance(value, bool)
        or not isinstance(value, (int, float))
        or not math.isfinite(value)
        or not (value > low if low_open else value >= low)
    ):
        raise ValueError(
            f"{name} must be a finite number {'>' if low_open else '>='} {low:g}, got {value!r}"
        )
    return float(value)


@dataclass(frozen=True)
class CostBudget:
    """A budget on the mean per-step CoM error cost and the rule moving its multiplier.

    Attributes:
        budget: D [m], the budget on the rollout's mean cost C̄ (finite, > 0).
        lr: RCPO's ascent rate [reward / m²] (> 0): a violation of 1 mm raises λ by lr / 1000.
        initial_lambda: λ_0 [reward / m] of the first rollout, in [0, lambda_max].
        method: "rcpo" (plain dual ascent) or "pid" (the PID Lagrangian, see the module).
        kp, ki, kd: the PID's gains K_P, K_I, K_D [reward / m²] (>= 0, not all 0; "pid" only).
        lambda_max: the multiplier's ceiling [reward / m] (> 0). The default 100 keeps the
            penalty at 2 cm of CoM error at 2 per step, the least a surviving step earns at the
            env's default reward weights, so that staying up keeps paying (docs/rl.md).
    """

    budget: float
    lr: float = 1000.0
    initial_lambda: float = 0.0
    method: str = "rcpo"
    kp: float = 5000.0
    ki: float = 1000.0
    kd: float = 0.0
    lambda_max: float = 100.0

    def __post_init__(self) -> None:
        for name, low, low_open in (
            ("budget", 0.0, True),
            ("lr", 0.0, True),
            ("lambda_max", 0.0, True),
            ("initial_lambda", 0.0, False),
            ("kp", 0.0, False),
            ("ki", 0.0, False),
            ("kd", 0.0, False),
        ):
            value = check_number(f"CostBudget.{name}", getattr(self, name), low, low_open)
            object.__setattr__(self, name, value)
        if self.initial_lambda > self.lambda_max:
            raise ValueError(
                f"CostBudget.initial_lambda must be in [0, lambda_max = {self.lambda_max:g}], "
                f"got {self.initial_lambda!r}"
            )
        if self.method not in BUDGET_METHODS:
            raise ValueError(
                f"CostBudget.method must be one of {BUDGET_METHODS}, got {self.method!r}"
            )
        if self.method == "pid" and self.kp == self.ki == self.kd == 0.0:
            raise ValueError("CostBudget.kp, ki, kd: the PID needs a gain > 0, got all 0")


class LagrangeMultiplier:
    """λ of a :class:`CostBudget` and its update from each rollout's mean cost (the module's)."""

    def __init__(self, budget: CostBudget) -> None:
        self.budget = budget
        self.value = budget.initial_lambda
        pid = budget.method == "pid" and budget.ki > 0
        self.integral = budget.initial_lambda / budget.ki if pid else 0.0
        self.last_cost: float | None = None

    def update(self, mean_cost: float) -> float:
        """λ after a rollout of mean cost C̄ = `mean_cost` [m]; returns it."""
        b = self.budget
        error = mean_cost - b.budget
        if b.method == "rcpo":
            self.value = min(max(self.value + b.lr * error, 0.0), b.lambda_max)
        else:
            if b.ki > 0:
                self.integral = min(max(self.integral + error, 0.0), b.lambda_max / b.ki)
            rise = 0.0 if self.last_cost is None else max(0.0, mean_cost - self.last_cost)
            raw = b.kp * error + b.ki * self.integral + b.kd * rise
            self.value = min(max(raw, 0.0), b.lambda_max)
        self.last_cost = mean_cost
        return self.value

    def restore(self, row: dict[str, float]) -> None:
        """Continue from a row of the budget file (a resumed run): λ, I and the last C̄."""
        self.value = min(max(row["lambda"], 0.0), self.budget.lambda_max)
        self.integral = row["integral"]
        self.last_cost = row["cost"]


class CostShapingVecEnv(VecEnvWrapper):
    """Returns r - λ c for each env's step; c = info["com_error_rms"] [m], stored in info["cost"].

    λ is `multiplier.value` at the time of the step. The costs since the last
    :meth:`pop_mean_cost` are summed here, in the main process, for the multiplier's update.
    """

    def __init__(
        self, venv: VecEnv, multiplier: LagrangeMultiplier, cost_key: str = COST_INFO_KEY
    ) -> None:
        super().__init__(venv)
        self.multiplier = multiplier
        self.cost_key = cost_key
        self._cost_sum = 0.0
        self._cost_count = 0

    def reset(self) -> VecEnvObs:
        """The wrapped envs' reset."""
        return self.venv.reset()

    def step_wait(self) -> VecEnvStepReturn:
        """The wrapped step with the shaped rewards r - λ c and info["cost"] = c."""
        obs, rewards, dones, infos = self.venv.step_wait()
        costs = np.empty(len(infos), dtype=np.float64)
        for i, info in enumerate(infos):
            if self.cost_key not in info:
                raise KeyError(
                    f"the env's step info has no {self.cost_key!r} (the CoM error cost of "
                    "com_budget); it is reported by ETSCMarch envs"
                )
            c = float(info[self.cost_key])
            c = min(c, COST_CAP) if math.isfinite(c) else COST_CAP
            info["cost"] = c
            costs[i] = c
        self._cost_sum += float(costs.sum())
        self._cost_count += len(costs)
        shaped = (rewards - self.multiplier.value * costs).astype(rewards.dtype)
        return obs, shaped, dones, infos

    def pop_mean_cost(self) -> float | None:
        """The mean cost [m] of the steps since the last call (None: none), and start anew."""
        if self._cost_count == 0:
            return None
        mean = self._cost_sum / self._cost_count
        self._cost_sum, self._cost_count = 0.0, 0
        return mean


class CostBudgetCallback(BaseCallback):
    """Updates λ from the mean cost, logs it and appends it to the budget file.

    PPO: at each rollout's end (`_on_rollout_end`). With `update_every` (SAC, whose rollout is
    `train_freq` steps): every `update_every` env steps (summed over the envs) instead. Each
    update records ``budget/lambda``, ``budget/cost`` and ``budget/violation`` in SB3's logger
    and appends a row of :data:`BUDGET_COLUMNS` to `path` (None: no file); `history` rows (of
    a resumed run) are written first.
    """

    def __init__(
        self,
        env: CostShapingVecEnv,
        path: Path | None,
        update_every: int | None = None,
        history: list[dict[str, float]] | None = None,
    ) -> None:
        super().__init__()
        if update_every is not None and update_every < 1:
            raise ValueError(f"update_every must be None or >= 1, got {update_every!r}")
        self.env = env
        self.path = path
        self.update_every = update_every
        self.history = list(history or [])
        self._since_update = 0

    def _on_training_start(self) -> None:
        if self.path is None:
            return
        self.path.parent.mkdir(parents=True, exist_ok=True)
        with self.path.open("w", newline="") as fh:
            writer = csv.writer(fh)
            writer.writerow(BUDGET_COLUMNS)
            for row in self.history:
                writer.writerow([_cell(row[k]) for k in BUDGET_COLUMNS])

    def _on_step(self) -> bool:
        if self.update_every is not None:
            self._since_update += self.env.num_envs
            if self._since_update >= self.update_every:
                self._since_update = 0
                self._update()
        return True

    def _on_rollout_end(self) -> None:
        if self.update_every is None:
            self._update()

    def _update(self) -> None:
        mean = self.env.pop_mean_cost()
        if mean is None:
            return
        multiplier = self.env.multiplier
        lam = multiplier.update(mean)
        violation = mean - multiplier.budget.budget
        self.logger.record("budget/lambda", lam)
        self.logger.record("budget/cost", mean)
        self.logger.record("budget/violation", violation)
        if self.path is not None:
            row = (self.num_timesteps, lam, mean, violation, multiplier.integral)
            with self.path.open("a", newline="") as fh:
                csv.writer(fh).writerow([_cell(x) for x in row])


def _cell(x: Any) -> str:
    return str(int(x)) if isinstance(x, int) else repr(float(x))


def read_budget_rows(path: Path) -> list[dict[str, float]]:
    """The rows of a budget file (:data:`BUDGET_COLUMNS`, floats; steps an int's value)."""
    with path.open(newline="") as fh:
        return [{k: float(row[k]) for k in BUDGET_COLUMNS} for row in csv.DictReader(fh)]


def resumed_history(resume: Path, steps: int) -> list[dict[str, float]]:
    """The budget rows of the run `resume` belongs to, up to `steps` env steps ([]: none).

    `resume` is a run directory or one of its policy files (the budget file is in the run
    directory); `steps` is the resumed model's env steps, so a resume from an earlier
    checkpoint drops the later rows.
    """
    for folder in (resume, resume.parent, resume.parent.parent):
        candidate = folder / BUDGET_FILE
        if folder.is_dir() and candidate.is_file():
            return [row for row in read_budget_rows(candidate) if row["steps"] <= steps]
    return []
