"""Residual RL with stable-baselines3 on top of the analytic controllers (the ``rl`` extra).

Residual policy learning (Silver et al. 2018; Johannink et al. 2019): the policy's action is a
correction δẍ_E added to the controller's reference acceleration, and the policy starts as the
controller itself: the output layer of the policy's mean is initialized to zero, so the initial
mean action is zero and a deterministic rollout of the untrained policy is exactly the analytic
baseline. With ``TrainConfig.initial_action`` the output layer's weights are zero and its bias
is that action instead: the untrained policy is that constant action (e.g. hand-tuned gains in
the "gains" mode), and training starts from it.

Training uses PPO by default (SAC as an option), N parallel environments (SubprocVecEnv when
N > 1; ``TrainConfig.vec_env`` picks "dummy" or "threaded",
:class:`etsc_gym.rl.vec_env.ThreadedVecEnv`, instead), VecNormalize on observations and
rewards, seeds, a progress bar, periodic checkpoints that store the normalization statistics
beside the model, an evaluation callback, TensorBoard logs when tensorboard is installed, and
resume from a checkpoint.

Importing this module imports torch and stable-baselines3; ``import etsc_gym`` does not.
"""

from __future__ import annotations

import dataclasses
import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import gymnasium as gym
import torch
from stable_baselines3 import PPO, SAC
from stable_baselines3.common.base_class import BaseAlgorithm
from stable_baselines3.common.callbacks import (
    BaseCallback,
    CallbackList,
    CheckpointCallback,
    EvalCallback,
)
from stable_baselines3.common.monitor import Monitor
from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv, VecEnv, VecNormalize

from etsc_gym.envs.march.spaces import constant_action
from etsc_gym.envs.registration import register_envs
from etsc_gym.policy.files import (
    CONFIG_FILE,
    MODEL_FILE,
    NORMALIZE_FILE,
    checkpoint_files,
)
from etsc_gym.rl.budget import (
    BUDGET_FILE,
    BUDGET_METHODS,
    CostBudget,
    CostBudgetCallback,
    CostShapingVecEnv,
    LagrangeMultiplier,
    check_number,
    resumed_history,
)
from etsc_gym.rl.choices import ALGORITHMS, LR_SCHEDULES, VEC_ENVS
from etsc_gym.rl.vec_env import ThreadedVecEnv

RUN_INFO_FILE = "run_info.json"  # what ran it: the compute backend, the library versions
#: The hidden layers' activation functions (`TrainConfig.activation`).
ACTIVATIONS: dict[str, type[torch.nn.Module]] = {"tanh": torch.nn.Tanh, "relu": torch.nn.ReLU}
#: The env of a run on a benchmark protocol (`TrainConfig.protocol`).
PROTOCOL_ENV_ID = "ETSCMarch-v0"
#: The env kwargs of the pushes and draws, which a protocol sets itself.
PUSH_KWARGS: tuple[str, ...] = (
    "push_force",
    "push_duration",
    "push_interval",
    "touchdown_velocity_range",
)
#: The evaluation env of a run is seeded seed + this.
EVAL_SEED_OFFSET = 10_000


