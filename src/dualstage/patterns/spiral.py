"""An Archimedean spiral of holes, equally spaced along the curve, with optional jitter."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ._box import at_least, inner, nonnegative, positive


@dataclass(frozen=True)
class Params:
    seed: int = 3
    n_points: int = 3000
    turns: float = 6.0
    jitter: float = 0.004
    margin: float = 0.03

    def __post_init__(self):
        at_least(self.seed, 0, "seed")
        at_least(self.n_points, 2, "n_points")
        positive(self.turns, "turns")
        nonnegative(self.jitter, "jitter")
        nonnegative(self.margin, "margin")


def generate(p: Params, box: tuple[float, float], rng: np.random.Generator) -> np.ndarray:
    lo, hi = inner(box, p.margin)
    radius = (hi - lo) / 2 - p.jitter
    if radius <= 0:
        raise ValueError(f"jitter: must be < {(hi - lo) / 2:.6g} m (got {p.jitter})")
    theta_end = 2 * np.pi * p.turns
    # r = b theta; arc length grows as theta^2 for large theta, so space theta by sqrt
    theta = theta_end * np.sqrt(np.linspace(0.0, 1.0, p.n_points))
    r = radius * theta / theta_end
    centre = (lo + hi) / 2
    points = centre + np.column_stack([r * np.cos(theta), r * np.sin(theta)])
    points += rng.uniform(-p.jitter, p.jitter, size=points.shape)
    return np.clip(points, lo, hi)
