"""Metrics of a run and two lower bounds on its machining time, from the run's tables.

Both bounds hold for any trajectory of the slow stage that meets the limits
(10b)-(10c) at all times, starts at rest at y_0 and machines the points in
order, each within the full stroke delta of the slow stage at its tick, one
point per T_f tick, the first at t = T_f (the simulator machines on ticks
1..M of each interval). Let v_up = v_max, v_dn = |v_min|, a_up = a_max,
a_dn = |a_min|.

``lower_bound_s`` (travel and rate), the larger of

(a) max over the axes of U_i / v_up + D_i / v_dn, with U_i and D_i the upward
    and downward travel of the least-travel sequence y_0, y_1..y_J,
    |y_j - c_j| <= delta, end free (:func:`dualstage.reference.least_travel`).
    Any admissible trajectory travels at least U_i up and D_i down (see the
    forced levels below), and moving up and moving down take disjoint times;
(b) J T_f: at most one point per tick, the first at T_f.

``lower_bound_stops_s`` (travel, stops and rate), the larger of (b) and, per
axis, the sum over the forced legs of their least duration:

    rest to rest over d:  T_rr(d) = sqrt(2 d (1/a_1 + 1/a_2))  if d <= v^2/2 (1/a_1 + 1/a_2)
                                    d / v + v/2 (1/a_1 + 1/a_2)  otherwise
    from rest, end free:  T_fr(d) = sqrt(2 d / a_1)  if d <= v^2 / (2 a_1),  d / v + v / (2 a_1)  otherwise

(v, a_1, a_2 the speed limit, accelerating and braking limit in the leg's
direction: up v_up, a_up, a_dn; down v_dn, a_dn, a_up); every leg but the
last is rest to rest, the last free at its end.

Proof. The least-travel sequence moves only when forced, to the nearest edge
of the tube, so the last value of each of its monotone runs is a forced
level: a run up ending at j_i has p_i = c_(j_i) - delta and every admissible
trajectory has y(t_(j_i)) >= p_i; a run down, p_i = c_(j_i) + delta and
y(t_(j_i)) <= p_i. The levels alternate (p_1 > p_0 = y_0 < ... if the first run
is up) at increasing times tau_i = t_(j_i). Let s_0 = 0 and, for an up level,
s_i = an argmax of y over [s_(i-1), tau_(i+1)] (argmin for a down level). By
induction s_(i-1) <= tau_i, so y(s_i) >= y(tau_i) >= p_i, while
y(s_(i-1)) <= p_(i-1) < p_i and y(tau_(i+1)) <= p_(i+1) < p_i: the extremum
is interior, dy/dt(s_i) = 0 and s_(i-1) < s_i. So between s_(i-1) and s_i the
trajectory goes from rest to rest (the start is at rest) across at least
d_i = |p_i - p_(i-1)|, which under the limits takes at least T_rr(d_i)
(bang-coast-bang is time optimal for a double integrator with bounded speed);
the last level is reached at tau_I, at least T_fr(d_I) after the rest at
s_(I-1). Summing the disjoint legs, t_J >= tau_I >= sum. The bound is tight
for a double integrator (a bang-coast profile on a straight sweep achieves
it); it ignores the servo's lag, which is why the offline plan stays above it.

``lower_bound_chain_s`` (the axes coupled through the common machining times),
b_(J-1) of the recursion over the points j = 0..J-1 (machined at t_j):

    b_j = max( (j + 1) T_f,  S_j,  max over i in [j - W, j) of  b_i + s_ij )
    s_ij = max( (j - i) T_f,  max over the axes of (|c_j - c_i| - 2 delta)^+ / v )
    S_j  = max over the axes of T_fr((|c_j - y_0| - delta)^+)

(v: v_up if c_j > c_i on that axis, else v_dn; T_fr with the direction of
c_j - y_0). Proof, by induction: b_j <= t_j for every admissible trajectory.
t_j >= (j + 1) T_f (one point a tick, the first at T_f); from rest at y_0 the
axis reaches within delta of c_j, at least (|c_j - y_0| - delta)^+ away, no
sooner than T_fr of that distance; and between t_i and t_j every axis moves
from within delta of c_i to within delta of c_j, at least
(|c_j - c_i| - 2 delta)^+ in the direction of c_j - c_i, at most at that
direction's speed, while the j - i points between take a tick each; so
t_j >= t_i + s_ij >= b_i + s_ij. Any window W gives a bound (a maximum over
fewer chains); ``CHAIN_WINDOW`` points give the full recursion's value on
every shipped pattern (docs/yardstick.md), at O(J W). Unlike the per-axis
bounds, it charges a move its slower axis: a sequence of diagonal hops far
apart (hackrf's holes) costs the sum of the hops' larger axis times, where
the per-axis bounds see each axis's travel alone. It ignores acceleration
between points (free velocities at t_i, t_j); the tightest bound is the
larger of the two (``lower_bound_tightest_s``).
"""

