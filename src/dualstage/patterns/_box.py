"""Shared helpers of the generated families."""

from __future__ import annotations

import numpy as np


def inner(box: tuple[float, float], margin: float, key: str = "margin") -> tuple[float, float]:
    """The part of ``box`` that keeps ``margin`` from its edges."""
    lo, hi = box[0] + margin, box[1] - margin
    if not lo < hi:
        raise ValueError(f"{key}: must be < half the reachable range {(box[1] - box[0]) / 2:.6g} m (got {margin})")
    return lo, hi


def fit(points: np.ndarray, lo: float, hi: float) -> np.ndarray:
    """Scale and shift ``points`` (uniformly on both axes) to fill [lo, hi] on the wider axis, centred."""
    pmin, pmax = points.min(axis=0), points.max(axis=0)
    span = float((pmax - pmin).max())
    scale = (hi - lo) / span if span > 0 else 1.0
    centre = (pmin + pmax) / 2
    return (points - centre) * scale + (lo + hi) / 2


def positive(value: float, key: str) -> None:
    if not value > 0:
        raise ValueError(f"{key}: must be > 0 (got {value})")


def at_least(value: int, minimum: int, key: str) -> None:
    if not (isinstance(value, int) and value >= minimum):
        raise ValueError(f"{key}: must be an integer >= {minimum} (got {value!r})")


def nonnegative(value: float, key: str) -> None:
    if not value >= 0:
        raise ValueError(f"{key}: must be >= 0 (got {value})")
