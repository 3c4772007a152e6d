"""The shared planner: the row successors used for the shifted warm start, what they buy, and planned machining."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from dualstage.controllers import REGISTRY, make
from dualstage.controllers.planning import PlanningController, row_successors
from dualstage import sets
from dualstage.sets import prediction_model
from dualstage.simulate import simulate


@pytest.mark.slow
@pytest.mark.parametrize("name", ["ecg_track", pytest.param("mpc", marks=pytest.mark.slow)])
def test_successor_is_the_same_constraint_one_step_later(name, cfg, resources):
    """For every matched row pair (i, j): row j at the next step, after applying the plan for T_s, is row i now."""
    spec = cfg.controllers[name]
    ctrl = make(name, spec.kind, spec.params, cfg, resources)
    pm = ctrl.plan_model
    succ = row_successors(pm, cfg)
    m = len(pm.b)
    matched = np.flatnonzero(succ[:m] >= 0)
    assert len(matched) > 0.5 * m
    model = prediction_model(cfg)
    rng = np.random.default_rng(0)
    n = pm.Ax.shape[1]
    j = succ[matched]
    ratios = []
    for _ in range(4):
        x, w = rng.normal(size=n), rng.normal(size=pm.Aw.shape[1])
        x_next = x.copy()
        for _ in range(cfg.timing.N):  # apply the plan's first command for T_s
            x_next = model.A @ x_next + model.B[:, 0] * (pm.command @ w)
        now = pm.Ax @ x + pm.Aw @ w - pm.b
        later = pm.Ax @ x_next + pm.Aw @ (pm.shift @ w) - pm.b
        ratios.append(later[j] / now[matched])
        # the boxes: the position at box instant i after t_k is the one at instant i - stride after t_k+1
        box_now, box_later = pm.box_x @ x + pm.box_w @ w, pm.box_x @ x_next + pm.box_w @ (pm.shift @ w)
        has = np.flatnonzero(succ[m:] >= 0)
        np.testing.assert_allclose(box_later[succ[m + has] - m], box_now[has], rtol=1e-9, atol=1e-9)
    # row j's residual later is row i's now times a positive scale (unit rows): the same for every (x, w)
    ratios = np.array(ratios)
    assert np.all(ratios > 0)
    np.testing.assert_allclose(ratios, np.broadcast_to(ratios[0], ratios.shape), rtol=1e-6)
    stride = len(pm.box_w) // len(pm.pos_w)
    assert stride == sets.box_points(cfg) * cfg.timing.N > cfg.timing.N  # the default boxes hold inside the T_p intervals too
    assert np.array_equal(succ[m + stride :], np.arange(m, m + len(pm.box_w) - stride))


def test_shifted_warm_start_needs_fewer_iterations(cfg, resources, small_pattern, small_reference):
    """The same run (same optima, same machining) takes fewer DAQP iterations from the shifted active set."""
    short = dataclasses.replace(cfg, simulation=dataclasses.replace(cfg.simulation, time_limit_s=60 * cfg.timing.Ts))
    spec = cfg.controllers["ecg_track"]
    counts, times = {}, {}
    for shifted in (True, False):
        ctrl = make("ecg_track", spec.kind, spec.params, short, resources)
        if not shifted:
            for qp in ctrl.qps:
                qp.successor = None
        iterations = []
        for qp in ctrl.qps:
            solve = qp.qp.solve

            def counted(solve=solve):
                out = solve()
                iterations.append(out[3]["iterations"])
                return out

            qp.qp = type("Counted", (), {"solve": staticmethod(counted), "update": qp.qp.update})()
        run = simulate(ctrl, small_pattern, small_reference, short)
        counts[shifted], times[shifted] = sum(iterations), run.machined["t"]
    np.testing.assert_allclose(times[True], times[False])
    assert counts[True] < 0.5 * counts[False]


@pytest.mark.parametrize("name", ["ecg", "ecg_eq21_interval_end", "ecg_track", pytest.param("mpc", marks=pytest.mark.slow)])
def test_compiled_step_matches_the_python_path(name, cfg, resources, small_pattern, small_reference):
    """On every step of a run: the compiled kernel's indexes, eq. (21) in the controller's reading and boxes are
    governor.targets' from the same predicted positions, and its shift is the register's (governor.shift)."""
    from dualstage import governor as g

    short = dataclasses.replace(cfg, simulation=dataclasses.replace(cfg.simulation, time_limit_s=40 * cfg.timing.Ts))
    spec = cfg.controllers[name]
    ctrl = make(name, spec.kind, spec.params, short, resources)
    rule = g.StrokeRule.from_config(cfg)
    prepare, checked = g.prepare, []

    def checked_prepare(first, plan, x, last, arrays, points, c_hat, j, reach, half, M, stride, after, buffers, hold, last_J):
        J = prepare(first, plan, x, last, arrays, points, c_hat, j, reach, half, M, stride, after, buffers, hold, last_J)
        shifted, _, r, box_lo, box_hi, lower, upper, f = buffers
        pm = ctrl.plan_model
        Y = np.array([np.r_[x[a, 0], pm.box_x @ x[a] + pm.box_w @ shifted[a]] for a in range(2)])
        want = g.targets(points, c_hat, j, Y, rule, after, last_J)
        np.testing.assert_array_equal(J, want.J)
        np.testing.assert_array_equal(r, want.r)
        np.testing.assert_array_equal(box_lo, want.box_lo)
        np.testing.assert_array_equal(box_hi, want.box_hi)
        np.testing.assert_array_equal(shifted, plan if first else plan @ pm.shift.T)
        if spec.kind != "mpc" and not first:
            np.testing.assert_allclose(shifted, np.array([g.shift(w) for w in plan]), atol=0)
        for a in range(2):  # the QP's data: f = F_x x + F_r r + f_last v_(k-1), bounds b - A_x x and the boxes
            np.testing.assert_allclose(f[a], pm.Fx @ x[a] + pm.Fr @ r[a] + pm.f_last * last[a], rtol=1e-12, atol=1e-12)
            offset = pm.box_x @ x[a]
            np.testing.assert_allclose(upper[a], np.r_[pm.b - pm.Ax @ x[a], box_hi[a] - offset], rtol=0, atol=1e-12)
            np.testing.assert_allclose(lower[a, len(pm.b) :], box_lo[a] - offset, rtol=0, atol=1e-12)
            assert np.all(lower[a, : len(pm.b)] == -g.INFINITE)
        checked.append(after)
        return J

    ctrl.g = type("Checked", (), {k: staticmethod(getattr(g, k)) for k in ("excess", "finish", "choose", "worst")})()
    ctrl.g.prepare = checked_prepare
    simulate(ctrl, small_pattern, small_reference, short)
    assert len(checked) > 30 and set(checked) == {getattr(spec.params, "eq21", "machined_by") == "interval_end"}


def planning_controllers():
    from dualstage.config import load_config

    return [name for name, c in load_config().controllers.items() if issubclass(REGISTRY[c.kind], PlanningController)]


@pytest.fixture(scope="module")
def turning_raster(cfg):
    """Two raster rows of 120 holes: the slow stage turns round at the row ends, inside a T_s interval (where
    boxes at the T_s instants only let the MPC plan a point it then left behind)."""
    from dualstage.patterns import make_pattern
    from dualstage.reference import minimal_motion_reference

    pts = make_pattern("turning", "raster", {**cfg.patterns["raster"].params, "rows": 2, "columns": 120}, cfg.reference_range)
    return pts, minimal_motion_reference(pts, cfg.stroke.delta - cfg.stroke.eps)


@pytest.mark.slow
@pytest.mark.parametrize("name", planning_controllers())
def test_planned_machining_without_violations(name, cfg, resources, turning_raster):
    """Every planning controller, machining exactly what it planned: every point, zero stroke violations, the
    clip never engaged, every limit kept on the T_f grid (independent re-simulation), each planned point within
    delta - margin (to tolerances.verify) of the true slow-stage position at its tick."""
    from test_simulate import check_on_fine_grid

    planned = dataclasses.replace(cfg, simulation=dataclasses.replace(cfg.simulation, machining="planned"))
    pts, ref = turning_raster
    spec = cfg.controllers[name]
    run = simulate(make(name, spec.kind, spec.params, planned, resources), pts, ref, planned)
    assert run.machining == "planned" and len(run.machined["j"]) == len(pts)
    assert run.steps["violations"].sum() == 0 and run.steps["clipped"].sum() == 0
    check_on_fine_grid(planned, run, pts)
    stroke = np.abs(np.column_stack([run.machined["ex"], run.machined["ey"]])).max()
    # the boxes are exact (sets.box_chord_bound is 0 with the hull), so a plan meets them to the tolerance it is
    # verified to; the box margin (1e-4 m) keeps that far inside the stroke
    assert stroke <= cfg.stroke.delta - cfg.tolerances.stroke_box_margin + cfg.tolerances.verify
