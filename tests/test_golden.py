"""Golden tests: the paper's equations rebuilt here from its text, independently, and compared with the package.

Nothing in this file goes through ``GovernorModel``, ``governor_model`` or the
set module's helpers. The slow stage is written down from its transfer
function and sampled with the matrix exponential; the auxiliary state is the
paper's full shift register x-bar in R^(nbar N) with (A-bar_p, C-bar_p) of
eq. (13) and the grouping of eq. (14); O_inf (4) is the intersection of the
output constraints over a long horizon with V' (5); the QP (17) is posed in
those full variables and solved by another solver (Clarabel through cvxpy,
where the package uses DAQP). Small horizons (nbar = 2, 3; N = 2, 3) and small
plants (the servo; the servo with a first-order lag, third order) keep the
construction checkable by hand, and Y is taken at the T_p instants only
(``sets.intersample: paper``) so that it is exactly the limits of eq. (10).

Reading of the paper used here (the package's docstrings say the same):

* (14) groups the register into blocks of N: entries (k-1)N+1..kN hold x-bar_k;
  the shift register feeds entry 1 to the command, v = C-bar x-bar + rho (13b),
  so block k is applied on sub-steps (k-1)N..kN-1 of T_p, then rho alone.
* (17)'s ||x-bar - Delta r||^2_Q with Q-bar = Q I_(nbar N): Delta r's entry for
  block k stands at each of the block's N register entries, so a block's offset
  is weighed N times.
* (21): r(t_k+l | t_k) = c-hat_(min(j(k+l|k) + 1, J)), with j(k+l|k) the number
  of points predicted machined by t_k+l (1-based c-hat: the first point not
  machined by then).
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import scipy.linalg
from test_simulate import Replay  # replays fixed commands: the simulator alone

from dualstage import governor as g
from dualstage import sets
from dualstage.config import load_config
from dualstage.controllers import Resources, make
from dualstage.controllers.base import Observation, Problem
from dualstage.controllers.ecg import Params
from dualstage.simulate import simulate

HORIZON = 1500  # T_p sub-steps of the long-horizon O_inf: far beyond where the tail settles (kstar ~ 100)

W_SERVO, LAG = 2 * np.pi * 4.0, 2 * np.pi * 20.0  # [rad/s] the default servo, and a 20 Hz amplifier lag in series
THIRD_ORDER = {  # G(s) = w^2 p / ((s^2 + 2 zeta w s + w^2)(s + p)): relative degree 3, DC gain 1
    "model": "transfer_function",
    "num": [W_SERVO**2 * LAG],
    "den": [float(c) for c in np.polymul([1.0, 2 * 0.8 * W_SERVO, W_SERVO**2], [1.0, LAG])],
}
CASES = {
    "nbar2-N2": {"governor.nbar": 2, "timing.N": 2},
    "nbar3-N2-slow": {"governor.nbar": 3, "timing.N": 2, "plant.slow.natural_frequency_hz": 2.5, "plant.slow.damping": 1.0},
    "nbar2-N3": {"governor.nbar": 2, "timing.N": 3},
    "nbar2-N2-third-order": {"governor.nbar": 2, "timing.N": 2, "plant.slow": THIRD_ORDER},
}


@pytest.fixture(scope="module", params=list(CASES), ids=list(CASES))
def case(request):
    cfg = load_config(overrides={**CASES[request.param], "sets.intersample": "paper"})
    gold, aset = Golden(cfg, CASES[request.param].get("plant.slow")), sets.admissible_set(cfg)
    gold.use_package_state(aset.model.C[: gold.n], aset.model.D[: gold.n, 0])
    return cfg, gold, aset


# -- the paper's system, written down from the text ---------------------------------------------


def servo(cfg, tf=None):
    """The slow stage G(s) = b / (s^n + a_(n-1) s^(n-1) + .. + a_0) (eq. 8, Sec. III) in phase variables.

    The paper's servo w^2 / (s^2 + 2 zeta w s + w^2) of the configuration, or
    the all-pole transfer function ``tf`` as written in the configuration file
    (num, den). State (y, dy/dt, .., d^(n-1)y/dt^(n-1)), outputs (y, dy/dt,
    d2y/dt2): a state entry while the order allows, else the model's last row,
    d^n y/dt^n = -a . x + b u.
    """
    if tf is None:
        w, z = 2 * np.pi * cfg.plant.slow.natural_frequency_hz, cfg.plant.slow.damping
        num, den = np.array([w * w]), np.array([1.0, 2 * z * w, w * w])
    else:
        num, den = np.asarray(tf["num"], float), np.asarray(tf["den"], float)
        assert len(num) == 1, "an all-pole model: the phase variables are then the derivatives of y"
    n, b = len(den) - 1, num[0] / den[0]
    A = np.eye(n, k=1)
    A[-1] = -den[:0:-1] / den[0]  # -a_0 .. -a_(n-1)
    B = np.eye(1, n, n - 1)[0] * b
    C, D = np.zeros((3, n)), np.zeros(3)
    for i in range(3):
        if i < n:
            C[i, i] = 1.0
        else:  # i == n (order 2): acceleration = -a . x + b u
            C[i], D[i] = A[-1], b
    return A, B, C, D


def zoh(A, B, dt):
    """Exact zero-order hold: expm of [[A, B], [0, 0]] dt."""
    n = len(A)
    big = np.zeros((n + 1, n + 1))
    big[:n, :n], big[:n, n] = A, B
    E = scipy.linalg.expm(big * dt)
    return E[:n, :n], E[:n, n]


class Golden:
    """Eqs. (12)-(14) in the full variables zeta = (x, x-bar_1..x-bar_(nbar N), rho), and their reduction.

    ``maps(steps)`` gives, for sub-steps 0..steps-1, the linear maps from zeta
    to the state and to z, by running the augmented system (12)-(13) itself.
    """

    def __init__(self, cfg, tf=None):
        self.cfg = cfg
        self.N, self.nbar = cfg.timing.N, cfg.governor.nbar
        self.L = self.nbar * self.N
        A, B, self.C, self.D = servo(cfg, tf)
        self.Ap, self.Bp = zoh(A, B, cfg.timing.Ts / self.N)  # T_p = T_s / N (Sec. IV-A.1)
        self.n = len(A)
        L, n = self.L, self.n
        self.A_bar = np.eye(L, k=1)  # shift register: entry i takes entry i+1, the last takes 0
        self.C_bar = np.eye(1, L)[0]  # the command reads entry 1
        # (14): x-bar_(kN - l) = x-bar_k, k = 1..nbar, l = 0..N-1 (1-based) -> E maps the nbar blocks to L entries
        self.E = np.zeros((L, self.nbar))
        for k in range(1, self.nbar + 1):
            for ell in range(self.N):
                self.E[k * self.N - ell - 1, k - 1] = 1.0
        self.dim_full = n + L + 1
        self.reduce = scipy.linalg.block_diag(np.eye(n), self.E, np.eye(1))  # theta -> zeta
        self.T = np.eye(n)  # package state -> this state (phase variables); see use_package_state

    def use_package_state(self, C_pkg, D_pkg):
        """The package's state basis is its own (balanced, for a transfer function); this file's is (y, .., y^(n-1)).

        For an all-pole model of order n <= 3 the package's outputs y, dy/dt,
        d2y/dt2 are the first n phase variables, so T = C_pkg[:n] maps its state
        to this one (D_pkg[:n] must then be 0): every comparison below goes
        through T, and a wrong C in the package shows up as a wrong A or set.
        """
        assert np.all(D_pkg[: self.n] == 0)
        self.T = np.asarray(C_pkg)[: self.n]

    def to_package(self, theta):
        """A point (x, blocks, rho) in this file's coordinates, in the package's (x = T^-1 x_gold)."""
        theta = np.array(theta, dtype=float)
        theta[..., : self.n] = np.linalg.solve(self.T, theta[..., : self.n].T).T
        return theta

    def state(self, x):
        """A state in this file's coordinates, in the package's."""
        return np.linalg.solve(self.T, x)

    def maps(self, steps):
        """(X, Z): x(s) = X[s] zeta and z(s) = Z[s] zeta, s = 0..steps-1 (the augmented system (3), stepped)."""
        n, L = self.n, self.L
        A_aug = np.zeros((self.dim_full, self.dim_full))  # zeta+ = A_aug zeta (rho constant)
        A_aug[:n, :n] = self.Ap
        A_aug[:n, n : n + L] = np.outer(self.Bp, self.C_bar)
        A_aug[:n, -1] = self.Bp
        A_aug[n : n + L, n : n + L] = self.A_bar
        A_aug[-1, -1] = 1.0
        out_v = np.r_[np.zeros(n), self.C_bar, 1.0]  # v = C-bar x-bar + rho (13b)
        S = np.eye(self.dim_full)
        X, Z = np.empty((steps, n, self.dim_full)), np.empty((steps, 3, self.dim_full))
        for s in range(steps):
            X[s] = S[:n]
            Z[s] = self.C @ S[:n] + np.outer(self.D, out_v @ S)
            S = A_aug @ S
        return X, Z

    def set_rows(self, steps=HORIZON):
        """O_inf over ``steps`` sub-steps with rho in V' (4)-(5), in the reduced theta: (H, h, sub-step of each row)."""
        _, Z = self.maps(steps)
        lo, hi = self.cfg.limits.z_lo, self.cfg.limits.z_hi
        m = self.cfg.sets.steady_state_margin
        rows = Z @ self.reduce  # (steps, 3, dim)
        H = np.vstack([rows.reshape(-1, rows.shape[-1]), -rows.reshape(-1, rows.shape[-1])])
        h = np.r_[np.tile(hi, steps), -np.tile(lo, steps)]
        when = np.r_[np.repeat(np.arange(steps), 3), np.repeat(np.arange(steps), 3)]
        e_rho = np.eye(1, self.n + self.nbar + 1, self.n + self.nbar)[0]
        p_lo, p_hi = self.cfg.limits.position
        H = np.vstack([H, e_rho, -e_rho])
        h = np.r_[h, p_hi - m, -(p_lo + m)]
        return H, h, np.r_[when, -1, -1]

    def positions(self, x, blocks, rho):
        """y(t_k), y(t_k+1), .., y(t_k+nbar+1) from state x under blocks x-bar_1..x-bar_nbar and rho."""
        X, _ = self.maps((self.nbar + 1) * self.N + 1)
        zeta = np.r_[x, self.E @ blocks, rho]
        return np.array([X[ell * self.N][0] @ zeta for ell in range(self.nbar + 2)])


