"""The training stage that both RL experiments share: set up the output directory, train seeds.

``etsc_gym.rl.experiment`` and its benchmark variant ``etsc_gym.rl.benchmark_experiment``
both start with it, so neither imports the other for it.
"""

from __future__ import annotations

import json
import os
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING

from etsc_gym.rl.experiment_config import ExperimentConfig

if TYPE_CHECKING:
    from etsc_gym.rl.train import TrainConfig

__all__ = ["train_stage"]


def train_stage(
    config: ExperimentConfig,
    out: Path,
    backend: str,
    address: str | None,
    seeds: Sequence[int] | None = None,
) -> tuple[TrainConfig, str, list[Path]]:
    """The first stage of both experiments: set up `out` and train every seed.

    Sets the config's compute backend for this process and the Ray workers it starts, writes
    ``out/experiment_config.json`` and trains the seeds into ``out/seed<k>/`` (a seed already
    trained is kept). Returns the training config, the compute backend in use and the runs.
    `seeds` trains only those (default: the config's; an empty list trains none).
    """
    from etsc_gym.control.native import BACKEND_ENV
    from etsc_gym.control.native import resolve_backend as resolve_compute_backend
    from etsc_gym.rl.train import config_from_dict, train_seeds

    if config.compute_backend is not None:
        os.environ[BACKEND_ENV] = config.compute_backend  # before Ray starts its workers
    compute_backend = resolve_compute_backend()
    out.mkdir(parents=True, exist_ok=True)
    (out / "experiment_config.json").write_text(json.dumps(config.to_json(), indent=2) + "\n")
    train_config = config_from_dict(config.train)
    seeds = list(config.seeds if seeds is None else seeds)
    if not seeds:
        return train_config, compute_backend, []
    runs = train_seeds(
        train_config,
        seeds,
        out,
        backend=backend,
        address=address,
        skip_done=True,
        cpus_per_seed=config.cpus_per_seed,
    )
    return train_config, compute_backend, runs
