"""The two-time-scale simulator, checked against an independent re-simulation on the T_f grid."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import scipy.linalg

from dualstage.controllers.base import Controller, Decision
from dualstage.plant import slow_stage
from dualstage.simulate import GREEDY, OUTPUTS, TickModel, excess, initial_state, machine, simulate


def exact_step(cfg, dt, axis=0):
    sys = slow_stage(cfg.plant.slow_axis(axis))
    n = sys.nstates
    big = np.zeros((n + 1, n + 1))
    big[:n, :n], big[:n, n:] = sys.A, sys.B
    E = scipy.linalg.expm(big * dt)
    return E[:n, :n], E[:n, n:][:, 0], np.asarray(sys.C), np.asarray(sys.D)[:, 0]


def test_tick_model_is_exact(cfg):
    tick = TickModel(cfg)
    X = np.array([[0.1, 0.02], [0.2, -0.05]])
    v = np.array([0.11, 0.19])
    states = tick.ticks(X, v)
    A, B, _, _ = exact_step(cfg, cfg.timing.Tf * 137)
    np.testing.assert_allclose(states[137], X @ A.T + v[:, None] * B, atol=1e-12)
    A, B, _, _ = exact_step(cfg, cfg.timing.Tp * 2)
    np.testing.assert_allclose(tick.instants(X, v)[2], X @ A.T + v[:, None] * B, atol=1e-12)


def test_greedy_machining_rule():
    """At most one point per tick, in order, only within delta on both axes."""
    pos = np.column_stack([np.linspace(0.0, 0.01, 11), np.zeros(11)])  # 10 ticks
    points = np.array([[0.0, 0.0], [0.0, 0.0], [0.05, 0.0], [0.0, 0.03]])
    yf = np.zeros(2)
    j, ticks, strokes, fast_max, _, violations, clipped = machine(pos, points, 0, 0.045, yf, 0.0, GREEDY)
    assert j == 4 and list(ticks) == [1, 2, 6, 7]  # point 2 (x = 0.05) enters the stroke at tick 6 (x = 0.006; at 0.005 it is a rounding error short)
    assert violations == 0
    assert clipped == 1  # point 2 is machined on the tick it enters the stroke: its command, from tick 5, was clipped
    j, ticks, *_ = machine(pos, points, 3, 0.029, np.zeros(2), 0.0, GREEDY)
    assert j == 3 and len(ticks) == 0  # y = 0.03 is outside a stroke of 0.029


def test_planned_machining_rule():
    """Exactly the planned count, one per tick from tick 1, out of reach or not: those are violations."""
    pos = np.column_stack([np.linspace(0.0, 0.01, 11), np.zeros(11)])
    points = np.array([[0.0, 0.0], [0.0, 0.0], [0.05, 0.0], [0.0, 0.03]])
    j, ticks, strokes, _, tool_error, violations, clipped = machine(pos, points, 0, 0.045, np.zeros(2), 0.0, 3)
    assert j == 3 and list(ticks) == [1, 2, 3]  # point 2 is machined at tick 3 (x = 0.003), 0.047 away
    assert violations == 1 and clipped == 1
    assert np.isclose(strokes[2, 0], 0.047)
    assert np.isclose(tool_error, 0.002)  # the fast stage, clipped at 0.045 from x = 0.002, misses it
    j, ticks, *_ = machine(pos, points, 0, 0.045, np.zeros(2), 0.0, 0)
    assert j == 0 and len(ticks) == 0  # nothing planned: nothing machined, even in reach


def test_planned_machining_at_given_ticks():
    """The planned points at the ticks the controller gives (a schedule of ticks): point 2 waits until tick 8, in reach."""
    pos = np.column_stack([np.linspace(0.0, 0.01, 11), np.zeros(11)])
    points = np.array([[0.0, 0.0], [0.0, 0.0], [0.05, 0.0], [0.0, 0.03]])
    j, ticks, strokes, _, _, violations, clipped = machine(pos, points, 0, 0.045, np.zeros(2), 0.0, 3, np.array([1, 4, 8]))
    assert j == 3 and list(ticks) == [1, 4, 8] and violations == 0 and clipped == 0
    j, ticks, _, _, _, violations, _ = machine(pos, points, 0, 0.045, np.zeros(2), 0.0, 3, np.array([1, 2, 3]))
    assert list(ticks) == [1, 2, 3] and violations == 1  # the default's ticks, given
    j, ticks, *_ = machine(pos, points, 0, 0.045, np.zeros(2), 0.0, 1, np.array([10]))
    assert j == 1 and list(ticks) == [10]  # the last tick, M, is in 1..M
    for bad in ([1, 4], [1, 4, 4], [0, 4, 8], [1, 4, 11]):
        with pytest.raises(ValueError, match="planned ticks"):
            machine(pos, points, 0, 0.045, np.zeros(2), 0.0, 3, np.array(bad))


class Replay(Controller):
    """A controller that replays given commands (for checking the simulator alone)."""

    kind = "replay-test"
    Params = type("Params", (), {"__dataclass_fields__": {}})

    def __init__(self, commands):
        self.commands = commands

    def reset(self, problem):
        pass

    def step(self, obs):
        return Decision(command=self.commands[min(obs.k, len(self.commands) - 1)], status="optimal")


def test_ecg_run_checked_on_the_fine_grid(cfg, ecg_run, small_pattern):
    check_on_fine_grid(cfg, ecg_run, small_pattern)


def check_on_fine_grid(cfg, run, pattern):
    """Re-simulate the logged commands independently on the T_f grid (matrix exponential, each axis its own model):

    positions match the log at every t_k, velocity and acceleration stay within Y at every tick, and
    every machined point is within delta of the true slow-stage position at its machining tick.
    """
    steps, machined = run.steps, run.machined
    M, Tf = cfg.timing.M, cfg.timing.Tf
    lo, hi = cfg.limits.z_lo, cfg.limits.z_hi
    tick_pos = np.empty((len(steps["k"]) * M, 2))
    for a, (y, v) in enumerate((("yx", "vx"), ("yy", "vy"))):
        A, B, C, D = exact_step(cfg, Tf, a)
        # m ticks into a step, with its command u held from the state x: P[m] x + S[m] u (P[m] = A^m,
        # S[m] = A^(m-1) B + ... + B), m = 0..M: every tick of a step at once, the last one t_k+1
        P, S = np.empty((M + 1, *A.shape)), np.empty((M + 1, len(A)))
        P[0], S[0] = np.eye(len(A)), 0.0
        for m in range(M):
            P[m + 1], S[m + 1] = A @ P[m], A @ S[m] + B
        x = np.linalg.solve(np.eye(len(A)) - A, B) * steps[y][0]  # at rest at the first logged position
        worst = -np.inf
        for k in range(len(steps["k"])):
            np.testing.assert_allclose(x[0], steps[y][k], atol=1e-12)
            u = steps[v][k]
            X = P @ x + S * u  # (M + 1, n): the state at ticks 0..M of the step
            Z = X @ C.T + D * u  # the outputs there, the last the left limit at t_k+1 (the step's own command)
            worst = max(worst, np.max(np.maximum(Z - hi, lo - Z)))
            tick_pos[k * M : (k + 1) * M, a] = X[1:, 0]
            x = X[M]
        assert worst <= 0.0, f"constraint exceeded by {worst} on the T_f grid (axis {'xy'[a]})"
    ticks = np.round(machined["t"] / Tf).astype(int) - 1
    gap = np.abs(pattern[machined["j"]] - tick_pos[ticks]).max()
    assert gap <= cfg.stroke.delta
    # the logged strokes are the signed c_j - y_s of each axis at the machining tick
    np.testing.assert_allclose(np.column_stack([machined["ex"], machined["ey"]]), pattern[machined["j"]] - tick_pos[ticks], rtol=0, atol=1e-9)
    assert len(np.unique(ticks)) == len(ticks)  # one point per tick
    assert np.array_equal(machined["j"], np.arange(len(pattern)))  # all, in order


def test_time_limit_reports_incomplete(cfg, small_pattern, small_reference):
    """A controller that never moves machines what is in reach and stops at the time limit."""
    short = dataclasses.replace(cfg, simulation=dataclasses.replace(cfg.simulation, time_limit_s=1.0))
    run = simulate(Replay([small_reference[0]]), small_pattern, small_reference, short)
    assert len(run.steps["k"]) == int(1.0 / cfg.timing.Ts) + 1
    assert 0 < len(run.machined["j"]) < len(small_pattern)
    # each step's largest stroke is over the points it machined: those in reach at the start, then none
    step_of = np.floor(run.machined["t"] / cfg.timing.Ts - 1e-9).astype(int)
    strokes = np.abs(np.column_stack([run.machined["ex"], run.machined["ey"]])).max(axis=1)
    want = np.zeros(len(run.steps["k"]))
    np.maximum.at(want, step_of, strokes)
    assert want[-1] == 0.0
    np.testing.assert_array_equal(run.steps["stroke_max"], want)


def test_progress_bar_only_when_asked_and_erased_at_the_end(cfg, small_pattern, small_reference, capsys):
    """Silent by default; with ``progress`` a "machining" bar on stderr that is cleared when the run ends."""
    short = dataclasses.replace(cfg, simulation=dataclasses.replace(cfg.simulation, time_limit_s=5 * cfg.timing.Ts))
    simulate(Replay([small_reference[0]]), small_pattern, small_reference, short)
    assert capsys.readouterr().err == ""
    simulate(Replay([small_reference[0]]), small_pattern, small_reference, short, progress=True)
    err = capsys.readouterr().err
    assert "machining" in err and not err.endswith("\n")  # leave=False: the last write blanks the line

def test_ecg_run_summary(ecg_run, small_pattern, cfg):
    assert len(ecg_run.machined["j"]) == len(small_pattern)
    assert ecg_run.metrics["machining"] == "greedy"
    assert ecg_run.steps["tool_error"].max() < 1e-4  # fast stage settles within a tick
    assert ecg_run.steps["excess_vel_tp"].max() <= 0 and ecg_run.steps["excess_acc_tp"].max() <= 0
    # the logged maxima are of the quantity named: the speed within its limit, the fast stage within its stroke
    assert 0 < ecg_run.steps["vel_max_tp"].max() <= max(-cfg.limits.velocity[0], cfg.limits.velocity[1])
    assert 0 < ecg_run.steps["fast_max"].max() <= cfg.stroke.delta * (1 + 1e-12)  # a convex mix of commands within it, to rounding
    assert np.all(np.diff(ecg_run.machined["t"]) > 0)


class Recorder(Controller):
    """Wraps a controller and keeps its decisions (what it planned and predicted at every step)."""

    kind = "recorder-test"
    Params = Replay.Params

    def __init__(self, inner):
        self.inner, self.decisions = inner, []

    def reset(self, problem):
        self.inner.reset(problem)

    def step(self, obs):
        self.decisions.append(self.inner.step(obs))
        return self.decisions[-1]


@pytest.fixture(scope="module")
def planned_cfg(cfg):
    return dataclasses.replace(cfg, simulation=dataclasses.replace(cfg.simulation, machining="planned"))


@pytest.fixture(scope="module", params=["ecg", "ecg_track", pytest.param("mpc", marks=pytest.mark.slow)])
def planned_run(request, planned_cfg, resources, small_pattern, small_reference):
    from dualstage.controllers import make

    spec = planned_cfg.controllers[request.param]
    rec = Recorder(make(request.param, spec.kind, spec.params, planned_cfg, resources))
    return simulate(rec, small_pattern, small_reference, planned_cfg), rec.decisions


def test_planned_machining_keeps_the_controllers_guarantee(planned_cfg, planned_run, small_pattern):
    """In planned mode nothing holds by construction: each interval machines what the controller planned,
    wherever the slow stage is. What the controller guarantees is then checked: every planned point within
    delta of the predicted and of the true slow-stage position at both ends of its interval, within delta of
    the true position (independent re-simulation on the T_f grid) at its tick, and the clip never engaged."""
    run, decisions = planned_run
    delta = planned_cfg.stroke.delta
    assert run.machining == "planned"
    check_on_fine_grid(planned_cfg, run, small_pattern)
    assert run.steps["violations"].sum() == 0 and run.steps["clipped"].sum() == 0
    j = np.r_[run.steps["j"], len(small_pattern)]
    true_pos = np.column_stack([run.steps["yx"], run.steps["yy"]])
    planned_total = 0
    for k, d in enumerate(decisions):
        assert d.planned[0] == j[k]
        lo, hi = d.planned[0], min(d.planned[1], d.planned[0] + planned_cfg.timing.M)
        assert j[k + 1] - j[k] == hi - lo  # exactly what was planned
        planned_total += hi - lo
        pts = small_pattern[lo:hi]
        for end in (0, 1):
            assert np.all(np.abs(pts - d.predicted[:, end]) <= delta)
        if k + 1 < len(true_pos):
            for end in (k, k + 1):
                assert np.all(np.abs(pts - true_pos[end]) <= delta)
    assert planned_total == len(small_pattern)


def test_planned_violations_are_counted_not_deferred(planned_cfg, small_pattern, small_reference):
    """A controller that plans points it never goes near: they are machined on schedule and counted."""

    class Liar(Replay):
        def step(self, obs):
            return Decision(command=small_reference[0], status="optimal", planned=np.array([obs.j, obs.j + 5]))

    run = simulate(Liar([small_reference[0]]), small_pattern, small_reference, planned_cfg)
    far = np.abs(small_pattern - small_reference[0]).max(axis=1) > planned_cfg.stroke.delta
    assert len(run.machined["j"]) == len(small_pattern)  # five a step, whatever the reach
    assert run.steps["violations"].sum() == far.sum() > 0
    assert run.steps["clipped"].sum() == far.sum()


def test_after_the_last_point_the_fast_stage_stays_at_it():
    """Once every point is machined the fast stage keeps its command towards the last point (c_J - y_s, within the
    stroke), the first-order lag y_f <- lag y_f + (1 - lag) u tick by tick. The pattern is a view into a longer
    array whose next rows are far away, so a command that read past the last point would be seen (the compiled
    rule does not check its indexes)."""
    M, lag, delta = 8, 0.5, 0.045
    buffer = np.array([[0.001, 0.0], [0.002, 0.0], [1.0, 1.0], [1.0, 1.0]])
    points = buffer[:2]
    pos = np.zeros((M + 1, 2))
    yf = np.zeros(2)
    j, ticks, _, fast_max, *_ = machine(pos, points, 0, delta, yf, lag, GREEDY)
    assert j == 2 and list(ticks) == [1, 2]
    want = np.zeros(2)
    for u in [points[0], *[points[1]] * (M - 1)]:  # tick 1 towards c_1, then towards c_2 = c_J to the end
        want = lag * want + (1 - lag) * u
    np.testing.assert_allclose(yf, want, rtol=0, atol=1e-15)
    assert fast_max == pytest.approx(want[0], abs=1e-15)


def test_excess_is_the_largest_violation_per_output_over_ticks_and_axes():
    """Per output (position, velocity, acceleration): the largest of z - hi and lo - z over every tick and both axes."""
    z = np.random.default_rng(7).normal(size=(6, 2, 3))
    lo, hi = np.array([-0.5, -1.0, -2.0]), np.array([0.4, 0.9, 1.5])
    got = excess(z, lo, hi, "tf")
    assert [name for name, _ in got] == [f"excess_{q}_tf" for q in OUTPUTS]
    for i, (_, value) in enumerate(got):
        assert value == max(max(z[k, a, i] - hi[i], lo[i] - z[k, a, i]) for k in range(6) for a in range(2))


def test_machining_nothing_reports_no_tool_error_and_strokes_are_per_axis():
    """A step that machines no point has a tool error of 0 (not a leftover); the strokes are (count, 2), one column an axis."""
    pos = np.zeros((5, 2))
    _, ticks, strokes, _, tool_error, _, _ = machine(pos, np.array([[1.0, 1.0]]), 0, 0.045, np.zeros(2), 0.5, GREEDY)
    assert len(ticks) == 0 and strokes.shape == (0, 2) and tool_error == 0.0
    _, ticks, strokes, _, tool_error, _, _ = machine(pos, np.array([[0.01, -0.02], [0.0, 0.03]]), 0, 0.045, np.zeros(2), 0.5, GREEDY)
    np.testing.assert_array_equal(strokes, [[0.01, -0.02], [0.0, 0.03]])  # c_j - y_s per axis, y_s = 0
    j, ticks, _, fast_max, tool_error, _, _ = machine(np.zeros((1, 2)), np.zeros((1, 2)), 0, 0.045, np.zeros(2), 0.5, GREEDY)
    assert j == 0 and len(ticks) == 0 and fast_max == 0.0 and tool_error == 0.0  # no tick at all: maxima over nothing are 0
    j, ticks, *_ = machine(np.zeros((11, 2)), np.zeros((12, 2)), 0, 0.045, np.zeros(2), 0.5, 10)  # 10 planned of 10 ticks
    assert j == 10 and list(ticks) == list(range(1, 11))  # the default schedule: one a tick, to the last


def test_path_lengths_are_per_axis(cfg, small_reference):
    """path_x and path_y are each axis's own travel on the T_f grid: a run that moves x only has path_y 0."""
    start = small_reference[0]
    target = start + np.array([0.002, 0.0])
    short = dataclasses.replace(cfg, simulation=dataclasses.replace(cfg.simulation, time_limit_s=20 * cfg.timing.Ts))
    run = simulate(Replay([target]), np.array([target + 1.0]), small_reference, short)  # a point never in reach
    assert run.steps["path_y"].sum() <= 1e-9  # rounding only (the y state at rest drifts by ~1e-15 a tick)
    assert 0.0019 < run.steps["path_x"].sum() < 0.0021  # 2 mm, with at most a small overshoot


