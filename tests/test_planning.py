"""The shared planner: the row successors used for the shifted warm start, and what they buy."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from dualstage.controllers import make
from dualstage.controllers.planning import row_successors
from dualstage.sets import prediction_model
from dualstage.simulate import simulate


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
    # row j's residual later is row i's now times a positive scale (unit rows): the same for every (x, w)
    ratios = np.array(ratios)
    assert np.all(ratios > 0)
    np.testing.assert_allclose(ratios, np.broadcast_to(ratios[0], ratios.shape), rtol=1e-6)
    # the boxes: y(t_k+l) becomes y(t_k+1 + l-1)
    assert np.array_equal(succ[m + 1 :], np.arange(m, m + len(pm.pos_w) - 1))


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

    def checked_prepare(first, plan, x, last, arrays, points, c_hat, j, reach, half, M, after):
        out = prepare(first, plan, x, last, arrays, points, c_hat, j, reach, half, M, after)
        shifted, J, r, box_lo, box_hi = out[:5]
        pm = ctrl.plan_model
        Y = np.array([np.r_[x[a, 0], pm.pos_x @ x[a] + pm.pos_w @ shifted[a]] for a in range(2)])
        want = g.targets(points, c_hat, j, Y, rule, after)
        np.testing.assert_array_equal(J, want.J)
        np.testing.assert_array_equal(r, want.r)
        np.testing.assert_array_equal(box_lo, want.box_lo)
        np.testing.assert_array_equal(box_hi, want.box_hi)
        if spec.kind != "mpc" and not first:
            np.testing.assert_allclose(shifted, np.array([g.shift(w) for w in plan]), atol=0)
        checked.append(after)
        return out

    ctrl.g = type("Checked", (), {k: staticmethod(getattr(g, k)) for k in ("excess", "finish", "choose", "worst")})()
    ctrl.g.prepare = checked_prepare
    simulate(ctrl, small_pattern, small_reference, short)
    assert len(checked) > 30 and set(checked) == {getattr(spec.params, "eq21", "machined_by") == "interval_end"}