def ray_exit(H, h, origin, direction):
    """Distance along ``direction`` from ``origin`` (inside) to the boundary of {H theta <= h}, and the row hit."""
    rate = H @ direction
    slack = h - H @ origin
    assert np.all(slack > 0)
    t = np.where(rate > 1e-15, slack / np.where(rate > 1e-15, rate, 1.0), np.inf)
    i = int(np.argmin(t))
    return t[i], i


# -- eq. (12): the prediction model ----------------------------------------------------------------


def test_prediction_model_is_the_zoh_of_the_servo(case):
    cfg, gold, aset = case
    T, Ti = gold.T, np.linalg.inv(gold.T)
    scale = np.abs(gold.Ap).max()
    np.testing.assert_allclose(T @ aset.model.A @ Ti, gold.Ap, atol=1e-13 * scale)
    np.testing.assert_allclose(T @ aset.model.B[:, 0], gold.Bp, atol=1e-13 * scale)
    # (for order 3, T is C's own rows: this then checks only the rounding of T^-1)
    np.testing.assert_allclose(aset.model.C @ Ti, gold.C, atol=1e-14 * np.linalg.norm(aset.model.C) * np.linalg.norm(Ti))
    np.testing.assert_allclose(aset.model.D[:, 0], gold.D, atol=1e-13 * max(1.0, np.abs(gold.D).max()))
    assert aset.model.dt == pytest.approx(cfg.timing.Ts / cfg.timing.N, rel=1e-15)