def test_a_point_exactly_delta_away_is_within_the_stroke():
    """The stroke is closed (eq. 11: |c_j - y_s| <= delta on each axis): a point exactly delta away on x, on y or both is machined."""
    delta = 0.045
    for point in ([delta, 0.0], [0.0, -delta], [delta, delta]):
        j, ticks, _, _, _, violations, _ = machine(np.zeros((3, 2)), np.array([point]), 0, delta, np.zeros(2), 0.0, GREEDY)
        assert j == 1 and list(ticks) == [1] and violations == 0
        j, ticks, _, _, _, violations, _ = machine(np.zeros((3, 2)), np.array([point]), 0, delta, np.zeros(2), 0.0, 1)
        assert j == 1 and violations == 0  # planned: machined on tick 1, in reach


def test_a_plan_ending_before_the_next_point_machines_nothing(cfg, planned_cfg, small_pattern, small_reference):
    """In planned mode a plan whose end is before the next point (j_end < j) is a count of 0, not greedy machining:
    the same controller, in reach of the first point, machines it in greedy mode and nothing in planned mode."""

    class Behind(Replay):
        def step(self, obs):
            return Decision(command=small_reference[0], status="optimal", planned=np.array([obs.j, obs.j - 1]))

    for base, want_any in ((planned_cfg, False), (cfg, True)):
        short = dataclasses.replace(base, simulation=dataclasses.replace(base.simulation, time_limit_s=5 * base.timing.Ts))
        run = simulate(Behind([small_reference[0]]), small_pattern, small_reference, short)
        assert (len(run.machined["j"]) > 0) == want_any


