"""``DIR/sweep.json``: reading it, and the store of a run's records rewritten after each one."""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

from etsc_gym.study.sweep_grid import RunKey, SweepGrid


def load_sweep(path: Path) -> dict[str, Any]:
    """Read a sweep.json (``{"grid": ..., "records": [...]}``); ValueError if it is not one."""
    try:
        data = json.loads(Path(path).read_text())
    except (OSError, json.JSONDecodeError) as exc:
        raise ValueError(f"{path}: cannot read it as a sweep.json ({exc})") from exc
    if not isinstance(data, dict) or not isinstance(data.get("records"), list):
        raise ValueError(f"{path}: not a sweep.json (needs 'grid' and 'records')")
    SweepGrid.from_json(data["grid"])  # validates
    return data


def write_json(path: Path, data: dict[str, Any]) -> None:
    """Write `data` to `path` as JSON, atomically (a temporary file then ``os.replace``)."""
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(json.dumps(data, indent=1, allow_nan=False) + "\n")
    os.replace(tmp, path)


class RecordStore:
    """The records of DIR/sweep.json, rewritten atomically after each new record."""

    def __init__(self, grid: SweepGrid, out: Path | None) -> None:
        self.grid = grid
        self.path = None if out is None else Path(out) / "sweep.json"
        self.records: dict[tuple[str, float, float, int], dict[str, Any]] = {}
        if self.path is not None and self.path.exists():
            data = load_sweep(self.path)
            old = SweepGrid.from_json(data["grid"])
            if old.settings() != grid.settings():
                raise ValueError(
                    f"{self.path} was written with other settings {old.settings()}; this run "
                    f"has {grid.settings()}. Use another output directory, or the same settings."
                )
            for r in data["records"]:
                if r.get("error") is None:  # errored runs are tried again
                    self.records[RunKey.of(r).as_tuple()] = r

    def done(self, key: RunKey) -> bool:
        """True when the record of `key` is in the store."""
        return key.as_tuple() in self.records

    def add(self, record: dict[str, Any]) -> None:
        """Keep `record` (replacing one of the same key) and rewrite sweep.json."""
        self.records[RunKey.of(record).as_tuple()] = record
        self.write()

    def ordered(self) -> list[dict[str, Any]]:
        """Records of the grid in grid order, then any others kept from earlier runs."""
        in_grid = [self.records[k.as_tuple()] for k in self.grid.runs() if self.done(k)]
        grid_keys = {k.as_tuple() for k in self.grid.runs()}
        others = [r for k, r in sorted(self.records.items()) if k not in grid_keys]
        return in_grid + others

    def write(self) -> None:
        """Rewrite sweep.json (nothing without a directory)."""
        if self.path is None:
            return
        self.path.parent.mkdir(parents=True, exist_ok=True)
        write_json(self.path, {"grid": self.grid.to_json(), "records": self.ordered()})
