"""Agents the benchmark scores, and the agent specs of the command line.

Every agent satisfies one protocol, :class:`Agent`: the env it acts in (a base controller, an
action mode and its own env kwargs) and :meth:`Agent.make_policy`, called once in the worker
that runs its episodes, which returns the ``obs -> action`` function (None: the mode's baseline
action, the analytic controller itself). Three kinds:

- :class:`AnalyticAgent`: an analytic controller, optionally with a registered gains preset
  and a constant action (``osc``, ``osc:gains=...``, ``osc_tuned``);
- :class:`PolicyAgent`: a stable-baselines3 policy written by ``etsc-gym train`` (a run
  directory or any policy file; the ``rl`` extra), in the env settings it was trained with;
- :class:`CallableAgent`: any Python callable obs -> action, through the API.

:func:`parse_agent` turns a command-line spec into a named agent (docs/benchmark.md, "Agents").
"""

from __future__ import annotations

import json
import re
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol, runtime_checkable

import numpy as np

from etsc_gym.control.config import CONTROLLERS
from etsc_gym.control.presets import load_preset, preset_names
from etsc_gym.envs.march.spaces import ACTION_MODES, GAIN_NAMES, action_dim, constant_action

__all__ = [
    "AGENT_ENV_KWARGS",
    "Agent",
    "AnalyticAgent",
    "CallableAgent",
    "Policy",
    "PolicyAgent",
    "agent_robot",
    "check_agent_robot",
    "parse_agent",
    "seed_groups",
]

Policy = Callable[[np.ndarray], np.ndarray]
#: The env kwargs an agent may set (how its action acts, what it observes); the protocol sets
#: all the others.
AGENT_ENV_KWARGS: tuple[str, ...] = (
    "residual_scale",
    "gain_range",
    "control_ticks_per_step",
    "gains_preset",
    "observation_history",
)
_SEED_RE = re.compile(r"(.+)_seed(\d+)$")


@runtime_checkable
class Agent(Protocol):
    """What the benchmark needs of an agent."""

    @property
    def controller(self) -> str:
        """The analytic base controller (a name of ``CONTROLLERS``)."""
        ...

    @property
    def action_mode(self) -> str:
        """The env's action mode ("residual", "gains" or "select")."""
        ...

    def env_kwargs(self) -> dict[str, Any]:
        """The agent's own env kwargs (keys of :data:`AGENT_ENV_KWARGS`)."""
        ...

    def make_policy(self) -> Policy | None:
        """The obs -> action function (None: the analytic baseline action)."""
        ...

    def describe(self) -> dict[str, Any]:
        """The agent as JSON (its identity: a resumed run checks it)."""
        ...


def _check_kwargs(owner: str, kwargs: dict[str, Any]) -> dict[str, Any]:
    unknown = sorted(set(kwargs) - set(AGENT_ENV_KWARGS))
    if unknown:
        raise ValueError(
            f"{owner}: env kwargs {unknown} are the protocol's; an agent may set only "
            f"{list(AGENT_ENV_KWARGS)}"
        )
    return dict(kwargs)


@dataclass(frozen=True)
class AnalyticAgent:
    """An analytic controller: nominal gains, a gains preset, and/or a constant action.

    Attributes:
        controller: the controller kind.
        action_mode: the mode of ``action`` ("residual" when there is none).
        action: a constant action held at every step (numbers in [-1, 1], the mode's size),
            None: the baseline action (the zero residual).
        preset: a registered gains preset of ``controller`` (the gains of the zero action).
    """

    controller: str
    action_mode: str = "residual"
    action: tuple[float, ...] | None = None
    preset: str | None = None

    def __post_init__(self) -> None:
        if self.controller not in CONTROLLERS:
            raise ValueError(
                f"AnalyticAgent.controller must be one of {CONTROLLERS}, got {self.controller!r}"
            )
        if self.action_mode not in ("residual", "gains"):
            raise ValueError(
                f"AnalyticAgent.action_mode must be 'residual' or 'gains', got {self.action_mode!r}"
            )
        if self.action is not None:
            action = constant_action(self.action, self.action_mode, "AnalyticAgent.action")
            object.__setattr__(self, "action", action)
        if self.preset is not None:
            found = load_preset(self.preset)
            if found.controller != self.controller:
                raise ValueError(
                    f"preset {self.preset!r} is for controller {found.controller!r}, "
                    f"not {self.controller!r}"
                )

    def env_kwargs(self) -> dict[str, Any]:
        """``gains_preset`` when there is a preset."""
        return {} if self.preset is None else {"gains_preset": self.preset}

    def make_policy(self) -> Policy | None:
        """The constant action (float64, exactly as given), or None."""
        if self.action is None:
            return None
        constant = np.asarray(self.action, dtype=np.float64)

        def policy(obs: np.ndarray) -> np.ndarray:
            return constant

        return policy

    def describe(self) -> dict[str, Any]:
        """The fields as JSON."""
        return {
            "kind": "analytic",
            "controller": self.controller,
            "action_mode": self.action_mode,
            "action": None if self.action is None else list(self.action),
            "preset": self.preset,
        }