def test_the_controller_measures_the_state_with_the_configured_noise(cfg, small_pattern, small_reference):
    """simulation.noise: the controller sees the true state plus Gaussian noise of the configured std, per state."""
    sim = cfg.simulation
    noise = dataclasses.replace(sim.noise, position=1e-5, velocity=0.0, seed=3)
    noisy = dataclasses.replace(cfg, simulation=dataclasses.replace(sim, noise=noise, time_limit_s=200 * cfg.timing.Ts))
    seen = []

    class Watch(Replay):
        def step(self, obs):
            seen.append(obs.x.copy())
            return super().step(obs)

    run = simulate(Watch([small_reference[0]]), np.array([small_reference[0] + 1.0]), small_reference, noisy)
    measured = np.array(seen)  # (steps, 2 axes, states)
    error = measured[:, :, 0] - np.column_stack([run.steps["yx"], run.steps["yy"]])
    assert 0.8e-5 < error.std() < 1.2e-5 and abs(error.mean()) < 0.3e-5  # 400 draws: the std within ~7 % (3 sigma)
    # seeded: the first step's error is the generator's first draw (both axes, both states) times the std
    np.testing.assert_allclose(error[0], np.random.default_rng(3).normal(size=(2, 2))[:, 0] * 1e-5, rtol=1e-9, atol=1e-15)
    assert np.abs(measured[:, :, 1]).max() < 1e-9  # no velocity noise: at rest (held), to rounding


