"""The residual-RL experiment's configuration (:class:`ExperimentConfig`) and its references."""

from __future__ import annotations

import dataclasses
import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from etsc_gym.rl.evaluate import Agent

#: How each seed's policy is chosen on the validation episodes (`select_policy`).
SELECTION_RULES: tuple[str, ...] = ("falls", "falls_com_held")


def _int_at_least(name: str, value: Any, lo: int) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or value < lo:
        raise ValueError(f"ExperimentConfig.{name} must be an int >= {lo}, got {value!r}")
    return value


@dataclass(frozen=True)
class ExperimentConfig:
    """The whole experiment.

    Attributes:
        train: the training run of every seed, as `TrainConfig` keyword arguments (JSON form;
            its `seed` is replaced by each of `seeds`).
        seeds: the training seeds.
        validation_seed, validation_episodes: the selection episodes' seeds.
        test_seed, test_episodes: the held-out test episodes' seeds (disjoint from validation).
        baselines: the analytic controllers compared (default: every name of `CONTROLLERS`).
            The best of them on the test episodes is the one the issue's target is judged
            against.
        references: further analytic agents tested on the same episodes and compared with
            every seed's policy, without entering the choice of the best baseline: name ->
            ``{"controller": kind, "action_mode": mode, "action": [...], "description": text}``,
            a constant action held at every step (e.g. hand-tuned gain multipliers in the
            "gains" mode; see `Agent`). "description" is optional.
        selection: how each seed's policy is chosen on the validation episodes, one of
            `SELECTION_RULES`: "falls", the fewest falls; "falls_com_held", the fewest falls
            among the candidates whose mean CoM error is at most that of the best baseline
            (fewest falls) on the same validation episodes, which are then run for every
            baseline too (see `select_policy`).
        chunk: episodes per evaluation job (with a protocol too: per runner job).
        cpus_per_seed: CPUs each training task requests from Ray (None: the run's n_envs).
        compute_backend: the simulations' backend, "python" or "native" (see
            `etsc_gym.control.native`): `run_experiment` sets ``ETSC_GYM_BACKEND`` to it before
            any job starts, so a local Ray instance's workers inherit it (the workers of a
            cluster joined with an address must have it set themselves; every evaluated
            episode records the backend it ran on and a mismatch is an error). None: whatever
            ``ETSC_GYM_BACKEND`` says (else `DEFAULT_BACKEND` of that module).
        description: free text, copied into the summary.
        protocol: None, or a benchmark protocol's name (e.g. "push-v1"): the experiment on
            the benchmark (`etsc_gym.rl.benchmark_experiment`). The seeds train on the
            protocol's training distribution (`train`'s ``protocol`` is set to it), every
            checkpoint is scored on the first `validation_limit` episodes of its validation
            split (the learning curve), the best analytic agent is chosen on the same
            episodes among `baselines` and `references`, and the selected policies and that
            agent are scored on the first `test_limit` episodes of its test split (None:
            all). `validation_seed`, `validation_episodes`, `test_seed` and `test_episodes`
            are then unused (the protocol fixes the episodes), and a reference may be a
            gains preset, ``{"preset": NAME}``.
        validation_limit, test_limit: with a protocol, the episodes scored per split (the
            first N; None: the whole split).
        front: with a protocol, the analytic front the policies are judged against: names
            among `baselines` and `references` (e.g. ``osc`` and its presets
            ``osc_tuned_c<N>``), each scored on the test split beside the best analytic
            agent. A seed meets the target against a point when its falls are fewer (paired
            95 % interval of the difference below 0) or the point's CoM error is resolvably
            better on the episodes both survive (`etsc_gym.rl.benchmark_experiment`).
    """

    train: dict[str, Any] = field(default_factory=dict)
    seeds: tuple[int, ...] = (0, 1, 2)
    validation_seed: int = 10_000
    validation_episodes: int = 20
    test_seed: int = 20_000
    test_episodes: int = 100
    baselines: tuple[str, ...] = ()
    references: dict[str, dict[str, Any]] = field(default_factory=dict)
    selection: str = "falls"
    chunk: int = 10
    cpus_per_seed: float | None = None
    compute_backend: str | None = None
    description: str = ""
    protocol: str | None = None
    validation_limit: int | None = None
    test_limit: int | None = None
    front: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        from etsc_gym.control.config import CONTROLLERS
        from etsc_gym.rl.train import config_from_dict

        object.__setattr__(self, "seeds", tuple(self.seeds))
        object.__setattr__(self, "baselines", tuple(self.baselines) or tuple(CONTROLLERS))
        if not self.seeds or len(set(self.seeds)) != len(self.seeds):
            raise ValueError(f"ExperimentConfig.seeds must be distinct ints, got {self.seeds!r}")
        for s in self.seeds:
            _int_at_least("seeds", s, 0)
        _int_at_least("validation_seed", self.validation_seed, 0)
        _int_at_least("test_seed", self.test_seed, 0)
        _int_at_least("validation_episodes", self.validation_episodes, 1)
        _int_at_least("test_episodes", self.test_episodes, 2)
        _int_at_least("chunk", self.chunk, 1)
        if self.selection not in SELECTION_RULES:
            raise ValueError(
                f"ExperimentConfig.selection must be one of {SELECTION_RULES}, "
                f"got {self.selection!r}"
            )
        val = range(self.validation_seed, self.validation_seed + self.validation_episodes)
        test = range(self.test_seed, self.test_seed + self.test_episodes)
        if val.start < test.stop and test.start < val.stop:
            raise ValueError(
                f"validation seeds {val.start}..{val.stop - 1} overlap the test seeds "
                f"{test.start}..{test.stop - 1}: they must be disjoint"
            )
        bad = [b for b in self.baselines if b not in CONTROLLERS]
        if bad:
            raise ValueError(f"unknown baselines {bad}; valid: {CONTROLLERS}")
        if not isinstance(self.references, dict):
            raise ValueError(
                f"ExperimentConfig.references must be a JSON object, got {self.references!r}"
            )
        for name in self.references:
            if self.protocol is not None and "preset" in self.references[name]:
                preset_reference(name, self.references[name], self.baselines)
            else:
                reference_agent(name, self.references[name], self.baselines)
        if self.cpus_per_seed is not None and not (
            isinstance(self.cpus_per_seed, (int, float))
            and math.isfinite(self.cpus_per_seed)
            and self.cpus_per_seed > 0
        ):
            raise ValueError(
                f"ExperimentConfig.cpus_per_seed must be None or > 0, got {self.cpus_per_seed!r}"
            )
        from etsc_gym.control.native import BACKENDS as COMPUTE_BACKENDS

        if self.compute_backend is not None and self.compute_backend not in COMPUTE_BACKENDS:
            raise ValueError(
                f"ExperimentConfig.compute_backend must be None or one of {COMPUTE_BACKENDS}, "
                f"got {self.compute_backend!r}"
            )
        object.__setattr__(self, "front", tuple(self.front))
        known = (*self.baselines, *self.references)
        bad_front = [n for n in self.front if n not in known]
        if bad_front or len(set(self.front)) != len(self.front):
            raise ValueError(
                f"ExperimentConfig.front must name distinct baselines or references {known}, "
                f"got {list(self.front)}"
            )
        if self.front and self.protocol is None:
            raise ValueError(
                "ExperimentConfig.front is judged on a protocol's test split: it needs `protocol`"
            )
        if self.protocol is not None:
            self._check_protocol()
        else:
            for name in ("validation_limit", "test_limit"):
                if getattr(self, name) is not None:
                    raise ValueError(
                        f"ExperimentConfig.{name} counts a protocol's episodes: it needs "
                        "`protocol` (without one, set validation_episodes / test_episodes)"
                    )
        config_from_dict(self.train)  # validates the training run

    def _check_protocol(self) -> None:
        from etsc_gym.benchmark.protocol import get_protocol

        protocol = get_protocol(str(self.protocol))  # ValueError naming the registered ones
        for name in ("validation_limit", "test_limit"):
            value = getattr(self, name)
            if value is not None:
                _int_at_least(name, value, 2)
        if self.train.get("protocol", protocol.name) != protocol.name:
            raise ValueError(
                f"ExperimentConfig.train.protocol {self.train['protocol']!r} differs from "
                f"ExperimentConfig.protocol {protocol.name!r} (leave it out: it is set)"
            )
        train = dict(self.train)
        train["protocol"] = protocol.name
        train.setdefault("env_id", "ETSCMarch-v0")
        object.__setattr__(self, "train", train)

    @classmethod
    def from_json(cls, path: Path) -> ExperimentConfig:
        """Read a config file; unknown keys raise a TypeError naming them."""
        data = json.loads(Path(path).read_text())
        if not isinstance(data, dict):
            raise ValueError(f"{path}: the experiment config must be a JSON object")
        valid = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(data) - valid)
        if unknown:
            raise TypeError(f"{path}: unknown experiment keys {unknown}; valid: {sorted(valid)}")
        return cls(**data)

    def to_json(self) -> dict[str, Any]:
        """The JSON form (what from_json reads)."""
        data = dataclasses.asdict(self)
        data["seeds"] = list(self.seeds)
        data["baselines"] = list(self.baselines)
        data["front"] = list(self.front)
        return data


