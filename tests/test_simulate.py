"""The two-time-scale simulator, checked against an independent re-simulation on the T_f grid."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import scipy.linalg

from dualstage.controllers.base import Controller, Decision
from dualstage.plant import slow_stage
from dualstage.simulate import GREEDY, TickModel, machine, simulate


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