def test_the_fine_grid_maxima_are_of_velocity_and_acceleration(cfg, ecg_run):
    """vel_max_tf and acc_max_tf are the largest |velocity| and |acceleration| on the T_f grid: every T_p instant is within
    T_f / 2 of a tick, so the fine grid's maximum is at least the T_p instants' less what changes in T_f / 2."""
    steps, Tf = ecg_run.steps, cfg.timing.Tf
    a_max = max(-cfg.limits.acceleration[0], cfg.limits.acceleration[1])
    assert np.all(steps["vel_max_tf"] >= steps["vel_max_tp"] - a_max * Tf / 2)
    assert np.all(steps["vel_max_tf"] <= max(-cfg.limits.velocity[0], cfg.limits.velocity[1]) * (1 + 1e-9))
    assert np.all(steps["acc_max_tf"] <= a_max * (1 + 1e-9))
    # the acceleration moves little in T_f / 2 (T_f = T_s / 500): a thousandth of its range is ample
    assert np.all(steps["acc_max_tf"] >= steps["acc_max_tp"] - 1e-3 * a_max)


def test_the_run_starts_at_rest_at_the_first_reference_point(cfg):
    """initial_state: each axis at rest at c-hat_1 (position, zero velocity), not at a later reference point."""
    reference = np.array([[0.01, -0.02], [0.03, 0.04], [0.05, 0.06]])
    np.testing.assert_array_equal(initial_state(reference), [[0.01, 0.0], [-0.02, 0.0]])
    np.testing.assert_array_equal(initial_state(reference, cfg)[:, 0], reference[0])
    # a model of another order (the resonant example, fourth order): each axis at rest in its own model's state,
    # dx/dt = A x + B u = 0 for the held command u = c-hat_1, with output c-hat_1
    from dualstage.config import load_config
    from dualstage.plant import axis_models

    resonant = load_config("config/examples/resonant_stage.yaml")
    X = initial_state(reference, resonant)
    for a, model in enumerate(axis_models(resonant)):
        sys = slow_stage(model)
        x = X[a, : sys.nstates]
        np.testing.assert_allclose(np.asarray(sys.A) @ x + np.asarray(sys.B)[:, 0] * reference[0, a], 0.0, atol=1e-9)
        assert np.asarray(sys.C)[0] @ x == pytest.approx(reference[0, a], abs=1e-12)


