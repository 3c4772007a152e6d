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


def successors_by_definition(pm, cfg, axis=0):
    """row_successors' map from its definition, pair by pair: row j is row i's successor if, after applying the plan
    for T_s (simulated, one T_p at a time), row j over (x, w) is row i scaled by a positive factor, with its bound
    scaled alike; the stroke boxes' rows move one T_s (stride box instants) earlier."""
    model = prediction_model(cfg, axis)
    n, nv = pm.Ax.shape[1], pm.Aw.shape[1]
    advance = np.zeros((n + nv, n + nv))  # (x, w) -> (x', shift w), column by column
    for c in range(n + nv):
        x, w = np.eye(n + nv)[c, :n], np.eye(n + nv)[c, n:]
        for _ in range(cfg.timing.N):
            x = model.A @ x + model.B[:, 0] * (pm.command @ w)
        advance[:, c] = np.r_[x, pm.shift @ w]
    rows = np.hstack([pm.Ax, pm.Aw])
    m, B = len(pm.b), len(pm.box_w)
    stride = B // len(pm.pos_w)
    successor = np.full(m + B, -1)
    for j in range(m):
        image = rows[j] @ advance
        scale = np.linalg.norm(image)
        if scale > 1e-9:
            same = np.all(np.abs(image / scale - rows) <= 1e-7, axis=1) & np.isclose(pm.b[j] / scale, pm.b, rtol=1e-7, atol=1e-12)
            successor[:m][same] = j
    successor[m + stride :] = np.arange(m, m + B - stride)
    return successor


def test_successors_are_every_matching_row_pair(cfg, resources):
    """The map finds every row whose image one T_s later is another row (not only some), and no other pair: the
    shifted warm start then starts from every active constraint that still exists, in its new place."""
    spec = cfg.controllers["ecg_track"]
    pm = make("ecg_track", spec.kind, spec.params, cfg, resources).plan_model
    got, want = row_successors(pm, cfg), successors_by_definition(pm, cfg)
    m = len(pm.b)
    assert got.dtype == np.int64 and len(got) == m + len(pm.box_w)
    assert 0.5 * m < np.count_nonzero(want[:m] >= 0) < m  # some rows have a successor, not all (P-tilde's tail)
    np.testing.assert_array_equal(got, want)


@pytest.fixture(scope="module")
def mixed_orders():
    """A second-order x axis and a third-order y axis (test_golden's servo with an amplifier lag), nbar = 2, N = 2:
    the axes' plans differ in state dimension and in row count, so the planner pads them to one shape."""
    from test_golden import THIRD_ORDER

    from dualstage.config import load_config
    from dualstage.controllers import Resources

    cfg = load_config(overrides={"governor.nbar": 2, "timing.N": 2, "plant.slow_y": THIRD_ORDER})
    spec = cfg.controllers["ecg_track"]
    return cfg, make("ecg_track", spec.kind, spec.params, cfg, Resources(cfg))