# -- eqs. (4), (5), (14): the admissible set, as a set -------------------------------------------


def base_points(gold):
    """Points strictly inside: at rest mid-range, and moving with register offsets."""
    nbar, still = gold.nbar, np.zeros(gold.n - 2)  # higher derivatives zero
    rest = np.r_[0.125, 0.0, still, np.zeros(nbar), 0.125]
    moving = np.r_[0.1, 0.01, still, 0.001 * (-1.0) ** np.arange(nbar), 0.105]
    return [rest, moving]


def ray_scale(gold):
    """Typical sizes along each coordinate (position, velocity, acceleration, blocks, rho) for random rays."""
    return np.r_[0.1, 0.1, np.ones(gold.n - 2), np.full(gold.nbar, 0.02), 0.1]


def test_admissible_set_matches_the_long_horizon_construction(case):
    """Along 600 random rays and the equilibrium line from two interior points, P-tilde's boundary is where the paper's O_inf cap V' puts it.

    Both the register rows (sub-steps < nbar N) and the tail rows (later
    sub-steps, built by the Gilbert-Tan recursion in the package) are hit,
    and V' too: every kind of row is pinned.
    """
    cfg, gold, aset = case
    H, h, when = gold.set_rows()
    rng = np.random.default_rng(7)
    scale = ray_scale(gold)
    hits = {"register": 0, "tail": 0, "V'": 0}
    along_rest = np.r_[1.0, np.zeros(gold.n - 1), np.zeros(gold.nbar), 1.0]  # slides along the equilibria to V''s ends
    for origin in base_points(gold):
        for d in [along_rest, -along_rest, *(rng.normal(size=len(origin)) * scale for _ in range(300))]:
            t_gold, row = ray_exit(H, h, origin, d)
            t_pkg, _ = ray_exit(aset.H, aset.h, gold.to_package(origin), gold.to_package(d))
            assert t_pkg == pytest.approx(t_gold, rel=1e-7, abs=1e-12)
            s = when[row]
            hits["V'" if s < 0 else "register" if s < gold.L else "tail"] += 1
            # and the point itself: just inside is in both, just outside in neither
            inside, outside = (gold.to_package(origin + f * t_gold * d) for f in (0.999, 1.001))
            assert aset.contains(inside) and not aset.contains(outside)
    assert hits["register"] >= 20 and hits["tail"] >= 20 and hits["V'"] >= 2, hits