def test_an_empty_schedule_of_ticks_plans_nothing():
    """A plan of no points comes with no ticks: accepted (nothing machined), not an index error."""
    pos = np.column_stack([np.linspace(0.0, 0.01, 11), np.zeros(11)])
    j, ticks, *_ = machine(pos, np.zeros((3, 2)), 1, 0.045, np.zeros(2), 0.0, 0, np.array([], dtype=np.int64))
    assert j == 1 and len(ticks) == 0


def test_the_logged_solve_time_is_the_controllers_step(cfg, small_pattern, small_reference):
    """solve_s is how long controller.step took (here a step that sleeps 5 ms), not a clock reading."""
    import time

    class Slow(Replay):
        def step(self, obs):
            time.sleep(0.005)
            return super().step(obs)

    short = dataclasses.replace(cfg, simulation=dataclasses.replace(cfg.simulation, time_limit_s=2 * cfg.timing.Ts))
    run = simulate(Slow([small_reference[0]]), np.array([small_reference[0] + 1.0]), small_reference, short)
    assert np.all((run.steps["solve_s"] >= 0.005) & (run.steps["solve_s"] < 5.0))


def test_the_prediction_instant_maxima_cover_the_logged_samples(cfg, ecg_run):
    """vel_max_tp and acc_max_tp are the largest |velocity| and |acceleration| at a step's T_p instants: at least those of
    the samples logged at its instants 0..N-1 (the left limit at instant N may add to them)."""
    N, samples, steps = cfg.timing.N, ecg_run.samples, ecg_run.steps
    for q, column in (("vel", "yd"), ("acc", "ydd")):
        logged = np.maximum(np.abs(np.asarray(samples[f"{column}x"])), np.abs(np.asarray(samples[f"{column}y"]))).reshape(-1, N).max(axis=1)
        assert np.all(steps[f"{q}_max_tp"] >= logged)