REFERENCE_KEYS: tuple[str, ...] = ("controller", "action_mode", "action", "description")
#: The keys of a preset reference (an experiment with a protocol only).
PRESET_REFERENCE_KEYS: tuple[str, ...] = ("preset", "description")


def preset_reference(name: str, spec: Any, baselines: tuple[str, ...] = ()) -> str:
    """The preset name of a ``{"preset": NAME}`` reference (ValueError naming the fault)."""
    from etsc_gym.control.presets import preset_names

    if not isinstance(name, str) or not name or name in baselines or name.startswith("seed"):
        raise ValueError(
            f"reference name {name!r} must be a non-empty string that is neither a baseline "
            f"{baselines} nor starts with 'seed' (the policies' names)"
        )
    unknown = sorted(set(spec) - set(PRESET_REFERENCE_KEYS))
    if unknown:
        raise ValueError(
            f"reference {name!r}: unknown keys {unknown}; a preset reference has "
            f"{list(PRESET_REFERENCE_KEYS)} (description optional)"
        )
    if spec["preset"] not in preset_names():
        raise ValueError(
            f"reference {name!r}: preset must be one of {list(preset_names())}, "
            f"got {spec['preset']!r}"
        )
    return str(spec["preset"])


def reference_agent(name: str, spec: Any, baselines: tuple[str, ...] = ()) -> Agent:
    """The `Agent` of one entry of `ExperimentConfig.references` (ValueError naming the fault)."""
    from etsc_gym.control.config import CONTROLLERS
    from etsc_gym.envs.march.spaces import ACTION_MODES

    if not isinstance(name, str) or not name or name in baselines or name.startswith("seed"):
        raise ValueError(
            f"reference name {name!r} must be a non-empty string that is neither a baseline "
            f"{baselines} nor starts with 'seed' (the policies' names)"
        )
    if not isinstance(spec, dict):
        raise ValueError(f"reference {name!r} must be a JSON object, got {spec!r}")
    if "preset" in spec:
        raise ValueError(
            f"reference {name!r}: a preset reference ({{'preset': NAME}}) needs the config's "
            "`protocol` (the benchmark's agents); without one give controller, action_mode, action"
        )
    unknown = sorted(set(spec) - set(REFERENCE_KEYS))
    missing = [k for k in ("controller", "action_mode", "action") if k not in spec]
    if unknown or missing:
        raise ValueError(
            f"reference {name!r}: unknown keys {unknown}, missing keys {missing}; "
            f"valid: {list(REFERENCE_KEYS)} (description optional)"
        )
    if spec["controller"] not in CONTROLLERS:
        raise ValueError(
            f"reference {name!r}: controller must be one of {CONTROLLERS}, "
            f"got {spec['controller']!r}"
        )
    if spec["action_mode"] not in ACTION_MODES:
        raise ValueError(
            f"reference {name!r}: action_mode must be one of {ACTION_MODES}, "
            f"got {spec['action_mode']!r}"
        )
    if not isinstance(spec["action"], (list, tuple)):
        raise ValueError(f"reference {name!r}: action must be a list, got {spec['action']!r}")
    return Agent(spec["controller"], None, spec["action_mode"], tuple(spec["action"]))


# --------------------------------------------------------------------------------------------
# Statistics
# --------------------------------------------------------------------------------------------
