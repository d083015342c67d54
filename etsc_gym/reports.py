"""Writing a result: its JSON, its Markdown and its figures, in one place.

Every command that reports a result (the benchmark's scorecard, the RL experiment's summary,
``evaluate --policy``) writes the same three things into its output directory. The figures
need matplotlib (the ``plots`` extra): without it they are skipped with one line on stderr,
and the JSON and the Markdown are written all the same.
"""

from __future__ import annotations

import json
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

__all__ = ["write_report_files"]


def write_report_files(
    out: Path,
    name: str,
    data: dict[str, Any],
    markdown: str,
    figures: Callable[[], list[Path]],
) -> list[Path]:
    """OUT/NAME.json (`data`), OUT/NAME.md (`markdown`) and what `figures()` writes.

    Returns the paths written, the figures last; `figures` raising ImportError (no
    matplotlib) skips them with one line on stderr naming the extra.
    """
    out.mkdir(parents=True, exist_ok=True)
    paths = [out / f"{name}.json", out / f"{name}.md"]
    paths[0].write_text(json.dumps(data, indent=2) + "\n")
    paths[1].write_text(markdown)
    try:
        paths += figures()
    except ImportError as exc:  # matplotlib is the "plots" extra
        print(f"figures skipped: {exc} (pip install 'etsc-gym[plots]')", file=sys.stderr)
    return paths