def test_padded_axes_keep_their_own_constraints_and_successors(mixed_orders):
    """Each axis's padded plan reads, on its state padded with zeros, exactly as its own plan (the extra rows are
    0 <= 1), and its warm start carries each row to that row's own successor (definition above), in the padded places."""
    from dualstage.controllers.planning import padded_plans

    cfg, ctrl = mixed_orders
    plans = [ctrl.plan_for(m) for m in ctrl.models]
    (n0, m0), (n1, m1) = [(p.Ax.shape[1], len(p.b)) for p in plans]
    assert n0 < n1 and m0 != m1
    n, m = max(n0, n1), max(m0, m1)
    rng = np.random.default_rng(3)
    for a, (pm, padded) in enumerate(zip(plans, padded_plans(plans))):
        extra = m - len(pm.b)
        assert padded.Ax.shape == (m, n) and padded.Aw.shape == (m, pm.Aw.shape[1]) and padded.b.shape == (m,)
        for _ in range(3):
            x, w = rng.normal(size=pm.Ax.shape[1]), rng.normal(size=pm.Aw.shape[1])
            xp = np.r_[x, np.zeros(n - len(x))]
            np.testing.assert_allclose(padded.Ax @ xp + padded.Aw @ w - padded.b, np.r_[pm.Ax @ x + pm.Aw @ w - pm.b, -np.ones(extra)], atol=1e-12)
            for k in ("pos", "box"):
                np.testing.assert_allclose(getattr(padded, f"{k}_x") @ xp, getattr(pm, f"{k}_x") @ x, atol=1e-12)
            np.testing.assert_allclose(padded.Fx @ xp, pm.Fx @ x, atol=1e-12)
        for k in ("pos_w", "box_w", "hessian", "Fr", "f_last", "shift", "command", "hold"):
            np.testing.assert_array_equal(getattr(padded, k), getattr(pm, k))
        own = successors_by_definition(pm, cfg, a)
        boxes = own[len(pm.b) :]
        want = np.r_[own[: len(pm.b)], np.full(extra, -1), np.where(boxes >= 0, boxes + extra, -1)]
        np.testing.assert_array_equal(ctrl.qps[a].successor, want)
        np.testing.assert_array_equal(row_successors(pm, cfg, a), own)


def test_axes_of_different_order_keep_every_limit(mixed_orders, small_pattern, small_reference):
    """The padded planner on axes of different order: every point machined as planned, no stroke violation, the clip
    never engaged, every step optimal, every limit kept on the T_f grid (independent re-simulation, per axis)."""
    from test_simulate import check_on_fine_grid

    cfg, ctrl = mixed_orders
    planned = dataclasses.replace(cfg, simulation=dataclasses.replace(cfg.simulation, machining="planned"))
    run = simulate(ctrl, small_pattern, small_reference, planned)
    assert len(run.machined["j"]) == len(small_pattern) and set(run.steps["status"]) == {"optimal"}
    assert run.steps["violations"].sum() == 0 and run.steps["clipped"].sum() == 0
    check_on_fine_grid(planned, run, small_pattern)


def test_a_successor_is_the_same_direction_and_the_same_bound(cfg):
    """Of a made-up plan model (a plan that holds w, v = w_1): a row whose image one T_s later is another row's direction
    with that row's bound is its successor; one with the direction but another bound (a parallel constraint), or
    with the bound but a direction 0.05 rad off, is not."""
    from dualstage.controllers.planning import PlanModel

    model = prediction_model(cfg)
    n, nv, L = model.n, 2, 2
    shift, command = np.eye(nv), np.array([1.0, 0.0])
    A_N = np.linalg.matrix_power(model.A, cfg.timing.N)
    B_N = sum(np.linalg.matrix_power(model.A, i) @ model.B[:, 0] for i in range(cfg.timing.N))
    advance = np.block([[A_N, np.outer(B_N, command)], [np.zeros((nv, n)), shift]])
    rng = np.random.default_rng(5)
    u, v = (d / np.linalg.norm(d) for d in rng.normal(size=(2, n + nv)))
    tilted = np.cos(0.05) * v + np.sin(0.05) * np.linalg.qr(np.c_[v, rng.normal(size=n + nv)])[0][:, 1]

    def before(target, bound):
        """The unit row (and its bound) that reads as ``target <= bound`` one T_s later."""
        row = np.linalg.solve(advance.T, target)
        scale = np.linalg.norm(row)
        return row / scale, bound / np.linalg.norm(target) / scale

    rows, b = [u, v], [0.3, 0.2]
    for target, bound in ((u, 0.3), (u, 0.45), (tilted, 0.2 * np.linalg.norm(tilted))):  # rows 2, 3, 4
        row, bound = before(target, bound)
        rows.append(row), b.append(bound)
    rows, b = np.array(rows), np.array(b)
    zero = np.zeros((2 * L, n))
    pm = PlanModel(Ax=rows[:, :n], Aw=rows[:, n:], b=b, pos_x=zero[:L], pos_w=np.zeros((L, nv)), box_x=zero, box_w=np.zeros((2 * L, nv)),
                   hessian=np.eye(nv), Fx=np.zeros((nv, n)), Fr=np.zeros((nv, L)), f_last=np.zeros(nv), shift=shift, command=command,
                   hold=np.ones(nv))  # fmt: skip
    succ = row_successors(pm, cfg)
    np.testing.assert_array_equal(succ[:5], [2, -1, -1, -1, -1])
    np.testing.assert_array_equal(succ[5:], [-1, -1, 5, 6])  # the boxes: one T_s is stride = 2 box instants here