@dataclass(frozen=True)
class TrainConfig:
    """One training run.

    Attributes:
        env_id: registered environment, e.g. "ETSCMarchPush-v0".
        algo: "ppo" or "sac".
        timesteps: environment steps to train for (summed over the parallel envs).
        n_envs: parallel environments (SubprocVecEnv when > 1, see vec_env).
        vec_env: how n_envs > 1 environments run: "subproc" (SB3's SubprocVecEnv, one process
            each), "dummy" (DummyVecEnv, one after the other in this process) or "threaded"
            (ThreadedVecEnv: threads in this process, min(n_envs, cores) of them).
        seed: seed of the algorithm and of the environments (env i gets seed + i).
        action_mode: env action mode; residual RL uses "residual".
        controller: the analytic base controller, "kdc", "idc" or "osc".
        env_kwargs: further keyword arguments of the environment.
        checkpoint_every: steps between checkpoints (model + normalization statistics).
        eval_every: steps between evaluations of the deterministic policy.
        eval_episodes: episodes per evaluation.
        learning_rate, n_steps, batch_size, gamma, gae_lambda, n_epochs, log_std_init,
        net_arch: PPO/SAC hyperparameters (n_steps, gae_lambda, n_epochs are PPO only;
            log_std_init is the initial log std of both, see `sac_log_std_init`).
        train_freq, gradient_steps: SAC only: gradient_steps updates every train_freq env
            steps (SB3's; the update-to-data ratio is their quotient; 1 and 1 by default).
        lr_schedule: "constant", or "linear" (from learning_rate at the start to 0 at the end
            of `timesteps`; SB3's progress_remaining schedule).
        target_kl: PPO only: stop an update's epochs early when the approximate KL divergence
            from the rollout's policy exceeds 1.5 target_kl (None: never; SB3's rule).
        device: torch device ("cpu": no GPU is assumed).
        torch_threads: torch intra-op threads (1 leaves the cores to the simulations).
        initial_action: the untrained policy's constant mean action, in [-1, 1] per component
            and of the action mode's dimension (checked on construction, and against the env's
            action space when the model is built); None: zero, the analytic baseline.
        clip_range, ent_coef, vf_coef, max_grad_norm: PPO only: the clip range, the entropy
            and value loss coefficients and the gradient norm limit (SB3's; defaults SB3's).
        activation: the hidden layers' activation, "tanh" (SB3's default) or "relu".
        ortho_init: PPO only: SB3's orthogonal initialization of the hidden layers (default
            True, SB3's); the policy's output layer is zeroed either way.
        protocol: a benchmark protocol's name (e.g. "push-v1"), or None. With a protocol the
            run trains on its distribution: ``env_id`` must be "ETSCMarch-v0", the env gets
            the protocol's env kwargs (`env_kwargs` may add only the agent's and the reward's
            settings, not the protocol's nor the push's) and its training randomization (one
            chest push per episode drawn from the grid's ranges, see
            `etsc_gym.benchmark.protocol.Protocol.training_randomization`); every env seed
            (seed + i, and seed + 10000 + i of the evaluation env) stays below the splits'.
        com_budget: train under a budget D [m] on the mean per-step CoM error (the step's
            ``info["com_error_rms"]``), finite and > 0; None: no budget (the env's reward
            alone). The run trains on r - λ c with λ moved at each rollout's end
            (`etsc_gym.rl.budget`; SAC: every `n_steps` env steps) and writes budget.csv.
        budget_lr: with "rcpo", the multiplier's ascent rate [reward / m²] (> 0; None:
            `CostBudget`'s 1000).
        budget_method: "rcpo" (dual ascent, Tessler et al. 2019) or "pid" (PID Lagrangian,
            Stooke et al. 2020); None: "rcpo".
        budget_gains: with "pid", (K_P, K_I, K_D) [reward / m²] (>= 0, not all 0; None:
            `CostBudget`'s).
        budget_lambda_max: λ's ceiling [reward / m] (finite, > 0; None: `CostBudget`'s 100,
            which keeps the penalty of 2 cm of CoM error at 2 per step, below what a standing
            step earns; above it a step far off the CoM can cost more than falling ends).
            The budget_* settings need `com_budget`.
    """

    env_id: str = "ETSCMarchPush-v0"
    algo: str = "ppo"
    timesteps: int = 200_000
    n_envs: int = 2
    vec_env: str = "subproc"
    seed: int = 0
    action_mode: str = "residual"
    controller: str = "idc"
    env_kwargs: dict[str, Any] = field(default_factory=dict)
    checkpoint_every: int = 25_000
    eval_every: int = 25_000
    eval_episodes: int = 4
    learning_rate: float = 3e-4
    n_steps: int = 1024
    batch_size: int = 256
    gamma: float = 0.99
    gae_lambda: float = 0.95
    n_epochs: int = 10
    log_std_init: float = -2.0
    net_arch: tuple[int, ...] = (256, 256)
    lr_schedule: str = "constant"
    target_kl: float | None = None
    device: str = "cpu"
    torch_threads: int = 1
    initial_action: tuple[float, ...] | None = None
    train_freq: int = 1
    gradient_steps: int = 1
    clip_range: float = 0.2
    ent_coef: float = 0.0
    vf_coef: float = 0.5
    max_grad_norm: float = 0.5
    activation: str = "tanh"
    ortho_init: bool = True
    protocol: str | None = None
    com_budget: float | None = None
    budget_lr: float | None = None
    budget_method: str | None = None
    budget_gains: tuple[float, float, float] | None = None
    budget_lambda_max: float | None = None

    def __post_init__(self) -> None:
        if self.initial_action is not None:
            action = constant_action(
                self.initial_action, self.action_mode, "TrainConfig.initial_action"
            )
            object.__setattr__(self, "initial_action", action)
        if self.algo not in ALGORITHMS:
            raise ValueError(f"algo must be one of {ALGORITHMS}, got {self.algo!r}")
        for name in (
            "timesteps",
            "n_envs",
            "checkpoint_every",
            "eval_every",
            "eval_episodes",
            "n_steps",
            "batch_size",
            "n_epochs",
            "torch_threads",
            "train_freq",
            "gradient_steps",
        ):
            value = getattr(self, name)
            if not isinstance(value, int) or value < 1:
                raise ValueError(f"TrainConfig.{name} must be an integer >= 1, got {value!r}")
        for name in ("learning_rate", "gamma", "gae_lambda"):
            value = getattr(self, name)
            if not (math.isfinite(value) and 0 < value <= 1):
                raise ValueError(f"TrainConfig.{name} must be in (0, 1], got {value!r}")
        if self.vec_env not in VEC_ENVS:
            raise ValueError(f"vec_env must be one of {VEC_ENVS}, got {self.vec_env!r}")
        for name, lo, hi in (
            ("clip_range", 0.0, 10.0),
            ("ent_coef", 0.0, 10.0),
            ("vf_coef", 0.0, 100.0),
            ("max_grad_norm", 0.0, 1e6),
        ):
            value = getattr(self, name)
            ok = isinstance(value, (int, float)) and not isinstance(value, bool)
            if not (ok and math.isfinite(value) and lo <= value <= hi) or (
                name in ("clip_range", "max_grad_norm") and value == 0
            ):
                raise ValueError(
                    f"TrainConfig.{name} must be a number in "
                    f"{'(' if name in ('clip_range', 'max_grad_norm') else '['}{lo:g}, {hi:g}], "
                    f"got {value!r}"
                )
        if self.activation not in ACTIVATIONS:
            raise ValueError(
                f"TrainConfig.activation must be one of {tuple(ACTIVATIONS)}, got "
                f"{self.activation!r}"
            )
        if not isinstance(self.ortho_init, bool):
            raise ValueError(
                f"TrainConfig.ortho_init must be true or false, got {self.ortho_init!r}"
            )
        if self.lr_schedule not in LR_SCHEDULES:
            raise ValueError(f"lr_schedule must be one of {LR_SCHEDULES}, got {self.lr_schedule!r}")
        if self.target_kl is not None and not (
            math.isfinite(self.target_kl) and self.target_kl > 0
        ):
            raise ValueError(f"TrainConfig.target_kl must be None or > 0, got {self.target_kl!r}")
        if self.env_id not in gym.registry:
            known = sorted(k for k in gym.registry if k.startswith("ETSC"))
            raise ValueError(f"unknown env_id {self.env_id!r}; registered: {known}")
        if self.protocol is not None:
            self._check_protocol()
        self._check_budget()

    def _check_budget(self) -> None:
        if self.budget_gains is not None:
            gains = self.budget_gains
            if isinstance(gains, (str, bytes)) or not hasattr(gains, "__len__") or len(gains) != 3:
                raise ValueError(
                    f"TrainConfig.budget_gains must be None or (K_P, K_I, K_D), got {gains!r}"
                )
            values = tuple(
                check_number(f"TrainConfig.budget_gains[{i}]", g, 0.0, False)
                for i, g in enumerate(gains)
            )
            object.__setattr__(self, "budget_gains", values)
        if self.com_budget is None:
            unused = [
                name
                for name in ("budget_lr", "budget_method", "budget_gains", "budget_lambda_max")
                if getattr(self, name) is not None
            ]
            if unused:
                raise ValueError(
                    f"TrainConfig.{', '.join(unused)} need{'s' * (len(unused) == 1)} com_budget"
                )
            return
        object.__setattr__(
            self, "com_budget", check_number("TrainConfig.com_budget", self.com_budget, 0.0, True)
        )
        for name in ("budget_lr", "budget_lambda_max"):
            if getattr(self, name) is not None:
                value = check_number(f"TrainConfig.{name}", getattr(self, name), 0.0, True)
                object.__setattr__(self, name, value)
        method = self._budget_method()
        if method not in BUDGET_METHODS:
            raise ValueError(
                f"TrainConfig.budget_method must be None or one of {BUDGET_METHODS}, got "
                f"{self.budget_method!r}"
            )
        if method == "rcpo" and self.budget_gains is not None:
            raise ValueError("TrainConfig.budget_gains are the PID's: they need budget_method pid")
        if method == "pid" and self.budget_lr is not None:
            raise ValueError(
                "TrainConfig.budget_lr is RCPO's ascent rate: with budget_method pid set "
                "budget_gains (K_I plays its part)"
            )
        if self.budget_gains is not None and not any(self.budget_gains):
            raise ValueError(
                f"TrainConfig.budget_gains must have a gain > 0, got {self.budget_gains!r}"
            )

    def _budget_method(self) -> str:
        return "rcpo" if self.budget_method is None else self.budget_method

    def cost_budget(self) -> CostBudget | None:
        """The run's `CostBudget` (None without `com_budget`)."""
        if self.com_budget is None:
            return None
        budget = CostBudget(budget=self.com_budget, method=self._budget_method())
        if self.budget_lr is not None:
            budget = dataclasses.replace(budget, lr=self.budget_lr)
        if self.budget_gains is not None:
            kp, ki, kd = self.budget_gains
            budget = dataclasses.replace(budget, kp=kp, ki=ki, kd=kd)
        if self.budget_lambda_max is not None:
            budget = dataclasses.replace(budget, lambda_max=self.budget_lambda_max)
        return budget

    def _check_protocol(self) -> None:
        from etsc_gym.benchmark.protocol import get_protocol

        protocol = get_protocol(str(self.protocol))  # ValueError naming the registered ones
        if self.env_id != PROTOCOL_ENV_ID:
            raise ValueError(
                f"TrainConfig.env_id must be {PROTOCOL_ENV_ID!r} with a protocol, got "
                f"{self.env_id!r}"
            )
        theirs = sorted(set(self.env_kwargs) & (set(protocol.env_kwargs()) | set(PUSH_KWARGS)))
        if theirs:
            raise ValueError(
                f"TrainConfig.env_kwargs {theirs} are set by the protocol {protocol.name!r}; "
                "with a protocol env_kwargs may set only the agent's and the reward's settings"
            )
        top = max(self.seed + self.n_envs, self.seed + EVAL_SEED_OFFSET + 1)
        if self.seed < 0 or top > protocol.min_split_seed():
            raise ValueError(
                f"TrainConfig.seed {self.seed} would reset envs with seeds up to {top - 1}; "
                f"with the protocol {protocol.name!r} they must stay in [0, "
                f"{protocol.min_split_seed()}) (below the splits' seeds)"
            )

    def env_kwargs_full(self) -> dict[str, Any]:
        """Keyword arguments passed to gymnasium.make (with a protocol, its env kwargs too)."""
        base: dict[str, Any] = {}
        if self.protocol is not None:
            from etsc_gym.benchmark.protocol import get_protocol

            base = get_protocol(self.protocol).env_kwargs()
        return {
            "action_mode": self.action_mode,
            "controller": self.controller,
            **base,
            **self.env_kwargs,
        }

    def make_env(self) -> gym.Env[Any, Any]:
        """One env of the run (with a protocol: its training randomization set)."""
        env = gym.make(self.env_id, **self.env_kwargs_full())
        if self.protocol is not None:
            from etsc_gym.benchmark.protocol import get_protocol

            env.unwrapped.randomization = get_protocol(self.protocol).training_randomization()  # type: ignore[attr-defined]
        return env