def test_the_progress_bar_counts_the_points_machined(cfg, small_pattern, small_reference, monkeypatch):
    """With ``progress`` the bar advances by the points each step machined: it ends at the number machined."""
    import tqdm

    counted = []

    class Bar:
        def __init__(self, total, **kwargs):
            assert total == len(small_pattern)

        def update(self, n):
            counted.append(n)

        def close(self):
            pass

    monkeypatch.setattr(tqdm, "tqdm", Bar)
    short = dataclasses.replace(cfg, simulation=dataclasses.replace(cfg.simulation, time_limit_s=20 * cfg.timing.Ts))
    run = simulate(Replay([small_reference[0]]), small_pattern, small_reference, short, progress=True)
    assert len(counted) == len(run.steps["k"]) and sum(counted) == len(run.machined["j"]) > 0


def test_planned_points_are_machined_at_the_controllers_ticks(planned_cfg, small_pattern, small_reference):
    """In planned mode the points are machined at the ticks the decision names (Decision.ticks, here 3 and M), not one
    per tick from tick 1."""
    M, Tf = planned_cfg.timing.M, planned_cfg.timing.Tf

    class Scheduled(Replay):
        def step(self, obs):
            return Decision(command=small_reference[0], status="optimal", planned=np.array([obs.j, obs.j + 2]), ticks=np.array([3, M]))

    short = dataclasses.replace(planned_cfg, simulation=dataclasses.replace(planned_cfg.simulation, time_limit_s=2 * planned_cfg.timing.Ts))
    run = simulate(Scheduled([small_reference[0]]), small_pattern, small_reference, short)
    steps = len(run.steps["k"])
    assert steps == 3 and len(small_pattern) > 2 * steps
    np.testing.assert_allclose(run.machined["t"], ((np.arange(steps)[:, None] * M + [3, M]) * Tf).ravel(), rtol=1e-12)


