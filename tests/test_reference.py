from __future__ import annotations

import cvxpy as cp
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from dualstage.reference import (
    least_travel,
    minimal_motion_axis,
    minimal_motion_lp,
    minimal_motion_reference,
    taut_string,
    total_variation,
)

# random tubes: targets as a random walk with jumps, repeated points, and a half width that may be 0
tubes = st.tuples(
    st.integers(min_value=1, max_value=80),
    st.floats(min_value=0.0, max_value=0.05),
    st.integers(min_value=0, max_value=2**32 - 1),
    st.sampled_from(["walk", "jumps", "repeats", "flat"]),
)


def make_targets(n, seed, kind):
    rng = np.random.default_rng(seed)
    if kind == "walk":
        return 0.1 + np.cumsum(rng.normal(0, 0.01, n))
    if kind == "jumps":
        return rng.uniform(0.0, 0.25, n)
    if kind == "repeats":
        return np.repeat(rng.uniform(0.0, 0.25, (n + 2) // 3), 3)[:n]
    return np.full(n, 0.125)


def lp_objective(c, w):
    return total_variation(minimal_motion_lp(c, w))


@pytest.mark.slow
@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(tubes)
def test_taut_string_is_an_lp_optimum(tube):
    n, w, seed, kind = tube
    c = make_targets(n, seed, kind)
    ref = minimal_motion_axis(c, w, "taut")
    # feasible and pinned
    assert np.all(np.abs(ref - c) <= w + 1e-12)
    assert ref[0] == c[0] and ref[-1] == c[-1]
    # same optimal objective as the LP (the LP optimum is the smallest travel of any feasible sequence)
    tv, tv_lp = total_variation(ref), lp_objective(c, w)
    assert abs(tv - tv_lp) <= 1e-7 * max(tv_lp, 1e-2)


@settings(max_examples=40, deadline=None)
@given(tubes)
def test_taut_string_is_the_shortest_path(tube):
    """The paper's particular optimum: straight where free, i.e. the least Euclidean length in (j, c-hat).

    The shortest path through a tube does not depend on the spacing of j, so a
    spacing of the order of the steps (0.01) keeps the SOCP well conditioned.
    """
    n, w, seed, kind = tube
    c = make_targets(n, seed, kind)
    ref = minimal_motion_axis(c, w, "taut")
    if n < 3:
        return
    x = cp.Variable(n)
    spacing = np.full(n - 1, 0.01)
    length = cp.sum(cp.norm(cp.vstack([spacing, cp.diff(x)]), 2, axis=0))
    problem = cp.Problem(cp.Minimize(length), [x - c <= w, c - x <= w, x[0] == c[0], x[-1] == c[-1]])
    problem.solve(solver=cp.CLARABEL)
    taut_length = np.hypot(spacing, np.diff(ref)).sum()
    # the length is strictly convex: no shorter feasible path means this is the unique minimiser
    assert taut_length <= problem.value * (1 + 1e-7)  # up to the solver's feasibility tolerance
    np.testing.assert_allclose(ref, x.value, atol=1e-4)  # the SOCP answer is only as close as its flat optimum allows


def cone_taut_string(lo, hi):
    """The shortest path through the tube by the O(J^2) visibility cone, independent of the funnel.

    From a knot, the slopes that pass every later tube form a cone [s_lo, s_hi];
    at the first index where it closes, the string bends at the bound that
    set the violated side (a ceiling if the cone closed from above, a floor if
    from below), which becomes the next knot. The pinned end closes it last.
    """
    J = len(lo)
    knots = [(0, lo[0])]
    while knots[-1][0] < J - 1:
        ax, ay = knots[-1]
        s_lo, s_hi, arg_lo, arg_hi = -np.inf, np.inf, None, None
        nxt = None
        for j in range(ax + 1, J):
            a, b = (lo[j] - ay) / (j - ax), (hi[j] - ay) / (j - ax)
            if a > s_hi:  # the floor at j is above every slope that clears the ceilings: bend under a ceiling
                nxt = (arg_hi, hi[arg_hi])
                break
            if b < s_lo:  # the ceiling at j is below every slope that clears the floors: bend over a floor
                nxt = (arg_lo, lo[arg_lo])
                break
            if a > s_lo:
                s_lo, arg_lo = a, j
            if b < s_hi:
                s_hi, arg_hi = b, j
        knots.append(nxt if nxt is not None else (J - 1, lo[J - 1]))
    kx, ky = np.array(knots, dtype=float).T
    return np.interp(np.arange(J, dtype=float), kx, ky)


@settings(max_examples=300, deadline=None)
@given(tubes)
def test_taut_string_matches_the_visibility_cone(tube):
    """The funnel (O(J)) and the visibility cone (O(J^2)) give the same string, to rounding."""
    n, w, seed, kind = tube
    c = make_targets(n, seed, kind)
    lo, hi = c - w, c + w
    lo[0] = hi[0] = c[0]
    lo[-1] = hi[-1] = c[-1]
    np.testing.assert_allclose(taut_string(lo, hi), cone_taut_string(lo, hi), rtol=0, atol=1e-12)


def test_taut_string_known_answer():
    """A tube that steps up by 2 and back: the string bends only where a bound forces it.

    Ceilings (upper bounds) push the string down into convex kinks, floors
    push it up into concave ones; between kinks it runs straight.
    """
    lo = np.array([0.0, 0.0, 0.0, 2.0, 2.0, 2.0, 0.0, 0.5])
    hi = np.array([0.0, 1.0, 1.0, 3.0, 3.0, 3.0, 1.0, 0.5])
    ref = taut_string(lo, hi)
    np.testing.assert_allclose(ref, [0.0, 0.5, 1.0, 2.0, 2.0, 2.0, 1.0, 0.5], atol=1e-15)
    assert total_variation(ref) == pytest.approx(3.5)


def test_taut_string_through_interior_pins():
    """Zero-width tubes inside the pattern (a target the reference must hit) are knots the string passes."""
    lo = np.array([0.0, -1.0, 0.5, -1.0, -1.0, 0.0, -1.0, 0.0])
    hi = np.array([0.0, 1.0, 0.5, 1.0, 1.0, 0.0, 1.0, 0.0])
    np.testing.assert_allclose(taut_string(lo, hi), [0.0, 0.25, 0.5, 1 / 3, 1 / 6, 0.0, 0.0, 0.0], atol=1e-15)
    np.testing.assert_allclose(taut_string(lo, hi), cone_taut_string(lo, hi), atol=1e-15)


def test_degenerate_inputs():
    one = minimal_motion_axis(np.array([0.1]), 0.02)
    np.testing.assert_array_equal(one, [0.1])
    same = minimal_motion_axis(np.full(10, 0.1), 0.02)
    np.testing.assert_allclose(same, 0.1)
    c = np.random.default_rng(1).uniform(0, 0.2, 30)
    np.testing.assert_allclose(minimal_motion_axis(c, 0.0), c)  # a tube of zero width is the targets
    two = minimal_motion_axis(np.array([0.0, 1.0]), 0.3)
    np.testing.assert_allclose(two, [0.0, 1.0])


def test_bad_inputs():
    with pytest.raises(ValueError):
        minimal_motion_axis(np.array([]), 0.1)
    with pytest.raises(ValueError, match="half_width must be >= 0"):
        minimal_motion_axis(np.zeros(3), -1e-3)
    with pytest.raises(ValueError):
        minimal_motion_axis(np.zeros(3), 0.1, "magic")
    with pytest.raises(ValueError, match="pinned"):
        taut_string(np.zeros(3), np.ones(3))
    with pytest.raises(ValueError, match="pinned"):  # one end free is not a tube of eq. (20) either
        taut_string(np.zeros(3), np.array([0.0, 1.0, 1.0]))
    with pytest.raises(ValueError, match="1-D"):
        taut_string(np.zeros((2, 2)), np.zeros((2, 2)))
    with pytest.raises(ValueError, match="non-empty"):
        taut_string(np.zeros(0), np.zeros(0))
    with pytest.raises(ValueError, match="equal length"):
        taut_string(np.zeros(3), np.zeros(4))
    with pytest.raises(ValueError, match="empty somewhere"):
        taut_string(np.array([0.0, 1.0, 0.0]), np.array([0.0, 0.5, 0.0]))


def test_two_axes():
    pts = np.column_stack([np.linspace(0, 0.2, 50), np.sin(np.linspace(0, 6, 50)) * 0.05 + 0.1])
    ref = minimal_motion_reference(pts, 0.01)
    assert ref.shape == pts.shape
    for i in range(2):
        np.testing.assert_array_equal(ref[:, i], minimal_motion_axis(pts[:, i], 0.01))


@pytest.mark.slow
@settings(max_examples=100, deadline=None)
@given(tubes, st.floats(min_value=-0.1, max_value=0.3))
def test_least_travel_matches_lp(tube, start):
    """The machining-time lower bound's free-end problem, against an LP."""
    n, w, seed, kind = tube
    c = make_targets(n, seed, kind)
    travel, seq = least_travel(c, start, w)
    assert np.all(np.abs(seq - c) <= w + 1e-12)
    assert travel == pytest.approx(total_variation(np.concatenate([[start], seq])), abs=1e-12)
    y = cp.Variable(n + 1)
    cons = [y[0] == start, y[1:] - c <= w, c - y[1:] <= w]
    prob = cp.Problem(cp.Minimize(cp.sum(cp.abs(cp.diff(y)))), cons)
    prob.solve(solver=cp.CLARABEL)
    assert travel == pytest.approx(prob.value, rel=1e-7, abs=2e-8)  # the LP's own accuracy