def test_set_is_not_finitely_implied_too_early(case):
    """The tail matters: cutting O_inf at the register's end (nbar N sub-steps) admits points P-tilde refuses."""
    cfg, gold, aset = case
    H_short, h_short, _ = gold.set_rows(gold.L)
    H, h, _ = gold.set_rows()
    rng = np.random.default_rng(3)
    origin = base_points(gold)[1]
    gaps = []
    for _ in range(200):
        d = rng.normal(size=len(origin)) * ray_scale(gold)
        gaps.append(ray_exit(H_short, h_short, origin, d)[0] - ray_exit(H, h, origin, d)[0])
    assert max(gaps) > 1e-3  # so the previous test's tail hits are real


# -- eq. (17): cost, constraints, solution; eq. (18): the command --------------------------------


def desired(r):
    """Delta r(t_k) of eq. (17), from the desired sequence (16) r(t_k..t_k+nbar)."""
    return r[:-1] - r[-1]


def golden_qp(gold, x, r, box_lo, box_hi):
    """Eq. (17) in the full register: min ||x-bar - Delta r||^2_Q-bar + R (r_end - rho)^2 over (x-bar, rho)."""
    import cvxpy as cp

    cfg, N, L, n = gold.cfg, gold.N, gold.L, gold.n
    xb, rho = cp.Variable(L), cp.Variable()
    dr_full = gold.E @ desired(r)  # each block's entry of Delta r at each of its N register entries
    H, h, _ = gold.set_rows()
    X, _ = gold.maps((gold.nbar + 1) * N + 1)
    zeta = cp.hstack([x, xb, rho])
    cons = [xb[k * N + i] == xb[k * N] for k in range(gold.nbar) for i in range(1, N)]  # grouping (14)
    cons.append(H[:, :n] @ x + H[:, n:-1] @ xb[::N] + H[:, -1] * rho <= h)  # H's rows are in (x, blocks, rho)
    for ell in range(1, gold.nbar + 2):  # S_k: y(t_k+l), l = 1..nbar+1
        y = X[ell * N][0] @ zeta
        cons += [y >= box_lo[ell - 1], y <= box_hi[ell - 1]]
    Q, R = cfg.governor.Q, cfg.governor.R
    prob = cp.Problem(cp.Minimize(Q * cp.sum_squares(xb - dr_full) + R * cp.square(r[-1] - rho)), cons)
    prob.solve(solver=cp.CLARABEL, tol_feas=1e-9, tol_gap_abs=1e-9, tol_gap_rel=1e-9)
    assert prob.status == cp.OPTIMAL
    return np.asarray(xb.value), float(rho.value), prob.value


