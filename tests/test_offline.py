"""The offline planner: a schedule of the whole pattern and its commands, checked independently."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from dualstage.controllers import make
from dualstage.controllers.base import Problem
from dualstage.controllers.offline import Params, Plan, Planner, interval_ticks, split, stroke_boxes, tick_intervals
from dualstage.metrics import lower_bound
from dualstage.simulate import TickModel, initial_state, simulate
from test_simulate import check_on_fine_grid


@pytest.fixture(scope="module")
def planned_cfg(cfg):
    return dataclasses.replace(cfg, simulation=dataclasses.replace(cfg.simulation, machining="planned"))


# the tests of the planned small pattern share one plan (`prepared`, with test_controllers' contract tests): one worker
pytestmark = pytest.mark.xdist_group("offline")


@pytest.fixture(scope="module")
def offline(planned_cfg, prepared, small_pattern, small_reference):
    """The configured offline controller's plan of the small pattern, machined in planned mode. The plan does not
    depend on the machining rule (Planner.reset: the same problem again is the same plan), so it is the one the
    contract tests made (in greedy mode), not planned again."""
    ctrl, _ = prepared("offline")
    assert ctrl.name == "offline" and ctrl.params == planned_cfg.controllers["offline"].params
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
    """Planned machining of the plan: every point, in its interval, on the T_f grid within Y, no violation, and the
    fast-stage clip never engaged (the tracking ECG's greedy start's plan was clipped on point 296's tick before
    the tail was re-planned unclipped: test_tail_is_replanned_unclipped)."""
    _, run = offline
    assert run.machining == "planned"
    check_on_fine_grid(planned_cfg, run, small_pattern)
    assert run.steps["violations"].sum() == 0
    assert run.steps["clipped"].sum() == 0


def plan_of(ctrl, start):
    """The candidate plan of ``ctrl`` that started from a run in machining mode ``start``."""
    (plan,) = [p for p in ctrl.candidates if p.start.endswith(start) and p.start.startswith("ecg_track")]
    return plan


@pytest.mark.slow
def test_plan_checked_by_exact_resimulation(planned_cfg, offline, small_pattern, small_reference):
    """The LP's answers against a second model: the exact T_f response of the commands. The boundary states
    match; a schedule of intervals (from a planned run) has every point of an interval within the stroke box
    of the slow stage at *every* tick of its interval (what the inter-sample bound a T_p^2/8 promises), not only
    where it is machined; a schedule of ticks (from a greedy run) every point within delta - verify (to the LP's
    tolerance) at its tick and at the tick before, every one (so the fast stage is never clipped: the last point,
    which keeps the greedy run's tick if an unclipped one would delay it, is re-planned by the tail's LP)."""
    ctrl, _ = offline
    tick, M = TickModel(planned_cfg), planned_cfg.timing.M
    limit = {"planned": planned_cfg.box_half_width,  # to the LP's tolerance: its vertex sits on the box
             "greedy": planned_cfg.stroke.delta - planned_cfg.tolerances.verify + planned_cfg.tolerances.solver}  # fmt: skip
    for start in ("planned", "greedy"):
        plan = plan_of(ctrl, start)
        X = plan.x[:, 0].copy()
        at, before = np.zeros(len(small_pattern)), np.zeros(len(small_pattern))
        for k in range(plan.u.shape[1]):
            states = tick.ticks(X, plan.u[:, k])
            sel = slice(plan.J[k], plan.J[k + 1])
            pts = small_pattern[sel]
            if len(pts) and start == "planned":
                at[sel] = np.abs(pts[:, None, :] - states[None, :, :, 0]).max(axis=(1, 2))
            elif len(pts):
                m = plan.ticks[sel] - k * M
                assert m.min() >= 1 and m.max() <= M
                at[sel] = np.abs(pts - states[m, :, 0]).max(axis=1)
                before[sel] = np.abs(pts - states[m - 1, :, 0]).max(axis=1)
            X = states[-1]
            np.testing.assert_allclose(X, plan.x[:, k + 1], atol=1e-9)
        assert at.max() <= limit[start] and before.max() <= limit[start]


def test_ticks_and_intervals():
    J = np.array([0, 2, 2, 5])
    np.testing.assert_array_equal(interval_ticks(J, 10), [1, 2, 21, 22, 23])  # 1, 2, ... in each interval
    np.testing.assert_array_equal(tick_intervals(np.array([1, 10, 11, 25, 30]), 3, 10), [0, 2, 3, 5])  # tick 10 ends interval 0


@pytest.mark.slow
def test_schedule_of_ticks_is_compressed_and_checked(planned_cfg, resources, offline, small_pattern, small_reference):
    """From the greedy run the window LPs remove intervals, never making the plan slower than the run; the exact
    re-simulation refuses a plan that leaves a point out of reach at its tick."""
    ctrl, _ = offline
    # from the paper ECG's greedy run, which lags: there is time to take out (the tracking ECG's run on this
    # small pattern may leave none)
    spec = planned_cfg.controllers["offline"]
    slow = make("offline", spec.kind, dataclasses.replace(spec.params, warm_start=("ecg",), starts=("greedy",)), planned_cfg, resources)
    problem = Problem(points=small_pattern, reference=small_reference, x0=initial_state(small_reference))
    slow.reset(problem)
    (plan,) = slow.candidates
    greedy = slow.warm_run(problem, "ecg", "greedy")
    assert plan.rounds["compress"] > 0 and plan.u.shape[1] < plan.grown == len(greedy.steps["k"])
    assert plan.ticks[-1] * planned_cfg.timing.Tf <= greedy.machined["t"][-1] - planned_cfg.timing.Ts  # one interval at least
    moved = small_pattern.copy()
    mid = len(moved) // 2
    moved[mid, 1] += 2 * planned_cfg.stroke.delta  # one point a stroke's width off the plan: out of reach at its tick
    with pytest.raises(RuntimeError, match=f"point {mid} is .* from the slow stage at its tick"):
        ctrl.planner.check_ticks(moved, plan)
    ctrl.planner.check_ticks(small_pattern, plan)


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
    with pytest.raises(ValueError, match="starts"):
        Params(starts=["planned", "fast"])
    with pytest.raises(ValueError, match="starts"):
        Params(starts=[])
    assert Params(warm_start="ecg").warm_start == ("ecg",) and Params(warm_start="").warm_start == ()
    assert Params(warm_start=["ecg", "mpc"], starts="greedy").starts == ("greedy",)
    with pytest.raises(ValueError, match="max_rounds"):
        Params(max_rounds=2.5)  # an integer, and at least 1 (the edge, 1, is taken: test_growing_stops_at_max_rounds)
    assert Params(max_rounds=1).max_rounds == 1
    for names in (["ecg_track", ""], ["ecg_track", 3]):  # every name a non-empty string
        with pytest.raises(ValueError, match="warm_start: must be names of configured controllers"):
            Params(warm_start=names)


def test_an_entry_without_parameters_is_the_shipped_offline_but_for_its_warm_start(cfg):
    """An offline entry without parameters (controllers.base: the kind's Params of the keys given) is the shipped
    ``offline``, config.yaml's values and config/README.md's table (max_rounds, compress, window, starts), except the
    warm start: none by default (the optimistic schedule), the shipped entry's online controllers otherwise."""
    shipped = cfg.controllers["offline"].params
    assert Params().warm_start == () and shipped.warm_start
    assert dataclasses.replace(Params(), warm_start=shipped.warm_start) == shipped


@pytest.mark.slow
def test_plan_is_never_slower_than_the_planners(planned_cfg, resources, offline, small_pattern, small_reference):
    """Warm-started from the tracking ECG's and the MPC's runs, the plan (machined in planned mode) is at least as
    fast as every planning controller in either machining mode (their runs: the same pattern)."""
    from test_planning import planning_controllers

    ctrl, run = offline
    assert set(ctrl.params.warm_start) == {"ecg_track", "mpc"} and ctrl.params.starts == ("planned", "greedy")
    assert len(ctrl.candidates) == 4 and ctrl.result in ctrl.candidates
    times = {}
    for name in planning_controllers():
        spec = planned_cfg.controllers[name]
        for mode in ("planned", "greedy"):
            c = dataclasses.replace(planned_cfg, simulation=dataclasses.replace(planned_cfg.simulation, machining=mode))
            times[name, mode] = simulate(make(name, spec.kind, spec.params, c, resources), small_pattern, small_reference, c).machined["t"][-1]
    assert run.machined["t"][-1] <= min(times.values()) + 1e-9, times
    assert run.machined["t"][-1] == pytest.approx(ctrl.result.ticks[-1] * planned_cfg.timing.Tf, abs=1e-12)


@pytest.mark.slow
def test_a_model_re_solved_with_new_bounds_agrees_with_a_fresh_one(planned_cfg, resources, offline, small_pattern):
    """The kept HiGHS model of a K, hot-started from another schedule's basis, gives the same least slack (the L1
    objective is unique, its argmin need not be) as a new model, for a feasible and an infeasible schedule."""
    ctrl, _ = offline
    plan = plan_of(ctrl, "planned")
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


def greedy_start(ctrl, points, reference, name="ecg_track"):
    """(problem, commands (2, K), machining ticks) of ``name``'s greedy run on the nominal plant."""
    problem = Problem(points=points, reference=reference, x0=initial_state(reference))
    run = ctrl.warm_run(problem, name, "greedy")
    return problem, np.array([run.steps["vx"], run.steps["vy"]]), np.rint(run.machined["t"] / ctrl.cfg.timing.Tf).astype(np.int64)


@pytest.mark.slow
def test_tail_is_replanned_unclipped(planned_cfg, resources, offline, small_pattern, small_reference):
    """On this pattern the greedy run's last points keep its ticks (an unclipped tick would delay the last point),
    and point 296 came in reach only at its tick, 6e-7 m out one tick before, where the simulator computes the fast
    stage's command: it was clipped there (the tolerance the exact re-simulation test used to allow). The tail's
    LP, boxes at every point's tick and the tick before, re-plans it unclipped, also without compression: the
    last point d = 0, 1, 2, 4 ... ticks later, the first d that is feasible (with the hull's exact boxes d = 1
    here, one T_f; with the former chord-shrunk boxes d = 0)."""
    ctrl, _ = offline
    delta = planned_cfg.stroke.delta
    problem, u, ticks = greedy_start(ctrl, small_pattern, small_reference)
    planner = Planner(planned_cfg, [resources.admissible_set(0, a) for a in range(2)], Params(compress=False))
    P = planner.positions(planner.boundary_states(problem.x0, u), u)
    t = planner.unclipped(small_pattern, P, ticks)
    assert t[-1] == ticks[-1]
    clipped = np.nonzero(np.abs(P[t - 1] - small_pattern).max(axis=1) > delta)[0]
    assert len(clipped) > 0 and clipped.min() >= len(small_pattern) - 5  # the greedy run's tail: the clip would engage
    plan = planner.plan_ticks(small_pattern, problem.x0, u, ticks)  # check_ticks inside: the tick before too
    Q = planner.positions(plan.x, plan.u)
    assert np.abs(Q[plan.ticks - 1] - small_pattern).max() <= delta and np.abs(Q[plan.ticks] - small_pattern).max() <= delta
    assert 0 <= plan.ticks[-1] - ticks[-1] <= 1  # at most one tick later than the run
    assert plan.rounds["compress"] >= 1 and plan.u.shape[1] > u.shape[1]  # the tail's LP, its extra intervals


@pytest.mark.slow
def test_check_ticks_refuses_a_point_out_of_reach_the_tick_before(planned_cfg, offline, small_pattern):
    """A point within delta at its tick but not at the tick before (the fast stage would be clipped) is refused."""
    ctrl, _ = offline
    plan = plan_of(ctrl, "greedy")
    delta = planned_cfg.stroke.delta
    P = ctrl.planner.positions(plan.x, plan.u)
    j = len(small_pattern) - 1
    step = P[plan.ticks[j]] - P[plan.ticks[j] - 1]
    a = int(np.argmax(np.abs(step)))
    assert abs(step[a]) > 1e-7  # the slow stage moves on this tick
    moved = small_pattern.copy()
    moved[j, a] = P[plan.ticks[j], a] + np.sign(step[a]) * (delta - 1e-9)  # in reach at its tick, not the one before
    with pytest.raises(RuntimeError, match=f"point {j} is .* at the tick before its own"):
        ctrl.planner.check_ticks(moved, plan)


@pytest.mark.slow
def test_plan_is_a_function_of_its_input(planned_cfg, resources):
    """The plan of a start is the same, to the bit, whether the planner made another start's plan before it or not:
    its HiGHS models are fresh (no basis left by the other plan's solves), so the LPs' non-unique argmins do not
    carry over from one plan to the next. (They did: on this pattern, the benchmark's at 1e3 points, the tracking
    ECG's greedy start gave 109 intervals alone and 110 after its planned start, the last point 500 ticks later.)"""
    from dualstage.patterns import make_pattern
    from dualstage.reference import minimal_motion_reference

    cfg = planned_cfg
    base = cfg.patterns["paper_like"].params
    pts = make_pattern("bench", "paper_like", {**base, "n_points": 1000, "path_length": base["path_length"] * 1000 / base["n_points"]}, cfg.reference_range)
    ref = minimal_motion_reference(pts, cfg.stroke.delta - cfg.stroke.eps)
    spec = cfg.controllers["offline"]
    ctrl = make("offline", spec.kind, dataclasses.replace(spec.params, warm_start=("ecg_track",)), cfg, resources)
    problem, u, ticks = greedy_start(ctrl, pts, ref)
    planned = ctrl.warm_run(problem, "ecg_track", "planned")
    J, up = np.r_[planned.steps["j"], len(pts)], np.array([planned.steps["vx"], planned.steps["vy"]])

    def planner():
        return Planner(cfg, [resources.admissible_set(0, a) for a in range(2)], ctrl.params)

    alone = planner().plan_ticks(pts, problem.x0, u, ticks)
    used = planner()
    first = used.plan(pts, problem.x0, J, up)
    after = used.plan_ticks(pts, problem.x0, u, ticks)
    for key in ("J", "u", "x", "ticks"):
        np.testing.assert_array_equal(getattr(after, key), getattr(alone, key))
    again = used.plan(pts, problem.x0, J, up)  # and a schedule of intervals after a schedule of ticks
    for key in ("J", "u", "x", "ticks"):
        np.testing.assert_array_equal(getattr(again, key), getattr(first, key))


@pytest.mark.slow
def test_lp_answer_agrees_with_clarabel(planned_cfg, resources, offline, small_pattern):
    """The LP's answer against a second method: the HiGHS model of a window (12 intervals of the plan, and the same
    points three intervals earlier, which needs slack), read back from HiGHS, solved by Clarabel (an interior-point
    conic solver, through cvxpy): the same least slack; and HiGHS's vertex meets every row and bound of it."""
    import cvxpy as cp
    import highspy
    import scipy.sparse as sp

    ctrl, _ = offline
    plan = plan_of(ctrl, "planned")
    J = plan.J[:13]
    squeezed = np.r_[J[0], J[np.minimum(np.arange(4, 15), 12)], J[-1]]
    planner = Planner(planned_cfg, [resources.admissible_set(0, a) for a in range(2)], Params())
    lp, tol = planner.lps[0], planned_cfg.tolerances.solver
    least = []
    for schedule in (J, squeezed):
        lo, hi = stroke_boxes(small_pattern, schedule, planner.half)
        out = lp.solve(plan.x[0, 0], schedule, lo[:, 0], hi[:, 0], plan.x[0, 12])
        h = lp.models[12][0]
        model = h.getLp()
        assert model.a_matrix_.format_ == highspy.MatrixFormat.kColwise
        A = sp.csc_matrix((np.asarray(model.a_matrix_.value_), np.asarray(model.a_matrix_.index_), np.asarray(model.a_matrix_.start_)), shape=(model.num_row_, model.num_col_))
        c, cl, cu = (np.asarray(v) for v in (model.col_cost_, model.col_lower_, model.col_upper_))
        rl, ru = np.asarray(model.row_lower_), np.asarray(model.row_upper_)
        xh = np.asarray(h.getSolution().col_value)
        r = A @ xh
        assert np.all(r >= rl - 10 * tol) and np.all(r <= ru + 10 * tol) and np.all(xh >= cl - 10 * tol) and np.all(xh <= cu + 10 * tol)
        x = cp.Variable(model.num_col_)
        Ax = A @ x
        eq, fl, fu = rl == ru, np.isfinite(rl) & (rl < ru), np.isfinite(ru) & (rl < ru)
        cons = [Ax[eq] == rl[eq], Ax[fl] >= rl[fl], Ax[fu] <= ru[fu]]
        cons += [x[np.isfinite(cl)] >= cl[np.isfinite(cl)], x[np.isfinite(cu)] <= cu[np.isfinite(cu)]]
        prob = cp.Problem(cp.Minimize(c @ x), cons)
        prob.solve(solver=cp.CLARABEL)
        assert prob.status == cp.OPTIMAL
        np.testing.assert_allclose(prob.value, c @ xh, rtol=1e-6, atol=1e-7)
        np.testing.assert_allclose(c @ xh, out[2].sum(), rtol=1e-12, atol=1e-15)
        least.append(prob.value)
    assert least[0] <= 1e-7 < 1e-4 < least[1]  # the plan's window is feasible, the squeezed one needs slack


def test_growing_stops_at_max_rounds(cfg, resources, small_pattern, small_reference):
    """The optimistic schedule needs splitting: with one solve allowed, growing it fails with a clear error."""
    planner = Planner(cfg, [resources.admissible_set(0, a) for a in range(2)], Params(max_rounds=1))
    with pytest.raises(RuntimeError, match=r"no feasible schedule after 1 rounds \(offline.max_rounds\)"):
        planner.plan(small_pattern, initial_state(small_reference))


def check_plan(cfg, plan, points):
    """A plan against the exact T_f response of its commands (the second model): the boundary states as planned,
    every point within delta at its tick and at the tick before (the fast stage is never clipped), every point of
    an interval schedule's interval within the stroke box at every tick of that interval, the ticks in order."""
    tick, M = TickModel(cfg), cfg.timing.M
    assert np.all(np.diff(plan.ticks) >= 1) and plan.J[0] == 0 and plan.J[-1] == len(points)
    np.testing.assert_array_equal(plan.J, tick_intervals(plan.ticks, plan.u.shape[1], M))
    X = plan.x[:, 0].copy()
    for k in range(plan.u.shape[1]):
        states = tick.ticks(X, plan.u[:, k])
        sel = slice(plan.J[k], plan.J[k + 1])
        m = plan.ticks[sel] - k * M
        assert np.all((m >= 1) & (m <= M))
        for before in (0, 1):
            assert np.abs(points[sel] - states[m - before, :, 0]).max(initial=0.0) <= cfg.stroke.delta
        if plan.start.endswith("planned") or plan.start == "optimistic":
            gap = np.abs(points[sel][:, None, :] - states[None, :, :, 0]).max(initial=0.0)
            assert gap <= cfg.box_half_width + cfg.tolerances.solver
        X = states[-1]
        np.testing.assert_allclose(X, plan.x[:, k + 1], rtol=0, atol=1e-9)


@pytest.fixture(scope="module")
def short_problem(cfg, small_pattern):
    """The first 40 points of the small pattern and their reference: a plan of a few LPs."""
    from dualstage.reference import minimal_motion_reference

    points = small_pattern[:40].copy()
    return points, minimal_motion_reference(points, cfg.stroke.half_width)


@pytest.mark.parametrize("warm_start", [pytest.param(("ecg_track",), marks=pytest.mark.slow), ()], ids=["ecg_track", "optimistic"])
def test_a_short_pattern_is_planned_within_the_limits_and_no_slower_than_its_starts(warm_start, planned_cfg, resources, short_problem):
    """Fast: on 40 points, from the tracking ECG's planned and greedy runs and from the optimistic schedule, every
    candidate plan checked by exact re-simulation (check_plan); the plan machined in planned mode completes within
    Y on the T_f grid, never clipped, at its last point's tick, no later than any start's own run."""
    points, reference = short_problem
    cfg = planned_cfg
    ctrl = make("offline", "offline", Params(warm_start=warm_start), cfg, resources)
    run = simulate(ctrl, points, reference, cfg)
    assert len(ctrl.candidates) == (2 if warm_start else 1) and ctrl.result in ctrl.candidates and not ctrl.skipped
    assert {p.start for p in ctrl.candidates} == ({"ecg_track planned", "ecg_track greedy"} if warm_start else {"optimistic"})
    for plan in ctrl.candidates:
        check_plan(cfg, plan, points)
        if not plan.start.endswith("greedy"):  # compression removed intervals of the grown schedule
            assert plan.u.shape[1] < plan.grown and plan.rounds["compress"] > 0
    assert len(run.machined["j"]) == len(points)
    check_on_fine_grid(cfg, run, points)
    assert run.steps["violations"].sum() == 0 and run.steps["clipped"].sum() == 0
    assert run.machined["t"][-1] == pytest.approx(ctrl.result.ticks[-1] * cfg.timing.Tf, abs=1e-12)
    assert ctrl.result.ticks[-1] == min(p.ticks[-1] for p in ctrl.candidates)
    problem = Problem(points=points, reference=reference, x0=initial_state(reference))
    from dualstage.controllers import Observation

    first = ctrl.step(Observation(k=0, t=0.0, x=problem.x0, j=0))  # predicted: the plan's positions at t_0, t_1
    np.testing.assert_array_equal(first.predicted, ctrl.result.x[:, :2, 0])
    np.testing.assert_allclose(first.predicted[:, 0], problem.x0[:, 0], rtol=0, atol=1e-12)
    for mode in ctrl.params.starts if warm_start else ():
        warm = ctrl.warm_run(problem, warm_start[0], mode)
        assert run.machined["t"][-1] <= warm.machined["t"][-1] + 1e-9
        if mode == "greedy":  # its last point moved earlier by the tail's trim (a fraction of an interval here)
            (plan,) = [p for p in ctrl.candidates if p.start.endswith("greedy")]
            assert plan.ticks[-1] * cfg.timing.Tf < warm.machined["t"][-1] - cfg.timing.Tf / 2


def test_two_intervals_merge_only_if_they_hold_at_most_M_points_in_one_box():
    """Intervals k and k + 1 can become one if together they hold at most M points (one a tick) that fit one
    stroke box (their spread on each axis at most span); an empty pair always can."""
    from dualstage.controllers.offline import mergeable

    pts = np.column_stack([np.full(6, 0.1), 0.1 + 1e-3 * np.arange(6)])
    J = np.array([0, 3, 6, 6, 6])
    assert mergeable(pts, J, 0, 6, 6e-3) and mergeable(pts, J, 2, 1, 0.0)
    assert not mergeable(pts, J, 0, 5, 6e-3)  # six points, five ticks
    assert not mergeable(pts, J, 0, 6, 4e-3)  # 5 mm apart on y: wider than the box


def test_compression_passes_scan_every_interval_from_the_first(planned_cfg, resources, short_problem):
    """plan_ticks' passes (its docstring): each starts at interval 0; a removal is tried again at the same c, a
    failure moves on to c + 1, up to the plan's last interval; a pass that removed something is followed by
    another, and the last pass removes nothing (the window LPs are recorded as the planner makes them)."""
    points, reference = short_problem
    ctrl = make("offline", "offline", Params(warm_start=("ecg",)), planned_cfg, resources)
    problem, u, ticks = greedy_start(ctrl, points, reference, "ecg")  # the paper ECG's run lags: intervals to remove
    planner = Planner(planned_cfg, [resources.admissible_set(0, a) for a in range(2)], Params())
    calls, remove = [], planner._remove

    def recorded(pts, plan, c, w):
        K = plan.u.shape[1]
        removed = remove(pts, plan, c, w)
        calls.append((c, K, removed))
        return removed

    planner._remove = recorded
    plan = planner.plan_ticks(points, problem.x0, u, ticks)
    assert plan.rounds["compress"] < planner.params.max_rounds
    assert any(r for _, _, r in calls) and not all(r for _, _, r in calls)
    passes, current = [], []
    for c, K, removed in calls:
        if c == 0 and current and not current[-1][2]:  # the previous pass ended at its last interval
            passes.append(current)
            current = []
        current.append((c, K, removed))
    passes.append(current)
    assert len(passes) >= 2
    for n, calls_of_pass in enumerate(passes):
        assert calls_of_pass[0][0] == 0
        for (c, _, removed), (c_next, _, _) in zip(calls_of_pass, calls_of_pass[1:]):
            assert c_next == (c if removed else c + 1)
        c, K, removed = calls_of_pass[-1]
        assert not removed and c == K - 1  # the pass went to the last interval
        assert any(r for _, _, r in calls_of_pass) == (n < len(passes) - 1)  # only the last pass removed nothing


def test_cut_starts_an_interval_only_when_the_points_would_not_fit():
    """cut (the optimistic schedule's boundaries): points wanted no later than the current interval stay in it
    while they fit one box (spread at most span on each axis) and number fewer than M; a wider spread, M points
    or a later want start a new one (empty intervals up to the wanted one)."""
    from dualstage.controllers.offline import cut

    pts = np.column_stack([np.full(5, 0.1), 0.1 + 1e-3 * np.arange(5)])  # 1 mm apart on y
    now = np.zeros(5, dtype=np.int64)
    np.testing.assert_array_equal(cut(pts, now, 10, 4.5e-3), [0, 5])  # 4 mm spread: one box
    np.testing.assert_array_equal(cut(pts, now, 10, 2.5e-3), [0, 3, 5])  # point 3 would make it 3 mm
    np.testing.assert_array_equal(cut(pts, now, 2, 1.0), [0, 2, 4, 5])  # at most M = 2 a box
    np.testing.assert_array_equal(cut(pts, np.array([0, 0, 2, 2, 2]), 10, 1.0), [0, 2, 2, 5])  # wanted in interval 2


def test_cut_counts_the_interval_it_starts_at_the_cap_or_the_spread():
    """cut: an interval started because the current one is full (M points) or too wide (spread > span), with
    no later want, is the next interval k + 1, and a later point's want is measured from it. Points at one spot,
    M = 2, want [0, 0, 0, 1]: points 0, 1 fill interval 0, point 2 starts interval 1 (J = [0, 2]); point 3 wants
    interval 1, which it is in, and it is the second point there: no cut, J = [0, 2, 4]. Want [0, 0, 0, 2]: point 3
    starts interval 2, one boundary more, J = [0, 2, 3, 4] (point 3 in interval 2, not 3). By the spread: y at 0,
    3, 3 mm, span 2.5 mm, want [0, 0, 1]: point 1 starts interval 1 (3 mm wide), point 2 is wanted there and fits
    (spread 0): J = [0, 1, 3]. Counting the started interval as still k (the cut not advancing it) would make
    these [0, 2, 3, 4], [0, 2, 3, 3, 4] and [0, 1, 2, 3]."""
    from dualstage.controllers.offline import cut

    spot = np.full((4, 2), 0.1)
    np.testing.assert_array_equal(cut(spot, np.array([0, 0, 0, 1]), 2, 1.0), [0, 2, 4])
    np.testing.assert_array_equal(cut(spot, np.array([0, 0, 0, 2]), 2, 1.0), [0, 2, 3, 4])
    wide = np.column_stack([np.full(3, 0.1), 0.1 + np.array([0.0, 3e-3, 3e-3])])
    np.testing.assert_array_equal(cut(wide, np.array([0, 0, 1]), 10, 2.5e-3), [0, 1, 3])


def test_optimistic_schedule_of_points_at_one_spot_is_bound_by_the_rate(cfg):
    """optimistic_schedule where only the point rate binds: 10 points at one spot within delta of the start on
    both axes (least travel zero, so every axis time is 0), T_s = 1/32 s and M = 4 (T_f = 1/128 s: every
    t / T_s below is exact). Point i (0-based) is no earlier than tick i + 1, t_i = (i + 1) T_f, so it is wanted
    in interval floor((i + 1) / 4): points 0-2 in 0, 3-6 in 1, 7-9 in 2 (tick M, t = T_s, counts to the next
    interval). cut starts an interval only at a later want (never at the M cap: at most 4 a box, spread 0), so
    J = [0, 3, 7, 10]. Points wanted two ticks earlier ((i - 1) T_f, the first at t = 0) would be cut by the
    M cap alone: [0, 4, 8, 10]."""
    from dualstage.controllers.offline import optimistic_schedule
    from dualstage.reference import least_travel

    c = dataclasses.replace(cfg, timing=dataclasses.replace(cfg.timing, Ts=1 / 32, M=4))
    assert c.timing.Tf == 1 / 128
    x0 = np.array([[0.01, 0.0], [-0.02, 0.0]])  # positions 1 cm and -2 cm, at rest
    points = np.zeros((10, 2))
    assert all(least_travel(points[:, a], x0[a, 0], c.stroke.delta)[0] == 0.0 for a in range(2))  # within 2.5 cm
    np.testing.assert_array_equal(optimistic_schedule(points, x0, c, 1e-3), [0, 3, 7, 10])


def test_plan_times_each_phase_from_its_own_start(cfg, resources, short_problem, monkeypatch):
    """Plan.seconds: each phase's time is the difference of the clock at its end and its start. A fake
    perf_counter (one unit a call, started far from 0) makes it deterministic: every phase non-negative, and
    together no longer than the whole call."""
    import itertools
    import time

    points, reference = short_problem
    planner = Planner(cfg, [resources.admissible_set(0, a) for a in range(2)], Params())
    clock = itertools.count(10**6)
    monkeypatch.setattr(time, "perf_counter", lambda: float(next(clock)))
    start = time.perf_counter()
    plan = planner.plan(points[:10], initial_state(reference))
    total = time.perf_counter() - start
    assert set(plan.seconds) == {"grow", "compress", "final"}
    assert all(0 <= s for s in plan.seconds.values()) and sum(plan.seconds.values()) <= total


@pytest.fixture(scope="module")
def interval_plan(cfg, resources, short_problem):
    """(planner, points, plan): the optimistic start's plan of the 40 points, a schedule of intervals whose ticks
    (interval_ticks) are also a valid schedule of ticks: every point within box_half_width < delta - verify of
    the slow stage at every tick of its interval. Tests copy it (dataclasses.replace) before changing it."""
    points, reference = short_problem
    planner = Planner(cfg, [resources.admissible_set(0, a) for a in range(2)], Params())
    return planner, points, planner.plan(points, initial_state(reference))


def test_shifting_the_tail_by_zero_ticks_keeps_every_tick(interval_plan):
    """_shift_tail(d = 0): every tick scaled by (last - 0) / last, rounded up, is the tick it was; the tail's LP
    at those ticks is feasible (the plan's own commands machine them), so the re-planned tail keeps them all."""
    planner, points, plan = interval_plan
    p = dataclasses.replace(plan, rounds=dict(plan.rounds))
    assert planner._shift_tail(points, p, 0, 0, planner.params.window)
    np.testing.assert_array_equal(p.ticks, plan.ticks)
    assert p.rounds["compress"] == plan.rounds["compress"] + 1


def test_a_clipped_tail_is_first_replanned_at_its_own_ticks(cfg, resources, interval_plan):
    """_trim_tail's re-plan of a clipped tail tries d = 0 first (then 1, 2, 4 ... M ticks later): a plan whose
    slow stage is moved off its points at the last interval's start (its boundary state, 5 cm out) is clipped,
    and re-planning the tail at the very same ticks is feasible, so it is unclipped with no tick moved, in one
    solve."""
    _, points, plan = interval_plan
    planner = Planner(cfg, [resources.admissible_set(0, a) for a in range(2)], Params(compress=False))
    p = dataclasses.replace(plan, rounds=dict(plan.rounds), x=plan.x.copy())
    p.x[:, -2, 0] += 0.05
    assert planner._clipped(points, p, 0)
    planner._trim_tail(points, p, 2 * planner.params.window + 1)
    assert not planner._clipped(points, p, 0)
    np.testing.assert_array_equal(p.ticks, plan.ticks)
    assert p.rounds["compress"] == plan.rounds["compress"] + 1


def test_lp_rows_are_the_instants_and_the_points_inside_each_sub_step(cfg, resources):
    """AxisLP's rows, in order: the dynamics, Y at the N + 1 instants of every interval, Y at the set's points
    strictly inside every T_p sub-step (offset_maps without its first and last maps, the sub-step's ends: rows of
    the instants already, with the same command, which would only be copied), two box rows an instant, the
    terminal set's rows."""
    from dualstage.controllers.offline import AxisLP
    from dualstage.sets import offset_maps

    lp = AxisLP(cfg, resources.admissible_set(0, 0), 0)
    Gx, Gv = offset_maps(cfg, 0)
    assert len(lp.inner) == len(Gx) - 2
    for (gx, gv), s in zip(lp.inner, range(1, len(Gx) - 1)):
        np.testing.assert_array_equal(gx, Gx[s])
        np.testing.assert_array_equal(gv, Gv[s])
    K, N, n, p = 3, lp.N, lp.n, lp.C.shape[0]
    h, box_row, term_row = lp._model(K)
    assert box_row == K * N * n + K * (N + 1) * p + (len(Gx) - 2) * K * N * p
    assert term_row == box_row + 2 * K * (N + 1) and h.getNumRow() == term_row + len(lp.T_h)


def test_plan_counts_every_lp_solve_of_each_phase(cfg, resources, short_problem):
    """Plan.rounds: the LP solves (both axes) of each phase, from zero: without a warm start, every solve of the
    growing, every splice compression tests, and the one whole-pattern solve of the final check, so together they
    are the planner's _solve calls."""
    points, reference = short_problem
    planner = Planner(cfg, [resources.admissible_set(0, a) for a in range(2)], Params())
    calls, solve = [], planner._solve

    def counted(*args, **kwargs):
        calls.append(1)
        return solve(*args, **kwargs)

    splices, splice = [], planner._splice
    planner._solve = counted
    planner._splice = lambda *args: splices.append(1) or splice(*args)
    plan = planner.plan(points[:10], initial_state(reference))
    assert splices and plan.rounds["compress"] == len(splices) and plan.rounds["final"] == 1
    assert sum(plan.rounds.values()) == len(calls)


def test_growing_stops_after_exactly_max_rounds_solves(cfg, resources, short_problem):
    """_grow solves at most max_rounds times: a schedule that needs n solves to grow is planned with max_rounds = n
    and refused with max_rounds = n - 1 (one solve short)."""
    points, reference = short_problem
    sets = [resources.admissible_set(0, a) for a in range(2)]
    n = Planner(cfg, sets, Params(compress=False)).plan(points[:10], initial_state(reference)).rounds["grow"]
    assert n >= 2  # the optimistic schedule needs splitting
    assert Planner(cfg, sets, Params(max_rounds=n, compress=False)).plan(points[:10], initial_state(reference)).rounds["grow"] == n
    with pytest.raises(RuntimeError, match=rf"no feasible schedule after {n - 1} rounds"):
        Planner(cfg, sets, Params(max_rounds=n - 1, compress=False)).plan(points[:10], initial_state(reference))


def test_removing_an_interval_scales_the_window_ticks_by_l_minus_one_over_l(interval_plan, monkeypatch):
    """_remove's window LP: the window's L intervals become L - 1, each tick t (counted from the window's start)
    becomes ceil(t (L - 1) / L), kept one a tick at most, in order. The LP is recorded (and refused: the plan
    stays as it was) to see the ticks it is asked for, from the plan's own interval ticks."""
    planner, points, plan = interval_plan
    M, w, K = planner.cfg.timing.M, planner.params.window, plan.u.shape[1]
    p = dataclasses.replace(plan, rounds=dict(plan.rounds))
    asked = []
    monkeypatch.setattr(planner, "_solve", lambda pts, x0, J, x_end=None, at=None: asked.append((J, at)))  # None: refused
    assert not planner._remove(points, p, 0, w)
    L = min(K, w + 1)
    assert L >= 2 and len(asked) == 1 and len(asked[0][0]) == L
    rel = plan.ticks[: plan.J[L]]
    want, prev = [], 0
    for t in rel.tolist():
        prev = max(prev + 1, (t * (L - 1) + L - 1) // L)
        want.append(prev)
    k, m, targets = asked[0][1]
    np.testing.assert_array_equal(k * M + m, want)
    np.testing.assert_array_equal(targets, points[: plan.J[L]])
    np.testing.assert_array_equal(p.ticks, plan.ticks)
    assert p.rounds["compress"] == plan.rounds["compress"] + 1


def test_removing_an_interval_tests_the_window_of_w_intervals_either_side(interval_plan, monkeypatch):
    """_remove's window around interval c: intervals max(0, c - w) to min(K, c + w + 1) (c and w either side of
    it, cut at the plan's ends), its LP asked for one interval fewer from the state at the window's start. The LP is
    recorded and refused: windows of w = 1 at the first interval (2 intervals), inside the plan (3) and at the
    last (2)."""
    planner, points, plan = interval_plan
    K = plan.u.shape[1]
    assert K >= 4
    for c, (a, b) in ((0, (0, 2)), (1, (0, 3)), (2, (1, 4)), (K - 1, (K - 2, K))):
        asked = []
        monkeypatch.setattr(planner, "_solve", lambda pts, x0, J, x_end=None, at=None: asked.append((x0, J, x_end)))
        p = dataclasses.replace(plan, rounds=dict(plan.rounds))
        assert not planner._remove(points, p, c, 1)
        (x0, J, x_end), = asked
        assert len(J) == b - a  # L boundaries: L - 1 intervals
        np.testing.assert_array_equal(x0, plan.x[:, a])
        if b == K:
            assert x_end is None  # the run's end: the terminal set
        else:
            np.testing.assert_array_equal(x_end, plan.x[:, b])


def test_a_warm_start_is_timed_from_its_own_start(cfg, resources, short_problem, monkeypatch):
    """Plan.seconds["warm"]: the warm-start run's time, the clock at its end minus the clock at its start. A fake
    perf_counter (one unit a call, started far from 0) and a run that takes 100 units (the real run, made before,
    returned with the clock moved on) make it deterministic: 101 units, within the whole call."""
    import time

    points, reference = short_problem
    ctrl = make("offline", "offline", Params(warm_start=("ecg_track",), starts=("greedy",)), cfg, resources)
    problem = Problem(points=points, reference=reference, x0=initial_state(reference))
    run = ctrl.warm_run(problem, "ecg_track", "greedy")
    now = [10.0**6]

    def clock():
        now[0] += 1
        return now[0]

    def warm_run(*args):
        now[0] += 100
        return run

    monkeypatch.setattr(time, "perf_counter", clock)
    monkeypatch.setattr(ctrl, "warm_run", warm_run)
    start = time.perf_counter()
    plan = ctrl.plan(problem)
    total = time.perf_counter() - start
    assert plan.start == "ecg_track greedy" and plan.seconds["warm"] == 101.0 <= total


def test_the_last_point_keeping_its_tick_resets_every_point_before_it_that_would_collide(cfg, resources):
    """unclipped: a point is taken on the first tick (no earlier than given) with it in reach at that tick and the
    one before; if that would delay the last point, the last keeps its given tick, and so does every point before
    it whose shifted tick would collide, down to the first. Here point 0 (given tick 1) is in reach from tick 5,
    point 1 (given tick 2) from tick 6: point 1 keeps tick 2, so point 0, at 5, collides and keeps tick 1; with
    point 1 given tick 9 nothing is delayed and point 0 keeps its shift to 5."""
    planner = Planner(cfg, [resources.admissible_set(0, a) for a in range(2)], Params())
    far = 10 * planner.tick_half
    P = np.r_[np.zeros((4, 2)), np.full((8, 2), far)]
    points = np.full((2, 2), far)
    np.testing.assert_array_equal(planner.unclipped(points, P, np.array([1, 2])), [1, 2])
    np.testing.assert_array_equal(planner.unclipped(points, P, np.array([1, 9])), [5, 9])


def test_a_splice_is_tested_on_window_intervals_either_side_of_its_merges(interval_plan, monkeypatch):
    """_splice's window LP (_compress's docstring): ``w`` intervals either side of the merged pairs (fewer at the
    plan's ends), the merged boundaries taken out, from the plan's state at the window's start to exactly its
    state at the window's end, or to the terminal set (no end state) when the window reaches the plan's last
    interval. The LP is recorded (and refused: the plan stays as it was) to see the window it is asked for."""
    planner, points, plan = interval_plan
    K = plan.u.shape[1]
    assert K == len(plan.J) - 1 >= 8
    asked = []
    monkeypatch.setattr(planner, "_solve", lambda pts, x0, J, x_end=None, at=None: asked.append((x0, J, x_end)))  # None: refused
    # (w, batch, the window's first and last boundary): clipped at the start, inside, two merges, ending at t_K
    cases = [(4, [1], 0, 7), (2, [1], 0, 5), (2, [3], 1, 7), (2, [1, 3], 0, 7), (2, [K - 4], K - 6, K), (1, [K - 3], K - 4, K)]
    for w, batch, a, b in cases:
        p = dataclasses.replace(plan, rounds=dict(plan.rounds))
        assert not planner._splice(points, p, batch, w)
        x0, J, x_end = asked[-1]
        np.testing.assert_array_equal(J, np.delete(plan.J[a : b + 1], np.asarray(batch) + 1 - a))
        np.testing.assert_array_equal(x0, plan.x[:, a])
        if b == K:
            assert x_end is None  # the end of the run: the terminal set, not the plan's last state
        else:
            np.testing.assert_array_equal(x_end, plan.x[:, b])
        np.testing.assert_array_equal(p.J, plan.J)
        assert p.rounds["compress"] == plan.rounds["compress"] + 1
    assert len(asked) == len(cases)


def test_compression_batches_every_other_pair_among_the_next_window_intervals(cfg, resources, monkeypatch):
    """_compress's batches (its docstring): from interval k, the merges (c, c + 1) among the next ``window``
    intervals that do not overlap, c = k, k + 2, ... (a pair taken, the next candidate is c + 2), halved while the
    window LP refuses them, then the same from k + 1. Six intervals of one point each, all at one place (every pair
    mergeable), window 4, every splice refused (recorded, no LP solved): the batches are known by hand."""
    planner = Planner(cfg, [resources.admissible_set(0, a) for a in range(2)], Params(window=4))
    K, M = 6, cfg.timing.M
    points = np.full((K, 2), 0.1)
    plan = Plan(np.arange(K + 1), np.zeros((2, K)), np.zeros((2, K + 1, 2)), np.arange(K) * M + 1, {"grow": 0, "compress": 0, "final": 0})
    asked = []
    monkeypatch.setattr(planner, "_splice", lambda pts, p, batch, w: asked.append(list(batch)) or False)  # refused
    planner._compress(points, plan)
    assert asked == [[0, 2], [0], [1, 3], [1], [2, 4], [2], [3], [4]]
    np.testing.assert_array_equal(plan.J, np.arange(K + 1))


def test_positions_are_the_slow_stage_at_every_tick_up_to_the_plans_end(interval_plan):
    """Planner.positions: the slow stage's positions at ticks 0..KM of a plan's commands, the exact T_f response
    from each interval's boundary state; the last row, tick KM (where a point on the last interval's last tick
    is machined, and checked by unclipped and _clipped), is the plan's end, its state at t_K."""
    planner, _, plan = interval_plan
    tick, M, K = TickModel(planner.cfg), planner.cfg.timing.M, plan.u.shape[1]
    P = planner.positions(plan.x, plan.u)
    assert P.shape == (K * M + 1, 2)
    for k in range(K):
        states = tick.ticks(plan.x[:, k], plan.u[:, k])
        np.testing.assert_allclose(P[k * M : (k + 1) * M + 1], states[:, :, 0], rtol=0, atol=1e-9)
    np.testing.assert_array_equal(P[-1], plan.y[:, -1])


def test_plan_ticks_counts_its_lp_solves_and_one_final_check(cfg, resources, interval_plan):
    """Plan.rounds of a schedule of ticks (plan_ticks, here of the interval plan's own commands and ticks): no
    growing, every LP solve (the removals and the tail's) counted as compression, and the final phase one exact
    re-simulation (check_ticks), as the final check of a schedule of intervals counts one."""
    _, points, start = interval_plan
    planner = Planner(cfg, [resources.admissible_set(0, a) for a in range(2)], Params(window=2))
    solves, checks = [], []
    solve, check = planner._solve, planner.check_ticks
    planner._solve = lambda *args, **kwargs: solves.append(1) or solve(*args, **kwargs)
    planner.check_ticks = lambda *args: checks.append(1) or check(*args)
    plan = planner.plan_ticks(points, start.x[:, 0], start.u, start.ticks)
    assert len(solves) > 0 and len(checks) == 1
    assert plan.rounds == {"grow": 0, "compress": len(solves), "final": 1}


def test_removing_stops_after_exactly_max_rounds_solves(cfg, resources, interval_plan):
    """plan_ticks' removals solve at most max_rounds times (as _grow does): from the interval plan's own commands and
    ticks, the removal passes end after exactly max_rounds = 1, 2, 3 window LPs (counted where the tail's trim
    starts), so the cap binds at each."""
    _, points, start = interval_plan
    sets = [resources.admissible_set(0, a) for a in range(2)]
    for n in (1, 2, 3):
        planner = Planner(cfg, sets, Params(window=2, max_rounds=n))
        at_trim, trim = [], planner._trim_tail
        planner._trim_tail = lambda pts, plan, L: at_trim.append(plan.rounds["compress"]) or trim(pts, plan, L)
        planner.plan_ticks(points, start.x[:, 0], start.u, start.ticks)
        assert at_trim == [n]


def test_a_clipped_tail_tries_every_power_of_two_ticks_later_then_m(cfg, resources, interval_plan, monkeypatch):
    """_trim_tail's unclipped re-plan: the last point d = 0, 1, 2, 4, ... 2**floor(log2 M) ticks later, then M, the
    first shift the tail's LP accepts. M = 500 here is not a power of two, so 256 and M are two shifts. The LP is
    recorded (the last point's asked tick) and refuses every shift but those of 256 ticks or more (an answer of
    zeros of the right shapes): the tail is moved 256 ticks, not M; refusing all, every shift is tried once."""
    _, points, plan = interval_plan
    planner = Planner(cfg, [resources.admissible_set(0, a) for a in range(2)], Params(compress=False))
    M, L = cfg.timing.M, 2 * planner.params.window + 1
    last = plan.ticks[-1] - max(0, plan.u.shape[1] - L) * M  # counted from the tail's first interval, as the LP's
    top = 2 ** int(np.log2(M))
    assert top < M  # not a power of two: the largest power below M is a shift of its own
    powers = [2**i for i in range(int(np.log2(M)) + 1)]  # 1, 2, 4, ... top
    for accept, shifts in ((top, [0, *powers]), (None, [0, *powers, M])):
        p = dataclasses.replace(plan, rounds=dict(plan.rounds), x=plan.x.copy())
        p.x[:, -2, 0] += 0.05  # the slow stage 5 cm off at the last interval's start: clipped (as in the test above)
        assert planner._clipped(points, p, 0)
        asked = []

        def solve(pts, x0, J, x_end=None, at=None):
            k, m, _ = at
            asked.append(int(k[-1] * M + m[-1] - last))
            if accept is None or asked[-1] < accept:
                return None
            K = len(J) - 1
            return np.zeros((2, K)), np.zeros((2, K + 1, plan.x.shape[2])), np.zeros(K)

        monkeypatch.setattr(planner, "_solve", solve)
        planner._trim_tail(points, p, L)
        assert asked == shifts
        assert p.rounds["compress"] == plan.rounds["compress"] + len(shifts)
        assert p.ticks[-1] == plan.ticks[-1] + (top if accept else 0)


def test_compressing_the_tail_starts_at_half_an_interval_and_halves_on_failure(cfg, resources, interval_plan, monkeypatch):
    """_trim_tail with ``compress``: the last point d = M // 2 ticks earlier first, the same d again after a success
    (the window then ends in the terminal set: no extra intervals), halved after each failure down to 1 tick. The
    shift is recorded and accepted only the first time: with M = 500, d = 250, 250, 125, 62, 31, 15, 7, 3, 1, the
    first with ``window`` extra intervals, the others with none; the plan is then not clipped, so no unclipped
    re-plan follows."""
    _, points, plan = interval_plan
    planner = Planner(cfg, [resources.admissible_set(0, a) for a in range(2)], Params(compress=True))
    M, w = cfg.timing.M, planner.params.window
    asked = []

    def shift(pts, p, a, d, extra):
        asked.append((d, extra))
        return len(asked) == 1

    monkeypatch.setattr(planner, "_shift_tail", shift)
    p = dataclasses.replace(plan, rounds=dict(plan.rounds))
    assert not planner._clipped(points, p, max(0, plan.u.shape[1] - (2 * w + 1)))
    planner._trim_tail(points, p, 2 * w + 1)
    halvings = [M // 2 ** i for i in range(1, int(np.log2(M)) + 1)]  # 250, 125, ... 1
    assert M == 500 and halvings[-1] == 1
    assert asked == [(M // 2, w), *((d, 0) for d in halvings)]


def test_shifting_the_tail_earlier_asks_the_lp_only_if_the_last_point_moves(cfg, resources, monkeypatch):
    """_shift_tail(d > 0): the ticks scaled by (last - d) / last, rounded up and kept one a tick at most; if that
    leaves the last point where it was (a tail of consecutive ticks: one a tick at most keeps it there) the
    shift is refused with no LP; otherwise the LP is asked for the scaled ticks, wherever the last point lands
    (after, or on, the former tick of the point before it), also when it is the tail's only point. The LP is
    recorded and refuses."""
    planner = Planner(cfg, [resources.admissible_set(0, a) for a in range(2)], Params())
    M = cfg.timing.M
    # (ticks, d, the ticks asked for, or None: refused without a solve)
    cases = [([1, 5, 10], 1, [1, 5, 9]), ([1, 5, 6], 2, [1, 4, 5]), ([10], 1, [9]), ([1, 2, 3], 1, None), ([1, 2, 3, 40], 4, [1, 2, 3, 36])]
    for ticks, d, want in cases:
        ticks = np.array(ticks, dtype=np.int64)
        plan = Plan(tick_intervals(ticks, 1, M), np.zeros((2, 1)), np.zeros((2, 2, 2)), ticks, {"grow": 0, "compress": 0, "final": 0})
        points = np.full((len(ticks), 2), 0.1)
        asked = []
        monkeypatch.setattr(planner, "_solve", lambda pts, x0, J, x_end=None, at=None: asked.append(at[0] * M + at[1]))  # None: refused
        assert not planner._shift_tail(points, plan, 0, d, 0)
        if want is None:
            assert asked == [] and plan.rounds["compress"] == 0
        else:
            assert len(asked) == 1 and plan.rounds["compress"] == 1
            np.testing.assert_array_equal(asked[0], want)
        np.testing.assert_array_equal(plan.ticks, ticks)


def test_plan_ticks_times_its_phases_one_after_another(cfg, resources, interval_plan, monkeypatch):
    """Plan.seconds of a schedule of ticks: grow (the setup: boundary states, unclipped ticks), compress (the
    removals and the tail's trim) from the setup's end, final (the exact re-simulation) from compression's end.
    A fake perf_counter (one unit a call, started far from 0) that the setup advances by 1000 units: grow counts
    them, compress does not, and the three phases together are within the whole call."""
    import itertools
    import time

    _, points, start = interval_plan
    planner = Planner(cfg, [resources.admissible_set(0, a) for a in range(2)], Params(window=2))
    clock, jump = itertools.count(10**6), [0]
    monkeypatch.setattr(time, "perf_counter", lambda: float(next(clock) + jump[0]))
    unclipped = planner.unclipped

    def slow_setup(*args):
        jump[0] += 1000
        return unclipped(*args)

    monkeypatch.setattr(planner, "unclipped", slow_setup)
    begin = time.perf_counter()
    plan = planner.plan_ticks(points, start.x[:, 0], start.u, start.ticks)
    total = time.perf_counter() - begin
    assert set(plan.seconds) == {"grow", "compress", "final"}
    assert all(0 <= s for s in plan.seconds.values())
    assert plan.seconds["grow"] >= 1000 > plan.seconds["compress"]
    assert sum(plan.seconds.values()) <= total


def test_a_warm_run_cut_before_the_last_point_is_skipped_not_a_start(cfg, resources, short_problem, monkeypatch):
    """OfflinePlanner.plan: a warm-start run that did not machine every point (here cut at a simulation.time_limit_s
    of one T_s, the real runs) is no start: each is recorded in ``skipped`` with its count and the time limit, and
    neither its schedule nor its ticks are planned from; with no start left, the plan is the optimistic schedule's.
    The planner is recorded (its plans stand-ins: only which calls plan() makes is checked)."""
    points, reference = short_problem
    cut = dataclasses.replace(cfg, simulation=dataclasses.replace(cfg.simulation, time_limit_s=cfg.timing.Ts))
    ctrl = make("offline", "offline", Params(warm_start=("ecg_track",)), cut, resources)
    problem = Problem(points=points, reference=reference, x0=initial_state(reference))
    done = {mode: len(ctrl.warm_run(problem, "ecg_track", mode).machined["j"]) for mode in ("planned", "greedy")}
    assert all(0 < n < len(points) for n in done.values())
    asked = []

    def record(method):
        def stand_in(*args):
            asked.append((method, len(args)))
            return Plan(np.array([0, len(points)]), np.zeros((2, 1)), np.zeros((2, 2, 2)), np.arange(len(points)) + 1, {}, {})

        monkeypatch.setattr(ctrl.planner, method, stand_in)

    record("plan"), record("plan_ticks")
    plan = ctrl.plan(problem)
    assert ctrl.skipped == [f"ecg_track {mode}: {done[mode]} of {len(points)} points in {cfg.timing.Ts:g} s" for mode in ("planned", "greedy")]
    assert asked == [("plan", 2)]  # points and x0 alone: the optimistic schedule
    assert ctrl.candidates == [plan] and plan.start == ""


def test_removing_an_interval_is_refused_without_a_solve_if_the_last_point_would_leave_the_window(cfg, resources, monkeypatch):
    """_remove: the window's ticks scaled by (L - 1) / L, rounded up and kept one a tick at most, must all fit the
    L - 1 intervals left, ticks up to (L - 1) M; the last point (the ticks only grow) decides. Consecutive ticks at
    the window's end scale onto one tick, so the last is pushed one tick past the window: refused with no LP,
    though the first fits. Two points ending a tick earlier fit, and the LP (recorded, accepting: an answer of
    zeros of the right shapes) is asked for them and spliced."""
    planner = Planner(cfg, [resources.admissible_set(0, a) for a in range(2)], Params())
    M = cfg.timing.M
    # (ticks, K = L, the ticks asked for, or None: refused without a solve)
    cases = [([2 * M - 1, 2 * M], 2, None), ([3 * M - 1, 3 * M], 3, None), ([2 * M - 2, 2 * M], 2, [M - 1, M])]
    for ticks, K, want in cases:
        ticks = np.array(ticks, dtype=np.int64)
        plan = Plan(tick_intervals(ticks, K, M), np.zeros((2, K)), np.zeros((2, K + 1, 2)), ticks, {"grow": 0, "compress": 0, "final": 0})
        points = np.full((len(ticks), 2), 0.1)
        asked = []

        def solve(pts, x0, J, x_end=None, at=None):
            asked.append(at[0] * M + at[1])
            return np.zeros((2, len(J) - 1)), np.zeros((2, len(J), 2)), np.zeros(len(J) - 1)

        monkeypatch.setattr(planner, "_solve", solve)
        assert planner._remove(points, plan, 0, K) == (want is not None)
        if want is None:
            assert asked == [] and plan.rounds["compress"] == 0
            np.testing.assert_array_equal(plan.ticks, ticks)
            assert plan.u.shape[1] == K
        else:
            assert len(asked) == 1 and plan.rounds["compress"] == 1
            np.testing.assert_array_equal(asked[0], want)
            np.testing.assert_array_equal(plan.ticks, want)
            assert plan.u.shape[1] == K - 1


def test_the_controller_applies_each_intervals_command_then_holds_the_last(cfg, resources):
    """OfflinePlanner.step: at t_k it applies the stored plan's command of interval k (u[:, k]), predicting its
    positions at t_k, t_k+1; after the plan's K intervals it holds the last command, u[:, K - 1], its status
    'holding' and its prediction the plan's end. A hand-made plan of K = 3 intervals, one point each, whose three
    commands all differ, stored as the result (no planning)."""
    from dualstage.controllers import Observation
    from dualstage.controllers.base import STATUS_OPTIMAL
    from dualstage.controllers.offline import STATUS_HOLDING

    ctrl = make("offline", "offline", Params(), cfg, resources)
    K, M = 3, cfg.timing.M
    u = np.array([[0.01, 0.02, 0.03], [-0.01, -0.02, -0.03]])
    x = np.arange(2 * (K + 1) * 2, dtype=float).reshape(2, K + 1, 2) / 100
    ctrl.result = Plan(np.arange(K + 1), u, x, np.arange(K) * M + 1, {"grow": 0, "compress": 0, "final": 0})
    for k in range(K + 2):
        d = ctrl.step(Observation(k=k, t=k * cfg.timing.Ts, x=x[:, min(k, K)], j=min(k, K)))
        np.testing.assert_array_equal(d.command, u[:, min(k, K - 1)])
        assert d.status == (STATUS_OPTIMAL if k < K else STATUS_HOLDING)
        np.testing.assert_array_equal(d.predicted, x[:, [min(k, K), min(k + 1, K)], 0])


def test_interval_ticks_of_a_window_count_from_its_first_interval():
    """interval_ticks takes any schedule, a window of one too (J[0] > 0, as stroke_boxes does: J = plan.J[a:b + 1]):
    its points J[0]..J[-1] - 1 get ticks 1, 2, ... in each interval, counted from the window's first, as a schedule
    from point 0 with the same counts."""
    np.testing.assert_array_equal(interval_ticks(np.array([3, 5, 5, 8]), 10), [1, 2, 21, 22, 23])
    np.testing.assert_array_equal(interval_ticks(np.array([2, 3]), 10), [1])  # one point: one tick
    np.testing.assert_array_equal(interval_ticks(np.array([4, 4, 6]), 7), [8, 9])  # an empty first interval


def test_a_kept_model_re_bounds_its_terminal_rows_at_every_solve(cfg, resources):
    """AxisLP.solve on the kept model of one K, in turn without and with an end state: the terminal set's rows are
    bounded by h (less verify) when the run must end in it, unbounded when it must end in x_end (a window), whatever
    the solve before left (the model is built with them unbounded); each answer ends where it must. Hand-made: three
    intervals of one point each at the start's position (at rest at 0.1 m), the end state the first answer's."""
    from dualstage.controllers.offline import AxisLP

    lp = AxisLP(cfg, resources.admissible_set(0, 0), 0)
    K, T = 3, len(lp.T_h)
    h, _, term_row = lp._model(K)
    x0 = initial_state(np.array([[0.1, 0.1]]), cfg)[0, : lp.n]
    J = np.arange(K + 1)
    lo, hi = stroke_boxes(np.full((K, 2), 0.1), J, Planner(cfg, [resources.admissible_set(0, a) for a in range(2)], Params()).half)
    x_end = lp.solve(x0, J, lo[:, 0], hi[:, 0])[1][-1]
    for end in (None, x_end, None, x_end, x_end, None, None):
        u, states, slack = lp.solve(x0, J, lo[:, 0], hi[:, 0], end)
        rows = h.getLp()
        np.testing.assert_array_equal(np.asarray(rows.row_lower_)[term_row : term_row + T], -np.inf)
        np.testing.assert_array_equal(np.asarray(rows.row_upper_)[term_row : term_row + T], lp.T_h if end is None else np.inf)
        assert len(lp.models) == 1 and slack.max() <= 1e-9
        if end is None:  # (x(KN), u_(K-1)) in the terminal set
            assert np.max(lp.T_H @ np.r_[states[-1], u[-1]] - lp.T_h) <= 1e-9
        else:
            np.testing.assert_allclose(states[-1], x_end, atol=1e-9)


def test_a_schedule_of_ticks_on_a_kept_model_of_interval_boxes_has_no_boxes(cfg, resources):
    """Planner._solve for a schedule of ticks (J all zeros: every interval empty, its interval boxes NaN, unused) on
    the kept HiGHS models of a K last solved with interval boxes: every box row is unbounded again (AxisLP.solve
    re-bounds them all: an empty interval has no box), so only the ticks' rows constrain and the answer needs no
    slack, as from a fresh planner. (HiGHS refuses a bound change with a NaN in it as a whole, kError, nothing
    changed: boxing the empty intervals would keep the previous schedule's boxes.) Hand-made: at rest at 0.1 m, three
    intervals of one point each at 0.08 m (boxes up to 0.08 + half < 0.105), then a target 0.03 m ahead of the start
    at the last tick, which takes the slow stage to 0.13 - (delta - verify) > 0.105 m, within its reach."""
    planner = Planner(cfg, [resources.admissible_set(0, a) for a in range(2)], Params())
    K, M = 3, cfg.timing.M
    x0 = initial_state(np.array([[0.1, 0.1]]), cfg)
    assert 0.08 + planner.half < 0.105 < 0.13 - planner.tick_half
    boxed = planner._solve(np.full((K, 2), 0.08), x0, np.arange(K + 1))
    assert boxed is not None and boxed[2].max() <= 1e-9
    at = (np.array([K - 1]), np.array([M]), np.array([[0.13, 0.13]]))
    ticks = planner._solve(np.full((1, 2), 0.13), x0, np.zeros(K + 1, dtype=np.int64), None, at)
    fresh = Planner(cfg, [resources.admissible_set(0, a) for a in range(2)], Params())._solve(np.full((1, 2), 0.13), x0, np.zeros(K + 1, dtype=np.int64), None, at)
    assert fresh is not None and fresh[2].max() <= 1e-9
    assert ticks is not None and ticks[2].max() <= 1e-9
    for lp in planner.lps:
        h, box_row, term_row = lp._model(K)
        assert len(lp.models) == 1 and h.getNumRow() == term_row + len(lp.T_h)  # the ticks' rows deleted again
        rows = h.getLp()
        np.testing.assert_array_equal(np.asarray(rows.row_lower_)[box_row:term_row], -np.inf)
        np.testing.assert_array_equal(np.asarray(rows.row_upper_)[box_row:term_row], np.inf)
    assert np.all(ticks[1][:, -1, 0] >= 0.13 - planner.tick_half - 1e-9)  # the target reached at the last tick (t_K)


def test_trimming_a_tail_of_empty_intervals_is_a_no_op(cfg, resources, monkeypatch):
    """_trim_tail: if the last L intervals hold no point (J ends in entries equal to the number of points: a tail
    with nothing to trim or re-plan, or no points at all) it returns at once, with no LP asked (_solve recorded,
    accepting), no round counted and the plan unchanged; shifting an empty tail would scale its ticks by their
    last, which is not there. Hand-made plans of K = 3 intervals, ticks in the first alone: L = 2 (the tail
    intervals 1 and 2), L = 3 and 7 with no points (the whole plan, a = 0)."""
    planner = Planner(cfg, [resources.admissible_set(0, a) for a in range(2)], Params())
    M, K = cfg.timing.M, 3
    asked = []

    def solve(pts, x0, J, x_end=None, at=None):
        asked.append(at)
        return np.zeros((2, len(J) - 1)), np.zeros((2, len(J), 2)), np.zeros(len(J) - 1)

    monkeypatch.setattr(planner, "_solve", solve)
    for ticks, L in (([1, 5, 10], 2), ([], 3), ([], 7)):
        ticks = np.array(ticks, dtype=np.int64)
        J = tick_intervals(ticks, K, M)
        assert J[max(0, K - L)] == len(ticks) == J[-1]
        plan = Plan(J, np.ones((2, K)), np.ones((2, K + 1, 2)), ticks, {"grow": 1, "compress": 2, "final": 0})
        points = np.full((len(ticks), 2), 0.1)
        planner._trim_tail(points, plan, L)
        assert asked == [] and plan.rounds == {"grow": 1, "compress": 2, "final": 0}
        assert plan.J is J and plan.ticks is ticks
        np.testing.assert_array_equal(plan.u, np.ones((2, K)))
        np.testing.assert_array_equal(plan.x, np.ones((2, K + 1, 2)))


def test_growing_by_windows_asks_each_window_of_the_start_and_the_last_with_empties_to_the_terminal_set(cfg, resources, monkeypatch):
    """_grow_windows: the start's schedule J (K intervals) is grown by windows of L = 2 w + 1 intervals, J[a:b + 1]
    with b = min(K, a + L), from the run's state at t_a to exactly its state at t_b; the last window (b = K) is
    J[a:K + 1] with w empty intervals more (w copies of J[-1]), to the terminal set (no end state); the windows'
    grown schedules, commands and states are joined. _grow is recorded (accepting each window as it is: zeros of
    the right shapes) and the run's boundary states are stand-ins, so the windows are known by hand: K a multiple
    of L and not (a last window of one interval, and of several), w = 0 (windows of one interval) too."""
    J = np.array([0, 2, 3, 3, 5, 8, 9, 11])  # up to K = 7: an empty interval (2) and one of two points (6)
    xr = np.arange(2 * len(J) * 2, dtype=float).reshape(2, len(J), 2)  # the states at t_0..t_7
    for w, K in ((1, 7), (1, 6), (2, 7), (2, 5), (0, 3), (3, 7)):
        planner = Planner(cfg, [resources.admissible_set(0, a) for a in range(2)], Params(window=w))
        L, Jk = 2 * w + 1, J[: K + 1]
        monkeypatch.setattr(planner, "boundary_states", lambda x0, u: xr[:, : u.shape[1] + 1])
        asked = []

        def grow(points, x0, Jw, x_end, rounds):
            asked.append((x0, Jw, x_end))
            return Jw, (np.full((2, len(Jw) - 1), float(len(asked))), np.zeros((2, len(Jw), 2)), np.zeros(len(Jw) - 1))

        monkeypatch.setattr(planner, "_grow", grow)
        rounds = {"grow": 0, "compress": 0, "final": 0}
        Jg, u, x = planner._grow_windows(np.zeros((Jk[-1], 2)), xr[:, 0], Jk, np.zeros((2, K)), rounds)
        starts = list(range(0, K, L))
        assert len(asked) == len(starts) == -(-K // L)
        for i, a in enumerate(starts):
            b = min(K, a + L)
            x0, Jw, x_end = asked[i]
            np.testing.assert_array_equal(x0, xr[:, a])
            if b < K:
                np.testing.assert_array_equal(Jw, Jk[a : b + 1])
                np.testing.assert_array_equal(x_end, xr[:, b])
            else:
                assert i == len(starts) - 1
                np.testing.assert_array_equal(Jw, np.r_[Jk[a:], np.full(w, Jk[-1])])
                assert x_end is None  # the end of the run: the terminal set
        np.testing.assert_array_equal(Jg, np.r_[Jk, np.full(w, Jk[-1])])  # every point in the grown schedule
        want = np.concatenate([np.full(len(Jw) - 1, float(i + 1)) for i, (_, Jw, _) in enumerate(asked)])
        np.testing.assert_array_equal(u, np.stack([want, want]))
        assert x.shape == (2, K + w + 1, 2) and rounds == {"grow": 0, "compress": 0, "final": 0}


def test_compression_passes_repeat_until_one_merges_nothing(cfg, resources, monkeypatch):
    """_compress's passes (its docstring): a pass that merged something is followed by another, from k = 0 again,
    until one merges nothing. Six intervals of one point each, all at one place (every pair mergeable: M = 500),
    window 4; the recorded _splice merges (deletes the boundaries, as the real one does) every batch whose merged
    intervals hold at most 4 points and refuses the rest. Pass 1 merges (0, 1) and (2, 3): J = 0 2 4 5 6; pass 2
    merges the new (0, 1) and (2, 3): J = 0 4 6; pass 3 is refused (6 points), merges nothing, and compression ends.
    One pass alone would leave four intervals."""
    planner = Planner(cfg, [resources.admissible_set(0, a) for a in range(2)], Params(window=4))
    K, M = 6, cfg.timing.M
    assert M >= K
    points = np.full((K, 2), 0.1)
    plan = Plan(np.arange(K + 1), np.zeros((2, K)), np.zeros((2, K + 1, 2)), np.arange(K) * M + 1, {"grow": 0, "compress": 0, "final": 0})
    asked = []

    def splice(pts, p, batch, w):
        asked.append((list(batch), list(p.J)))
        p.rounds["compress"] += 1
        if max(p.J[c + 2] - p.J[c] for c in batch) > 4:
            return False
        p.J = np.delete(p.J, np.asarray(batch) + 1)
        return True

    monkeypatch.setattr(planner, "_splice", splice)
    planner._compress(points, plan)
    assert asked == [([0, 2], [0, 1, 2, 3, 4, 5, 6]), ([0, 2], [0, 2, 4, 5, 6]), ([0], [0, 4, 6])]
    np.testing.assert_array_equal(plan.J, [0, 4, 6])
    assert plan.rounds["compress"] == 3


def test_the_horizons_it_declares_are_the_sets_it_asks_for(cfg, resources, monkeypatch):
    """horizons() is what the workflow builds and passes for a controller (dualstage.workflow.horizons): the shipped
    offline entry, and one without warm starts, must declare every set it asks its Resources for when made (the
    terminal set, nbar = 0, that its LPs end in) and those of its warm starts, or it would build them at run time."""
    from dualstage.controllers import REGISTRY

    real = type(resources).admissible_set
    for params in (cfg.controllers["offline"].params, Params()):  # the shipped warm starts, and none (optimistic)
        asked = []
        monkeypatch.setattr(type(resources), "admissible_set", lambda self, nbar, axis=0: asked.append(nbar) or real(self, nbar, axis))
        make("offline", "offline", params, cfg, resources)
        declared = REGISTRY["offline"].horizons(cfg, params)
        assert asked and set(asked) <= set(declared), (params.warm_start, asked, declared)
        for name in params.warm_start:
            start = cfg.controllers[name]
            assert set(REGISTRY[start.kind].horizons(cfg, start.params)) <= set(declared)


@pytest.mark.parametrize("answer", ["infeasible", "slack"])
def test_a_compressed_schedule_that_does_not_solve_as_a_whole_is_refused(cfg, resources, short_problem, monkeypatch, answer):
    """The final check of a plan without a warm start (one LP over the whole compressed schedule) refuses the
    plan if that LP has no answer or needs slack beyond ``tolerances.accept``: its LP answer made infeasible, or
    its slack raised by twice the tolerance, after the compression (the solves before it unchanged)."""
    points, reference = short_problem
    planner = Planner(cfg, [resources.admissible_set(0, a) for a in range(2)], Params())
    compressed, compress, solve = [], planner._compress, planner._solve
    monkeypatch.setattr(planner, "_compress", lambda *args: compress(*args) or compressed.append(1))

    def final(*args, **kwargs):
        out = solve(*args, **kwargs)
        if not compressed or out is None:
            return out
        return None if answer == "infeasible" else (out[0], out[1], out[2] + 2 * planner.slack_tol)

    monkeypatch.setattr(planner, "_solve", final)
    with pytest.raises(RuntimeError, match="does not solve as a whole"):
        planner.plan(points[:10], initial_state(reference))


def test_the_plan_is_the_start_whose_last_point_is_machined_first(cfg, resources, short_problem, monkeypatch):
    """OfflineController.plan keeps, of its starts' plans, the one with the earliest last tick: two stand-in plans
    whose last ticks (9 before 10) and the ticks before them (5 after 2) order them differently; the second wins."""
    from types import SimpleNamespace

    points, reference = short_problem
    ctrl = make("offline", "offline", Params(warm_start=("ecg_track",)), cfg, resources)
    n = len(points)
    run = SimpleNamespace(machined={"j": np.arange(n), "t": np.arange(1, n + 1) * cfg.timing.Tf}, steps={"vx": np.zeros(1), "vy": np.zeros(1), "j": np.zeros(1, dtype=int)})
    monkeypatch.setattr(ctrl, "warm_run", lambda problem, name, mode: run)
    stand_ins = {"plan": [1, 2, 10], "plan_ticks": [1, 5, 9]}
    for method, ticks in stand_ins.items():
        plan = Plan(np.array([0, n]), np.zeros((2, 1)), np.zeros((2, 2, 2)), np.array(ticks), {}, {})
        monkeypatch.setattr(ctrl.planner, method, lambda *args, plan=plan: plan)
    chosen = ctrl.plan(Problem(points=points, reference=reference, x0=initial_state(reference)))
    assert [list(p.ticks) for p in ctrl.candidates] == [[1, 2, 10], [1, 5, 9]]
    assert list(chosen.ticks) == [1, 5, 9] and chosen.start == "ecg_track greedy"


def test_a_kept_model_frees_the_end_state_without_an_end_and_fixes_it_with_one(cfg, resources):
    """AxisLP.solve's state columns at t_0 and t_K: the first always fixed to x0; the last free (-inf to inf: the
    terminal set's rows alone constrain it) when the run must end in the terminal set, fixed to x_end when it must
    end there, whatever the solve before left. The same hand-made three intervals as the test above."""
    from dualstage.controllers.offline import AxisLP

    lp = AxisLP(cfg, resources.admissible_set(0, 0), 0)
    K, n = 3, lp.n
    h = lp._model(K)[0]
    first, last = K + np.arange(n), K + K * lp.N * n + np.arange(n)  # the commands' K columns come first
    x0 = initial_state(np.array([[0.1, 0.1]]), cfg)[0, :n]
    J = np.arange(K + 1)
    lo, hi = stroke_boxes(np.full((K, 2), 0.1), J, Planner(cfg, [resources.admissible_set(0, a) for a in range(2)], Params()).half)
    x_end = lp.solve(x0, J, lo[:, 0], hi[:, 0])[1][-1]
    for end in (None, x_end, None):
        lp.solve(x0, J, lo[:, 0], hi[:, 0], end)
        cols = h.getLp()
        lower, upper = np.asarray(cols.col_lower_), np.asarray(cols.col_upper_)
        np.testing.assert_array_equal(lower[first], x0)
        np.testing.assert_array_equal(upper[first], x0)
        np.testing.assert_array_equal(lower[last], -np.inf if end is None else end)
        np.testing.assert_array_equal(upper[last], np.inf if end is None else end)


@pytest.mark.parametrize("compress", [False, True])
def test_the_grown_count_is_the_intervals_before_compressing(cfg, resources, short_problem, monkeypatch, compress):
    """Plan.grown: the number of intervals the growing left, K = len(J) - 1 when compression starts (recorded
    there); without compression, the plan's own."""
    points, reference = short_problem
    planner = Planner(cfg, [resources.admissible_set(0, a) for a in range(2)], Params(compress=compress))
    at_compress, squeeze = [], planner._compress
    monkeypatch.setattr(planner, "_compress", lambda pts, plan: at_compress.append(len(plan.J) - 1) or squeeze(pts, plan))
    plan = planner.plan(points[:10], initial_state(reference))
    if compress:
        assert at_compress == [plan.grown] and plan.grown > plan.u.shape[1]  # compression removed some
    else:
        assert at_compress == [] and plan.grown == len(plan.J) - 1 == plan.u.shape[1]


def test_a_point_exactly_tick_half_from_the_slow_stage_is_in_reach(cfg, resources):
    """unclipped: a point is in reach at a tick if both axes are within tick_half of the slow stage at that tick and
    the one before, the bound included. The first point is exactly tick_half away (x) at ticks 0 and 1 and on the
    stage from tick 2: it keeps tick 1 (not 3). The second, on the stage at its ticks 4 and 5, keeps 5."""
    planner = Planner(cfg, [resources.admissible_set(0, a) for a in range(2)], Params())
    h = planner.tick_half
    points = np.array([[0.0, 0.0], [0.1, 0.1]])
    P = np.array([[h, 0.0], [h, 0.0], [0.0, 0.0], [0.0, 0.0], [0.1, 0.1], [0.1, 0.1], [0.1, 0.1]])
    assert np.abs(P[1, 0] - points[0, 0]) == h
    np.testing.assert_array_equal(planner.unclipped(points, P, np.array([1, 5])), [1, 5])


def test_optimistic_schedule_of_a_sweep_times_each_direction_by_its_own_limit(cfg):
    """optimistic_schedule, a straight sweep of 16 points 1 cm apart along x, at rest on y (the axis travel binds,
    not the rate): the sweep in +x under velocity limits (lo, hi) is the schedule of its mirror image in -x under
    (-hi, -lo), for symmetric and asymmetric limits, and longer than the rate alone allows; halving the limit of
    the direction it travels in lengthens it, halving the other's does not. (Each step is timed by its own
    direction's limit: a step in -x once took a negative time, -steps / v_lo, so a sweep in -x was bound by the
    rate alone.)"""
    from dualstage.controllers.offline import cut, optimistic_schedule

    xs = 0.04 + 0.01 * np.arange(16)
    rate_only = cut(np.c_[xs, np.full(16, 0.1)], np.floor((np.arange(16) + 1) * cfg.timing.Tf / cfg.timing.Ts).astype(np.int64), cfg.timing.M, 1e-3)

    def schedule(x, velocity):
        c = dataclasses.replace(cfg, limits=dataclasses.replace(cfg.limits, velocity=velocity))
        return optimistic_schedule(np.c_[x, np.full(16, 0.1)], np.array([[x[0], 0.0], [0.1, 0.0]]), c, 1e-3)

    for lo, hi in ((-0.1, 0.1), (-0.1, 0.05), (-0.05, 0.1)):
        np.testing.assert_array_equal(schedule(xs, (lo, hi)), schedule(0.25 - xs, (-hi, -lo)))
    base = schedule(0.25 - xs, (-0.1, 0.1))
    assert len(base) > len(rate_only)  # the travel binds
    assert len(schedule(0.25 - xs, (-0.05, 0.1))) > len(base)
    np.testing.assert_array_equal(schedule(0.25 - xs, (-0.1, 0.05)), base)


def test_a_start_with_its_commands_is_grown_by_windows_and_without_them_as_a_whole(cfg, resources, interval_plan, monkeypatch):
    """Planner.plan grows by windows (_grow_windows) exactly when it is given a start and the commands that machine
    it; a start alone, or neither, grows the whole pattern at once."""
    planner, points, plan = interval_plan
    x0 = plan.x[:, 0]
    calls, grow = [], planner._grow_windows
    monkeypatch.setattr(planner, "_grow_windows", lambda *args: calls.append(1) or grow(*args))
    planner.plan(points, x0, plan.J, plan.u)
    assert calls == [1]
    planner.plan(points, x0, plan.J)
    planner.plan(points[:10], x0)
    assert calls == [1]


@pytest.mark.slow  # 65 models, up to 65 intervals each: seconds
def test_an_axis_lp_keeps_its_last_keep_models_and_rebuilds_the_oldest(cfg, resources):
    """AxisLP._model keeps one HiGHS model per K, at most KEEP = 64 of them, the oldest dropped first: after models
    for K = 1..64 the first is the one kept; a 65th K drops it (asked again, it is built anew), and keeps the 64th."""
    from dualstage.controllers.offline import AxisLP

    lp = AxisLP(cfg, resources.admissible_set(0, 0), 0)
    made = {K: lp._model(K)[0] for K in range(1, 65)}
    assert lp._model(1)[0] is made[1] and len(lp.models) == 64
    lp._model(65)
    assert 1 not in lp.models and lp._model(64)[0] is made[64]
    assert lp._model(1)[0] is not made[1]
