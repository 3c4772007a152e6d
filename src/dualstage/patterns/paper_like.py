"""The default, paper-like pattern: rapid variation within a band along a long path.

The paper's own pattern is not published. Its Figs. 1-2 show targets that jump
about quickly within a few stroke lengths while the pattern as a whole spans
much more than the stroke, so the slow stage must travel while the fast stage
machines. This family draws a smooth random centre path (a cubic spline
through random control points, cut to ``path_length``) and scatters
``n_points`` targets uniformly in a square band of width ``band`` around
equally spaced stations along it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ._box import at_least, inner, nonnegative, positive


@dataclass(frozen=True)
class Params:
    seed: int = 2017
    n_points: int = 4000
    band: float = 0.05
    path_length: float = 1.6
    margin: float = 0.03

    def __post_init__(self):
        at_least(self.seed, 0, "seed")
        at_least(self.n_points, 2, "n_points")
        positive(self.band, "band")
        positive(self.path_length, "path_length")
        nonnegative(self.margin, "margin")


def _curve(ctrl: np.ndarray, lo: float, hi: float, per_point: int) -> tuple[np.ndarray, np.ndarray]:
    """The clipped natural cubic spline through ``ctrl`` and its arc length, ``per_point`` samples a control point."""
    from scipy.interpolate import CubicSpline  # here, not at import: a config error stays quick

    spline = CubicSpline(np.arange(len(ctrl)), ctrl, bc_type="natural")
    curve = np.clip(spline(np.linspace(0, len(ctrl) - 1, per_point * len(ctrl))), lo, hi)  # it may bulge out
    arc = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(curve, axis=0).T))])
    return curve, arc


def centre_path(length: float, lo: float, hi: float, rng: np.random.Generator, samples: int = 20000) -> np.ndarray:
    """A smooth random path inside [lo, hi]^2, sampled at equal arc length, of total ``length``.

    New random control points are drawn, one more each time, until the
    spline through them is long enough. A coarse sampling of each candidate
    (an inscribed polyline, so never longer than the curve) rules out the
    clearly short ones cheaply, which keeps long paths (many control points)
    fast; only a candidate that may be long enough is measured finely.
    """
    n_ctrl = 4
    while True:
        ctrl = rng.uniform(lo, hi, size=(n_ctrl, 2))
        if _curve(ctrl, lo, hi, 200)[1][-1] >= length * (1 - 1e-3):
            curve, arc = _curve(ctrl, lo, hi, samples)
            if arc[-1] >= length:
                break
        n_ctrl += 1
    stations = np.linspace(0.0, length, samples)
    return np.column_stack([np.interp(stations, arc, curve[:, k]) for k in range(2)])


def generate(p: Params, box: tuple[float, float], rng: np.random.Generator) -> np.ndarray:
    lo, hi = inner(box, p.margin)
    half = p.band / 2
    if not lo + half < hi - half:
        raise ValueError(f"band: must be < {hi - lo:.6g} m, the range left inside the margin (got {p.band})")
    path = centre_path(p.path_length, lo + half, hi - half, rng)
    idx = np.linspace(0, len(path) - 1, p.n_points).round().astype(int)
    points = path[idx] + rng.uniform(-half, half, size=(p.n_points, 2))
    return np.clip(points, lo, hi)