def made_up_plan(cfg, rows, b, L, B):
    """A made-up plan model over the rows (x part, then w part) and bounds b: a plan that holds w, v = w_1, with L
    positions and B box instants (zero maps: only their counts matter to the successors)."""
    from dualstage.controllers.planning import PlanModel

    n = prediction_model(cfg).n
    nv = rows.shape[1] - n
    shift, command = np.eye(nv), np.r_[1.0, np.zeros(nv - 1)]
    return PlanModel(Ax=rows[:, :n], Aw=rows[:, n:], b=np.asarray(b, dtype=float), pos_x=np.zeros((L, n)), pos_w=np.zeros((L, nv)),
                     box_x=np.zeros((B, n)), box_w=np.zeros((B, nv)), hessian=np.eye(nv), Fx=np.zeros((nv, n)), Fr=np.zeros((nv, L)),
                     f_last=np.zeros(nv), shift=shift, command=command, hold=np.ones(nv))  # fmt: skip


def made_up_advance(cfg, nv):
    """(x, w) -> (x', w) of made_up_plan's plan one T_s later."""
    model = prediction_model(cfg)
    n = model.n
    A_N = np.linalg.matrix_power(model.A, cfg.timing.N)
    B_N = sum(np.linalg.matrix_power(model.A, i) @ model.B[:, 0] for i in range(cfg.timing.N))
    return np.block([[A_N, np.outer(B_N, np.r_[1.0, np.zeros(nv - 1)])], [np.zeros((nv, n)), np.eye(nv)]])


def test_the_boxes_move_by_the_box_instants_of_one_step_not_by_the_plan_length(cfg):
    """The stroke boxes' successors move stride = B / L box instants (one T_s) earlier, L the plan model's positions:
    here 3 positions, 6 box instants (stride 2) and a plan of 2 entries, so the plan's length (which every shipped
    plan shares with L) would give another stride."""
    n, nv, L, B = prediction_model(cfg).n, 2, 3, 6
    rows = np.eye(n + nv)[:1]
    pm = made_up_plan(cfg, rows, [0.1], L, B)
    succ = row_successors(pm, cfg)
    np.testing.assert_array_equal(succ[1:], [-1, -1, 1, 2, 3, 4])


def test_the_same_bound_is_to_1e_9_or_1e_9_relative_above_1(cfg):
    """row_successors' "same bound": |b_i - b_j / |image j|| <= 1e-9 max(1, |b_i|). Four rows and their predecessors
    (made so that one T_s later they read as that row with the bound given): a bound 0 matched by 5e-10 (below 1 the
    tolerance is absolute: a zero bound up to rounding is zero), 0.3 not by 1.5e-9, 500 by 500 (1 + 5e-10) (above 1
    it is relative) and not by 500 (1 + 1.5e-9)."""
    n, nv, L = prediction_model(cfg).n, 2, 2
    advance = made_up_advance(cfg, nv)
    rng = np.random.default_rng(13)
    directions = [d / np.linalg.norm(d) for d in rng.normal(size=(4, n + nv))]
    bounds = [0.0, 0.3, 500.0, 500.0]
    later = [5e-10, 0.3 + 1.5e-9, 500.0 * (1 + 5e-10), 500.0 * (1 + 1.5e-9)]
    rows, b = list(directions), list(bounds)
    for u, bound in zip(directions, later):
        row = np.linalg.solve(advance.T, u)  # row @ advance = u: the row that reads as u <= bound one T_s later
        scale = np.linalg.norm(row)
        rows.append(row / scale), b.append(bound / scale)
    pm = made_up_plan(cfg, np.array(rows), b, L, 2 * L)
    succ = row_successors(pm, cfg)
    np.testing.assert_array_equal(succ[:8], [4, -1, 6, -1, -1, -1, -1, -1])


