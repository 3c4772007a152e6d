"""The two-time-scale simulator, checked against an independent re-simulation on the T_f grid."""

from __future__ import annotations

import numpy as np
import scipy.linalg

from dualstage.controllers.base import Controller, Decision
from dualstage.plant import slow_stage
from dualstage.simulate import TickModel, machine, simulate


def exact_step(cfg, dt):
    sys = slow_stage(cfg.plant.slow)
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


def test_machining_rule():
    """At most one point per tick, in order, only within delta on both axes."""
    pos = np.column_stack([np.linspace(0.0, 0.01, 11), np.zeros(11)])  # 10 ticks
    points = np.array([[0.0, 0.0], [0.0, 0.0], [0.05, 0.0], [0.0, 0.03]])
    yf = np.zeros(2)
    j, ticks, strokes, fast_max, _ = machine(pos, points, 0, 0.045, yf, 0.0)
    assert j == 4 and list(ticks) == [1, 2, 6, 7]  # point 2 (x = 0.05) enters the stroke at tick 6 (x = 0.006; at 0.005 it is a rounding error short)
    assert np.all(strokes <= 0.045)
    assert fast_max <= 0.045 + 1e-15  # the fast stage never leaves its stroke
    j, ticks, _, _, _ = machine(pos, points, 3, 0.029, np.zeros(2), 0.0)
    assert j == 3 and len(ticks) == 0  # y = 0.03 is outside a stroke of 0.029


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
    """Re-simulate the logged commands independently on the T_f grid (matrix exponential, both axes):

    positions match the log at every t_k, velocity and acceleration stay within Y at every tick, and
    every machined point is within delta of the true slow-stage position at its machining tick.
    """
    small_pattern = pattern
    steps, machined = run.steps, run.machined
    A, B, C, D = exact_step(cfg, cfg.timing.Tf)
    M, Tf = cfg.timing.M, cfg.timing.Tf
    X = np.array([[small_pattern[0, 0], 0.0], [small_pattern[0, 1], 0.0]])
    X[:, 0] = [steps["yx"][0], steps["yy"][0]]
    lo, hi = cfg.limits.z_lo, cfg.limits.z_hi
    tick_pos = []
    worst = -np.inf
    for k in range(len(steps["k"])):
        np.testing.assert_allclose(X[:, 0], [steps["yx"][k], steps["yy"][k]], atol=1e-12)
        v = np.array([steps["vx"][k], steps["vy"][k]])
        for m in range(M):
            z = X @ C.T + v[:, None] * D
            worst = max(worst, np.max(np.maximum(z - hi, lo - z)))
            X = X @ A.T + v[:, None] * B
            tick_pos.append(X[:, 0].copy())
        z = X @ C.T + v[:, None] * D  # left limit at t_k+1
        worst = max(worst, np.max(np.maximum(z - hi, lo - z)))
    assert worst <= 0.0, f"constraint exceeded by {worst} on the T_f grid"
    tick_pos = np.array(tick_pos)
    ticks = np.round(machined["t"] / Tf).astype(int) - 1
    gap = np.abs(small_pattern[machined["j"]] - tick_pos[ticks]).max()
    assert gap <= cfg.stroke.delta
    assert len(np.unique(ticks)) == len(ticks)  # one point per tick
    assert np.array_equal(machined["j"], np.arange(len(small_pattern)))  # all, in order


def test_time_limit_reports_incomplete(cfg, small_pattern, small_reference):
    """A controller that never moves machines what is in reach and stops at the time limit."""
    import dataclasses

    short = dataclasses.replace(cfg, simulation=dataclasses.replace(cfg.simulation, time_limit_s=1.0))
    run = simulate(Replay([small_reference[0]]), small_pattern, small_reference, short)
    assert len(run.steps["k"]) == int(1.0 / cfg.timing.Ts) + 1
    assert 0 < len(run.machined["j"]) < len(small_pattern)


def test_ecg_run_summary(ecg_run, small_pattern, cfg):
    assert len(ecg_run.machined["j"]) == len(small_pattern)
    assert ecg_run.steps["fast_max"].max() <= cfg.stroke.delta + 1e-15
    assert ecg_run.steps["stroke_max"].max() <= cfg.stroke.delta
    assert ecg_run.steps["tool_error"].max() < 1e-4  # fast stage settles within a tick
    assert ecg_run.steps["excess_vel_tp"].max() <= 0 and ecg_run.steps["excess_acc_tp"].max() <= 0
    assert np.all(np.diff(ecg_run.machined["t"]) > 0)
