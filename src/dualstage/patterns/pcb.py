"""PCB-like drilling: component footprints (DIP, SOIC, QFP, pin headers) and via clusters.

Components are placed at random on the board, rotated by a multiple of 90
degrees, visited in nearest-neighbour order from the board's lower-left corner
(a common CAM default), and drilled pin by pin within each component. The
holes are dense within a footprint (pitch 0.8-2.54 mm) and the footprints are
spread over the board, so the fast stage drills a component while the slow
stage moves on to the next.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ._box import at_least, inner, nonnegative

MM = 1e-3


@dataclass(frozen=True)
class Params:
    seed: int = 7
    n_components: int = 60
    margin: float = 0.03

    def __post_init__(self):
        at_least(self.seed, 0, "seed")
        at_least(self.n_components, 1, "n_components")
        nonnegative(self.margin, "margin")


def _dual_row(n: int, pitch: float, spacing: float) -> np.ndarray:
    """Pins 1..n of a dual-row package, numbered down one side and up the other."""
    half = n // 2
    ys = (np.arange(half) - (half - 1) / 2) * pitch
    left = np.column_stack([np.full(half, -spacing / 2), ys[::-1]])
    right = np.column_stack([np.full(half, spacing / 2), ys])
    return np.vstack([left, right])


def _quad(per_side: int, pitch: float, body: float) -> np.ndarray:
    t = (np.arange(per_side) - (per_side - 1) / 2) * pitch
    h = body / 2
    sides = [
        np.column_stack([np.full(per_side, -h), t[::-1]]),
        np.column_stack([t, np.full(per_side, -h)]),
        np.column_stack([np.full(per_side, h), t]),
        np.column_stack([t[::-1], np.full(per_side, h)]),
    ]
    return np.vstack(sides)


def footprint(rng: np.random.Generator) -> np.ndarray:
    """Hole positions of one random component, centred at the origin [m]."""
    kind = rng.choice(["dip", "soic", "qfp", "header", "vias"], p=[0.2, 0.25, 0.15, 0.2, 0.2])
    if kind == "dip":
        n = int(rng.choice([8, 14, 16, 20, 28, 40]))
        holes = _dual_row(n, 2.54 * MM, (15.24 if n >= 28 else 7.62) * MM)
    elif kind == "soic":
        holes = _dual_row(int(rng.choice([8, 14, 16])), 1.27 * MM, 5.4 * MM)
    elif kind == "qfp":
        holes = _quad(int(rng.choice([8, 12, 16])), 0.8 * MM, 12.0 * MM)
    elif kind == "header":
        n = int(rng.integers(2, 21))
        holes = np.column_stack([(np.arange(n) - (n - 1) / 2) * 2.54 * MM, np.zeros(n)])
    else:
        holes = rng.uniform(-3 * MM, 3 * MM, size=(int(rng.integers(5, 31)), 2))
    quarter_turns = int(rng.integers(4))
    rot = np.linalg.matrix_power(np.array([[0.0, -1.0], [1.0, 0.0]]), quarter_turns)
    return holes @ rot.T


def generate(p: Params, box: tuple[float, float], rng: np.random.Generator) -> np.ndarray:
    lo, hi = inner(box, p.margin)
    parts = [footprint(rng) for _ in range(p.n_components)]
    centres = []
    for holes in parts:
        reach = np.abs(holes).max(axis=0)
        centres.append(rng.uniform(lo + reach, hi - reach))
    centres = np.array(centres)
    order, here, todo = [], np.array([lo, lo]), list(range(p.n_components))
    while todo:
        k = min(todo, key=lambda i: float(np.hypot(*(centres[i] - here))))
        order.append(k)
        todo.remove(k)
        here = centres[k]
    points = np.vstack([parts[k] + centres[k] for k in order])
    return np.clip(points, lo, hi)
