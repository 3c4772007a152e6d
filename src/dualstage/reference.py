"""Minimal-motion slow-stage reference, eq. (20), per axis.

Given the targets c_1..c_J of one axis, find c-hat minimising the travel
sum_j |c-hat_(j+1) - c-hat_j| subject to c-hat_1 = c_1, c-hat_J = c_J and
|c-hat_j - c_j| <= delta - eps. Two methods:

* :func:`minimal_motion_lp`: the LP exactly as stated, in cvxpy, solved by
  Clarabel (the reference answer);
* :func:`taut_string`: the particular optimum the paper picks, the one that
  "follows a straight-line path when it does not coincide with a constraint
  boundary": the shortest path through the tube of points (j, [lo_j, hi_j]),
  found in O(J) by the funnel algorithm. A shortest path through a tube
  minimises every convex function of its increments, the total variation among
  them, so it is an optimum of the LP; it is unique, so it is the one the paper
  describes.

:func:`least_travel` solves the companion problem of the machining-time lower
bound (free end, given start).
"""

from __future__ import annotations

import numba
import numpy as np

METHODS = ("taut", "lp")


def total_variation(values: np.ndarray) -> float:
    """Travel of a sequence, sum_j |v_(j+1) - v_j|."""
    return float(np.abs(np.diff(np.asarray(values, dtype=float))).sum())


def _tube(c: np.ndarray, half_width: float) -> tuple[np.ndarray, np.ndarray]:
    """Bounds of eq. (20): |c-hat_j - c_j| <= half_width, both ends pinned to the targets."""
    c = np.asarray(c, dtype=float)
    if c.ndim != 1 or c.size == 0:
        raise ValueError("targets must be a non-empty 1-D array")
    if not half_width >= 0:
        raise ValueError(f"half_width must be >= 0 (got {half_width})")
    lo, hi = c - half_width, c + half_width
    lo[0] = hi[0] = c[0]
    lo[-1] = hi[-1] = c[-1]
    return lo, hi