@dataclass(frozen=True)
class PolicyAgent:
    """A policy written by ``etsc-gym train``: a run directory or policy file (rl extra).

    The base controller, action mode and the action-related env kwargs are the training
    run's (its train_config.json); everything else is the protocol's.
    """

    path: str
    _config: dict[str, Any] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        from etsc_gym.policy.files import checkpoint_files, run_config

        path = Path(self.path)
        checkpoint_files(path)  # FileNotFoundError naming what is missing
        object.__setattr__(self, "_config", run_config(path))

    @property
    def controller(self) -> str:
        """The training run's base controller."""
        return str(self._config.get("controller", "idc"))

    @property
    def action_mode(self) -> str:
        """The training run's action mode."""
        return str(self._config.get("action_mode", "residual"))

    def env_kwargs(self) -> dict[str, Any]:
        """The training run's env kwargs among :data:`AGENT_ENV_KWARGS`."""
        kwargs = self._config.get("env_kwargs", {})
        return {k: v for k, v in kwargs.items() if k in AGENT_ENV_KWARGS}

    def make_policy(self) -> Policy | None:
        """The deterministic policy with its frozen observation normalization.

        Its forward pass is :class:`etsc_gym.policy.MlpPolicy`'s, the same on every CPU.
        """
        from etsc_gym.policy.sb3 import load_policy

        return load_policy(Path(self.path))

    def describe(self) -> dict[str, Any]:
        """The path and the training run's settings."""
        return {
            "kind": "policy",
            "path": str(self.path),
            "controller": self.controller,
            "action_mode": self.action_mode,
            "env_kwargs": self.env_kwargs(),
            "train_env_id": self._config.get("env_id"),
            "training_seed": self._config.get("seed"),
        }


@dataclass(frozen=True)
class CallableAgent:
    """Any callable obs -> action (API only), acting in the given mode on ``controller``.

    The callable must be picklable (cloudpickle: closures work) for Ray workers; it gets the
    (112,) float32 observation and returns an action of the mode's size.
    """

    fn: Policy
    controller: str = "idc"
    action_mode: str = "residual"
    kwargs: tuple[tuple[str, Any], ...] = ()
    label: str = "callable"

    def __post_init__(self) -> None:
        if not callable(self.fn):
            raise ValueError(f"CallableAgent.fn must be callable obs -> action, got {self.fn!r}")
        if self.controller not in CONTROLLERS:
            raise ValueError(f"CallableAgent.controller must be one of {CONTROLLERS}")
        if self.action_mode not in ACTION_MODES:
            raise ValueError(f"CallableAgent.action_mode must be one of {ACTION_MODES}")
        _check_kwargs("CallableAgent", dict(self.kwargs))

    def env_kwargs(self) -> dict[str, Any]:
        """``kwargs`` as a dict."""
        return dict(self.kwargs)

    def make_policy(self) -> Policy | None:
        """The callable itself."""
        return self.fn

    def describe(self) -> dict[str, Any]:
        """The label and the env settings (a callable has no JSON identity)."""
        return {
            "kind": "callable",
            "label": self.label,
            "controller": self.controller,
            "action_mode": self.action_mode,
            "env_kwargs": self.env_kwargs(),
        }


# --------------------------------------------------------------------------------------------
# Command-line specs
# --------------------------------------------------------------------------------------------
SPEC_HELP = (
    "an agent spec: a controller (kdc, idc, osc, osc_full); CONTROLLER:gains=A1,...,A10 (the "
    "gains-mode exponents, gain = nominal * 4 ** a) or CONTROLLER:gains=NAME:A,NAME:A (the "
    "others 0); CONTROLLER:residual=A1,...,A28; a gains preset name; or a run directory or "
    "policy file of `etsc-gym train`; NAME=SPEC names it"
)