def make_vec_env(config: TrainConfig, n_envs: int, seed: int) -> VecEnv:
    """n_envs Monitor-wrapped environments seeded seed + i, run as `config.vec_env` says.

    With n_envs > 1: in subprocesses ("subproc"), one after the other ("dummy") or by threads
    ("threaded"); one env is a DummyVecEnv.
    """
    register_envs()
    # Build one env here first: a bad argument then raises its ValueError in this process
    # instead of killing the subprocess workers.
    config.make_env().close()

    def factory(rank: int) -> Any:
        def make() -> gym.Env[Any, Any]:
            register_envs()  # in a spawned worker too
            env = Monitor(config.make_env())
            env.reset(seed=seed + rank)
            env.action_space.seed(seed + rank)
            return env

        return make

    fns = [factory(i) for i in range(n_envs)]
    vec: VecEnv
    if n_envs == 1 or config.vec_env == "dummy":
        vec = DummyVecEnv(fns)
    elif config.vec_env == "threaded":
        vec = ThreadedVecEnv(fns)
    else:
        vec = SubprocVecEnv(fns, start_method="spawn")
    vec.seed(seed)
    return vec


def zero_residual_init(model: BaseAlgorithm, action: tuple[float, ...] | None = None) -> None:
    """Zero the output layer of the policy's mean: the initial mean action is exactly 0.

    With `action` the layer's bias is set so that the initial mean action is exactly that
    constant (PPO: the bias is the action; SAC: its atanh, SAC squashing its mean by tanh).
    """
    with torch.no_grad():
        if isinstance(model, PPO):
            layer = model.policy.action_net
        elif isinstance(model, SAC):
            layer = model.actor.mu
        else:  # pragma: no cover - ALGORITHMS is checked on construction
            raise TypeError(f"unsupported algorithm {type(model).__name__}")
        for param in layer.parameters():
            param.zero_()
        if action is None:
            return
        if not isinstance(layer, torch.nn.Linear):  # pragma: no cover - SB3's layers are Linear
            raise TypeError(f"the policy's output layer is a {type(layer).__name__}, not Linear")
        if len(action) != layer.bias.shape[0]:
            raise ValueError(
                f"TrainConfig.initial_action has {len(action)} components; the env's action "
                f"space has {layer.bias.shape[0]}"
            )
        bias = torch.as_tensor(action, dtype=layer.bias.dtype)
        if isinstance(model, SAC):
            bias = torch.atanh(bias.clamp(-1.0 + 1e-6, 1.0 - 1e-6))
        layer.bias.copy_(bias)


