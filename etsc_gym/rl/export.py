"""Ship a trained policy: its model without the optimizer state, its statistics, its config.

A policy file SB3 writes holds the Adam moments of every parameter besides the parameters (3x
the size) in an uncompressed zip. :func:`export_policy` writes a policy directory that
:func:`etsc_gym.rl.train.load_policy` and ``etsc-gym evaluate --policy`` read like a run
directory (``model.zip``, ``vecnormalize.pkl``, ``train_config.json``, ``run_info.json``), with
a fresh optimizer (no moments) and a deflated zip: the deterministic actions are the same (the
optimizer plays no part in them; tested), about a third of the bytes. Resuming the training
from an exported policy restarts Adam's moments.
"""

from __future__ import annotations

import json
import shutil
import zipfile
from pathlib import Path
from typing import Any

from etsc_gym.policy.files import (
    CONFIG_FILE,
    MODEL_FILE,
    NORMALIZE_FILE,
    checkpoint_files,
    run_config,
)
from etsc_gym.policy.sb3 import load_sb3

RUN_INFO = "run_info.json"


def _deflate(path: Path) -> None:
    """Rewrite a zip file with every member deflated (SB3 stores them uncompressed)."""
    tmp = path.with_suffix(".tmp.zip")
    with zipfile.ZipFile(path) as src, zipfile.ZipFile(tmp, "w", zipfile.ZIP_DEFLATED) as dst:
        for info in src.infolist():
            dst.writestr(info.filename, src.read(info.filename), zipfile.ZIP_DEFLATED)
    tmp.replace(path)


def export_policy(source: Path, dest: Path, note: dict[str, Any] | None = None) -> Path:
    """Write the policy file `source` (any file `train` writes) as a policy directory `dest`.

    Args:
        source: a run directory, model.zip, best/best_model.zip or a checkpoint zip.
        dest: the directory to write (created; its policy files are replaced).
        note: written as ``dest/policy.json`` when given (e.g. where the policy comes from).

    Returns `dest`.
    """
    model_path, norm_path = checkpoint_files(Path(source))
    config = run_config(Path(source))
    model, _ = load_sb3(Path(source))
    policy = model.policy
    optimizer_class: Any = policy.optimizer_class  # SB3's default: Adam; lr is the start's
    policy.optimizer = optimizer_class(
        policy.parameters(), lr=model.lr_schedule(1.0), **policy.optimizer_kwargs
    )
    dest.mkdir(parents=True, exist_ok=True)
    model.save(str(dest / MODEL_FILE))
    _deflate(dest / MODEL_FILE)
    shutil.copyfile(norm_path, dest / NORMALIZE_FILE)
    (dest / CONFIG_FILE).write_text(json.dumps(config, indent=2) + "\n")
    for folder in (model_path.parent, model_path.parent.parent):
        if (folder / RUN_INFO).is_file():
            shutil.copyfile(folder / RUN_INFO, dest / RUN_INFO)
            break
    if note is not None:
        (dest / "policy.json").write_text(json.dumps(note, indent=2) + "\n")
    return dest