def test_the_plan_model_is_the_x_axis_s_and_successors_default_to_x(mixed_orders):
    """With axes that differ, the controller's plan_model (what tests and subclasses read as the plan) is the x
    axis's, padded to the common shape; and row_successors without an axis is the x axis's (as every model helper's)."""
    from dualstage.controllers.planning import padded_plans

    cfg, ctrl = mixed_orders
    plans = [ctrl.plan_for(m) for m in ctrl.models]
    x, y = padded_plans(plans)
    for k in ("Ax", "Aw", "b", "pos_x", "box_x", "box_w", "Fx"):
        np.testing.assert_array_equal(getattr(ctrl.plan_model, k), getattr(x, k))
    assert not np.array_equal(ctrl.plan_model.b, y.b)
    np.testing.assert_array_equal(row_successors(plans[0], cfg), row_successors(plans[0], cfg, 0))


def test_a_plan_model_is_frozen(cfg):
    """A plan model is shared by the controller's kernels and QPs, set up once: it cannot be changed in place."""
    pm = made_up_plan(cfg, np.eye(prediction_model(cfg).n + 2)[:1], [0.1], 2, 4)
    with pytest.raises(dataclasses.FrozenInstanceError):
        pm.b = pm.b + 1.0


KERNELS = ("predict_indexes", "fill_stroke_boxes", "positions_into", "prepare", "excess", "carry_active", "finish")  # the step's


def short_run(cfg, steps):
    return dataclasses.replace(cfg, simulation=dataclasses.replace(cfg.simulation, time_limit_s=steps * cfg.timing.Ts))


def test_the_warm_up_and_the_steps_run_as_python_give_the_compiled_run(mixed_orders, small_pattern, small_reference, monkeypatch):
    """Compiled kernels do not check their indexes, so a warm-up call (PlanningController._compile) or a step with
    an array too short (the last step's J of reset, a plan, a state) reads past it unseen. With every kernel of the
    step run as Python (``py_func``: bounds-checked; the kernels they call too), the warm-up writes the buffers the
    compiled one does, and a run gives the compiled run's commands and statuses."""
    from dualstage import governor as g

    cfg, ctrl = mixed_orders
    short = short_run(cfg, 12)
    compiled = simulate(ctrl, small_pattern, small_reference, short)
    ctrl._compile()
    warm = [b.copy() for b in ctrl.buffers]
    for name in KERNELS:
        monkeypatch.setattr(g, name, getattr(g, name).py_func)
    for b in ctrl.buffers:
        b[...] = np.nan
    ctrl.buffers[5][:, : len(ctrl.plan_model.b)] = -g.INFINITE  # step_buffers' once-for-all bounds (only them)
    ctrl._compile()
    for mine, theirs in zip(ctrl.buffers, warm):
        np.testing.assert_allclose(mine, theirs, rtol=1e-12, atol=1e-12)
    python = simulate(ctrl, small_pattern, small_reference, short)
    assert list(python.steps["status"]) == list(compiled.steps["status"]) and len(compiled.steps["k"]) == 13
    for k in ("vx", "vy"):
        np.testing.assert_allclose(python.steps[k], compiled.steps[k], rtol=0, atol=1e-9)