def sac_log_std_init(model: SAC, log_std_init: float) -> None:
    """Start SAC's exploration at std exp(log_std_init) (before tanh) for every observation.

    SB3's SAC (without gSDE) predicts log std with a Linear layer of random weights and ignores
    `log_std_init`; its initial std is then about 1 before tanh, which explores the whole
    action range. Zero weights and a bias of `log_std_init` make the initial exploration the
    narrow one PPO starts with, around the initial mean action. (SB3's warm-up still takes
    uniformly random actions for the first `learning_starts` = 1000 steps, to fill the replay
    buffer.)
    """
    layer = model.actor.log_std
    if not isinstance(layer, torch.nn.Linear):  # pragma: no cover - gSDE is not used here
        raise TypeError(f"SAC's log std is a {type(layer).__name__}, not Linear")
    with torch.no_grad():
        layer.weight.zero_()
        layer.bias.fill_(log_std_init)


class LinearSchedule:
    """learning_rate * progress_remaining: from learning_rate at the start to 0 at the end."""

    def __init__(self, learning_rate: float) -> None:
        self.learning_rate = learning_rate

    def __call__(self, progress_remaining: float) -> float:
        """The learning rate at progress_remaining (1 at the start, 0 at the end)."""
        return self.learning_rate * progress_remaining