from __future__ import annotations

from typing import Any, Mapping

import numba
import numpy as np

from .reference import least_travel

CHAIN_WINDOW = 2000  # segments of the chain bound span at most this many points (a bound for any; module docstring)


def forced_legs(c: np.ndarray, start: float, delta: float) -> np.ndarray:
    """Signed lengths of the forced legs of one axis (the monotone runs of the least-travel sequence)."""
    _, seq = least_travel(c, start, delta)
    steps = np.diff(np.r_[start, seq])
    steps = steps[steps != 0.0]
    if len(steps) == 0:
        return steps
    run = np.r_[0, np.cumsum(np.sign(steps[1:]) != np.sign(steps[:-1]))]  # run index of every move
    return np.bincount(run, weights=steps)


def leg_time(d: np.ndarray, v: float, a_1: float, a_2: float | None) -> np.ndarray:
    """Least time to move d >= 0 from rest: to rest (braking at a_2), or free at the end (a_2 None)."""
    k = 1.0 / a_1 + (1.0 / a_2 if a_2 is not None else 0.0)
    return np.where(d <= 0.5 * v * v * k, np.sqrt(2.0 * d * k), d / v + 0.5 * v * k)


def stops_time(legs: np.ndarray, velocity, acceleration) -> float:
    """The stops bound of one axis from its signed forced legs (module docstring)."""
    if len(legs) == 0:
        return 0.0
    up = legs > 0
    v = np.where(up, velocity[1], -velocity[0])
    a_1 = np.where(up, acceleration[1], -acceleration[0])
    a_2 = np.where(up, -acceleration[0], acceleration[1])
    d = np.abs(legs)
    rest_to_rest = leg_time(d[:-1], v[:-1], a_1[:-1], a_2[:-1]).sum()
    return float(rest_to_rest + leg_time(d[-1:], v[-1], a_1[-1], None)[0])


def chain_bound(points: np.ndarray, start: np.ndarray, delta: float, velocity, acceleration, Tf: float, window: int = CHAIN_WINDOW) -> float:
    """The chain bound (module docstring) [s]."""
    c = np.ascontiguousarray(points, dtype=float)
    first = np.zeros(len(c))
    for a in range(c.shape[1]):
        gap = c[:, a] - start[a]
        up = gap > 0
        d = np.maximum(np.abs(gap) - delta, 0.0)
        first = np.maximum(first, np.where(up, leg_time(d, velocity[1], acceleration[1], None), leg_time(d, -velocity[0], -acceleration[0], None)))
    return float(_chain(c, first, delta, float(velocity[1]), float(-velocity[0]), Tf, window)) if len(c) else 0.0


@numba.njit(cache=True)
def _chain(c, first, delta, v_up, v_dn, Tf, window):  # pragma: no cover - compiled; see chain_bound
    J = c.shape[0]
    b = np.empty(J)
    for j in range(J):
        best = max((j + 1) * Tf, first[j])
        for i in range(max(0, j - window), j):
            s = (j - i) * Tf
            for a in range(c.shape[1]):
                gap = c[j, a] - c[i, a]
                s = max(s, (abs(gap) - 2.0 * delta) / (v_up if gap > 0 else v_dn))
            best = max(best, b[i] + s)
        b[j] = best
    return b[J - 1]