def test_the_step_and_point_columns_are_integers(ecg_run):
    """steps["k"] and steps["j"] are int64 (indices, written as such to the run's files), the other columns float."""
    assert ecg_run.steps["k"].dtype == np.int64 and ecg_run.steps["j"].dtype == np.int64
    assert ecg_run.steps["t"].dtype == np.float64


@pytest.mark.slow
def test_compiled_kernels_stay_in_bounds(tmp_path, cfg, small_pattern, resources):
    """numba does not check indexes: a kernel reading past an array (e.g. a fast-stage buffer one entry short) runs
    on undefined memory and can pass every other test. A run with bounds checking on (NUMBA_BOUNDSCHECK, compiled
    afresh into its own cache) fails with an IndexError instead; it must complete and machine every point."""
    import os
    import subprocess
    import sys

    from dualstage import sets
    from dualstage.patterns import write_csv

    pattern, set_file = tmp_path / "p.csv", tmp_path / "set.npz"
    write_csv(pattern, small_pattern[:60])
    sets.save(resources.admissible_set(cfg.governor.nbar), set_file)
    env = {**os.environ, "NUMBA_BOUNDSCHECK": "1", "NUMBA_CACHE_DIR": str(tmp_path / "numba")}
    args = ["run", "--pattern", str(pattern), "--controller", "ecg", "--out", str(tmp_path / "r"), "--no-recording", "--set-file", str(set_file)]
    r = subprocess.run([sys.executable, "-m", "dualstage", *args], capture_output=True, text=True, env=env)
    assert r.returncode == 0, r.stderr[-2000:]
    assert "machined 60/60 points" in r.stdout, r.stdout