def test_the_warm_up_compiles_the_kernels_for_the_step_s_types(mixed_orders, small_pattern, small_reference, monkeypatch):
    """PlanningController._compile calls each kernel of the step with the types the step calls it with (numba.typeof
    of every argument), so the first control step compiles nothing (its solve time is the solver's)."""
    import numba

    from dualstage import governor as g

    cfg, ctrl = mixed_orders
    calls, phase = {"warm-up": set(), "step": set()}, ["warm-up"]
    for name in ("prepare", "excess", "carry_active", "finish"):

        def recording(*args, kernel=getattr(g, name), name=name):
            calls[phase[0]].add((name, tuple(numba.typeof(a) for a in args)))
            return kernel(*args)

        monkeypatch.setattr(g, name, recording)
    ctrl._compile()
    phase[0] = "step"
    simulate(ctrl, small_pattern, small_reference, short_run(cfg, 6))
    assert {name for name, _ in calls["step"]} == {"prepare", "excess", "carry_active", "finish"}
    assert calls["step"] <= calls["warm-up"], calls["step"] - calls["warm-up"]


def fail_the_second_step(ctrl, monkeypatch, record):
    """Both QPs of ``ctrl`` fail at step 1 (None: the base planner's failed solve, no deadline); ``record(decision)``
    after every step."""
    failing = [False]
    for qp in ctrl.qps:
        monkeypatch.setattr(qp, "solve", lambda f, lower, upper, solve=qp.solve: None if failing[0] else solve(f, lower, upper))
    step = ctrl.step

    def stepping(obs):
        failing[0] = obs.k == 1
        decision = step(obs)
        record(decision)
        return decision

    monkeypatch.setattr(ctrl, "step", stepping)


def test_a_failed_solve_applies_the_last_plan_shifted_one_block_as_a_fallback(mixed_orders, small_pattern, small_reference, monkeypatch):
    """When both QPs fail at step 1 (no deadline, the base planner's solve), the step applies step 0's plan shifted
    by one block (not the plan as it was: only step 0 takes the plan unshifted) and says ``fallback``, not late."""
    cfg, ctrl = mixed_orders
    plans = []
    fail_the_second_step(ctrl, monkeypatch, lambda decision: plans.append(ctrl.plan.copy()))
    run = simulate(ctrl, small_pattern, small_reference, short_run(cfg, 2))
    pm = ctrl.plan_model
    assert list(run.steps["status"]) == ["optimal", "fallback", "optimal"]
    np.testing.assert_allclose(plans[1], plans[0] @ pm.shift.T, rtol=0, atol=0)
    v0, v1 = plans[0] @ pm.command, plans[0] @ pm.shift.T @ pm.command
    assert not np.allclose(v0, v1)
    np.testing.assert_allclose([run.steps["vx"][1], run.steps["vy"][1]], v1, rtol=1e-12)


def test_the_next_step_holds_the_points_of_the_last_solved_step_only(mixed_orders, small_pattern, small_reference, monkeypatch):
    """The index predictor's hysteresis (the robust option's hold) gets the last step's J only if that step solved its
    QPs (a fallback's plan was not made for its J): over steps optimal, fallback, optimal the step's prepare gets reset's
    nothing held, step 0's J, then nothing held again."""
    from dualstage import governor as g

    cfg, ctrl = mixed_orders
    held, planned = [], []

    def recording(*args, prepare=g.prepare):
        held.append(args[-1].copy())
        return prepare(*args)

    monkeypatch.setattr(g, "prepare", recording)
    fail_the_second_step(ctrl, monkeypatch, lambda decision: planned.append(decision.planned.copy()))
    run = simulate(ctrl, small_pattern, small_reference, short_run(cfg, 2))
    assert list(run.steps["status"]) == ["optimal", "fallback", "optimal"]
    nothing = np.zeros(len(ctrl.plan_model.pos_w) + 1, dtype=np.int64)
    assert planned[0][-1] > 0  # step 0 planned points: its J is not "nothing held"
    np.testing.assert_array_equal(held[0], nothing)
    np.testing.assert_array_equal(held[1], planned[0])
    np.testing.assert_array_equal(held[2], nothing)
