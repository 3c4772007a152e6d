"""Patterns from a user's file: a CSV with a header naming columns ``x`` and ``y``.

One row per target point, in machining order, metres, slow-stage coordinates;
other columns are ignored. Everything is checked before any work starts and a
problem is reported on one line naming the file, the line and the problem.
"""

from __future__ import annotations

import csv
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import InputError
from ..io import atomic_file


CSV_DIGITS = 12  # significant digits of a written coordinate


@dataclass(frozen=True)
class Params:
    """A pattern entry of family ``csv`` names its file."""

    path: str

    def __post_init__(self):
        if not isinstance(self.path, str) or not self.path:
            raise ValueError(f"path: must name a CSV file (got {self.path!r})")


def generate(p: Params, box: tuple[float, float], rng: np.random.Generator) -> np.ndarray:
    return read_csv(p.path)


def read_csv(path: str | Path) -> np.ndarray:
    """Read and validate a pattern CSV.

    Returns
    -------
    numpy.ndarray
        Shape (J, 2), columns x and y [m].

    Raises
    ------
    InputError
        Missing file or column, a non-number, NaN or infinity, no data rows.
    """
    return read_csv_lines(path)[0]


def read_csv_lines(path: str | Path) -> tuple[np.ndarray, np.ndarray]:
    """:func:`read_csv`, and the file line of each point (for messages)."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8-sig")
    except FileNotFoundError:
        raise InputError(f"{path}: no such pattern file") from None
    except (OSError, UnicodeDecodeError) as err:
        raise InputError(f"{path}: cannot be read as a text CSV ({type(err).__name__})") from None
    reader = csv.reader(text.splitlines())
    header = next(reader, None)
    if header is None or not any(h.strip() for h in header):
        raise InputError(f"{path}: empty file (expected a header with columns x,y and one row per point)")
    names = [h.strip().lower() for h in header]
    missing = [c for c in ("x", "y") if c not in names]
    if missing:
        found = text.splitlines()[0].strip()
        raise InputError(
            f"{path}: line 1: missing column '{missing[0]}' (found header {found[:60]!r}; the header must name "
            f"columns x and y, separated by commas)"
        )
    ix, iy = names.index("x"), names.index("y")
    rows, lines = [], []
    for line, row in enumerate(reader, start=2):
        if not row or all(not cell.strip() for cell in row):
            continue
        point = []
        for col, i in (("x", ix), ("y", iy)):
            cell = row[i].strip() if i < len(row) else ""
            try:
                value = float(cell)
            except ValueError:
                raise InputError(f"{path}: line {line}: column {col} is not a number ({cell!r}; must be a number of metres)") from None
            if not math.isfinite(value):
                raise InputError(f"{path}: line {line}: column {col} is {cell} (must be a finite number of metres)")
            point.append(value)
        rows.append(point)
        lines.append(line)
    if not rows:
        raise InputError(f"{path}: no data rows (expected one row per point after the header x,y)")
    return np.array(rows, dtype=float), np.array(lines)


def write_csv(path: str | Path, points: np.ndarray) -> None:
    """Write a pattern (or a reference) as CSV with columns x,y [m], 12 significant digits.

    12 digits keep 0.1 pm at the stage's 0.1 m scale (far below any machine's resolution) and drop
    binary float noise: 0.17453, not 0.17453000000000002.
    """
    points = np.asarray(points, dtype=float)
    lines = ["x,y"] + [f"{x:.{CSV_DIGITS}g},{y:.{CSV_DIGITS}g}" for x, y in points.tolist()]
    with atomic_file(path) as tmp:
        tmp.write_text("\n".join(lines) + "\n")