def _numbers(text: str, mode: str, spec: str) -> tuple[float, ...]:
    parts = [p.strip() for p in text.split(",") if p.strip()]
    if mode == "gains" and parts and all(":" in p for p in parts):
        values = dict.fromkeys(GAIN_NAMES, 0.0)
        for part in parts:
            key, _, value = part.partition(":")
            if key not in values:
                raise ValueError(f"agent spec {spec!r}: unknown gain {key!r}; valid: {GAIN_NAMES}")
            values[key] = _float(value, spec)
        return tuple(values.values())
    numbers = tuple(_float(p, spec) for p in parts)
    if len(numbers) != action_dim(mode):
        raise ValueError(
            f"agent spec {spec!r}: {mode}= needs {action_dim(mode)} comma-separated numbers in "
            f"[-1, 1], got {len(numbers)}"
        )
    return numbers


def _float(text: str, spec: str) -> float:
    try:
        return float(text)
    except ValueError:
        raise ValueError(f"agent spec {spec!r}: {text!r} is not a number") from None


def parse_agent(spec: str) -> tuple[str, Agent]:
    """(name, agent) of a command-line spec (:data:`SPEC_HELP`); ValueError naming the fault."""
    if not isinstance(spec, str) or not spec.strip():
        raise ValueError(f"empty agent spec; expected {SPEC_HELP}")
    name, text = None, spec.strip()
    head, sep, rest = text.partition("=")
    if sep and ":" not in head and "/" not in head and rest and head not in CONTROLLERS:
        name, text = head, rest
    base, colon, option = text.partition(":")
    agent: Agent
    if base in CONTROLLERS:
        if not colon:
            agent = AnalyticAgent(base)
        else:
            mode, eq, values = option.partition("=")
            if mode not in ("gains", "residual") or not eq:
                raise ValueError(
                    f"agent spec {spec!r}: after '{base}:' expected gains=... or residual=..., "
                    f"got {option!r}"
                )
            agent = AnalyticAgent(base, mode, _numbers(values, mode, spec))
    elif text in preset_names():
        agent = AnalyticAgent(load_preset(text).controller, preset=text)
    elif Path(text).exists():
        agent = PolicyAgent(text)
        if name is None:
            p = Path(text)
            name = p.name if p.is_dir() else f"{p.parent.name}/{p.stem}"
    else:
        raise ValueError(
            f"unknown agent {spec!r}: not a controller {CONTROLLERS}, a preset "
            f"{list(preset_names())}, nor an existing path; expected {SPEC_HELP}"
        )
    return (name or text), agent


def seed_groups(names: list[str]) -> dict[str, list[str]]:
    """Agents trained with several seeds: stem -> names, for names ``<stem>_seed<N>`` (>= 2)."""
    groups: dict[str, list[str]] = {}
    for n in names:
        m = _SEED_RE.fullmatch(n)
        if m:
            groups.setdefault(m.group(1), []).append(n)
    return {k: v for k, v in groups.items() if len(v) >= 2}


def agent_robot(agent: Agent) -> str | None:
    """The robot an agent is bound to, None for any robot.

    An :class:`AnalyticAgent` with a gains preset is bound to the preset's robot, a
    :class:`PolicyAgent` to its training env's (``robot`` of its env kwargs, else of the
    registered id's, else the paper's humanoid); the others act on any robot.
    """
    if isinstance(agent, AnalyticAgent):
        return None if agent.preset is None else load_preset(agent.preset).robot
    if isinstance(agent, PolicyAgent):
        from etsc_gym.model.described import PAPER_ROBOT

        config = agent._config
        robot = config.get("env_kwargs", {}).get("robot")
        if robot is None and config.get("env_id"):
            import gymnasium as gym

            from etsc_gym.envs.registration import register_envs

            register_envs()
            try:
                robot = gym.spec(str(config["env_id"])).kwargs.get("robot")
            except gym.error.Error:
                robot = None
        return str(robot) if robot is not None else PAPER_ROBOT
    return None


def check_agent_robot(name: str, agent: Agent, robot: str) -> None:
    """ValueError when the agent is bound to another robot than ``robot`` (:func:`agent_robot`)."""
    bound = agent_robot(agent)
    if bound is not None and bound != robot:
        what = "its gains preset" if isinstance(agent, AnalyticAgent) else "its training env"
        raise ValueError(
            f"agent {name!r} acts on robot {bound!r} ({what}), but the protocol's robot is "
            f"{robot!r}; score it on a protocol of robot {bound!r}"
        )


def agent_json(agent: Agent) -> str:
    """A canonical JSON string of an agent's identity."""
    return json.dumps(agent.describe(), sort_keys=True)
