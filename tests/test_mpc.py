"""The bounded tracking-error MPC baseline."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg
import scipy.optimize

from dualstage import sets
from dualstage.controllers import make
from dualstage.controllers.mpc import Params
from dualstage.governor import UNBOUNDED


# the module's controller (its rows: seconds to build) is built once: the module on one xdist worker
pytestmark = pytest.mark.xdist_group("mpc")


@pytest.fixture(scope="module")
def ctrl(cfg, resources):
    return make("mpc", "mpc", cfg.controllers["mpc"].params, cfg, resources)


@pytest.mark.slow
def test_rows_are_irredundant_but_equivalent(cfg, resources, ctrl):
    """Removing redundant rows over (x, u) keeps the feasible set: same LP optima as the full rows."""
    m = ctrl.models[0]
    H_full = np.hstack([m.Gx, m.Gu])
    assert len(m.g) < 6 * cfg.timing.N * m.horizon * cfg.sets.intersample_points  # many of the per-point rows were implied
    rng = np.random.default_rng(0)
    terminal = resources.admissible_set(0)
    full = mpc_model_rows(cfg, terminal, m.horizon)
    for _ in range(10):
        c = rng.normal(size=H_full.shape[1])
        a = scipy.optimize.linprog(-c, A_ub=H_full, b_ub=m.g, bounds=(None, None), method="highs")
        b = scipy.optimize.linprog(-c, A_ub=full[0], b_ub=full[1], bounds=(None, None), method="highs")
        assert a.fun == pytest.approx(b.fun, rel=1e-7, abs=1e-9)


def mpc_model_rows(cfg, terminal, H):
    """The unreduced rows, built independently of mpc_model: outputs at every constrained point of every
    sub-step (matrix exponential at the offsets; with the hull, its vertex maps, tested in test_sets), the left
    limits at block ends, and the terminal set; with ``sets.intersample: paper``, Y at the T_p instants only
    (Sec. IV-A.1)."""
    from dualstage.plant import slow_stage

    model = sets.prediction_model(cfg)
    lo, hi = sets.bounds_at_instants(cfg, 0, H - 1)
    paper = cfg.sets.intersample == "paper"
    q = 1 if paper else cfg.sets.intersample_points
    Gx, Gv = sets.offset_maps(cfg)
    sys = slow_stage(cfg.plant.slow)
    n, N = model.n, cfg.timing.N
    big = np.zeros((n + 1, n + 1))
    big[:n, :n], big[:n, n:] = sys.A, sys.B
    C, D = np.asarray(sys.C), np.asarray(sys.D)
    rows, b = [], []
    x = np.hstack([np.eye(n), np.zeros((n, H))])
    for k in range(H * N):
        e = np.zeros((1, n + H))
        e[0, n + k // N] = 1.0
        for s in range(q + 1 if k % N == N - 1 and not paper else q):
            if sets.uses_hull(cfg):
                z = Gx[s] @ x + Gv[s][:, None] @ e
            else:
                E = scipy.linalg.expm(big * s * cfg.timing.Tp / q)
                z = C @ (E[:n, :n] @ x + E[:n, n:] @ e) + D @ e
            rows += [z, -z]
            b += [hi, -lo]
        x = model.A @ x + model.B @ e
    e = np.zeros((1, n + H))
    e[0, -1] = 1.0
    rows.append(terminal.H @ np.vstack([x, e]))
    b.append(terminal.h)
    return np.vstack(rows), np.concatenate(b)


@pytest.mark.slow
def test_shifted_solution_is_feasible(cfg, ctrl):
    """Recursive feasibility: solve, apply the first command for T_s, and the shifted plan verifies.

    The QP's linear term and Hessian are written out here from the MPC's cost and compared with the planner's.
    """
    from dualstage.governor import excess

    m, pm = ctrl.models[0], ctrl.plan_model
    p = ctrl.params
    x = np.array([0.1, 0.0])
    r = np.full(m.horizon + 1, 0.18)
    f = 2.0 * p.tracking_weight * m.pos_u.T @ (m.pos_x @ x - r)
    f[0] -= 2.0 * p.rate_weight * x[0]
    np.testing.assert_allclose(pm.Fx @ x + pm.Fr @ r + pm.f_last * x[0], f, atol=1e-12)
    diff = np.eye(m.horizon) - np.eye(m.horizon, k=-1)
    np.testing.assert_allclose(pm.hessian, 2 * (p.tracking_weight * m.pos_u.T @ m.pos_u + p.rate_weight * diff.T @ diff))
    no_box = np.full(len(m.box_u), UNBOUNDED)

    def bounds(x):
        upper = np.r_[m.g - m.Gx @ x, no_box - m.box_x @ x]
        return np.r_[np.full(len(m.g), -1e30), -no_box - m.box_x @ x], upper

    u = ctrl.qps[0].solve(f, *bounds(x))
    assert excess(ctrl.A[0], u, *bounds(x)) <= 1e-9
    aset = sets.prediction_model(cfg)
    for _ in range(cfg.timing.N):
        x = aset.A @ x + aset.B[:, 0] * u[0]
    shifted = pm.shift @ u
    np.testing.assert_array_equal(shifted, np.r_[u[1:], u[-1]])
    assert excess(ctrl.A[0], shifted, *bounds(x)) <= 1e-9
    assert u[0] > 0.1  # it moves towards the reference


def test_params_validated():
    with pytest.raises(ValueError, match="tracking_weight"):
        Params(tracking_weight=0.0)


def test_params_and_model_cannot_change_after_they_are_made(cfg):
    """The parameters are checked once, when made (a field set later would bypass the check), and the condensed
    model is shared by the steps: neither can be changed. An entry without parameters is the shipped ``mpc``."""
    import dataclasses

    from dualstage.controllers.mpc import MpcModel

    assert Params() == cfg.controllers["mpc"].params
    with pytest.raises(dataclasses.FrozenInstanceError):
        Params().tracking_weight = -1.0
    model = MpcModel(*(np.zeros((1, 1)),) * 7, horizon=1)
    with pytest.raises(dataclasses.FrozenInstanceError):
        model.horizon = 2


@pytest.mark.slow
def test_a_fast_servo_builds_and_keeps_the_feasible_set():
    """A 10 Hz servo's condensed rows once sent the redundancy removal into an endless loop (an LP answer
    whose ray met an already kept row first, a near tie): it must end, and keep the feasible set."""
    import signal

    from dualstage.config import load_config
    from dualstage.controllers import Resources
    from dualstage.controllers.mpc import mpc_model

    fast = load_config(overrides={"plant.slow.natural_frequency_hz": 10.0})
    terminal = Resources(fast).admissible_set(0)

    def stuck(signum, frame):
        raise TimeoutError("mpc_model did not end in 300 s")

    previous = signal.signal(signal.SIGALRM, stuck)
    signal.alarm(300)  # seconds on this machine when idle; the loop never ended
    try:
        m = mpc_model(fast, Params(), terminal)
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, previous)
    full = mpc_model_rows(fast, terminal, m.horizon)
    rng = np.random.default_rng(1)
    H_kept = np.hstack([m.Gx, m.Gu])
    for _ in range(10):
        c = rng.normal(size=H_kept.shape[1])
        a = scipy.optimize.linprog(-c, A_ub=H_kept, b_ub=m.g, bounds=(None, None), method="highs")
        b = scipy.optimize.linprog(-c, A_ub=full[0], b_ub=full[1], bounds=(None, None), method="highs")
        assert a.fun == pytest.approx(b.fun, rel=1e-7, abs=1e-9)


def test_tracking_terms_are_the_tracking_cost():
    """0.5 w'Hw + (F_x x + F_r r)'w is q sum_l (y(t_k+l) - r(t_k+l))^2, l = 1..L, up to a constant in w, for a
    weight q other than 1; the desired position at the last instant t_k+L is r(t_k+L-1) again (eq. 21 has L values)."""
    from dualstage.controllers.mpc import tracking_terms

    rng = np.random.default_rng(5)
    L, n, nv, q = 5, 3, 4, 3.5
    pos_x, pos_w = rng.normal(size=(L, n)), rng.normal(size=(L, nv))
    x, r = rng.normal(size=n), rng.normal(size=L)  # r(t_k..t_k+L-1)

    def tracking(w):
        y = pos_x @ x + pos_w @ w  # y(t_k+1..t_k+L)
        return q * sum((y[i] - r[min(i + 1, L - 1)]) ** 2 for i in range(L))

    H, Fx, Fr = tracking_terms(pos_x, pos_w, q)
    for _ in range(5):
        w = rng.normal(size=nv)
        np.testing.assert_allclose(0.5 * w @ H @ w + (Fx @ x + Fr @ r) @ w, tracking(w) - tracking(np.zeros(nv)), rtol=1e-10)


@pytest.mark.parametrize("reading", ["paper", pytest.param("tightened", marks=pytest.mark.slow)])  # tightened: ~10 s (its margins)
def test_rows_are_y_at_the_reading_s_points_with_a_binding_acceleration_limit(cfg, reading):
    """The MPC imposes Y where the set's reading says: with ``sets.intersample: paper`` at the T_p instants only, as
    the paper's set does; tightened, at every constrained point and at the acceleration's left limit at each block
    end (the old command's). Same feasible set as the rows written out here, with an acceleration limit that binds
    (at the default 10 m/s^2 the velocity limit keeps every left limit below it): paper, the LP reaches past a_max
    at the first block end's left limit; tightened, it stops at the tightened bound."""
    import dataclasses

    from dualstage.controllers import Resources
    from dualstage.controllers.mpc import mpc_model
    from dualstage.plant import slow_stage

    limits = dataclasses.replace(cfg.limits, acceleration=(-1.0, 1.0))
    c = dataclasses.replace(cfg, sets=dataclasses.replace(cfg.sets, intersample=reading), limits=limits)
    terminal = Resources(c).admissible_set(0)
    m = mpc_model(c, Params(), terminal)
    G = np.hstack([m.Gx, m.Gu])
    full = mpc_model_rows(c, terminal, m.horizon)
    model, sys, n, N = sets.prediction_model(c), slow_stage(c.plant.slow), m.Gx.shape[1], c.timing.N
    X = np.hstack([np.eye(n), np.zeros((n, m.horizon))])
    first = np.zeros((1, n + m.horizon))
    first[0, n] = 1.0
    for _ in range(N):
        X = model.A @ X + model.B @ first
    left_limit = (np.asarray(sys.C) @ X + np.asarray(sys.D) @ first)[2]  # d2y/dt2 at the first block end under u_0
    rng = np.random.default_rng(1)
    highest = []
    for direction in [left_limit, *rng.normal(size=(5, G.shape[1]))]:
        a = scipy.optimize.linprog(-direction, A_ub=G, b_ub=m.g, bounds=(None, None), method="highs")
        b = scipy.optimize.linprog(-direction, A_ub=full[0], b_ub=full[1], bounds=(None, None), method="highs")
        assert a.fun == pytest.approx(b.fun, rel=1e-7, abs=1e-9)
        highest.append(-a.fun)
    bound = sets.bounds_at_instants(c)[1][2]
    if reading == "paper":
        assert highest[0] > limits.acceleration[1]
    else:
        assert highest[0] == pytest.approx(bound, rel=1e-7)


def test_a_higher_order_stage_gets_the_margins_of_the_ecg_s_horizon():
    """The MPC's plan of H commands is an ECG plan of H - 1 blocks, which the ECG's set's inter-sample margins
    cover: with a fourth-order stage (its margins come from the admitted states, so they depend on the horizon)
    its rows are those written out here with the ECG's margins, and the start's acceleration reaches their bound."""
    from dualstage.config import load_config
    from dualstage.controllers import Resources
    from dualstage.controllers.mpc import mpc_model

    w, w2 = 2 * np.pi * 4.0, 2 * np.pi * 20.0  # the default servo, and a 20 Hz mode in series
    den = np.polymul([1.0, 2 * 0.8 * w, w * w], [1.0, 2 * 0.5 * w2, w2 * w2])
    stage = {"model": "transfer_function", "num": [w * w * w2 * w2], "den": [float(c) for c in den]}
    c = load_config(overrides={"governor.nbar": 2, "timing.N": 2, "plant.slow": stage})
    terminal = Resources(c).admissible_set(0)
    m = mpc_model(c, Params(), terminal)
    G = np.hstack([m.Gx, m.Gu])
    full = mpc_model_rows(c, terminal, m.horizon)
    start = np.r_[np.asarray(sets.axis_stage(c, 0).C)[2], np.zeros(m.horizon)]  # d2y/dt2 at t_k (D = 0)
    rng = np.random.default_rng(2)
    for direction in [start, *rng.normal(size=(5, G.shape[1]))]:
        a = scipy.optimize.linprog(-direction, A_ub=G, b_ub=m.g, bounds=(None, None), method="highs")
        b = scipy.optimize.linprog(-direction, A_ub=full[0], b_ub=full[1], bounds=(None, None), method="highs")
        assert a.fun == pytest.approx(b.fun, rel=1e-7, abs=1e-9)
        if direction is start:
            assert -a.fun == pytest.approx(sets.bounds_at_instants(c)[1][2], rel=1e-9)


@pytest.mark.slow  # three MPC models and two sets: seconds
def test_axes_with_one_model_share_one_mpc_model(cfg, resources):
    """The default axes share a slow-stage model: the y axis gets the x axis's MPC model, built once, and it is the
    model the y axis builds by itself; axes that differ get each its own (a short horizon keeps the builds quick)."""
    from dualstage.config import load_config
    from dualstage.controllers import Resources
    from dualstage.controllers.mpc import mpc_model

    params = Params(horizon=3)
    shared = make("mpc", "mpc", params, cfg, resources)
    assert shared.models[1] is shared.models[0]
    alone = mpc_model(cfg, params, resources.admissible_set(0, 1), 1)
    for field in ("Gx", "Gu", "g", "pos_x", "pos_u", "box_x", "box_u"):
        np.testing.assert_array_equal(getattr(alone, field), getattr(shared.models[1], field))
    differ = load_config(overrides={"plant.slow_y": {"model": "second_order", "natural_frequency_hz": 2.5, "damping": 1.0}})
    own = make("mpc", "mpc", params, differ, Resources(differ))
    assert own.models[1] is not own.models[0] and not np.array_equal(own.models[1].pos_u, own.models[0].pos_u)


def test_controllers_of_one_resources_build_each_model_once(cfg, request, monkeypatch):
    """MPCs made with one Resources (the offline planner's warm starts, a study's runs of one machine) share each
    axis's model, built once; other parameters and other resources build their own."""
    import dualstage.controllers.mpc as mpc
    from conftest import cached_resources

    built, build = [], mpc.mpc_model
    monkeypatch.setattr(mpc, "mpc_model", lambda *a, **k: built.append(a[1]) or build(*a, **k))
    params, other = Params(horizon=3), Params(horizon=3, rate_weight=0.02)
    shared = cached_resources(cfg, request)
    first, second = (make("mpc", "mpc", params, cfg, shared) for _ in range(2))
    assert built == [params] and second.models[0] is first.models[0]
    make("mpc", "mpc", other, cfg, shared)
    make("mpc", "mpc", params, cfg, cached_resources(cfg, request))
    assert built == [params, other, params]


def test_params_accept_their_ranges_edges_included():
    """The horizon is a whole number of T_s steps (0: the ECG's nbar), q positive, q_du may be 0 (no rate term)."""
    assert Params(horizon=0).horizon == 0 and Params(horizon=1).horizon == 1
    assert Params(rate_weight=0.0).rate_weight == 0.0
    assert Params(tracking_weight=1e-12).tracking_weight == 1e-12


@pytest.mark.parametrize(
    "field, value",
    [("horizon", -1), ("horizon", 2.0), ("horizon", "3"), ("tracking_weight", 0.0), ("tracking_weight", -1.0), ("rate_weight", -1e-3)],
)
def test_params_refuse_values_outside_them_by_name(field, value):
    with pytest.raises(ValueError, match=f"^{field}: must be"):
        Params(**{field: value})


def test_a_model_named_without_its_axis_is_the_x_axis_s():
    """``mpc_model``'s axis defaults to x (0), as every model helper's: with axes that differ, a call naming no axis
    builds the x axis's rows and positions, not the y axis's (a short horizon on a coarse grid keeps it quick)."""
    from dualstage.config import load_config
    from dualstage.controllers import Resources
    from dualstage.controllers.mpc import mpc_model

    slow_y = {"model": "second_order", "natural_frequency_hz": 2.5, "damping": 1.0}
    differ = load_config(overrides={"governor.nbar": 2, "timing.N": 2, "plant.slow_y": slow_y})
    resources, params = Resources(differ), Params()
    unnamed, x = mpc_model(differ, params, resources.admissible_set(0, 0)), mpc_model(differ, params, resources.admissible_set(0, 0), 0)
    y = mpc_model(differ, params, resources.admissible_set(0, 1), 1)
    for field in ("Gx", "Gu", "g", "pos_x", "pos_u", "box_x", "box_u"):
        np.testing.assert_array_equal(getattr(unnamed, field), getattr(x, field))
    assert not np.allclose(y.pos_u, x.pos_u)


def test_a_longer_horizon_gets_the_margins_of_its_own_ecg_plan():
    """The margins cover an ECG plan of H - 1 blocks (sets.admitted_margins): with a horizon H = nbar + 1 on the
    fourth-order stage (fourth_order_config), the start's acceleration reaches the bound of the margins of nbar
    blocks, not of H."""
    from dualstage.controllers import Resources
    from dualstage.controllers.mpc import mpc_model

    c = fourth_order_config()
    H = c.governor.nbar + 1
    m = mpc_model(c, Params(horizon=H), Resources(c).admissible_set(0))
    start = np.r_[np.asarray(sets.axis_stage(c, 0).C)[2], np.zeros(H)]  # d2y/dt2 at t_k (D = 0)
    reach = -scipy.optimize.linprog(-start, A_ub=np.hstack([m.Gx, m.Gu]), b_ub=m.g, bounds=(None, None), method="highs").fun
    own, longer = sets.bounds_at_instants(c, 0, H - 1)[1][2], sets.bounds_at_instants(c, 0, H)[1][2]
    assert abs(own - longer) > 1e-6 * abs(own)  # the margins depend on the horizon here
    assert reach == pytest.approx(own, rel=1e-9)


def test_predicted_positions_are_the_servo_s_at_each_t_k(cfg, ctrl):
    """y(t_k+l) = pos_x[l-1] x + pos_u[l-1] u, l = 1..H+1, is the servo's position at t_k + l T_s with u_l held over
    [t_k+l, t_k+l+1) (u_(H-1) held once more), by the matrix exponential (independent of the model's grids)."""
    from dualstage.plant import slow_stage

    m = ctrl.models[0]
    sys = slow_stage(cfg.plant.slow)
    n = sys.nstates
    big = np.zeros((n + 1, n + 1))
    big[:n, :n], big[:n, n:] = sys.A, sys.B
    E = scipy.linalg.expm(big * cfg.timing.Ts)
    rng = np.random.default_rng(7)
    for _ in range(3):
        x0, u = rng.normal(size=n), rng.normal(size=m.horizon)
        x, want = x0, []
        for ell in range(m.horizon + 1):
            x = E[:n, :n] @ x + E[:n, n] * u[min(ell, m.horizon - 1)]
            want.append(x[0])
        np.testing.assert_allclose(m.pos_x @ x0 + m.pos_u @ u, want, rtol=1e-9, atol=1e-12)


def test_the_horizons_it_names_are_the_sets_it_reads():
    """``horizons`` names the admissible sets the workflow builds files for: the MPC reads only the terminal set, the
    reference governor's (nbar = 0), and that is all it names (a short horizon on a coarse grid keeps it quick)."""
    from dualstage.config import load_config
    from dualstage.controllers import REGISTRY, Resources

    c = load_config(overrides={"governor.nbar": 2, "timing.N": 2})
    asked = set()

    class Recording(Resources):
        def admissible_set(self, nbar, axis=0):
            asked.add(nbar)
            return super().admissible_set(nbar, axis)

    make("mpc", "mpc", Params(), c, Recording(c))
    assert asked == {0}
    assert REGISTRY["mpc"].horizons(c, Params()) == (0,)


def test_after_the_horizon_only_the_terminal_set_constrains():
    """Y is imposed at the points of the H steps of the horizon, with the margins of an ECG plan of H - 1 blocks; the
    hold of u_(H-1) after it is the terminal set's (its own margins, of nbar blocks). With H = nbar + 2 on the
    fourth-order stage (fourth_order_config) the MPC's margins are wider than the terminal set's (and than those
    of H - 2 blocks): the start's acceleration reaches the bound of H - 1 blocks, the velocity inside step H the
    terminal set's."""
    from dualstage.controllers import Resources
    from dualstage.controllers.mpc import mpc_model

    c = fourth_order_config()
    H = c.governor.nbar + 2
    m = mpc_model(c, Params(horizon=H), Resources(c).admissible_set(0))
    model, servo = sets.prediction_model(c), sets.axis_stage(c, 0)
    n, N = model.n, c.timing.N
    X, last = np.hstack([np.eye(n), np.zeros((n, H))]), np.zeros((1, n + H))
    last[0, -1] = 1.0
    for k in range(H * N + 1):  # to t_k + H T_s + T_p: inside step H, u_(H-1) held
        e = np.zeros((1, n + H))
        e[0, n + min(k // N, H - 1)] = 1.0
        X = model.A @ X + model.B @ e
    velocity = np.asarray(servo.C)[1] @ X + np.asarray(servo.D)[1] @ last
    reach = -scipy.optimize.linprog(-velocity, A_ub=np.hstack([m.Gx, m.Gu]), b_ub=m.g, bounds=(None, None), method="highs").fun
    terminal, own = sets.bounds_at_instants(c, 0, 0)[1][1], sets.bounds_at_instants(c, 0, H - 1)[1][1]
    assert terminal - own > 1e-7 * terminal  # the MPC's bound is the tighter here
    assert reach == pytest.approx(terminal, rel=1e-9)
    start = np.r_[np.asarray(servo.C)[2], np.zeros(H)]  # d2y/dt2 at t_k (D = 0)
    start_reach = -scipy.optimize.linprog(-start, A_ub=np.hstack([m.Gx, m.Gu]), b_ub=m.g, bounds=(None, None), method="highs").fun
    own, shorter = sets.bounds_at_instants(c, 0, H - 1)[1][2], sets.bounds_at_instants(c, 0, H - 2)[1][2]
    assert abs(own - shorter) > 1e-6 * abs(own)
    assert start_reach == pytest.approx(own, rel=1e-9)


def fourth_order_config():
    """The default servo with a 20 Hz, zeta 0.5 mode in series (a fourth-order stage), nbar = 2, N = 2."""
    from dualstage.config import load_config

    w, w2 = 2 * np.pi * 4.0, 2 * np.pi * 20.0
    den = np.polymul([1.0, 2 * 0.8 * w, w * w], [1.0, 2 * 0.5 * w2, w2 * w2])
    stage = {"model": "transfer_function", "num": [w * w * w2 * w2], "den": [float(c) for c in den]}
    return load_config(overrides={"governor.nbar": 2, "timing.N": 2, "plant.slow": stage})
