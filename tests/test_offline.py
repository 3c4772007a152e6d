"""The offline planner: a schedule of the whole pattern and its commands, checked independently."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from dualstage.controllers import make
from dualstage.controllers.base import Problem
from dualstage.controllers.offline import Params, Planner, split, stroke_boxes
from dualstage.metrics import lower_bound
from dualstage.simulate import TickModel, initial_state, simulate
from test_simulate import check_on_fine_grid


@pytest.fixture(scope="module")
def planned_cfg(cfg):
    return dataclasses.replace(cfg, simulation=dataclasses.replace(cfg.simulation, machining="planned"))


@pytest.fixture(scope="module")
def offline(planned_cfg, resources, small_pattern, small_reference):
    spec = planned_cfg.controllers["offline"]
    ctrl = make("offline", spec.kind, spec.params, planned_cfg, resources)
    run = simulate(ctrl, small_pattern, small_reference, planned_cfg)
    return ctrl, run


def test_split_and_boxes():
    J = np.array([0, 4, 5, 9])
    np.testing.assert_array_equal(split(J, np.array([0, 1])), [0, 2, 4, 4, 5, 5, 9])  # halves; the lone point 4 gets empties around it
    pts = np.array([[0.0, 1.0], [0.2, 0.5], [0.1, 0.7], [0.3, 0.3]])
    lo, hi = stroke_boxes(pts, np.array([1, 3, 3, 4]), 0.5)  # a window starting at point 1, an empty interval
    np.testing.assert_allclose(lo, [[-0.3, 0.2], [-np.inf, -np.inf], [-0.2, -0.2]])
    np.testing.assert_allclose(hi, [[0.6, 1.0], [np.inf, np.inf], [0.8, 0.8]])


@pytest.mark.slow
def test_plan_machines_everything_within_the_limits(planned_cfg, offline, small_pattern):
    """Planned machining of the plan: every point, in its interval, on the T_f grid within Y, no violation, no clip."""
    _, run = offline
    assert run.machining == "planned"
    check_on_fine_grid(planned_cfg, run, small_pattern)
    assert run.steps["violations"].sum() == 0 and run.steps["clipped"].sum() == 0


@pytest.mark.slow
def test_plan_checked_by_exact_resimulation(planned_cfg, offline, small_pattern):
    """The LP's answer against a second model: the exact T_f response of its commands. The predicted boundary
    states match, and every point of an interval is within the stroke box of the slow stage at *every* tick of
    its interval (what the inter-sample bound a T_p^2/8 promises), not only where it is machined."""
    ctrl, _ = offline
    plan = ctrl.result
    tick = TickModel(planned_cfg)
    X = plan.x[:, 0].copy()
    worst = 0.0
    for k in range(plan.u.shape[1]):
        states = tick.ticks(X, plan.u[:, k])
        pts = small_pattern[plan.J[k] : plan.J[k + 1]]
        if len(pts):
            gap = np.abs(pts[:, None, :] - states[None, :, :, 0]).max()
            worst = max(worst, gap)
        X = states[-1]
        np.testing.assert_allclose(X, plan.x[:, k + 1], atol=1e-9)
    assert worst <= planned_cfg.box_half_width


@pytest.mark.slow
def test_plan_is_bounded_below_and_compression_helps(planned_cfg, resources, offline, small_pattern, small_reference):
    ctrl, run = offline
    cfg = planned_cfg
    b = lower_bound(small_pattern, small_pattern[0], cfg.stroke.delta, cfg.limits.velocity, cfg.limits.acceleration, cfg.timing.Tf)
    t = run.machined["t"][-1]
    assert b["lower_bound_stops_s"] <= t
    grown = Planner(cfg, [resources.admissible_set(0)] * 2, Params(compress=False)).plan(small_pattern, initial_state(small_reference))
    assert ctrl.result.u.shape[1] < 0.9 * grown.u.shape[1]  # compression removes at least a tenth of the intervals
    assert ctrl.result.rounds["final"] == 1
    plan = ctrl.result
    ctrl.reset(Problem(points=small_pattern, reference=small_reference, x0=initial_state(small_reference)))
    assert ctrl.result is plan  # the same problem again: not planned again


def test_bad_params():
    with pytest.raises(ValueError, match="max_rounds"):
        Params(max_rounds=0)
    with pytest.raises(ValueError, match="window"):
        Params(window=-1)


@pytest.mark.slow
def test_warm_start_is_never_slower_than_the_planners(planned_cfg, resources, offline, small_pattern, small_reference):
    """Warm-started from the tracking ECG's planned schedule, the plan is at least as fast as every planning
    controller machining what it plans (their runs: planned mode, the same pattern)."""
    from test_planning import planning_controllers

    ctrl, run = offline
    assert ctrl.params.warm_start == "ecg_track"
    times = {}
    for name in planning_controllers():
        spec = planned_cfg.controllers[name]
        times[name] = simulate(make(name, spec.kind, spec.params, planned_cfg, resources), small_pattern, small_reference, planned_cfg).machined["t"][-1]
    assert run.machined["t"][-1] <= min(times.values()) + 1e-9, times


@pytest.mark.slow
def test_a_model_re_solved_with_new_bounds_agrees_with_a_fresh_one(planned_cfg, resources, offline, small_pattern):
    """The kept HiGHS model of a K, hot-started from another schedule's basis, gives the same least slack (the L1
    objective is unique, its argmin need not be) as a new model, for a feasible and an infeasible schedule."""
    ctrl, _ = offline
    plan = ctrl.result
    J = plan.J[:13]  # a window of 12 intervals, from the plan's start to its state at t_12
    squeezed = np.r_[J[0], J[np.minimum(np.arange(4, 15), 12)], J[-1]]  # every point three intervals earlier

    def window(lp, schedule):
        lo, hi = stroke_boxes(small_pattern, schedule, Planner(planned_cfg, [resources.admissible_set(0, a) for a in range(2)], Params()).half)
        return lp.solve(plan.x[0, 0], schedule, lo[:, 0], hi[:, 0], plan.x[0, 12])

    kept = Planner(planned_cfg, [resources.admissible_set(0, a) for a in range(2)], Params()).lps[0]
    answers = [window(kept, s) for s in (J, squeezed, J)]  # each after the other's basis
    fresh = [window(Planner(planned_cfg, [resources.admissible_set(0, a) for a in range(2)], Params()).lps[0], s) for s in (J, squeezed)]
    assert len(kept.models) == 1  # one model for K = 12, re-solved
    assert answers[0][2].sum() <= 1e-9 and answers[2][2].sum() <= 1e-9 and fresh[0][2].sum() <= 1e-9
    assert answers[1][2].sum() > 1e-4  # three intervals too fast: it needs slack
    np.testing.assert_allclose(answers[1][2].sum(), fresh[1][2].sum(), rtol=1e-6)
    for u, states, _ in answers:  # the end state is the plan's, and the commands reach the states (T_f model)
        np.testing.assert_allclose(states[-1], plan.x[0, 12], atol=1e-9)
        tick = TickModel(planned_cfg)
        X = np.array([states[0], states[0]])
        for k in range(12):
            X = tick.ticks(X, np.array([u[k], u[k]]))[-1]
            np.testing.assert_allclose(X[0], states[k + 1], atol=1e-9)


def test_warm_start_must_be_a_planning_controller(cfg, resources):
    from dualstage.errors import InputError

    with pytest.raises(InputError, match="warm_start.*'freqsplit' is not a configured planning controller"):
        make("offline", "offline", Params(warm_start="freqsplit"), cfg, resources)