def learning_rate_schedule(config: TrainConfig) -> float | LinearSchedule:
    """SB3's learning_rate argument: a constant or a LinearSchedule."""
    if config.lr_schedule == "linear":
        return LinearSchedule(config.learning_rate)
    return config.learning_rate


def build_model(config: TrainConfig, env: VecEnv, log_dir: Path | None) -> BaseAlgorithm:
    """A fresh PPO or SAC model whose initial mean action is zero (or `initial_action`)."""
    tensorboard_log = None
    if log_dir is not None:
        try:
            import tensorboard  # noqa: F401
        except ImportError:
            tensorboard_log = None
        else:
            tensorboard_log = str(log_dir / "tb")
    policy_kwargs: dict[str, Any] = {
        "net_arch": list(config.net_arch),
        "activation_fn": ACTIVATIONS[config.activation],
    }
    common: dict[str, Any] = {
        "learning_rate": learning_rate_schedule(config),
        "gamma": config.gamma,
        "seed": config.seed,
        "device": config.device,
        "tensorboard_log": tensorboard_log,
        "verbose": 0,
    }
    model: BaseAlgorithm
    if config.algo == "ppo":
        policy_kwargs["log_std_init"] = config.log_std_init
        policy_kwargs["ortho_init"] = config.ortho_init
        model = PPO(
            "MlpPolicy",
            env,
            n_steps=max(1, config.n_steps // env.num_envs),
            batch_size=config.batch_size,
            gae_lambda=config.gae_lambda,
            n_epochs=config.n_epochs,
            target_kl=config.target_kl,
            clip_range=config.clip_range,
            ent_coef=config.ent_coef,
            vf_coef=config.vf_coef,
            max_grad_norm=config.max_grad_norm,
            policy_kwargs=policy_kwargs,
            **common,
        )
    else:
        model = SAC(
            "MlpPolicy",
            env,
            batch_size=config.batch_size,
            policy_kwargs=policy_kwargs,
            learning_starts=1000,
            train_freq=config.train_freq,
            gradient_steps=config.gradient_steps,
            **common,
        )
    zero_residual_init(model, config.initial_action)
    if isinstance(model, SAC):
        sac_log_std_init(model, config.log_std_init)
    return model


def _config_json(config: TrainConfig) -> dict[str, Any]:
    data = dataclasses.asdict(config)
    data["net_arch"] = list(config.net_arch)
    return data


class SaveBestNormalization(BaseCallback):
    """On a new best evaluation, save the VecNormalize statistics beside best/best_model.zip.

    EvalCallback saves only the model; without the observation statistics it was trained with,
    the best model cannot be evaluated.
    """

    def __init__(self, path: Path) -> None:
        super().__init__()
        self.path = path

    def _on_step(self) -> bool:
        vec = self.model.get_vec_normalize_env()
        if vec is not None:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            vec.save(str(self.path))
        return True


def train(
    config: TrainConfig, out: Path, resume: Path | None = None, progress_bar: bool = True
) -> Path:
    """Train a residual policy; returns the directory holding model.zip and vecnormalize.pkl.

    Args:
        config: the run.
        out: output directory (checkpoints/, eval/, tb/, model.zip, vecnormalize.pkl; with
            `config.com_budget` budget.csv, the multiplier's trajectory).
        resume: a directory or a checkpoint .zip to continue from (its vecnormalize statistics
            are loaded from beside it; with a budget, λ and the budget rows up to its steps
            from its run's budget.csv, if any).
        progress_bar: show SB3's progress bar (needs tqdm and rich).
    """
    torch.set_num_threads(config.torch_threads)
    out.mkdir(parents=True, exist_ok=True)
    (out / CONFIG_FILE).write_text(json.dumps(_config_json(config), indent=2) + "\n")
    (out / RUN_INFO_FILE).write_text(json.dumps(run_info(), indent=2) + "\n")
    env = make_vec_env(config, config.n_envs, config.seed)
    eval_env = make_vec_env(config, 1, config.seed + EVAL_SEED_OFFSET)
    budget = config.cost_budget()
    shaping: CostShapingVecEnv | None = None
    if budget is not None:
        # Above each env's Monitor (its episode returns stay the env's reward) and below
        # VecNormalize (which normalizes the shaped reward the algorithm optimizes).
        shaping = CostShapingVecEnv(env, LagrangeMultiplier(budget))
        env = shaping
    algo = PPO if config.algo == "ppo" else SAC
    model: BaseAlgorithm
    if resume is not None:
        model_path, norm_path = checkpoint_files(resume)
        env = VecNormalize.load(str(norm_path), env)
        env.training = True
        model = algo.load(str(model_path), env=env, device=config.device)
        reset_num_timesteps = False
    else:
        env = VecNormalize(env, norm_obs=True, norm_reward=True, gamma=config.gamma)
        model = build_model(config, env, out)
        reset_num_timesteps = True
    if shaping is not None:
        # The evaluation env mirrors the training env's wrappers: SB3's EvalCallback syncs the
        # normalization by walking both chains in step. Its returns are the Monitors' below,
        # the env's own reward; its λ is the training's (read, never updated here).
        eval_env = CostShapingVecEnv(eval_env, shaping.multiplier)
    eval_env = VecNormalize(eval_env, norm_obs=True, norm_reward=False, training=False)
    per_env = max(1, config.n_envs)
    budget_callbacks: list[BaseCallback] = []
    if shaping is not None:
        history = [] if resume is None else resumed_history(resume, model.num_timesteps)
        if history:
            shaping.multiplier.restore(history[-1])
        budget_callbacks.append(
            CostBudgetCallback(
                shaping,
                out / BUDGET_FILE,
                update_every=config.n_steps if config.algo == "sac" else None,
                history=history,
            )
        )
    callbacks = CallbackList(
        [
            *budget_callbacks,
            CheckpointCallback(
                save_freq=max(1, config.checkpoint_every // per_env),
                save_path=str(out / "checkpoints"),
                name_prefix="model",
                save_vecnormalize=True,
            ),
            EvalCallback(
                eval_env,
                n_eval_episodes=config.eval_episodes,
                eval_freq=max(1, config.eval_every // per_env),
                log_path=str(out / "eval"),
                best_model_save_path=str(out / "best"),
                callback_on_new_best=SaveBestNormalization(out / "best" / NORMALIZE_FILE),
                deterministic=True,
                verbose=0,
            ),
        ]
    )
    model.learn(
        total_timesteps=config.timesteps,
        callback=callbacks,
        progress_bar=progress_bar,
        reset_num_timesteps=reset_num_timesteps,
    )
    model.save(str(out / MODEL_FILE))
    env.save(str(out / NORMALIZE_FILE))
    env.close()
    eval_env.close()
    return out


def run_info() -> dict[str, str]:
    """The compute backend of this process's simulations, and the torch and SB3 versions.

    The backend is "python" or "native", from ``ETSC_GYM_BACKEND`` (what the envs resolve).
    """
    import stable_baselines3

    from etsc_gym.control.native import resolve_backend

    return {
        "compute_backend": resolve_backend(),
        "torch": str(torch.__version__),
        "stable_baselines3": str(stable_baselines3.__version__),
    }


def config_from_dict(data: dict[str, Any]) -> TrainConfig:
    """A TrainConfig from its JSON form (train_config.json, an experiment config's "train").

    Unknown keys raise a TypeError naming them; missing keys take the defaults.
    """
    valid = {f.name for f in dataclasses.fields(TrainConfig)}
    unknown = sorted(set(data) - valid)
    if unknown:
        raise TypeError(f"unknown TrainConfig keys {unknown}; valid: {sorted(valid)}")
    kwargs = dict(data)
    if "net_arch" in kwargs:
        kwargs["net_arch"] = tuple(kwargs["net_arch"])
    return TrainConfig(**kwargs)


def seed_dir(out: Path, seed: int) -> Path:
    """The directory of training seed `seed` in a multi-seed run: out/seed<k>."""
    return out / f"seed{seed}"


def _train_job(config_data: dict[str, Any], out: str, skip_done: bool) -> str:
    """One training seed (a Ray task or a serial job): train and return its directory."""
    config = config_from_dict(config_data)
    path = Path(out)
    if skip_done and _is_trained(path):
        return str(path)
    return str(train(config, path, progress_bar=False))


def train_seeds(
    config: TrainConfig,
    seeds: list[int],
    out: Path,
    backend: str = "auto",
    address: str | None = None,
    skip_done: bool = False,
    cpus_per_seed: float | None = None,
) -> list[Path]:
    """Train one run per seed, in parallel as Ray tasks (or serially), into out/seed<k>/.

    Each seed is `config` with its `seed` replaced, an independent SB3 run with its own
    directory (model.zip, vecnormalize.pkl, checkpoints/, best/, train_config.json). Each Ray
    task requests `cpus_per_seed` CPUs (default `config.n_envs`; e.g. 2/3 runs 3 seeds at once
    on 2 cores instead of 2 and then 1). With `skip_done` a seed whose directory already holds
    model.zip and vecnormalize.pkl is not trained again (resume a long experiment).
    """
    from etsc_gym.jobs import print_progress, run_jobs

    if not seeds or len(set(seeds)) != len(seeds):
        raise ValueError(f"seeds must be a non-empty list of distinct ints, got {seeds!r}")
    dirs = [seed_dir(out, seed) for seed in seeds]
    jobs = [
        (_config_json(dataclasses.replace(config, seed=seed)), str(path), skip_done)
        for seed, path in zip(seeds, dirs, strict=True)
        if not (skip_done and _is_trained(path))
    ]
    run_jobs(
        _train_job,
        jobs,
        backend=backend,
        address=address,
        cpus_per_job=float(config.n_envs) if cpus_per_seed is None else cpus_per_seed,
        progress=print_progress("training seeds done"),
    )
    return dirs


def _is_trained(path: Path) -> bool:
    return (path / MODEL_FILE).is_file() and (path / NORMALIZE_FILE).is_file()
