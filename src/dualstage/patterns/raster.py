"""A serpentine raster over a rectangular hole array (rows machined alternately left and right)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ._box import at_least, inner, nonnegative


@dataclass(frozen=True)
class Params:
    seed: int = 11
    rows: int = 24
    columns: int = 120
    jitter: float = 0.0
    margin: float = 0.03

    def __post_init__(self):
        at_least(self.seed, 0, "seed")
        at_least(self.rows, 1, "rows")
        at_least(self.columns, 2, "columns")
        nonnegative(self.jitter, "jitter")
        nonnegative(self.margin, "margin")


def generate(p: Params, box: tuple[float, float], rng: np.random.Generator) -> np.ndarray:
    lo, hi = inner(box, p.margin)
    xs = np.linspace(lo, hi, p.columns)
    ys = np.linspace(lo, hi, p.rows) if p.rows > 1 else np.array([(lo + hi) / 2])
    rows = [np.column_stack([xs if r % 2 == 0 else xs[::-1], np.full(p.columns, y)]) for r, y in enumerate(ys)]
    points = np.vstack(rows)
    points += rng.uniform(-p.jitter, p.jitter, size=points.shape)
    return np.clip(points, lo, hi)