def lower_bound(points: np.ndarray, start: np.ndarray, delta: float, velocity, acceleration, Tf: float) -> dict[str, float]:
    """Both machining-time lower bounds and their parts [s].

    Parameters
    ----------
    start
        The initial position of each axis (at rest).
    velocity, acceleration
        The limits (lo, hi) of eqs. (10b), (10c); lo < 0 < hi.
    """
    by_rate = len(points) * Tf
    travel, by_travel, by_stops = {}, 0.0, 0.0
    for a, axis in enumerate("xy"[: points.shape[1]]):
        legs = forced_legs(points[:, a], start[a], delta)
        up, down = legs[legs > 0].sum(), -legs[legs < 0].sum()
        travel[axis] = float(up + down)
        by_travel = max(by_travel, up / velocity[1] - down / velocity[0])
        by_stops = max(by_stops, stops_time(legs, velocity, acceleration))
    by_chain = chain_bound(points, start, delta, velocity, acceleration, Tf)
    return {
        "lower_bound_s": max(by_travel, by_rate),
        "lower_bound_travel_s": float(by_travel),
        "lower_bound_rate_s": by_rate,
        "lower_bound_stops_s": max(by_stops, by_rate),
        "lower_bound_chain_s": by_chain,
        "lower_bound_tightest_s": max(by_stops, by_rate, by_chain),
        "least_travel_m": travel,
    }


def run_metrics(
    steps: Mapping[str, np.ndarray],
    machined: Mapping[str, np.ndarray],
    points: np.ndarray,
    x0: np.ndarray,
    cfg,
    machining: str = "greedy",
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
    bound = lower_bound(points, x0[:, 0], cfg.stroke.delta, cfg.limits.velocity, cfg.limits.acceleration, cfg.timing.Tf)
    t_last = float(machined["t"][-1]) if n_machined else float("nan")
    excess = {
        grid: {q: float(np.max(steps[f"excess_{q}_{grid}"])) for q in ("pos", "vel", "acc")} for grid in ("tf", "tp")
    }
    statuses, counts = np.unique(status, return_counts=True)
    return {
        "machining": machining,  # the rule applied (dualstage.simulate)
        "machining_time_s": t_last,
        "complete": bool(n_machined == len(points)),
        "n_machined": n_machined,
        **bound,
        "time_over_bound": t_last / bound["lower_bound_s"] if n_machined == len(points) else float("nan"),
        "time_over_stops_bound": t_last / bound["lower_bound_stops_s"] if n_machined == len(points) else float("nan"),
        "time_over_tightest_bound": t_last / bound["lower_bound_tightest_s"] if n_machined == len(points) else float("nan"),
        "max_velocity_tf": float(np.max(steps["vel_max_tf"])),
        "max_acceleration_tf": float(np.max(steps["acc_max_tf"])),
        "max_velocity_tp": float(np.max(steps["vel_max_tp"])),
        "max_acceleration_tp": float(np.max(steps["acc_max_tp"])),
        "max_excess_tf": excess["tf"],  # largest excess over the limits, physical units (<= 0: none)
        "max_excess_tp": excess["tp"],
        "max_stroke_m": float(np.max(steps["stroke_max"])),  # |c_j - y_s| at the machining ticks
        "max_fast_stage_m": float(np.max(steps["fast_max"])),  # |y_f| on the T_f grid
        "max_tool_error_m": float(np.max(steps["tool_error"])),  # |y_s + y_f - c_j| at the machining ticks
        "stroke_violations": int(np.sum(steps["violations"])),  # planned points machined out of reach
        "clip_engaged_ticks": int(np.sum(steps["clipped"])),  # machining ticks with the fast-stage command clipped
        "fallbacks": int(np.sum(np.char.startswith(status, "fallback"))),
        "statuses": {str(s): int(c) for s, c in zip(statuses, counts)},
        "controller_time_median_s": float(np.median(solve)),
        "controller_time_p99_s": float(np.percentile(solve, 99)),
        "controller_time_max_s": float(np.max(solve)),
        "path_length_m": {"x": float(np.sum(steps["path_x"])), "y": float(np.sum(steps["path_y"]))},
        "steps": int(len(status)),
    }