def test_cost_matrix_and_linear_term(case):
    """0.5 w'Hw + f'w of the package equals (17) in the full register, reduced by (14), up to a constant."""
    cfg, gold, aset = case
    model = g.governor_model(aset, cfg)
    Q, R = cfg.governor.Q, cfg.governor.R
    H_full = 2 * scipy.linalg.block_diag(Q * gold.E.T @ gold.E, R)
    np.testing.assert_allclose(model.hessian, H_full, rtol=1e-14)
    rng = np.random.default_rng(0)
    for _ in range(5):
        r = 0.1 + 0.02 * rng.normal(size=gold.nbar + 1)
        f_full = -2 * np.r_[Q * gold.E.T @ gold.E @ desired(r), R * r[-1]]
        np.testing.assert_allclose(g.linear_term(model, r), f_full, rtol=1e-13, atol=1e-16)
        # and the value: cost(w) + constant = (17) at w
        w = rng.normal(size=gold.nbar + 1) * 0.01
        value = Q * np.sum((gold.E @ w[:-1] - gold.E @ desired(r)) ** 2) + R * (r[-1] - w[-1]) ** 2
        constant = Q * np.sum((gold.E @ desired(r)) ** 2) + R * r[-1] ** 2
        assert g.cost(model, w, r) + constant == pytest.approx(value, rel=1e-10, abs=1e-15)


def test_predicted_positions(case):
    """y(t_k+l), l = 0..nbar+1, of the package's plan equal the augmented system's, at sub-steps l N."""
    cfg, gold, aset = case
    model = g.governor_model(aset, cfg)
    rng = np.random.default_rng(1)
    for _ in range(5):
        x = np.r_[0.1 + 0.01 * rng.normal(), 0.05 * rng.normal(), rng.normal(size=gold.n - 2)]
        w = np.r_[0.01 * rng.normal(size=gold.nbar), 0.12]
        y_pkg = g.predicted_positions(model, gold.state(x), w)
        np.testing.assert_allclose(y_pkg, gold.positions(x, w[:-1], w[-1]), atol=1e-14)