def taut_string(lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """Shortest path through the tube lo_j <= v_j <= hi_j with v_0 and v_(J-1) pinned.

    The funnel algorithm: from the current apex keep a convex chain hugging
    the upper bounds and a concave chain hugging the lower bounds; a new bound
    that crosses the other chain turns the string around that chain's vertices,
    which become fixed knots. Every index enters and leaves a chain at most
    once, so the cost is O(J).

    Parameters
    ----------
    lo, hi
        Bounds, ``lo <= hi``, with ``lo[0] == hi[0]`` and ``lo[-1] == hi[-1]``.

    Returns
    -------
    numpy.ndarray
        The string's values at j = 0..J-1, piecewise linear in j between the
        knots where it touches a bound.
    """
    lo = np.ascontiguousarray(lo, dtype=float)
    hi = np.ascontiguousarray(hi, dtype=float)
    if lo.shape != hi.shape or lo.ndim != 1 or lo.size == 0:
        raise ValueError("lo and hi must be non-empty 1-D arrays of equal length")
    if lo[0] != hi[0] or lo[-1] != hi[-1]:
        raise ValueError("both ends must be pinned (lo == hi at the first and last index)")
    if np.any(lo > hi):
        raise ValueError("the tube is empty somewhere (lo > hi)")
    knots_x, knots_y, n = _funnel(lo, hi)
    values = np.interp(np.arange(lo.size, dtype=float), knots_x[:n], knots_y[:n])
    return np.clip(values, lo, hi)  # only rounding can put a value outside


@numba.njit(cache=True)
def _funnel(lo, hi):  # pragma: no cover - compiled; exercised through taut_string
    J = lo.size
    kx = np.empty(J + 1)
    ky = np.empty(J + 1)
    kx[0], ky[0] = 0.0, lo[0]
    n = 1
    ax, ay = 0.0, lo[0]
    # chains as stacks with a movable head: upper is convex (slopes increase),
    # lower concave (slopes decrease); both start at the apex (ax, ay)
    ux = np.empty(J)
    uy = np.empty(J)
    lx = np.empty(J)
    ly = np.empty(J)
    uh = ut = lh = lt = 0
    for i in range(1, J):
        x = float(i)
        # -- upper bound point (x, hi[i]); (by-ay)(cx-ax) <= (cy-ay)(bx-ax) means slope b <= slope c
        qy = hi[i]
        if lt > lh and (qy - ay) * (lx[lh] - ax) <= (ly[lh] - ay) * (x - ax):
            # q is under the lower chain: the string wraps around the lower vertices
            while lt > lh and (qy - ay) * (lx[lh] - ax) <= (ly[lh] - ay) * (x - ax):
                ax, ay = lx[lh], ly[lh]
                kx[n], ky[n] = ax, ay
                n += 1
                lh += 1
            uh = ut = 0
        else:
            while ut > uh:
                if ut - uh > 1:
                    px, py = ux[ut - 2], uy[ut - 2]
                else:
                    px, py = ax, ay
                if (qy - py) * (ux[ut - 1] - px) <= (uy[ut - 1] - py) * (x - px):
                    ut -= 1
                else:
                    break
        ux[ut], uy[ut] = x, qy  # the apex is a vertex of an earlier index, so q always joins the chain
        ut += 1
        # -- lower bound point (x, lo[i])
        py_ = lo[i]
        if ut > uh and (uy[uh] - ay) * (x - ax) <= (py_ - ay) * (ux[uh] - ax):
            # p is over the upper chain: the string wraps around the upper vertices
            while ut > uh and (uy[uh] - ay) * (x - ax) <= (py_ - ay) * (ux[uh] - ax):
                ax, ay = ux[uh], uy[uh]
                kx[n], ky[n] = ax, ay
                n += 1
                uh += 1
            lh = lt = 0
            if ax == x:
                continue
        else:
            while lt > lh:
                if lt - lh > 1:
                    px, py = lx[lt - 2], ly[lt - 2]
                else:
                    px, py = ax, ay
                if (ly[lt - 1] - py) * (x - px) <= (py_ - py) * (lx[lt - 1] - px):
                    lt -= 1
                else:
                    break
        lx[lt], ly[lt] = x, py_
        lt += 1
    # No closing knot is needed: the pinned end (lo = hi at J - 1) always becomes one. Its upper
    # point either starts a fresh upper chain, which its lower point then wraps at once, or ends
    # a convex upper chain whose slopes from the apex are all at most its own, so its lower point
    # wraps the whole chain up to and including itself.
    return kx, ky, n


def minimal_motion_lp(c: np.ndarray, half_width: float) -> np.ndarray:
    """Eq. (20) as an LP in cvxpy, solved with Clarabel.

    The bound |c-hat_j - c_j| <= half_width is written as two linear
    inequalities; the end points are pinned to the targets.
    """
    import cvxpy as cp  # slow to import; only the LP needs it

    lo, hi = _tube(c, half_width)
    c = np.asarray(c, dtype=float)
    if c.size == 1:
        return c.copy()
    x = cp.Variable(c.size)
    constraints = [x - c <= half_width, c - x <= half_width, x[0] == c[0], x[-1] == c[-1]]
    problem = cp.Problem(cp.Minimize(cp.sum(cp.abs(cp.diff(x)))), constraints)
    problem.solve(solver=cp.CLARABEL)
    if problem.status != cp.OPTIMAL or x.value is None:
        raise RuntimeError(f"minimal-motion LP not solved: status {problem.status}")
    return np.clip(np.asarray(x.value, dtype=float), lo, hi)


def minimal_motion_axis(c: np.ndarray, half_width: float, method: str = "taut") -> np.ndarray:
    """Minimal-motion reference (20) of one axis by ``method`` ('taut' or 'lp')."""
    if method == "taut":
        return taut_string(*_tube(c, half_width))
    if method == "lp":
        return minimal_motion_lp(c, half_width)
    raise ValueError(f"unknown reference method {method!r}; choose from {', '.join(METHODS)}")


def minimal_motion_reference(points: np.ndarray, half_width: float, method: str = "taut") -> np.ndarray:
    """Minimal-motion reference (19)-(20) of a pattern, both axes.

    Parameters
    ----------
    points
        Targets, shape (J, 2), columns x and y, in machining order.
    half_width
        delta - eps [m].
    method
        'taut' (exact, O(J)) or 'lp' (cvxpy + Clarabel).

    Returns
    -------
    numpy.ndarray
        c-hat, shape (J, 2).
    """
    points = np.asarray(points, dtype=float)
    return np.column_stack([minimal_motion_axis(points[:, i], half_width, method) for i in range(points.shape[1])])


def least_travel(c: np.ndarray, start: float, half_width: float) -> tuple[float, np.ndarray]:
    """Least travel of y_0 = start, y_1..y_J with |y_j - c_j| <= half_width, end free.

    Move only when forced, to the nearest admissible value (the "play"
    operator). It is optimal: by induction, the cost-to-come of reaching value
    y after j targets is cost_j + dist(y, [a_j, b_j]) where [a_j, b_j] is the
    tube at j and the clamp sits at its nearest point, which is the least cost.

    Returns
    -------
    (float, numpy.ndarray)
        The least travel and the sequence y_1..y_J.
    """
    c = np.asarray(c, dtype=float).tolist()
    y = float(start)
    out = np.empty(len(c))
    travel = 0.0
    for j, cj in enumerate(c):
        nxt = min(max(y, cj - half_width), cj + half_width)
        travel += abs(nxt - y)
        y = out[j] = nxt
    return travel, out
