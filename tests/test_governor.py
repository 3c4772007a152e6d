"""The ECG's QP, its two solver paths, the index predictor and the stroke boxes."""

from __future__ import annotations

import dataclasses
import warnings

import numpy as np
import pytest

from dualstage import governor as g
from dualstage.controllers import make
from dualstage.controllers.ecg import Params
from dualstage.simulate import simulate


@pytest.fixture(scope="module")
def model(cfg, resources):
    return g.governor_model(resources.admissible_set(cfg.governor.nbar), cfg)


def brute_force_indexes(points, j0, Y, M, reach, stride=1, half=np.inf, hold=0.0, last=None):
    """predict_indexes's contract by enumeration (``half``: the half box, none by default): interval l takes the
    next points while each is within ``reach`` of every box instant of the interval and the points sharing its first instant
    (interval l-1's and its own) spread at most 2 half on each axis; a point the last step's plan (``last``, its J
    at t_k-1..) was to machine by the interval's end, t_k+l+1 = t_(k-1)+(l+2), fits within ``reach + hold``."""
    J = [j0]
    for ell in range((Y.shape[1] - 1) // stride):
        j = J[-1]
        start = J[-2] if ell else j0
        instants = range(ell * stride, (ell + 1) * stride + 1)
        kept = j0 if last is None else last[min(ell + 2, len(last) - 1)]
        while j < len(points) and j - J[-1] < M:
            fits = reach + hold if j < kept else reach
            near = all(abs(points[j, a] - Y[a, i]) <= fits for a in range(2) for i in instants)
            group = points[start : j + 1]
            if not (near and np.all(np.ptp(group, axis=0) <= 2 * half)):
                break
            j += 1
        J.append(j)
    return np.array(J)


def test_shift_moves_the_register_one_block_on():
    """The previous plan one interval later (Sec. II's shifted sequence): blocks 2..nbar move up one,
    the last block is zero and rho is kept."""
    w = np.array([1.0, 2.0, 3.0, 4.0, 9.0])  # nbar = 4 blocks, then rho
    np.testing.assert_array_equal(g.shift(w), [2.0, 3.0, 4.0, 0.0, 9.0])
    np.testing.assert_array_equal(w, [1.0, 2.0, 3.0, 4.0, 9.0])  # a new plan, the old one kept

def test_desired_reference_reads_eq21_as_machined_by_unless_asked():
    """Eq. (21) by default: r(t_k+l) is c-hat at the first point not machined by t_k+l (J_l); the other
    reading (``after``) takes J_(l+1); both stop at the last point."""
    c_hat = np.column_stack([np.arange(6.0), -np.arange(6.0)])
    J = np.array([0, 2, 5, 6])
    np.testing.assert_array_equal(g.desired_reference(c_hat, J), c_hat[[0, 2, 5]].T)
    np.testing.assert_array_equal(g.desired_reference(c_hat, J, after=True), c_hat[[2, 5, 5]].T)
    Y = np.zeros((2, 3))  # at rest at the origin: only the points within reach of it fit
    points = np.array([[0.0, 0.0], [0.0, 0.0], [1.0, 0.0]])
    rule = g.StrokeRule(reach=0.1, half_box=0.1, M=5, stride=1)  # boxes at the T_s instants
    t = g.targets(points, points, 0, Y, rule)
    np.testing.assert_array_equal(t.J, [0, 2, 2])
    np.testing.assert_array_equal(t.r, points[[0, 2]].T)

def test_predict_indexes_matches_brute_force():
    rng = np.random.default_rng(0)
    for _ in range(50):
        pts = np.cumsum(rng.normal(0, 0.005, (400, 2)), axis=0) + 0.12
        Y = 0.12 + np.cumsum(rng.normal(0, 0.01, (2, 13)), axis=1)
        j0 = int(rng.integers(0, 50))
        for M in (1, 7, 500):
            for stride in (1, 3):  # boxes at the T_s instants, or at every T_p instant (N = 3)
                J = g.predict_indexes(pts, j0, Y, M, 0.02, stride)
                assert len(J) == 12 // stride + 1
                np.testing.assert_array_equal(J, brute_force_indexes(pts, j0, Y, M, 0.02, stride))
                assert np.all(np.diff(J) >= 0) and np.all(np.diff(J) <= M)


def test_stroke_boxes_contain_exactly_the_admissible_positions():
    rng = np.random.default_rng(1)
    pts = rng.uniform(0.1, 0.14, (60, 2))
    J = np.array([0, 5, 5, 12, 30])
    lo, hi = g.stroke_boxes(pts, J, 0.025, g.UNBOUNDED, 1)
    for ell in range(len(J) - 1):
        group = pts[J[ell] : J[ell + 1]]
        for a in range(2):
            if len(group) == 0:
                continue
            want_lo, want_hi = group[:, a].max() - 0.025, group[:, a].min() + 0.025
            # the interval's end instant (index ell) and its start (index ell - 1) are inside the box
            assert lo[a, ell] >= want_lo - 1e-15 and hi[a, ell] <= want_hi + 1e-15
            if ell > 0:
                assert lo[a, ell - 1] >= want_lo - 1e-15 and hi[a, ell - 1] <= want_hi + 1e-15
    # instant 1 (end of interval 0, start of the empty interval 1) carries interval 0's box exactly
    np.testing.assert_allclose([lo[0, 0], hi[0, 0]], [pts[0:5, 0].max() - 0.025, pts[0:5, 0].min() + 0.025])
    assert lo[0, 1] == pts[5:12, 0].max() - 0.025  # instant 2 only bounds interval 2's points


def test_stroke_boxes_at_every_tp_instant():
    """With N box instants per T_s: the T_s instants get the same boxes as before, the instants inside an
    interval exactly that interval's box (its points must be in reach all the way, not only at its ends)."""
    rng = np.random.default_rng(2)
    pts = rng.uniform(0.1, 0.14, (60, 2))
    J = np.array([0, 5, 5, 12, 30])
    lo1, hi1 = g.stroke_boxes(pts, J, 0.025, g.UNBOUNDED, 1)
    lo3, hi3 = g.stroke_boxes(pts, J, 0.025, g.UNBOUNDED, 3)
    assert lo3.shape == (2, 12)
    np.testing.assert_array_equal(lo3[:, 2::3], lo1)
    np.testing.assert_array_equal(hi3[:, 2::3], hi1)
    for ell, inner in ((0, [0, 1]), (2, [6, 7]), (3, [9, 10])):
        group = pts[J[ell] : J[ell + 1]]
        np.testing.assert_array_equal(lo3[:, inner], np.repeat(group.max(axis=0)[:, None] - 0.025, 2, axis=1))
        np.testing.assert_array_equal(hi3[:, inner], np.repeat(group.min(axis=0)[:, None] + 0.025, 2, axis=1))
    assert np.all(lo3[:, 3:5] == -g.UNBOUNDED)  # inside the empty interval 1: no box


def test_excess_is_the_largest_violation_of_every_row():
    """The compiled check against numpy on random rows and bounds, met and violated; a non-finite plan never passes."""
    rng = np.random.default_rng(3)
    A = rng.normal(size=(300, 41)) * (rng.uniform(size=(300, 41)) < 0.6)
    for _ in range(50):
        w = rng.normal(size=41)
        y = A @ w
        lower, upper = y - rng.uniform(-1e-6, 1.0, 300), y + rng.uniform(-1e-6, 1.0, 300)
        want = max((y - upper).max(), (lower - y).max())
        assert abs(g.excess(A, w, lower, upper) - want) <= 1e-12
    for bad in (np.nan, np.inf):
        w[7] = bad
        assert g.excess(A, w, np.full(300, -g.INFINITE), np.full(300, g.INFINITE)) == np.inf


def test_carry_active_moves_each_active_row_to_its_successor():
    lam = np.array([0.0, 2.0, -1.0, 0.5, 0.0, -3.0])
    successor = np.array([1, 0, 4, -1, 5, 2])
    sense = np.full(6, 7, dtype=np.int32)
    g.carry_active(lam, successor, sense)
    # row 1 (upper) -> 0, row 2 (lower) -> 4, row 3 has no successor, row 5 (lower) -> 2
    np.testing.assert_array_equal(sense, [g.DAQP_ACTIVE_UPPER, 0, g.DAQP_ACTIVE_LOWER, 0, g.DAQP_ACTIVE_LOWER, 0])


def test_shift_source_is_the_shift_as_a_selection():
    rng = np.random.default_rng(4)
    for shift in (np.eye(6, k=1), np.eye(6, k=1) + np.diag([0, 0, 0, 0, 0, 1.0])):
        source = g.shift_source(shift)
        w = rng.normal(size=6)
        np.testing.assert_array_equal(np.where(source >= 0, w[source], 0.0), shift @ w)
    with pytest.raises(ValueError, match="select one"):
        g.shift_source(0.5 * np.eye(3))


class Shadow:
    """Wraps the ECG's solve: checks the compiled step's QP data against the Python path (FastQP), solves
    with both QP paths, records the largest difference of the commands and returns the fast answer."""

    def __init__(self, ctrl, tol):
        self.model = ctrl.models[0]
        precise = dataclasses.replace(tol, solver=1e-10)
        self.fast, self.reference = g.FastQP(self.model, tol), g.ReferenceQP(self.model, precise)
        self.inner = ctrl.solve
        self.diffs, self.worse, self.gaps = [], [], []

    def __call__(self, axis, x, f, lower, upper, r, box_lo, box_hi):
        np.testing.assert_allclose(f, g.linear_term(self.model, r), rtol=1e-12, atol=1e-12)
        want_lo, want_up = g.constraint_bounds(self.model, x, box_lo, box_hi)
        np.testing.assert_allclose(upper, want_up, rtol=0, atol=1e-12)
        np.testing.assert_allclose(lower[len(self.model.h) :], want_lo[len(self.model.h) :], rtol=0, atol=1e-12)
        w, late = self.inner(axis, x, f, lower, upper, r, box_lo, box_hi)
        np.testing.assert_allclose(w, self.fast.solve(x, r, box_lo, box_hi), atol=1e-12)
        w_ref = self.reference.solve(x, r, box_lo, box_hi)
        self.diffs.append(abs((w[0] + w[-1]) - (w_ref[0] + w_ref[-1])))
        # how much worse the fast answer's objective is, where the reference answer is admissible
        if g.violation(self.model, x, w_ref, box_lo, box_hi) <= 1e-9:
            self.worse.append(g.cost(self.model, w, r) - g.cost(self.model, w_ref, r))
        return w, late


@pytest.mark.slow
# Clarabel may stop at "inaccurate" on these flat QPs: the reference path takes such an answer only if it meets the rows
@pytest.mark.filterwarnings("ignore:Solution may be inaccurate:UserWarning")
def test_fast_and_reference_paths_agree(cfg, resources, small_pattern, small_reference):
    """On every QP of a run (72 steps), both paths reach the same optimum, and the compiled step's QP data is eq. (17)'s.

    The objective is very flat along some directions (R = 0.01 against
    N Q = 3, and many rows nearly active), so an interior-point answer
    (Clarabel) may sit up to ~3e-5 m away in command for a cost 1e-11 higher.
    DAQP's active-set answer is exact to its primal tolerance: its cost is
    never worse than Clarabel's, the costs agree to 1e-9, and the commands to
    1e-4 m (median 1e-6 m). On the worst step seen, OSQP at 1e-12 accuracy
    gives DAQP's command exactly.
    """
    short = dataclasses.replace(cfg, simulation=dataclasses.replace(cfg.simulation, time_limit_s=100 * cfg.timing.Ts))
    ctrl = make("ecg", "ecg", Params(), short, resources)
    ctrl.solve = shadow = Shadow(ctrl, cfg.tolerances)
    simulate(ctrl, small_pattern, small_reference, short)
    diffs = np.array(shadow.diffs)
    assert len(diffs) > 100 and np.median(diffs) < 1e-6 and diffs.max() < 1e-4
    worse = np.array(shadow.worse)
    assert len(worse) > 0.9 * len(diffs) and worse.max() <= 1e-12 and np.abs(worse).max() <= 1e-9


def test_qp_answer_is_optimal_and_admissible(cfg, model):
    """Against the reference path on one step from rest, and its constraints hold."""
    x = np.array([0.1, 0.0])
    r = np.linspace(0.1, 0.16, model.nbar + 1)  # a reference running away
    stride = len(model.box_w) // len(model.pos_w)
    box_lo = np.full(len(model.box_w), -g.UNBOUNDED)
    box_hi = np.full(len(model.box_w), g.UNBOUNDED)
    box_hi[: 3 * stride] = 0.105  # the next three T_s must stay near the start
    fast = g.FastQP(model, cfg.tolerances).solve(x, r, box_lo, box_hi)
    ref = g.ReferenceQP(model, dataclasses.replace(cfg.tolerances, solver=1e-10)).solve(x, r, box_lo, box_hi)
    assert g.violation(model, x, fast, box_lo, box_hi) <= 1e-9
    assert g.cost(model, fast, r) <= g.cost(model, ref, r) + 1e-9
    np.testing.assert_allclose(fast, ref, atol=1e-5)
    y = g.predicted_positions(model, x, fast)
    assert y[1:4].max() <= 0.105 + 1e-9 and y[-1] > 0.13  # it moves on once the boxes allow


def test_shifted_plan_stays_admissible(cfg, model, resources):
    """Recursive feasibility as the controller uses it: the shifted plan from the next state verifies."""
    aset = resources.admissible_set(cfg.governor.nbar)
    x = np.array([0.1, 0.0])
    r = np.full(model.nbar + 1, 0.2)
    no_box = np.full(len(model.box_w), g.UNBOUNDED)
    w = g.FastQP(model, cfg.tolerances).solve(x, r, -no_box, no_box)
    A, B = aset.model.A, aset.model.B
    for _ in range(aset.N):
        x = A @ x + B[:, 0] * (w[0] + w[-1])
    assert g.violation(model, x, g.shift(w), -no_box, no_box) <= 1e-9


@pytest.mark.parametrize("kind, status", [("fail", "fallback"), ("timeout", "fallback_timeout")])
def test_injected_faults_fall_back_to_the_shifted_plan(cfg, resources, small_pattern, small_reference, kind, status):
    """With 20 % of solves failing (or late), the loop completes, counts each fallback and stays admissible.

    The constraints are checked on the true trajectory on the T_f grid by the independent re-simulation.
    """
    from test_simulate import check_on_fine_grid

    ctrl = make("ecg", "ecg", Params(fault_fraction=0.2, fault_kind=kind, fault_seed=3), cfg, resources)
    run = simulate(ctrl, small_pattern, small_reference, cfg)
    statuses = run.steps["status"]
    # each step fails if either axis does: 1 - 0.8^2 = 36 % expected
    assert 0.25 * len(statuses) <= (statuses == status).sum() <= 0.5 * len(statuses)
    assert not (statuses == "fallback_unverified").any()
    assert len(run.machined["j"]) == len(small_pattern)
    check_on_fine_grid(cfg, run, small_pattern)


def test_steady_progress(ecg_run, cfg):
    """No standing still: the known trap (boxes met to solver precision, tested exactly) freezes the machine.

    Every second of the run machines points, and no stretch of 10 steps machines none.
    """
    j = ecg_run.steps["j"]
    gaps = np.diff(j)
    assert np.all(gaps >= 0)
    window = 10
    stalled = np.convolve(gaps > 0, np.ones(window), "valid") == 0
    assert not stalled.any()
    assert (ecg_run.steps["status"] == "optimal").all()


def test_constant_qp_data_are_values(cfg, model):
    """The governor's constant data cannot be changed by a controller by accident."""
    rule = g.StrokeRule.from_config(cfg)
    t = g.targets(np.zeros((1, 2)), np.zeros((1, 2)), 0, np.zeros((2, 2)), rule)
    for value, field in ((rule, "M"), (model, "nbar"), (t, "J")):
        with pytest.raises(dataclasses.FrozenInstanceError):
            setattr(value, field, 0)


def test_reference_path_returns_no_plan_from_an_unfinished_solve(cfg, model):
    """The reference path is the independent check: a solve Clarabel stopped at its iteration limit (status
    user_limit) is no answer, even where its iterate happens to meet every constraint."""
    x = np.array([0.1, 0.0])
    r = np.linspace(0.1, 0.16, model.nbar + 1)
    no_box = np.full(len(model.box_w), g.UNBOUNDED)
    met = 0
    for iterations in range(1, 11):
        qp = g.ReferenceQP(model, cfg.tolerances)
        qp.options["max_iter"] = iterations
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", UserWarning)  # cvxpy: "Solution may be inaccurate"
            w = qp.solve(x, r, -no_box, no_box)
        if qp.problem.status == "user_limit":
            assert w is None
            met += g.violation(model, x, np.array(qp.w.value), -no_box, no_box) <= cfg.tolerances.verify
    assert met > 0  # some unfinished iterate was admissible: the status alone refused it


def test_a_point_at_exactly_the_reach_fits():
    """A point fits an interval while within the reach of the slow stage, the bound included (|y - c| <= reach,
    as the stroke |y_f| <= delta is closed): points exactly the reach away on either side of either axis fit."""
    points = np.array([[0.1, 0.0], [-0.1, 0.0], [0.0, 0.1], [0.0, -0.1], [0.1 + 1e-12, 0.0]])
    J = g.predict_indexes(points, 0, np.zeros((2, 2)), 10, 0.1, 1)
    np.testing.assert_array_equal(J, [0, 4])  # the last, just beyond, does not


def test_predict_indexes_keeps_each_stroke_box_nonempty():
    """With a finite half box, no interval takes a point that would spread the points sharing a box instant
    beyond 2 half on either axis (an empty box); the axes sit at different offsets, so each axis's spread is
    its own."""
    rng = np.random.default_rng(5)
    spread_limited = 0
    for _ in range(40):
        pts = np.cumsum(rng.normal(0, 0.004, (300, 2)), axis=0) + [0.12, -0.07]
        along = np.sort(rng.integers(0, 300, 13))
        Y = pts[along].T + rng.normal(0, 0.003, (2, 13))  # the slow stage follows the path, roughly
        j0 = int(rng.integers(0, along[0] + 1))
        for stride in (1, 3):
            for half in (0.004, 0.008):
                J = g.predict_indexes(pts, j0, Y, 50, 0.02, stride, half)
                np.testing.assert_array_equal(J, brute_force_indexes(pts, j0, Y, 50, 0.02, stride, half))
                spread_limited += not np.array_equal(J, g.predict_indexes(pts, j0, Y, 50, 0.02, stride))
    assert spread_limited > 20  # the half box limited many predictions


def test_predict_indexes_holds_the_points_the_last_plan_was_for():
    """The robust option's hysteresis against the enumeration: with a last step's J, a point that plan was to
    machine by the end of an interval fits it within reach + hold, every other point within reach."""
    rng = np.random.default_rng(6)
    held = 0
    for _ in range(40):
        pts = np.cumsum(rng.normal(0, 0.004, (300, 2)), axis=0) + [0.12, -0.07]
        along = np.sort(rng.integers(0, 300, 13))
        Y = pts[along].T + rng.normal(0, 0.01, (2, 13))
        j0 = int(rng.integers(0, along[0] + 1))
        for stride in (1, 3):
            L = 12 // stride
            last = np.r_[max(j0 - 3, 0), np.sort(rng.integers(j0, j0 + 60, L))]  # the last step's J, one T_s earlier
            for half in (0.008, np.inf):
                J = g.predict_indexes(pts, j0, Y, 50, 0.015, stride, half, 0.01, last)
                want = brute_force_indexes(pts, j0, Y, 50, 0.015, stride, half, 0.01, last)
                np.testing.assert_array_equal(J, want)
                held += not np.array_equal(J, g.predict_indexes(pts, j0, Y, 50, 0.015, stride, half))
    assert held > 20  # the hold let many predictions take more points


def test_reference_path_returns_no_plan_when_the_solver_fails(cfg, model, monkeypatch):
    """A solver error (cvxpy's SolverError, e.g. Clarabel's numerical failure) is no answer: the reference path
    returns None, as for any unfinished solve, and the caller falls back."""
    import cvxpy as cp

    qp = g.ReferenceQP(model, cfg.tolerances)
    no_box = np.full(len(model.box_w), g.UNBOUNDED)

    def fail(*args, **kwargs):
        raise cp.SolverError("Solver 'CLARABEL' failed.")

    monkeypatch.setattr(qp.problem, "solve", fail)
    assert qp.solve(np.array([0.1, 0.0]), np.full(model.nbar + 1, 0.12), -no_box, no_box) is None


def test_choose_applies_the_plan_else_the_verified_shifted_plan():
    """The QP's plan when there is one; else the shifted plan, verified to the tolerance as the QP paths verify
    theirs (a violation equal to it passes, as in DenseQP and ReferenceQP), late or failed as the solve was."""
    plan, shifted, tol = np.array([1.0, 2.0]), np.array([3.0, 4.0]), 1e-9
    never = lambda w: pytest.fail("the QP's own plan is verified by its path")  # noqa: E731
    at_tol, beyond = (lambda w: tol), (lambda w: np.nextafter(tol, 1.0))  # noqa: E731
    cases = [
        ((plan, never, False), plan, g.STATUS_OPTIMAL),
        ((None, at_tol, False), shifted, g.STATUS_FALLBACK),
        ((None, at_tol, True), shifted, g.STATUS_LATE),
        ((None, beyond, False), shifted, g.STATUS_UNVERIFIED),
        ((None, beyond, True), shifted, g.STATUS_UNVERIFIED),
    ]
    for (candidate, violation, late), applied, status in cases:
        got, why = g.choose(candidate, shifted, violation, tol, late)
        assert got is applied and why == status


def test_shift_source_refuses_a_row_that_sums_entries():
    """A selection takes one earlier entry per entry: a shift row with two ones (a sum of two entries) is not one."""
    shift = np.eye(4, k=1)
    shift[0, 3] = 1.0  # entry 0 would take entries 1 and 3
    with pytest.raises(ValueError, match="select one"):
        g.shift_source(shift)


class Scripted:
    """Stands in for DAQP's model in a DenseQP: returns the given answers (w, flag) in turn, records the senses."""

    def __init__(self, answers):
        self.answers, self.senses = list(answers), []

    def update(self, f, bupper, blower, sense):
        self.senses.append(None if sense is None else sense.copy())

    def solve(self):
        w, flag = self.answers.pop(0)
        return np.array(w, dtype=float), 0.0, flag, {"lam": np.zeros(2)}


def test_dense_qp_returns_only_an_optimal_answer_that_meets_its_constraints():
    """An answer is the optimum only if DAQP calls it optimal and it meets lower <= A w <= upper to check_tol:
    an 'optimal' point that violates them (a warm start gone wrong) is solved again from a cold start, and an
    answer of an unfinished solve (iteration limit) is refused even where it happens to meet them."""
    qp = g.DenseQP(2.0 * np.eye(2), np.eye(2), 1e-12, 1e-9)
    f, lower, upper = np.array([-2.0, -2.0]), np.full(2, -g.INFINITE), np.array([0.5, 2.0])
    good, bad = [0.5, 1.0], [0.9, 1.0]  # the optimum; a point beyond the first row's bound
    qp.qp = Scripted([(bad, 1), (good, 1)])
    np.testing.assert_array_equal(qp.solve(f, lower, upper), good)
    assert qp.qp.senses[0] is None and np.array_equal(qp.qp.senses[1], qp.cold)  # DAQP's own start, then cold
    qp.qp = Scripted([(good, -4), (good, -4)])  # stopped at the iteration limit, twice
    assert qp.solve(f, lower, upper) is None and qp.lam is None
    qp.qp = Scripted([(bad, 1), (bad, 2)])
    assert qp.solve(f, lower, upper) is None
    qp.qp = Scripted([(good, 2)])  # DAQP's other optimal exit (soft constraints met) is an answer too
    np.testing.assert_array_equal(qp.solve(f, lower, upper), good)
    at_tol, upper_at_0 = [1e-9, 1.0], np.array([0.0, 2.0])  # beyond the first row's bound by exactly check_tol
    qp.qp = Scripted([(at_tol, 1)])
    np.testing.assert_array_equal(qp.solve(f, lower, upper_at_0), at_tol)  # within it: the tolerance is closed


def test_reference_path_verifies_its_answer_to_the_tolerance(cfg, model, monkeypatch):
    """The reference path returns Clarabel's answer only if its largest violation is within tolerances.verify,
    the bound included (as DenseQP and choose verify theirs)."""
    qp = g.ReferenceQP(model, cfg.tolerances)
    x, r, no_box = np.array([0.1, 0.0]), np.full(model.nbar + 1, 0.12), np.full(len(model.box_w), g.UNBOUNDED)
    tol = cfg.tolerances.verify
    for found, answered in ((tol, True), (np.nextafter(tol, 1.0), False)):
        monkeypatch.setattr(g, "violation", lambda *args, found=found: found)
        assert (qp.solve(x, r, -no_box, no_box) is not None) == answered


def test_carried_active_set_restarts_daqp_at_the_optimum():
    """The shifted warm start in DAQP's own terms (its sense flags: active 1, at the lower bound + 2): the last
    optimum's active set carried on with every row its own successor is the same QP's optimal active set, so
    solving it again takes one iteration (a row carried as inactive, or as immutable, costs more)."""
    f = np.array([-4.0, 4.0, -1.0, 0.0])  # unconstrained optimum (2, -2, 0.5, 0): row 0 at its upper bound, row 1 at its lower
    lower, upper = -np.ones(4), np.ones(4)
    qp = g.DenseQP(2.0 * np.eye(4), np.eye(4), 1e-12, 1e-9, successor=np.arange(4))
    daqp_solve, iterations = qp.qp.solve, []

    def counted():
        out = daqp_solve()
        iterations.append(out[3]["iterations"])
        return out

    qp.qp = type("Counted", (), {"solve": staticmethod(counted), "update": qp.qp.update})()
    for _ in range(2):
        np.testing.assert_allclose(qp.solve(f, lower, upper), [1.0, -1.0, 0.5, 0.0], atol=1e-12)
    assert iterations[0] > 1 and iterations[1:] == [1]


def test_points_spreading_exactly_the_box_width_fit():
    """Points that spread exactly 2 half on an axis leave a stroke box of one point (max c - half = min c + half),
    not an empty one: the index prediction takes them, on either axis (the bound is closed, as the reach is), and
    stops at a point just beyond."""
    half = 0.125  # 2 half = 0.25 exactly
    for a in range(2):
        points = np.zeros((3, 2))
        points[1, a], points[2, a] = 2 * half, 2 * half + 1e-12
        J = g.predict_indexes(points, 0, np.zeros((2, 2)), 10, 1.0, 1, half)
        np.testing.assert_array_equal(J, [0, 2])
        lo, hi = g.stroke_boxes(points, J, half, g.UNBOUNDED, 1)
        assert lo[a, 0] == hi[a, 0] == half


def brute_force_boxes(points, J, half, stride):
    """stroke_boxes's contract by enumeration: box instant i (at t_k + (i + 1) / stride T_s) bounds every interval
    l whose span [t_k+l, t_k+l+1] contains it, by that interval's points' max c - half and min c + half."""
    L = len(J) - 1
    lo, hi = np.full((2, L * stride), -g.UNBOUNDED), np.full((2, L * stride), g.UNBOUNDED)
    for i in range(L * stride):
        for ell in range(L):
            group = points[J[ell] : J[ell + 1]]
            if len(group) and ell * stride <= i + 1 <= (ell + 1) * stride:
                lo[:, i] = np.maximum(lo[:, i], group.max(axis=0) - half)
                hi[:, i] = np.minimum(hi[:, i], group.min(axis=0) + half)
    return lo, hi


def test_stroke_boxes_match_brute_force():
    """Every box instant's bounds, exactly, and nothing else: the last instant carries only the last interval's box."""
    rng = np.random.default_rng(7)
    pts = rng.uniform(0.1, 0.14, (60, 2))
    for J in (np.array([0, 5, 5, 12, 30]), np.array([3, 9, 20, 20, 21])):
        for stride in (1, 3):
            lo, hi = g.stroke_boxes(pts, J, 0.025, g.UNBOUNDED, stride)
            want_lo, want_hi = brute_force_boxes(pts, J, 0.025, stride)
            assert lo.shape == hi.shape == (2, 4 * stride)
            np.testing.assert_array_equal(lo, want_lo)
            np.testing.assert_array_equal(hi, want_hi)


def test_carry_active_reads_the_sign_of_every_multiplier():
    """A multiplier's sign alone says which bound is active, however small or large it is."""
    lam = np.array([0.5, -0.5, 2.0, -2.0, 1e-9, -1e-9])
    sense = np.zeros(6, dtype=np.int32)
    g.carry_active(lam, np.array([1, 2, 3, 0, 5, 4]), sense)
    up, down = g.DAQP_ACTIVE_UPPER, g.DAQP_ACTIVE_LOWER
    np.testing.assert_array_equal(sense, [down, up, down, up, down, up])


def test_choose_calls_a_fallback_failed_unless_told_late():
    """Without ``late``, a verified fallback is the failed solve's (STATUS_FALLBACK), not a late one's."""
    shifted = np.array([3.0, 4.0])
    got, why = g.choose(None, shifted, lambda w: 0.0, 1e-9)
    assert got is shifted and why == g.STATUS_FALLBACK


def test_hold_defaults_to_none():
    """Given the last step's J but no hold (predict_indexes, or a StrokeRule without one), a point the last plan was
    for fits within the reach, as every other point: no hysteresis unless asked for."""
    points = np.array([[0.05, 0.0], [0.5, 0.0]])  # within the reach of the slow stage at 0, and far beyond it
    Y, last = np.zeros((2, 2)), np.array([0, 2])  # the last plan was to machine both by this interval's end
    np.testing.assert_array_equal(g.predict_indexes(points, 0, Y, 10, 0.1, 1, np.inf, last=last), [0, 1])
    rule = g.StrokeRule(reach=0.1, half_box=1.0, M=10, stride=1)
    np.testing.assert_array_equal(g.targets(points, points, 0, Y, rule, last=last).J, [0, 1])
    np.testing.assert_array_equal(g.predict_indexes(points, 0, Y, 10, 0.1, 1, np.inf, 1.0, last), [0, 2])  # with a hold


def test_a_governor_model_named_without_its_axis_is_the_x_axis_s():
    """``governor_model``'s axis defaults to x (0), as every model helper's: with axes that differ, a call naming no
    axis gets the x axis's box and position maps, not the y axis's (one axis's prediction model stands in for the set,
    whose rows these maps do not use)."""
    from types import SimpleNamespace

    from dualstage import sets
    from dualstage.config import load_config

    differ = load_config(overrides={"plant.slow_y": {"model": "second_order", "natural_frequency_hz": 2.5, "damping": 1.0}})
    model, nbar = sets.prediction_model(differ, 0), 3
    aset = SimpleNamespace(n=model.n, nbar=nbar, N=differ.timing.N, model=model, H=np.zeros((1, model.n + nbar + 1)), h=np.zeros(1))
    unnamed, x, y = (g.governor_model(aset, differ, *axis) for axis in ((), (0,), (1,)))
    for field in ("pos_x", "pos_w", "box_x", "box_w"):
        np.testing.assert_array_equal(getattr(unnamed, field), getattr(x, field))
    assert not np.allclose(y.box_w, x.box_w)


def test_step_buffers_are_what_prepare_writes():
    """One buffer per output of the step, of the documented shape for both axes (L = B / stride intervals), zero but
    for the admissibility rows' lower bounds, -INFINITE once for all steps."""
    m, B, nv, stride = 7, 12, 5, 3
    buffers = g.step_buffers(m, B, nv, stride)
    shapes = [(2, nv), (2, B + 1), (2, B // stride), (2, B), (2, B), (2, m + B), (2, m + B), (2, nv)]
    assert [b.shape for b in buffers] == shapes
    lower = buffers[5]
    assert np.all(lower[:, :m] == -g.INFINITE) and np.all(lower[:, m:] == 0.0)
    assert all(np.all(b == 0.0) for i, b in enumerate(buffers) if i != 5)


def test_prepare_matches_numpy_on_random_data():
    """The compiled step's outputs, both axes, against their definitions on random data: the shift as a selection
    (entries taken from entry 0 and none), the positions from it, governor.targets' indexes, eq. (21) and boxes (the
    points run out within the horizon: r stops at the last point), f = F_x x + F_r r + f_last v_(k-1), the bounds."""
    rng = np.random.default_rng(8)
    n, nv, m, stride, L = 3, 4, 5, 2, 3
    B = L * stride
    Ax, b = rng.normal(size=(2, m, n)), rng.normal(size=(2, m))
    box_x, box_w = 0.1 * rng.normal(size=(2, B, n)), 0.1 * rng.normal(size=(2, B, nv))
    Fx, Fr, f_last = rng.normal(size=(2, nv, n)), rng.normal(size=(2, nv, L)), rng.normal(size=(2, nv))
    source = np.array([1, 0, -1, 3])
    arrays = (Ax.transpose(0, 2, 1).copy(), b, box_x, box_x.transpose(0, 2, 1).copy(), box_w, Fx, Fr, f_last, source)
    points = 0.1 + np.cumsum(rng.uniform(0.0, 0.004, (10, 2)), axis=0)
    c_hat = points + 0.001 * rng.normal(size=points.shape)
    reach, half, M, hold = 1.0, 0.02, 4, 0.0
    rule = g.StrokeRule(reach, half, M, stride, hold)
    for first in (True, False):
        for after in (False, True):
            plan, x, last = rng.normal(size=(2, nv)), rng.normal(size=(2, n)), rng.normal(size=2)
            buffers = g.step_buffers(m, B, nv, stride)
            J = g.prepare(first, plan, x, last, arrays, points, c_hat, 2, reach, half, M, stride, after, buffers, hold, np.zeros(L + 1, dtype=np.int64))
            shifted, Y, r, box_lo, box_hi, lower, upper, f = buffers
            want_shifted = plan if first else np.where(source >= 0, plan[:, source], 0.0)
            np.testing.assert_array_equal(shifted, want_shifted)
            want_Y = np.array([np.r_[x[a, 0], box_x[a] @ x[a] + box_w[a] @ shifted[a]] for a in range(2)])
            np.testing.assert_allclose(Y, want_Y, rtol=1e-12, atol=1e-14)
            want = g.targets(points, c_hat, 2, Y, rule, after)
            np.testing.assert_array_equal(J, want.J)
            assert J[-1] == len(points)  # the points ran out: eq. (21) is clipped to the last one
            np.testing.assert_array_equal(r, want.r)
            np.testing.assert_array_equal(box_lo, want.box_lo)
            np.testing.assert_array_equal(box_hi, want.box_hi)
            for a in range(2):
                np.testing.assert_allclose(f[a], Fx[a] @ x[a] + Fr[a] @ r[a] + f_last[a] * last[a], rtol=1e-12, atol=1e-12)
                offset = box_x[a] @ x[a]
                np.testing.assert_allclose(upper[a], np.r_[b[a] - Ax[a] @ x[a], box_hi[a] - offset], rtol=1e-12, atol=1e-12)
                np.testing.assert_allclose(lower[a], np.r_[np.full(m, -g.INFINITE), box_lo[a] - offset], rtol=1e-12, atol=1e-12)


def test_predict_indexes_matches_brute_force_on_either_side_of_zero():
    """The contract holds wherever the axes sit: the same paths mirrored onto negative positions, axis by axis
    (the spans and spreads start from no point at all, not from 0)."""
    rng = np.random.default_rng(9)
    for _ in range(10):
        pts = np.cumsum(rng.normal(0, 0.004, (300, 2)), axis=0) + 0.1
        along = np.sort(rng.integers(0, 300, 13))
        Y = pts[along].T + rng.normal(0, 0.003, (2, 13))
        j0 = int(rng.integers(0, along[0] + 1))
        for sign in ([1.0, 1.0], [-1.0, 1.0], [1.0, -1.0], [-1.0, -1.0]):
            p, y = pts * sign, Y * np.array(sign)[:, None]
            for stride in (1, 3):
                J = g.predict_indexes(p, j0, y, 50, 0.02, stride, 0.006)
                np.testing.assert_array_equal(J, brute_force_indexes(p, j0, y, 50, 0.02, stride, 0.006))


def test_finish_matches_numpy_on_random_data():
    """The applied plan's predicted positions y(t_k..t_k+L) (2, L + 1) and commands (2,), both axes, against their
    definitions (y(t_k) is the measured position, x's first entry); the kernel run as Python (``py_func``, every index
    bounds-checked, which the compiled code is not) gives the same: it reads and writes only its arrays."""
    rng = np.random.default_rng(10)
    n, nv, L = 3, 5, 4
    x, plan = rng.normal(size=(2, n)), rng.normal(size=(2, nv))
    pos_x, pos_w, command = rng.normal(size=(2, L, n)), rng.normal(size=(2, L, nv)), rng.normal(size=nv)
    Y, v = g.finish(x, plan, pos_x, pos_w, command)
    assert Y.shape == (2, L + 1) and v.shape == (2,)
    np.testing.assert_allclose(Y, [np.r_[x[a, 0], pos_x[a] @ x[a] + pos_w[a] @ plan[a]] for a in range(2)], rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(v, plan @ command, rtol=1e-12, atol=1e-12)
    Y_py, v_py = g.finish.py_func(x, plan, pos_x, pos_w, command)
    np.testing.assert_allclose(Y_py, Y, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(v_py, v, rtol=1e-12, atol=1e-12)


def test_kernels_run_as_python_give_the_compiled_results():
    """Compiled code does not check its indexes: a kernel reading or writing past its arrays can still pass every
    test of its results. Run as Python (``py_func``: every index bounds-checked), each kernel gives the compiled
    results on the same data, so it stays within its arrays (the index prediction with half box and hold, the boxes,
    the step, the check and the warm start's carry)."""
    rng = np.random.default_rng(11)
    pts = np.cumsum(rng.normal(0, 0.004, (300, 2)), axis=0) + [0.12, -0.07]
    along = np.sort(rng.integers(0, 300, 13))
    Y = pts[along].T + rng.normal(0, 0.01, (2, 13))
    for stride in (1, 3):
        last = np.r_[0, np.sort(rng.integers(0, 60, 12 // stride))]
        args = (pts, 0, Y, 50, 0.015, stride, 0.008, 0.01, last)
        J = g.predict_indexes(*args)
        np.testing.assert_array_equal(g.predict_indexes.py_func(*args), J)
        lo, hi = g.stroke_boxes(pts, J, 0.025, g.UNBOUNDED, stride)
        lo_py, hi_py = np.empty_like(lo), np.empty_like(hi)
        g.fill_stroke_boxes.py_func(pts, J, 0.025, g.UNBOUNDED, stride, lo_py, hi_py)
        np.testing.assert_array_equal(lo_py, lo)
        np.testing.assert_array_equal(hi_py, hi)
    # the step, on random QP data (as in test_prepare_matches_numpy_on_random_data)
    n, nv, m, stride, L = 3, 4, 5, 2, 3
    B = L * stride
    Ax, b = rng.normal(size=(2, m, n)), rng.normal(size=(2, m))
    box_x, box_w = 0.1 * rng.normal(size=(2, B, n)), 0.1 * rng.normal(size=(2, B, nv))
    arrays = (Ax.transpose(0, 2, 1).copy(), b, box_x, box_x.transpose(0, 2, 1).copy(), box_w, rng.normal(size=(2, nv, n)), rng.normal(size=(2, nv, L)), rng.normal(size=(2, nv)), np.array([1, 0, -1, 3]))
    points = 0.1 + np.cumsum(rng.uniform(0.0, 0.004, (10, 2)), axis=0)
    plan, x, last_v = rng.normal(size=(2, nv)), rng.normal(size=(2, n)), rng.normal(size=2)
    for first in (True, False):
        for after in (False, True):
            outs = []
            for prepare in (g.prepare, g.prepare.py_func):
                buffers = g.step_buffers(m, B, nv, stride)
                J = prepare(first, plan, x, last_v, arrays, points, points, 2, 1.0, 0.02, 4, stride, after, buffers, 0.0, np.zeros(L + 1, dtype=np.int64))
                outs.append((J, buffers))
            np.testing.assert_array_equal(outs[1][0], outs[0][0])
            for mine, compiled in zip(outs[1][1], outs[0][1]):
                np.testing.assert_allclose(mine, compiled, rtol=1e-12, atol=1e-12)
    A, w = rng.normal(size=(30, 6)), rng.normal(size=6)
    lower, upper = A @ w - rng.uniform(-0.1, 1.0, 30), A @ w + rng.uniform(-0.1, 1.0, 30)
    assert g.excess.py_func(A, w, lower, upper) == pytest.approx(g.excess(A, w, lower, upper), rel=1e-12)
    lam, successor = np.array([0.0, 2.0, -1.0, 0.5, 0.0, -3.0]), np.array([1, 0, 4, -1, 5, 2])
    sense, sense_py = np.zeros(6, dtype=np.int32), np.zeros(6, dtype=np.int32)
    g.carry_active(lam, successor, sense)
    g.carry_active.py_func(lam, successor, sense_py)
    np.testing.assert_array_equal(sense_py, sense)


def test_the_block_weight_is_n_times_q():
    """Q-bar = Q I_(nbar N) weighs each block offset N times, once per sub-step (eq. 17): with Q = 2.5 (the shipped
    1.0 cannot tell N Q from N / Q) the block weight is N Q, the Hessian 2 diag(N Q, .., N Q, R), and the cost is
    (17) itself, N Q ||x-bar - Delta r||^2 + R (r(t_k+nbar) - rho)^2, up to the constant."""
    from types import SimpleNamespace

    from dualstage import sets
    from dualstage.config import load_config

    weighted = load_config(overrides={"governor.Q": 2.5, "governor.R": 0.04})
    model, nbar, N = sets.prediction_model(weighted, 0), 3, weighted.timing.N
    aset = SimpleNamespace(n=model.n, nbar=nbar, N=N, model=model, H=np.zeros((1, model.n + nbar + 1)), h=np.zeros(1))
    gm = g.governor_model(aset, weighted)
    assert gm.block_weight == pytest.approx(N * 2.5) and gm.end_weight == pytest.approx(0.04)
    np.testing.assert_allclose(gm.hessian, 2.0 * np.diag([N * 2.5] * nbar + [0.04]), rtol=1e-15)
    rng = np.random.default_rng(12)
    r = rng.normal(size=nbar + 1)

    def eq17(w):
        return N * 2.5 * np.sum((w[:-1] - (r[:-1] - r[-1])) ** 2) + 0.04 * (r[-1] - w[-1]) ** 2

    for _ in range(3):
        w = rng.normal(size=nbar + 1)
        assert g.cost(gm, w, r) - g.cost(gm, np.zeros(nbar + 1), r) == pytest.approx(eq17(w) - eq17(np.zeros(nbar + 1)), rel=1e-12)
