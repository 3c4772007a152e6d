"""The machining-time lower bounds: exact values, asymmetric limits, cases where they are tight, and no run beats them."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from dualstage.metrics import forced_legs, leg_time, lower_bound
from dualstage.simulate import GREEDY, machine

SYM_V, SYM_A = (-0.1, 0.1), (-10.0, 10.0)


def test_lower_bound_by_travel():
    """Targets 0.1 m apart on x, stroke 0.02: the stage must travel at least 0.1 - 2*0.02 ... per leg."""
    points = np.array([[0.0, 0.0], [0.1, 0.0], [0.0, 0.0]])
    b = lower_bound(points, np.array([0.0, 0.0]), 0.02, SYM_V, SYM_A, Tf=1e-4)
    # from 0 to within 0.02 of 0.1 (0.08), then back to within 0.02 of 0 (0.02): 0.08 + 0.06
    assert b["least_travel_m"]["x"] == pytest.approx(0.14)
    assert b["lower_bound_s"] == pytest.approx(1.4)
    assert b["lower_bound_rate_s"] == pytest.approx(3e-4)
    # stops: 0.08 rest to rest (0.8 + v/a = 0.81 s), then 0.06 from rest, end free (0.6 + v/2a = 0.605 s)
    assert b["lower_bound_stops_s"] == pytest.approx(0.81 + 0.605)


def test_asymmetric_velocity_limits():
    """Up at 0.1 m/s, down at only 0.05 m/s: 0.08/0.1 + 0.06/0.05 = 2.0 s, not 0.14/0.05 = 2.8 s.

    A trajectory at the limits (infinite acceleration) takes exactly 2.0 s, so 2.8 s would not be a bound;
    with very large acceleration limits the stops bound tends to the same 2.0 s from above.
    """
    points = np.array([[0.0, 0.0], [0.1, 0.0], [0.0, 0.0]])
    b = lower_bound(points, np.zeros(2), 0.02, (-0.05, 0.1), SYM_A, Tf=1e-6)
    assert b["lower_bound_travel_s"] == pytest.approx(2.0)
    stiff = lower_bound(points, np.zeros(2), 0.02, (-0.05, 0.1), (-1e6, 1e6), Tf=1e-6)
    assert 2.0 < stiff["lower_bound_stops_s"] < 2.0 + 1e-6
    # asymmetric acceleration: speeding up at 10, braking at 5 (up), the reverse down
    c = lower_bound(points, np.zeros(2), 0.02, SYM_V, (-5.0, 10.0), Tf=1e-6)
    rr = 0.08 / 0.1 + 0.1 / 2 * (1 / 10 + 1 / 5)
    free = 0.06 / 0.1 + 0.1 / (2 * 5)
    assert c["lower_bound_stops_s"] == pytest.approx(rr + free)


def test_forced_legs_and_short_legs():
    legs = forced_legs(np.array([0.0, 0.05, 0.05, 0.2, 0.0]), 0.0, 0.02)
    np.testing.assert_allclose(legs, [0.18, -0.16])  # up to 0.2 - 0.02, down to 0.02; the stop at 0.05 is no reversal
    # a leg too short to reach the speed limit is a triangle: 2 sqrt(d / a)
    assert leg_time(np.array([1e-4]), 0.1, 10.0, 10.0)[0] == pytest.approx(2 * np.sqrt(1e-4 / 10))


def test_lower_bound_by_rate():
    points = np.zeros((1001, 2))
    b = lower_bound(points, np.zeros(2), 0.02, SYM_V, SYM_A, Tf=1e-4)
    assert b["lower_bound_s"] == pytest.approx(0.1001) and b["lower_bound_travel_s"] == 0.0
    assert b["lower_bound_stops_s"] == b["lower_bound_rate_s"]


def test_dense_spot_is_achieved_exactly(cfg, resources):
    """Every point at one spot: only the point rate limits, and the ECG machines them in exactly J T_f."""
    from dualstage.controllers import make
    from dualstage.simulate import simulate

    points = np.tile([0.1, 0.12], (3 * cfg.timing.M + 17, 1))
    spec = cfg.controllers["ecg"]
    run = simulate(make("ecg", spec.kind, spec.params, cfg, resources), points, points, cfg)
    b = lower_bound(points, points[0], cfg.stroke.delta, cfg.limits.velocity, cfg.limits.acceleration, cfg.timing.Tf)
    assert run.machined["t"][-1] == pytest.approx(b["lower_bound_stops_s"], rel=1e-12)
    assert b["lower_bound_stops_s"] == pytest.approx(len(points) * cfg.timing.Tf)


def bang_coast(a: float, v: float, t: np.ndarray) -> np.ndarray:
    """Position of a double integrator from rest: full acceleration a up to speed v, then coasting."""
    t1 = v / a
    return np.where(t < t1, 0.5 * a * t**2, 0.5 * a * t1**2 + v * (t - t1))


def test_straight_sweep_at_the_velocity_limit_is_tight(cfg):
    """A sweep along x: the stops bound is exactly (L - delta)/v + v/(2a), and the double integrator's
    time-optimal profile (full acceleration, then v_max) machines every point within two ticks of it."""
    delta, Tf = cfg.stroke.delta, cfg.timing.Tf
    v, a = cfg.limits.velocity[1], cfg.limits.acceleration[1]
    L = 0.2
    points = np.column_stack([np.linspace(0.0, L, 800), np.full(800, 0.1)])
    b = lower_bound(points, points[0], delta, cfg.limits.velocity, cfg.limits.acceleration, Tf)
    exact = (L - delta) / v + v / (2 * a)
    assert b["lower_bound_stops_s"] == pytest.approx(exact, rel=1e-12)
    assert b["lower_bound_s"] < exact - 0.004  # the travel bound misses the start-up
    ticks = np.arange(int(1.2 * exact / Tf))
    pos = np.column_stack([bang_coast(a, v, ticks * Tf), np.full(len(ticks), 0.1)])
    j, machined, *_ = machine(pos, points, 0, delta, np.zeros(2), 0.0, GREEDY)
    assert j == len(points)
    t_last = machined[-1] * Tf
    assert exact <= t_last <= exact + 2 * Tf


def chase(points, delta, v_lim, a_lim, Tf, rng):
    """An admissible double-integrator trajectory that chases the stroke's edge around each point in turn
    nearly time-optimally (brake-in-time speed, randomly a little slower), on the T_f grid until all are in reach."""
    y, vel, j, pos = points[0].copy(), np.zeros(2), 0, [points[0].copy()]
    while j < len(points) and len(pos) < 100000:
        e = points[j] - y
        e = np.sign(e) * np.maximum(np.abs(e) - 0.99 * delta, 0.0)
        brake = np.where(e > 0, -a_lim[0], a_lim[1])
        want = np.sign(e) * np.minimum(np.where(e > 0, v_lim[1], -v_lim[0]), np.sqrt(2 * brake * np.abs(e))) * rng.uniform(0.8, 1.0)
        acc = np.clip((want - vel) / Tf, a_lim[0], a_lim[1])
        new_vel = vel + acc * Tf  # within the speed limits: want is
        y = y + 0.5 * (vel + new_vel) * Tf  # exact for the constant acceleration over the tick
        vel = new_vel
        pos.append(y.copy())
        if np.all(np.abs(points[j] - y) <= delta):
            j += 1
    return np.array(pos)


@pytest.mark.slow
@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 2**31), n=st.integers(2, 30), spread=st.floats(0.005, 0.15))
def test_no_admissible_double_integrator_beats_the_bound(seed, n, spread):
    """Random patterns, admissible trajectories that chase them (at the limits most of the time), machined
    greedily on the T_f grid: every one completes and none finishes before the stops bound."""
    rng = np.random.default_rng(seed)
    Tf, delta, v_lim, a_lim = 1e-3, 0.02, (-0.08, 0.1), (-6.0, 10.0)
    points = np.cumsum(rng.uniform(-spread, spread, (n, 2)), axis=0)
    pos = chase(points, delta, v_lim, a_lim, Tf, rng)
    j, machined, *_ = machine(pos, points, 0, delta, np.zeros(2), 0.0, GREEDY)
    b = lower_bound(points, points[0], delta, v_lim, a_lim, Tf)
    assert j == n
    assert machined[-1] * Tf >= b["lower_bound_stops_s"] - 1e-12
    assert b["lower_bound_stops_s"] >= b["lower_bound_s"] - 1e-12


def test_runs_respect_the_bounds(ecg_run, small_pattern, cfg):
    b = lower_bound(small_pattern, small_pattern[0], cfg.stroke.delta, cfg.limits.velocity, cfg.limits.acceleration, cfg.timing.Tf)
    assert b["lower_bound_s"] <= b["lower_bound_stops_s"] <= ecg_run.metrics["machining_time_s"]