QP_SCENARIOS = {
    "running-away": (np.array([0.1, 0.0]), lambda nb: np.linspace(0.1, 0.16, nb + 1), None),
    "boxed": (np.array([0.1, 0.02]), lambda nb: np.linspace(0.1, 0.2, nb + 1), (0, 2, 0.001)),
    "coming-back": (np.array([0.14, 0.08]), lambda nb: np.full(nb + 1, 0.12), None),
}


@pytest.mark.parametrize("scenario", list(QP_SCENARIOS))
def test_qp_solution_and_command(case, scenario):
    """The package's QP answer (DAQP) is the solution of (17) posed in the full register (Clarabel); v by (18)."""
    cfg, gold, aset = case
    model = g.governor_model(aset, cfg)
    x, make_r, box = QP_SCENARIOS[scenario]
    x = np.r_[x, np.zeros(gold.n - 2)]  # (position, velocity), higher derivatives zero
    r = make_r(gold.nbar)
    box_lo = np.full(gold.nbar + 1, -g.UNBOUNDED)
    box_hi = np.full(gold.nbar + 1, g.UNBOUNDED)
    if box:  # y(t_k+1..) within +-half of the start: the drift at 0.02 m/s would leave it
        first, last, half = box
        box_lo[first:last], box_hi[first:last] = x[0] - half, x[0] + half
    xb, rho, value = golden_qp(gold, x, r, box_lo, box_hi)
    w = g.FastQP(model, cfg.tolerances).solve(gold.state(x), r, box_lo, box_hi)
    assert w is not None
    const = cfg.governor.Q * np.sum((gold.E @ desired(r)) ** 2) + cfg.governor.R * r[-1] ** 2
    assert g.cost(model, w, r) + const == pytest.approx(value, rel=1e-7, abs=1e-10)
    np.testing.assert_allclose(w[:-1], xb[:: gold.N], atol=2e-6)
    assert w[-1] == pytest.approx(rho, abs=2e-6)
    assert w[0] + w[-1] == pytest.approx(gold.C_bar @ xb + rho, abs=2e-6)  # v = C-bar x-bar + rho (18)
    if box:  # the box binds, so the test sees it
        y = gold.positions(x, xb[:: gold.N], rho)[first + 1 : last + 1]
        assert np.abs(y - x[0]).max() == pytest.approx(half, abs=1e-7)


def test_constant_admissible_reference_is_reached_in_finite_time(case):
    """Property (c) of Sec. II: at rest at an admissible r, with r constant, the optimum is x-bar = 0, rho = r."""
    cfg, gold, aset = case
    model = g.governor_model(aset, cfg)
    r0 = 0.13
    no_box = np.full(gold.nbar + 1, g.UNBOUNDED)
    at_rest = gold.state(np.r_[r0, np.zeros(gold.n - 1)])
    w = g.FastQP(model, cfg.tolerances).solve(at_rest, np.full(gold.nbar + 1, r0), -no_box, no_box)
    np.testing.assert_allclose(w, np.r_[np.zeros(gold.nbar), r0], atol=1e-9)


# -- the predicted indexes, the desired sequence (21), the stroke boxes S_k: one full step -------


def golden_indexes(points, j0, Y, M, reach):
    """Assumption (15): interval l machines the next points, in order, at most M, each within reach of both ends."""
    J = [j0]
    for ell in range(Y.shape[1] - 1):
        j = J[-1]
        while j < len(points) and j - J[-1] < M:
            ends = Y[:, ell : ell + 2]  # (axis, start/end)
            if not np.all(np.abs(points[j][:, None] - ends) <= reach):
                break
            j += 1
        J.append(j)
    return np.array(J)


