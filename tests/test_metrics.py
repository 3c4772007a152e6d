"""The machining-time lower bounds: exact values, asymmetric limits, cases where they are tight, and no run beats them."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from dualstage.metrics import chain_bound, forced_legs, leg_time, lower_bound, stops_time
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


def test_each_leg_uses_its_own_direction_s_limits():
    """Up, down, up (two rest-to-rest legs in opposite directions, then a free one) with asymmetric limits:
    each leg speeds up, brakes and cruises with the limits of its own direction."""
    points = np.array([[0.1, 0.0], [0.0, 0.0], [0.1, 0.0]])
    v, a = (-0.05, 0.1), (-5.0, 10.0)
    legs = forced_legs(points[:, 0], 0.0, 0.02)
    np.testing.assert_allclose(legs, [0.08, -0.06, 0.06])
    up_rr = 0.08 / 0.1 + 0.1 / 2 * (1 / 10 + 1 / 5)
    down_rr = 0.06 / 0.05 + 0.05 / 2 * (1 / 5 + 1 / 10)
    up_free = 0.06 / 0.1 + 0.1 / (2 * 10)
    assert stops_time(legs, v, a) == pytest.approx(up_rr + down_rr + up_free)
    assert lower_bound(points, np.zeros(2), 0.02, v, a, Tf=1e-6)["lower_bound_stops_s"] == pytest.approx(up_rr + down_rr + up_free)

def test_leg_time_is_bang_coast_bang():
    """At 0.1 m/s and 10 m/s^2 both ways the speed limit is reached after 0.5 mm: a 2 mm rest-to-rest move
    takes 10 ms up to speed, 10 ms cruising (1 mm), 10 ms braking; 0.5 mm is a triangle (2 sqrt(d / a)).
    The two formulas meet at 1 mm, where the peak speed is just v."""
    v, a = 0.1, 10.0
    np.testing.assert_allclose(leg_time(np.array([2e-3, 5e-4, 1e-3]), v, a, a), [0.03, 2 * np.sqrt(5e-4 / a), 0.02])
    # from rest, end free: 10 ms up to speed (0.5 mm), then cruising; 0.2 mm is reached still accelerating
    np.testing.assert_allclose(leg_time(np.array([1.5e-3, 2e-4]), v, a, None), [0.02, np.sqrt(2 * 2e-4 / a)])

def test_forced_legs_and_short_legs():
    legs = forced_legs(np.array([0.0, 0.05, 0.05, 0.2, 0.0]), 0.0, 0.02)
    np.testing.assert_allclose(legs, [0.18, -0.16])  # up to 0.2 - 0.02, down to 0.02; the stop at 0.05 is no reversal
    # a leg too short to reach the speed limit is a triangle: 2 sqrt(d / a)
    assert leg_time(np.array([1e-4]), 0.1, 10.0, 10.0)[0] == pytest.approx(2 * np.sqrt(1e-4 / 10))


def test_no_forced_leg_takes_no_time():
    """A pattern the stage reaches without moving (every point within the stroke of the start) forces no leg."""
    legs = forced_legs(np.array([0.01, -0.015, 0.0]), 0.0, 0.02)
    assert len(legs) == 0 and stops_time(legs, SYM_V, SYM_A) == 0.0

def test_lower_bound_by_rate():
    points = np.zeros((1001, 2))
    b = lower_bound(points, np.zeros(2), 0.02, SYM_V, SYM_A, Tf=1e-4)
    assert b["lower_bound_s"] == pytest.approx(0.1001) and b["lower_bound_travel_s"] == 0.0
    assert b["lower_bound_stops_s"] == b["lower_bound_rate_s"]


def test_one_point_pattern_is_bounded_on_both_axes():
    """A single hole 0.1 m away along y: the stage still has to travel 0.08 m along y."""
    b = lower_bound(np.array([[0.0, 0.1]]), np.zeros(2), 0.02, SYM_V, SYM_A, Tf=1e-4)
    assert b["least_travel_m"] == {"x": 0.0, "y": pytest.approx(0.08)}
    assert b["lower_bound_travel_s"] == pytest.approx(0.8)

def test_run_metrics_reads_every_column_of_the_tables(cfg):
    """run.json's metrics from small hand-made tables: each maximum, sum, count, median and percentile is
    the one named, over all rows, and the ratios to the bounds use the last machining time."""
    from dualstage.metrics import run_metrics
    from dualstage.simulate import EXTRA_COLUMNS

    rows = 5
    base = np.arange(1.0, rows + 1)  # distinct, increasing: the maximum is the last row, the sum 15
    steps = {name: base * (i + 2) for i, name in enumerate(EXTRA_COLUMNS)}
    steps["violations"] = np.array([0, 1, 0, 2, 0])
    steps["clipped"] = np.array([1, 0, 0, 0, 1])
    steps["solve_s"] = np.array([4.0, 1.0, 3.0, 2.0, 100.0])
    steps["status"] = np.array(["optimal", "fallback_shift", "optimal", "fallback", "optimal"], dtype=object)
    points = np.array([[0.0, 0.0], [0.1, 0.0], [0.0, 0.05]])
    x0 = np.zeros((2, 4))
    x0[:, 0] = [0.06, -0.04]  # the bounds start from the initial position (the state's first entry), at rest
    t = np.array([0.5, 1.0, 7.0])
    m = run_metrics(steps, {"j": np.arange(3), "t": t}, points, x0, cfg, machining="planned")
    b = lower_bound(points, x0[:, 0], cfg.stroke.delta, cfg.limits.velocity, cfg.limits.acceleration, cfg.timing.Tf)
    assert b != lower_bound(points, np.zeros(2), cfg.stroke.delta, cfg.limits.velocity, cfg.limits.acceleration, cfg.timing.Tf)
    assert m["machining"] == "planned" and m["complete"] is True and m["n_machined"] == 3 and m["steps"] == rows
    assert m["machining_time_s"] == 7.0
    assert {k: m[k] for k in b} == b
    assert m["time_over_bound"] == pytest.approx(7.0 / b["lower_bound_s"])
    assert m["time_over_stops_bound"] == pytest.approx(7.0 / b["lower_bound_stops_s"])
    for key, column in [("max_velocity_tf", "vel_max_tf"), ("max_acceleration_tf", "acc_max_tf"), ("max_velocity_tp", "vel_max_tp"),
                        ("max_acceleration_tp", "acc_max_tp"), ("max_stroke_m", "stroke_max"), ("max_fast_stage_m", "fast_max"),
                        ("max_tool_error_m", "tool_error")]:  # fmt: skip
        assert m[key] == steps[column].max()
    for grid in ("tf", "tp"):
        assert m[f"max_excess_{grid}"] == {q: steps[f"excess_{q}_{grid}"].max() for q in ("pos", "vel", "acc")}
    assert m["path_length_m"] == {"x": steps["path_x"].sum(), "y": steps["path_y"].sum()}
    assert m["stroke_violations"] == 3 and m["clip_engaged_ticks"] == 2
    assert m["fallbacks"] == 2 and m["statuses"] == {"fallback": 1, "fallback_shift": 1, "optimal": 3}
    assert m["controller_time_median_s"] == 3.0 and m["controller_time_max_s"] == 100.0
    assert m["controller_time_p99_s"] == pytest.approx(np.interp(0.99 * (rows - 1), np.arange(rows), np.sort(steps["solve_s"])))
    # an incomplete run: the time is its last point's, but no ratio to a bound of the whole pattern
    part = run_metrics(steps, {"j": np.arange(2), "t": t[:2]}, points, x0, cfg)
    assert part["complete"] is False and part["machining_time_s"] == 1.0 and part["machining"] == "greedy"
    assert np.isnan(part["time_over_bound"]) and np.isnan(part["time_over_stops_bound"])
    none = run_metrics(steps, {"j": np.arange(0), "t": t[:0]}, points, x0, cfg)
    assert none["n_machined"] == 0 and np.isnan(none["machining_time_s"])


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
    assert machined[-1] * Tf >= b["lower_bound_tightest_s"] - 1e-12
    assert b["lower_bound_stops_s"] >= b["lower_bound_s"] - 1e-12
    assert b["lower_bound_tightest_s"] == max(b["lower_bound_stops_s"], b["lower_bound_chain_s"])


def test_chain_bound_by_hand():
    """Start at rest at (0, 0); a hop of 0.1 m in x, then 0.1 m in y, stroke 0.02, v 0.1 (down 0.05), a 10:
    the first point no sooner than from rest over 0.08 (0.8 + v/2a = 0.805 s), the second 0.06/0.1 later
    (y must move from within 0.02 of 0 to within 0.02 of 0.1 after x got there); the per-axis bounds see
    each axis alone (0.805 s). Down the same hop takes 0.06/0.05. A window of 0 keeps the start and rate terms."""
    points = np.array([[0.1, 0.0], [0.1, 0.1]])
    v, a = (-0.05, 0.1), (-10.0, 10.0)
    assert chain_bound(points, np.zeros(2), 0.02, v, a, Tf=1e-6) == pytest.approx(0.805 + 0.6)
    back = np.array([[0.1, 0.1], [0.1, 0.0]])
    assert chain_bound(back, np.array([0.0, 0.1]), 0.02, v, a, Tf=1e-6) == pytest.approx(0.805 + 1.2)
    assert chain_bound(points, np.zeros(2), 0.02, v, a, Tf=1e-6, window=0) == pytest.approx(0.805)
    b = lower_bound(points, np.zeros(2), 0.02, v, a, Tf=1e-6)
    assert b["lower_bound_stops_s"] == pytest.approx(0.805) and b["lower_bound_tightest_s"] == pytest.approx(1.405)
    assert chain_bound(np.tile([0.0, 0.0], (7, 1)), np.zeros(2), 0.02, v, a, Tf=0.1) == pytest.approx(0.7)  # the rate alone


def test_chain_bound_is_tight_for_a_hop_in_x_then_y(cfg):
    """(0, 0), then (L, 0), then (L, L): a double integrator sweeps x at full speed to L - delta (braking after),
    while y, started so that it passes delta at full speed just after, sweeps on: it machines the last point
    within a few ticks of the chain bound (L - delta)/v + v/(2a) + (L - 2 delta)/v, far above the per-axis bounds."""
    delta, Tf = cfg.stroke.delta, cfg.timing.Tf
    v, a = cfg.limits.velocity[1], cfg.limits.acceleration[1]
    L = 0.2
    points = np.array([[0.0, 0.0], [L, 0.0], [L, L]])
    b = lower_bound(points, points[0], delta, cfg.limits.velocity, cfg.limits.acceleration, Tf)
    t1 = (L - delta) / v + v / (2 * a)
    exact = t1 + (L - 2 * delta) / v
    assert b["lower_bound_chain_s"] == pytest.approx(exact, rel=1e-12)
    assert b["lower_bound_stops_s"] == pytest.approx(t1, rel=1e-12) and b["lower_bound_tightest_s"] == b["lower_bound_chain_s"]
    t = np.arange(int(1.2 * exact / Tf)) * Tf
    x = np.where(t < t1, bang_coast(a, v, t), L - delta + v * (t - t1) - 0.5 * a * np.minimum(t - t1, v / a) ** 2 - v * np.maximum(t - t1 - v / a, 0.0))
    reach = (delta - v * v / (2 * a)) / v + v / a  # bang-coast time to delta
    t_s = t1 - reach + 2 * Tf  # y passes delta two ticks after t1
    y = bang_coast(a, v, np.maximum(t - t_s, 0.0))
    j, machined, *_ = machine(np.column_stack([x, y]), points, 0, delta, np.zeros(2), 0.0, GREEDY)
    assert j == 3
    assert exact <= machined[-1] * Tf <= exact + 4 * Tf


def test_runs_respect_the_bounds(ecg_run, small_pattern, cfg):
    b = lower_bound(small_pattern, small_pattern[0], cfg.stroke.delta, cfg.limits.velocity, cfg.limits.acceleration, cfg.timing.Tf)
    assert b["lower_bound_s"] <= b["lower_bound_stops_s"] <= b["lower_bound_tightest_s"] <= ecg_run.metrics["machining_time_s"]
    assert ecg_run.metrics["time_over_tightest_bound"] == ecg_run.metrics["machining_time_s"] / b["lower_bound_tightest_s"]

