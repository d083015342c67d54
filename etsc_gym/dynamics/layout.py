"""The row layout of the extended task coordinates x_E (Sec. 2), in one place.

x_E = (x_G, x_T, x_N) has n + 6 = 28 rows: the CoM and the base orientation (x_G, 6 rows),
the task frames (x_T, m = 18 rows: each foot's position and orientation, each hand's
position) and the null-space coordinates (x_N, r = n - m = 4 rows, unitless). The 24 rows of
x_G and x_T are the "task rows" that the gains K_P, K_D act on (14); :data:`X_E` names every
block::

    rows    block                 unit   gain group
    0:3     com                   m      com
    3:6     base_orientation      rad    base
    6:9     left_foot_linear      m      foot
    9:12    left_foot_angular     rad    foot
    12:15   right_foot_linear     m      foot
    15:18   right_foot_angular    rad    foot
    18:21   left_hand             m      hand
    21:24   right_hand            m      hand
    24:28   null                  1      (null gains kd_null, ki_null)

Velocities are in unit/s and accelerations in unit/s² of each block. The environments' residual
and observation scales, the gain diagonals and the task errors are laid out by these blocks.
"""

from __future__ import annotations

from collections.abc import Iterator, Mapping
from dataclasses import dataclass

import numpy as np

__all__ = ["N_TASK_ROWS", "N_X_E", "TASK_ROWS", "X_E", "Block", "Layout", "extended_layout"]


@dataclass(frozen=True)
class Block:
    """Consecutive rows of x_E.

    Attributes:
        name: the block's name.
        start: its first row.
        size: its number of rows.
        unit: the unit of its positions ("m", "rad" or "1"); velocities are unit/s.
        gain: the gain group of its rows ("com", "base", "foot", "hand"), None for x_N.
    """

    name: str
    start: int
    size: int
    unit: str
    gain: str | None

    def __post_init__(self) -> None:
        if self.start < 0 or self.size < 1:
            raise ValueError(f"Block {self.name!r}: start >= 0 and size >= 1 required")

    @property
    def stop(self) -> int:
        """One past its last row."""
        return self.start + self.size

    @property
    def rows(self) -> slice:
        """Its rows as a slice."""
        return slice(self.start, self.stop)


@dataclass(frozen=True)
class Layout:
    """Blocks that tile rows 0 .. size - 1 in order."""

    blocks: tuple[Block, ...]

    def __post_init__(self) -> None:
        row = 0
        for b in self.blocks:
            if b.start != row:
                raise ValueError(f"Layout: block {b.name!r} starts at {b.start}, expected {row}")
            row = b.stop
        names = [b.name for b in self.blocks]
        if len(set(names)) != len(names):
            raise ValueError(f"Layout: block names repeat: {names}")

    @property
    def size(self) -> int:
        """Total number of rows."""
        return self.blocks[-1].stop if self.blocks else 0

    @property
    def names(self) -> tuple[str, ...]:
        """Block names in row order."""
        return tuple(b.name for b in self.blocks)

    def __getitem__(self, name: str) -> Block:
        for b in self.blocks:
            if b.name == name:
                return b
        raise KeyError(f"no block {name!r}; blocks: {self.names}")

    def __iter__(self) -> Iterator[Block]:
        return iter(self.blocks)

    def __len__(self) -> int:
        return len(self.blocks)

    def sub(self, *names: str) -> Layout:
        """The layout of these consecutive blocks, from row 0 (e.g. the task rows)."""
        blocks = [self[n] for n in names]
        offset = blocks[0].start if blocks else 0
        return Layout(
            tuple(Block(b.name, b.start - offset, b.size, b.unit, b.gain) for b in blocks)
        )

    def per_block(self, values: Mapping[str, float]) -> np.ndarray:
        """A (size,) float vector with each block's rows set to ``values[block name]``."""
        missing = [b.name for b in self.blocks if b.name not in values]
        unknown = sorted(set(values) - set(self.names))
        if missing or unknown:
            raise ValueError(
                f"per_block needs one value per block {self.names}; "
                f"missing {missing}, unknown {unknown}"
            )
        return np.repeat(
            [float(values[b.name]) for b in self.blocks], [b.size for b in self.blocks]
        ).astype(np.float64)

    def per_gain(self, values: Mapping[str, float]) -> np.ndarray:
        """A (size,) float vector with each block's rows set to ``values[block gain group]``.

        Every block must have a gain group (e.g. the task rows, :data:`TASK_ROWS`).
        """
        groups: list[str] = []
        for b in self.blocks:
            if b.gain is None:
                raise ValueError(f"per_gain: block {b.name!r} has no gain group")
            groups.append(b.gain)
        missing = sorted({g for g in groups if g not in values})
        if missing:
            raise ValueError(f"per_gain needs the gain groups {missing}")
        return np.repeat([float(values[g]) for g in groups], [b.size for b in self.blocks]).astype(
            np.float64
        )


def extended_layout(r: int) -> Layout:
    """The rows of x_E for a robot with r = nv - 24 null-space rows (the 24 task rows fixed).

    The task blocks are those of the module docs; the null block ``null`` has r rows (4 for
    the paper's humanoid: :data:`X_E`).
    """
    if isinstance(r, bool) or not isinstance(r, int) or r < 1:
        raise ValueError(f"extended_layout: r must be an int >= 1 (null-space rows), got {r!r}")
    return Layout(
        (
            Block("com", 0, 3, "m", "com"),
            Block("base_orientation", 3, 3, "rad", "base"),
            Block("left_foot_linear", 6, 3, "m", "foot"),
            Block("left_foot_angular", 9, 3, "rad", "foot"),
            Block("right_foot_linear", 12, 3, "m", "foot"),
            Block("right_foot_angular", 15, 3, "rad", "foot"),
            Block("left_hand", 18, 3, "m", "hand"),
            Block("right_hand", 21, 3, "m", "hand"),
            Block("null", 24, r, "1", None),
        )
    )


#: The rows of x_E of the paper's humanoid (module docs): r = 4.
X_E = extended_layout(4)
#: The 24 task rows (x_G, x_T) that K_P and K_D act on (the same for every robot).
TASK_ROWS = X_E.sub(*X_E.names[:-1])
#: Number of task rows (24) and of rows of the paper robot's x_E (28).
N_TASK_ROWS: int = TASK_ROWS.size
N_X_E: int = X_E.size
