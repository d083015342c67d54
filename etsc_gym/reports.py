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

__all__ = ["errorbar_point", "save_figure", "write_report_files"]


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


def errorbar_point(
    ax: Any,
    x: float,
    y: float,
    x_ci: tuple[float, float],
    y_ci: tuple[float, float],
    label: str,
    **style: Any,
) -> tuple[float, float]:
    """One labelled point at (x, y) on matplotlib axes `ax`, its intervals as error bars.

    `x_ci`, `y_ci` are (low, high) in the axes' units; `style` goes to ``ax.errorbar`` (marker,
    colour, ...). Returns (x, y).
    """
    ax.errorbar(
        [x],
        [y],
        xerr=[[x - x_ci[0]], [x_ci[1] - x]],
        yerr=[[y - y_ci[0]], [y_ci[1] - y]],
        capsize=3,
        **style,
    )
    ax.annotate(label, (x, y), textcoords="offset points", xytext=(6, 6), fontsize=8)
    return x, y


def save_figure(fig: Any, path: Path) -> Path:
    """Lay out the matplotlib figure `fig`, save it to `path` (110 dpi) and close it."""
    import matplotlib.pyplot as plt

    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