def golden_boxes(points, J, half):
    """S_k of (17): the points of interval l = 0..nbar lie within ``half`` of y(t_k+l) and of y(t_k+l+1).

    Returns bounds on y(t_k+1..t_k+nbar+1), shape (2, nbar + 1) each (y(t_k) is measured, not bounded).
    """
    L = len(J) - 1
    lo, hi = np.full((2, L), -np.inf), np.full((2, L), np.inf)
    for ell in range(L):
        group = points[J[ell] : J[ell + 1]]
        if len(group) == 0:
            continue
        for instant in (ell, ell + 1):  # y(t_k+instant); index instant - 1 in the bounds
            if instant == 0:
                continue
            lo[:, instant - 1] = np.maximum(lo[:, instant - 1], group.max(axis=0) - half)
            hi[:, instant - 1] = np.minimum(hi[:, instant - 1], group.min(axis=0) + half)
    return lo, hi


def test_one_governor_step_end_to_end(case):
    """Two control steps of the ECG, rebuilt: shifted plan, predicted indexes, r by (21), S_k, QP (17), v by (18).

    The pattern makes every piece matter: a cluster the stage must stay over
    (boxes bind), then points far along both axes (r pulls, limits bind).
    """
    cfg, gold, aset = case
    rng = np.random.default_rng(11)
    cluster = 0.1 + rng.uniform(-0.01, 0.01, (40, 2))
    far = np.column_stack([np.linspace(0.12, 0.2, 60), np.linspace(0.1, 0.15, 60)]) + rng.uniform(-0.01, 0.01, (60, 2))
    points = np.vstack([cluster, far])
    c_hat = points + 0.001  # any reference will do: (21) only picks from it
    delta, tol = cfg.stroke.delta, cfg.tolerances
    reach, half = delta - tol.stroke_box_margin + tol.accept, delta - tol.stroke_box_margin
    M = 7  # few points per interval, so the schedule spreads over the horizon
    cfg_m = dataclasses.replace(cfg, timing=dataclasses.replace(cfg.timing, M=M))
    ctrl = make("ecg", "ecg", Params(), cfg_m, Resources(cfg_m))
    x0 = np.array([np.r_[points[0, a], np.zeros(gold.n - 1)] for a in range(2)])  # at rest, this file's state
    in_package = lambda X: np.array([gold.state(xa) for xa in X])  # noqa: E731
    ctrl.reset(Problem(points=points, reference=c_hat, x0=in_package(x0)))

    plan = np.array([np.r_[np.zeros(gold.nbar), x0[a, 0]] for a in range(2)])  # at rest: hold the start
    X, j, schedules = x0.copy(), 0, []
    for k in range(2):
        if k > 0:  # the previous plan one block on: x-bar_2..x-bar_nbar, 0, the same rho
            plan = np.array([np.r_[p[1:-1], 0.0, p[-1]] for p in plan])
        Y = np.array([gold.positions(X[a], plan[a, :-1], plan[a, -1]) for a in range(2)])
        J = golden_indexes(points, j, Y, M, reach)
        schedules.append(J)
        r = c_hat[np.minimum(J[:-1] + 1, len(points)) - 1].T  # (21), 1-based c-hat
        lo, hi = golden_boxes(points, J, half)
        want = []
        for a in range(2):
            lo_a = np.where(np.isfinite(lo[a]), lo[a], -g.UNBOUNDED)
            hi_a = np.where(np.isfinite(hi[a]), hi[a], g.UNBOUNDED)
            xb, rho, _ = golden_qp(gold, X[a], r[a], lo_a, hi_a)
            plan[a] = np.r_[xb[:: gold.N], rho]
            want.append(gold.C_bar @ xb + rho)
        decision = ctrl.step(Observation(k=k, t=k * cfg.timing.Ts, x=in_package(X), j=j))
        assert decision.status == "optimal"
        np.testing.assert_allclose(decision.command, want, atol=2e-6)
        predicted = [gold.positions(X[a], plan[a, :-1], plan[a, -1]) for a in range(2)]
        np.testing.assert_allclose(decision.predicted, predicted, atol=1e-5)
        # the package's own schedule from the same positions, and its boxes, equal the golden ones
        tg = g.targets(points, c_hat, j, Y, g.StrokeRule.from_config(cfg_m))
        np.testing.assert_array_equal(tg.J, J)
        np.testing.assert_allclose(tg.r, r, atol=0)
        np.testing.assert_allclose(tg.box_lo, np.where(np.isfinite(lo), lo, -g.UNBOUNDED), atol=1e-15)
        np.testing.assert_allclose(tg.box_hi, np.where(np.isfinite(hi), hi, g.UNBOUNDED), atol=1e-15)
        # next state: N sub-steps of T_p under the command (the plant, not the package's simulator)
        for a in range(2):
            for _ in range(gold.N):
                X[a] = gold.Ap @ X[a] + gold.Bp * want[a]
        j = J[1]
    assert all(np.all(np.diff(J) > 0) for J in schedules)  # points are scheduled in every interval


