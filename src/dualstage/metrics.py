"""Metrics of a run and the lower bound on machining time, from the run's tables.

Lower bound (any admissible trajectory needs at least this long): the larger of

(a) max over the axes of T_i / v_max, with T_i the least travel of any
    sequence y_0, y_1..y_J with y_0 the slow stage's initial position and
    |y_j - c_j| <= delta (the full stroke, eps = 0), the end free
    (:func:`dualstage.reference.least_travel`, exact, O(J));
(b) (J - 1) T_f: at most one point per machining tick.

It ignores acceleration and servo lag, so on patterns with many reversals
it is loose.
"""

from __future__ import annotations

from typing import Any, Mapping

import numpy as np

from .reference import least_travel


def lower_bound(points: np.ndarray, start: np.ndarray, delta: float, v_max: float, Tf: float) -> dict[str, float]:
    """The machining-time lower bound and its two parts [s]; ``start`` is the initial position of each axis."""
    travel = [least_travel(points[:, a], start[a], delta)[0] for a in range(points.shape[1])]
    by_travel = max(travel) / v_max
    by_rate = (len(points) - 1) * Tf
    return {
        "lower_bound_s": max(by_travel, by_rate),
        "lower_bound_travel_s": by_travel,
        "lower_bound_rate_s": by_rate,
        "least_travel_m": {"x": travel[0], "y": travel[1]},
    }


def run_metrics(
    steps: Mapping[str, np.ndarray],
    machined: Mapping[str, np.ndarray],
    points: np.ndarray,
    x0: np.ndarray,
    cfg,
) -> dict[str, Any]:
    """Everything run.json reports under ``metrics``.

    Parameters
    ----------
    steps, machined
        The tables of a run (see :mod:`dualstage.rundir`); ``steps`` must carry
        the simulator's diagnostics columns (maxima on the T_f grid and at
        the T_p instants).
    points, x0
        The pattern and the initial state (2, n).
    """
    status = np.asarray(steps["status"]).astype(str)
    solve = np.asarray(steps["solve_s"], dtype=float)
    n_machined = len(machined["j"])
    v_max = min(abs(cfg.limits.velocity[0]), cfg.limits.velocity[1])
    bound = lower_bound(points, x0[:, 0], cfg.stroke.delta, v_max, cfg.timing.Tf)
    t_last = float(machined["t"][-1]) if n_machined else float("nan")
    excess = {
        grid: {q: float(np.max(steps[f"excess_{q}_{grid}"])) for q in ("pos", "vel", "acc")} for grid in ("tf", "tp")
    }
    statuses, counts = np.unique(status, return_counts=True)
    return {
        "machining_time_s": t_last,
        "complete": bool(n_machined == len(points)),
        "n_machined": n_machined,
        **bound,
        "time_over_bound": t_last / bound["lower_bound_s"] if n_machined == len(points) else float("nan"),
        "max_velocity_tf": float(np.max(steps["vel_max_tf"])),
        "max_acceleration_tf": float(np.max(steps["acc_max_tf"])),
        "max_velocity_tp": float(np.max(steps["vel_max_tp"])),
        "max_acceleration_tp": float(np.max(steps["acc_max_tp"])),
        "max_excess_tf": excess["tf"],  # largest excess over the limits, physical units (<= 0: none)
        "max_excess_tp": excess["tp"],
        "max_stroke_m": float(np.max(steps["stroke_max"])),  # |c_j - y_s| at the machining ticks
        "max_fast_stage_m": float(np.max(steps["fast_max"])),  # |y_f| on the T_f grid
        "max_tool_error_m": float(np.max(steps["tool_error"])),  # |y_s + y_f - c_j| at the machining ticks
        "fallbacks": int(np.sum(np.char.startswith(status, "fallback"))),
        "statuses": {str(s): int(c) for s, c in zip(statuses, counts)},
        "controller_time_median_s": float(np.median(solve)),
        "controller_time_p99_s": float(np.percentile(solve, 99)),
        "controller_time_max_s": float(np.max(solve)),
        "path_length_m": {"x": float(np.sum(steps["path_x"])), "y": float(np.sum(steps["path_y"]))},
        "steps": int(len(status)),
    }