# -- the grids: T_s steps, T_p instants, T_f machining ticks -------------------------------------


def test_time_grids_and_machining_ticks():
    """t_k = k T_s; samples at t_k + i T_p (i < N); a point machined at tick m of step k has t = (k M + m) T_f.

    The golden machining rule (Sec. IV-A.2): at every T_f tick the next point is
    machined if it is within delta of the slow stage's position at that tick on
    both axes, at most one point per tick.
    """
    cfg = load_config(overrides={"timing.M": 20, "timing.N": 4})
    Ts, M, N, delta = cfg.timing.Ts, cfg.timing.M, cfg.timing.N, cfg.stroke.delta
    Tf, Tp = Ts / M, Ts / N
    A, B, C, D = servo(cfg)
    commands = [np.array([0.15, 0.11]), np.array([0.2, 0.11]), np.array([0.2, 0.16])] + [np.array([0.2, 0.16])] * 40
    points = np.array([[0.1, 0.1], [0.1, 0.1], [0.13, 0.1], [0.15, 0.105], [0.19, 0.12], [0.2, 0.16], [0.21, 0.17]])
    run = simulate(Replay(commands), points, points, cfg)
    # golden: the exact response on the T_f grid and at the T_p instants
    Af, Bf = zoh(A, B, Tf)
    Ap, Bp = zoh(A, B, Tp)
    x = np.array([[0.1, 0.0], [0.1, 0.0]])
    j, machined, samples = 0, [], []
    for k in range(len(run.steps["k"])):
        assert run.steps["t"][k] == pytest.approx(k * Ts, rel=1e-15, abs=0)
        np.testing.assert_allclose([run.steps["yx"][k], run.steps["yy"][k]], x[:, 0], atol=1e-12)
        v = commands[min(k, len(commands) - 1)]
        xp = x.copy()
        for i in range(N):
            samples.append(np.r_[k * Ts + i * Tp, [c for a in range(2) for c in C @ xp[a] + D * v[a]]])
            xp = np.array([Ap @ xp[a] + Bp * v[a] for a in range(2)])
        for m in range(1, M + 1):
            x = np.array([Af @ x[a] + Bf * v[a] for a in range(2)])
            if j < len(points) and np.all(np.abs(points[j] - x[:, 0]) <= delta):
                machined.append((j, (k * M + m) * Tf))
                j += 1
        if j == len(points):
            break
    assert len(run.steps["k"]) == k + 1  # the run ends with the step that machines the last point
    np.testing.assert_array_equal(run.machined["j"], [jj for jj, _ in machined])
    np.testing.assert_allclose(run.machined["t"], [t for _, t in machined], rtol=1e-13)
    cols = ["t", "yx", "ydx", "yddx", "yy", "ydy", "yddy"]
    np.testing.assert_allclose(np.column_stack([run.samples[c] for c in cols]), np.array(samples), rtol=1e-10, atol=1e-12)
    assert 0 < run.machined["t"][0] < Ts and run.machined["t"][-1] > 2 * Ts  # the test spans several steps
