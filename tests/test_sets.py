"""The constraint-admissible set, checked by simulation from points in it and just outside it.

The simulator here is independent of the set's construction: it integrates
the continuous-time servo exactly (matrix exponential of the augmented
system) at a finer step than T_p, applying the register's commands block by
block and rho once it runs out.
"""

from __future__ import annotations

import dataclasses
import json
import re
import types

import numpy as np
import pytest
import scipy.linalg
import scipy.optimize

from dualstage import sets
from dualstage.config import load_config
from dualstage.plant import slow_stage

FINE = 8  # evaluation points per T_p for the inter-sample check


@pytest.fixture(scope="module", params=[8, pytest.param(40, marks=pytest.mark.slow)], ids=["nbar8", "nbar40"])
def small_cfg(request):
    """A short horizon, and the paper's nbar = 40; N = 3 as in the paper; Y at q instants per T_p with the margins
    (``tightened``: the default ``hull`` has its own tests below, and uses the same construction)."""
    return load_config(overrides={"governor.nbar": request.param, "sets.intersample": "tightened"})


@pytest.fixture(scope="module")
def aset(small_cfg, request):
    from conftest import cached_set

    return cached_set(request, small_cfg)  # once per run, not once per xdist worker


class Simulator:
    """Outputs z(t) of the slow stage under the register's commands, on a grid of T_p / FINE."""

    def __init__(self, cfg, fine=FINE, axis=0):
        sys = slow_stage(cfg.plant.slow_axis(axis))
        self.C, self.D = np.asarray(sys.C), np.asarray(sys.D)
        n = sys.nstates
        big = np.zeros((n + 1, n + 1))
        big[:n, :n], big[:n, n:] = sys.A, sys.B
        E = scipy.linalg.expm(big * cfg.timing.Tp / fine)
        self.Ad, self.Bd = E[:n, :n], E[:n, n:]
        self.n, self.N, self.fine = n, cfg.timing.N, fine

    def outputs(self, theta, nbar, steps):
        """z at every fine point of sub-steps 0..steps-1; shape (points, steps * fine, 3)."""
        theta = np.atleast_2d(theta)
        x = theta[:, : self.n].copy()
        rho = theta[:, -1]
        out = np.empty((len(theta), steps * self.fine, 3))
        for k in range(steps):
            v = theta[:, self.n + k // self.N] + rho if k < nbar * self.N else rho
            for f in range(self.fine):
                out[:, k * self.fine + f] = x @ self.C.T + v[:, None] * self.D[:, 0]
                x = x @ self.Ad.T + v[:, None] * self.Bd[:, 0]
        return out

    def at_instants(self, theta, nbar, steps):
        return self.outputs(theta, nbar, steps)[:, :: self.fine]

    def left_limits(self, theta, nbar):
        """z at the end of each block, under the block's own command (the left limit); shape (points, nbar, 3)."""
        theta = np.atleast_2d(theta)
        x = theta[:, : self.n].copy()
        rho = theta[:, -1]
        out = np.empty((len(theta), nbar, 3))
        for k in range(nbar * self.N):
            v = theta[:, self.n + k // self.N] + rho
            for _ in range(self.fine):
                x = x @ self.Ad.T + v[:, None] * self.Bd[:, 0]
            if k % self.N == self.N - 1:
                out[:, k // self.N] = x @ self.C.T + v[:, None] * self.D[:, 0]
        return out

    def at_constrained_points(self, theta, nbar, steps, q):
        """z where the set imposes Y: q points per T_p interval and the block ends' left limits."""
        assert self.fine % q == 0
        return np.concatenate([self.outputs(theta, nbar, steps)[:, :: self.fine // q], self.left_limits(theta, nbar)], axis=1)


def violation(z, lo, hi):
    """Largest excess of z over [lo, hi], per point (<= 0 when inside)."""
    return np.maximum(z - hi, lo - z).max(axis=(1, 2))


def sample_inside(aset, count, seed=0):
    """Hit-and-run from the Chebyshev centre, plus points pushed almost onto the boundary."""
    rng = np.random.default_rng(seed)
    centre, _ = sets._chebyshev_centre(aset.H, aset.h)
    x, points = centre.copy(), []
    for _ in range(count):
        d = rng.normal(size=aset.dim)
        rate, slack = aset.H @ d, aset.h - aset.H @ x
        t_hi = np.min(slack[rate > 0] / rate[rate > 0])
        t_lo = np.max(slack[rate < 0] / rate[rate < 0])
        points.append(x + (1 - 1e-9) * t_hi * d)  # on the boundary, just inside
        x = x + rng.uniform(t_lo, t_hi) * d
        points.append(x)
    return np.array(points)


def test_artifact_shape(aset, small_cfg):
    assert aset.H.shape == (aset.rows_after, aset.n + aset.nbar + 1)
    np.testing.assert_allclose(np.linalg.norm(aset.H, axis=1), 1.0)
    assert aset.rows_after < aset.rows_before
    assert aset.kstar >= aset.nbar * aset.N
    assert aset.contains(np.r_[0.12, 0.0, np.zeros(aset.nbar), 0.12])  # at rest at the command


def test_points_inside_satisfy_every_constraint(aset, small_cfg):
    """At the constrained points (q per T_p interval, and the acceleration's left limit at every block end,
    old command) they meet the imposed bounds; between them, on a fine grid, Y itself."""
    sim = Simulator(small_cfg)
    pts = sample_inside(aset, 150)
    assert aset.contains(pts, tol=1e-12).all()
    steps = aset.kstar + 300
    z = sim.outputs(pts, aset.nbar, steps)
    q = small_cfg.sets.intersample_points
    assert violation(z[:, :: FINE // q], aset.z_lo_tight, aset.z_hi_tight).max() <= 1e-9
    assert violation(sim.left_limits(pts, aset.nbar), aset.z_lo_tight, aset.z_hi_tight).max() <= 1e-9  # block ends
    assert violation(z, aset.z_lo, aset.z_hi).max() <= 1e-9  # inter-sample: tightening works
    rho = pts[:, -1]
    assert np.all((rho >= aset.rho_range[0] - 1e-12) & (rho <= aset.rho_range[1] + 1e-12))


def test_points_just_outside_a_facet_violate(aset, small_cfg):
    """For sampled rows, a point just past that facet (inside the others) violates Y or V'."""
    sim = Simulator(small_cfg)
    centre, _ = sets._chebyshev_centre(aset.H, aset.h)
    rng = np.random.default_rng(1)
    rows = rng.choice(aset.rows_after, size=min(80, aset.rows_after), replace=False)
    checked = 0
    for r in rows:
        # a point of facet r that is strictly inside every other row: walk from the centre along its normal
        d = aset.H[r]
        rate, slack = aset.H @ d, aset.h - aset.H @ centre
        t = slack / np.where(rate > 1e-12, rate, np.nan)
        if np.nanargmin(t) != r:  # the normal from the centre exits through another facet first
            d = _facet_point(aset, r) - centre
            rate = aset.H @ d
            t = slack / np.where(rate > 1e-12, rate, np.nan)
        t_exit = t[r]
        outside = centre + t_exit * d * (1 + 1e-6)
        others = np.delete(np.arange(aset.rows_after), r)
        assert np.all(aset.H[others] @ outside <= aset.h[others] + 1e-12), "not inside the other rows"
        assert aset.H[r] @ outside > aset.h[r]
        z = sim.at_constrained_points(outside, aset.nbar, aset.kstar + 1, small_cfg.sets.intersample_points)
        rho_out = outside[-1] < aset.rho_range[0] or outside[-1] > aset.rho_range[1]
        assert rho_out or violation(z, aset.z_lo_tight, aset.z_hi_tight)[0] > 0, f"row {r} is needlessly tight"
        checked += 1
    assert checked == len(rows)


def _facet_point(aset, r):
    """A point in the relative interior of facet r (LP: maximise the margin to the other rows on it)."""
    others = np.delete(np.arange(aset.rows_after), r)
    dim = aset.dim
    c = np.r_[np.zeros(dim), -1.0]
    A_ub = np.hstack([aset.H[others], np.ones((len(others), 1))])
    res = scipy.optimize.linprog(
        c, A_ub=A_ub, b_ub=aset.h[others], A_eq=np.r_[aset.H[r], 0.0][None], b_eq=[aset.h[r]],
        bounds=[(None, None)] * dim + [(0, 1)], method="highs",
    )
    assert res.status == 0 and res.x[-1] > 0
    return res.x[:dim]


def test_recursive_feasibility(aset, small_cfg):
    """N sub-steps later, with the register shifted by one block and a zero block entering, still in P-tilde."""
    sim = Simulator(small_cfg, fine=1)
    pts = sample_inside(aset, 150, seed=2)
    n, nbar, N = aset.n, aset.nbar, aset.N
    x = pts[:, :n].copy()
    v = pts[:, n] + pts[:, -1]
    for _ in range(N):
        x = x @ sim.Ad.T + v[:, None] * sim.Bd[:, 0]
    shifted = np.hstack([x, pts[:, n + 1 : n + nbar], np.zeros((len(pts), 1)), pts[:, -1:]])
    assert aset.contains(shifted, tol=1e-9).all()


def test_nbar_zero_is_the_reference_governor_set(small_cfg):
    rg = sets.admissible_set(small_cfg, nbar=0)
    assert rg.dim == rg.n + 1 and rg.kstar >= 1
    sim = Simulator(small_cfg)
    pts = sample_inside(rg, 100, seed=3)
    z = sim.outputs(pts, 0, rg.kstar + 300)
    assert violation(z, rg.z_lo, rg.z_hi).max() <= 1e-9
    # at rest at any rho of V' is admissible, and so is a small step from rest
    for rho in np.linspace(*rg.rho_range, 7):
        assert rg.contains(np.array([rho, 0.0, rho]))
        assert rg.contains(np.array([rho, 0.0, min(rho + 0.001, rg.rho_range[1])]))


def test_a_perturbed_set_fails_the_inside_check(aset, small_cfg):
    """The inside check can fail: loosen one row by 1e-4 and a point of the loosened facet violates Y or V'."""
    sim = Simulator(small_cfg)
    rng = np.random.default_rng(6)
    for r in rng.choice(aset.rows_after, size=12, replace=False):
        loose = dataclasses.replace(aset, h=aset.h + 1e-4 * (np.arange(aset.rows_after) == r))
        best = scipy.optimize.linprog(-loose.H[r], A_ub=loose.H, b_ub=loose.h, bounds=(None, None), method="highs")
        p = best.x
        assert aset.H[r] @ p > aset.h[r] + 1e-9  # the row was irredundant: loosening it grew the set
        z = sim.at_constrained_points(p, loose.nbar, loose.kstar + 1, small_cfg.sets.intersample_points)
        rho_bad = not (aset.rho_range[0] <= p[-1] <= aset.rho_range[1])
        assert rho_bad or violation(z, aset.z_lo_tight, aset.z_hi_tight)[0] > 1e-9


def test_intersample_margins_are_needed_and_enough(small_cfg):
    """With the paper's sampling only, some admissible point overshoots between the T_p instants."""
    paper = dataclasses.replace(small_cfg, sets=dataclasses.replace(small_cfg.sets, intersample="paper"))
    pset = sets.admissible_set(paper)
    sim = Simulator(paper, fine=16)
    pts = sample_inside(pset, 300, seed=4)
    z = sim.outputs(pts, pset.nbar, pset.kstar + 10)
    assert violation(z[:, ::16], pset.z_lo, pset.z_hi).max() <= 1e-9
    assert violation(z, pset.z_lo, pset.z_hi).max() > 1e-6
    lo_m, hi_m = sets.intersample_margins(small_cfg)
    assert np.all(lo_m >= 0) and np.all(hi_m >= 0) and hi_m[1] < 0.1 * small_cfg.limits.velocity[1]


def test_more_points_per_interval_shrink_the_margin(small_cfg):
    """Halving the interval between constrained points cuts the velocity margin by more than half (it is ~ T^2)."""
    one = dataclasses.replace(small_cfg, sets=dataclasses.replace(small_cfg.sets, intersample_points=1))
    two = dataclasses.replace(small_cfg, sets=dataclasses.replace(small_cfg.sets, intersample_points=2))
    m1, m2 = sets.intersample_margins(one)[1], sets.intersample_margins(two)[1]
    assert np.all(m2 <= m1) and m2[1] < 0.5 * m1[1]


def test_block_end_rows_are_in_the_set(small_cfg, aset):
    """The left-limit rows at block ends are constrained: a set built without them contains no point that breaks
    them either (they are implied here), and with them every sampled point keeps them (test above)."""
    with_rows = aset  # the module's set of small_cfg (built with them)
    q = small_cfg.sets.intersample_points
    original = sets.constraint_points
    try:
        sets.constraint_points = lambda cfg: (q, False)
        without = sets.admissible_set(small_cfg)
    finally:
        sets.constraint_points = original
    sim = Simulator(small_cfg)
    pts = sample_inside(without, 100, seed=9)
    assert violation(sim.left_limits(pts, without.nbar), with_rows.z_lo_tight, with_rows.z_hi_tight).max() <= 1e-9
    rows = sets.register_constraint_outputs(sets.prediction_model(small_cfg), sets.offset_maps(small_cfg), small_cfg.timing.N, without.nbar, True)
    assert len(rows) == small_cfg.timing.N * without.nbar * q + without.nbar  # q per interval, one left limit per block


def test_an_artifact_stores_its_parameters_in_key_order(aset, tmp_path):
    """save writes the parameters as JSON sorted by key: the same set, its parameters in reverse insertion order,
    is saved with the very same parameters text (artifacts do not depend on how a dict was built), and loads back
    to the same parameters."""
    reordered = dataclasses.replace(aset, params=dict(reversed(list(aset.params.items()))))
    assert list(reordered.params) != sorted(reordered.params)
    texts = []
    for name, a in (("as_built", aset), ("reordered", reordered)):
        sets.save(a, tmp_path / f"{name}.npz")
        with np.load(tmp_path / f"{name}.npz") as z:
            texts.append(str(z["params"]))
    assert texts[0] == texts[1] == json.dumps(aset.params, sort_keys=True)
    assert sets.load(tmp_path / "reordered.npz").params == aset.params


def test_save_load_round_trip_and_staleness(aset, small_cfg, tmp_path):
    f = tmp_path / "set.npz"
    sets.save(aset, f)
    back = sets.load(f, expect=sets.set_params(small_cfg))
    np.testing.assert_array_equal(back.H, aset.H)
    np.testing.assert_array_equal(back.h, aset.h)
    assert (back.kstar, back.nbar, back.N) == (aset.kstar, aset.nbar, aset.N)
    np.testing.assert_array_equal(back.robust, np.zeros(3))  # no robust option: no robust margin in its bounds
    other = load_config(overrides={"governor.nbar": aset.nbar, "limits.velocity": [-0.2, 0.2]})
    with pytest.raises(sets.InputError, match="built from other parameters .*limits"):
        sets.load(f, expect=sets.set_params(other))
    with pytest.raises(sets.InputError, match="no such set artifact"):
        sets.load(tmp_path / "missing.npz")


def test_robust_margins_travel_with_the_artifact(tmp_path, monkeypatch):
    """With the robust option the set build's robust margins are stored in the artifact, and a run's resources take
    them from it: the index predictor's hysteresis (StrokeRule.hold) comes out the same with their computation
    disabled. An artifact written before they were stored still loads, and then nothing is taken from it."""
    from dualstage import governor
    from dualstage.controllers import Resources

    cfg = load_config(overrides={"governor.nbar": 4, "robust.natural_frequency": 0.1, "robust.damping": 0.1, "robust.noise_position": 2e-5})
    aset = sets.admissible_set(cfg)
    expected = sets.robust_margins(cfg)
    assert expected[0] > 0
    np.testing.assert_array_equal(aset.robust, expected)
    f = tmp_path / "set.npz"
    sets.save(aset, f)
    np.testing.assert_array_equal(sets.load(f, expect=sets.set_params(cfg)).robust, expected)
    hold = governor.StrokeRule.from_config(cfg).hold
    assert hold == expected[0]  # both axes share the model

    def recomputed(*args):
        raise AssertionError("the robust margins were recomputed")

    monkeypatch.setattr(sets, "_ROBUST", {})
    monkeypatch.setattr(sets, "_robust_margins", recomputed)
    Resources(cfg, [str(f)])
    assert governor.StrokeRule.from_config(cfg).hold == hold
    with pytest.raises(AssertionError, match="recomputed"):  # the check can fail: another configuration is not covered
        sets.robust_margins(load_config(overrides={"governor.nbar": 4, "robust.damping": 0.2}))

    old = tmp_path / "old.npz"
    with np.load(f) as z:
        np.savez(old, **{k: z[k] for k in z.files if k != "robust_margins"})
    monkeypatch.setattr(sets, "_ROBUST", {})
    assert sets.load(old, expect=sets.set_params(cfg)).robust is None
    Resources(cfg, [str(old)])
    assert sets._ROBUST == {}


@pytest.mark.slow
def test_redundancy_removal_keeps_the_set(aset, small_cfg):
    """Every removed row is implied: re-adding all rows, register and tail, changes no LP maximum.

    The directions: every coordinate both ways, and 100 random ones.
    """
    rng = np.random.default_rng(5)
    model = sets.prediction_model(small_cfg)
    lo, hi = sets.bounds_at_instants(small_cfg)
    dim, maps = aset.dim, sets.offset_maps(small_cfg)
    Phi = sets.register_constraint_outputs(model, maps, aset.N, aset.nbar, sets.constraint_points(small_cfg)[1])
    count = len(Phi)
    Phi = Phi.reshape(-1, dim)
    H_xi, h_xi, _ = sets._tail_set(model, maps, lo, hi, aset.rho_range, small_cfg.sets.max_steps)
    H_tail = H_xi @ sets.tail_map(model, aset.N, aset.nbar)
    H_full = np.vstack([Phi, -Phi, H_tail, aset.H])
    h_full = np.concatenate([np.tile(hi, count), -np.tile(lo, count), h_xi, aset.h])
    # everything the recursion produced is back (normalise had dropped zero rows and exact repeats)
    assert len(h_full) - len(aset.h) >= aset.rows_before
    directions = [*np.eye(dim), *-np.eye(dim), *rng.normal(size=(100, dim))]
    for c in directions:
        a = scipy.optimize.linprog(-c, A_ub=aset.H, b_ub=aset.h, bounds=(None, None), method="highs")
        b = scipy.optimize.linprog(-c, A_ub=H_full, b_ub=h_full, bounds=(None, None), method="highs")
        assert a.status == 0 and b.status == 0
        assert a.fun == pytest.approx(b.fun, rel=1e-7, abs=1e-9)


def test_the_tail_recursion_may_take_all_of_max_steps():
    """_tail_set tries the sub-steps k = 0 .. max_steps: a tail finitely determined at k* (its rows up to k* imply
    step k* + 1, found at the (k* + 1)-th new step) is built with max_steps = k* + 1 to the same rows, and refused
    with max_steps = k*, naming the key to raise."""
    cfg = load_config(overrides={"governor.nbar": 8, "sets.intersample": "tightened"})
    model, maps = sets.prediction_model(cfg), sets.offset_maps(cfg)
    lo, hi = sets.bounds_at_instants(cfg)
    H, h, k = sets._tail_set(model, maps, lo, hi, cfg.reference_range, cfg.sets.max_steps)
    assert 0 < k < cfg.sets.max_steps - 1
    H1, h1, k1 = sets._tail_set(model, maps, lo, hi, cfg.reference_range, k + 1)
    assert k1 == k
    np.testing.assert_array_equal(H1, H)
    np.testing.assert_array_equal(h1, h)
    with pytest.raises(RuntimeError, match=f"within sets.max_steps = {k} sub-steps; raise it"):
        sets._tail_set(model, maps, lo, hi, cfg.reference_range, k)


# -- higher-order, lightly damped models: the admitted-states inter-sample bound --------------------------

RESONANT = "config/examples/resonant_stage.yaml"


@pytest.fixture(scope="module")
def resonant_cfg():
    """The shipped example (x: 4th order with a 25 Hz, zeta 0.05 mode; y: 6 Hz second order), a short horizon."""
    return load_config(RESONANT, overrides={"governor.nbar": 4})


@pytest.mark.parametrize("nbar", [0, 3])
def test_start_maps_give_the_state_at_every_sub_interval_start(resonant_cfg, nbar):
    """The admitted-states bound's starts (x, v) from theta: at t = k T_p + s T_p / q, k < N, s < q (q = 4 points
    per T_p on the 4th-order axis), the servo's state from x with the first command held (x-bar_1 + rho, or rho
    alone without a register), by an independent matrix exponential of the continuous model."""
    cfg = resonant_cfg  # _start_maps takes the horizon apart
    q, N = cfg.sets.intersample_points, cfg.timing.N
    sys = slow_stage(cfg.plant.slow)
    n = sys.nstates
    starts = sets._start_maps(cfg, 0, nbar)
    assert q == 4 and starts.shape == (N * q, n + 1, n + nbar + 1)
    big = np.zeros((n + 1, n + 1))
    big[:n, :n], big[:n, n:] = sys.A, sys.B
    theta = np.random.default_rng(4).normal(size=n + nbar + 1)
    v = theta[-1] + (theta[n] if nbar else 0.0)
    for k in range(N):
        for s in range(q):
            F = scipy.linalg.expm(big * (k + s / q) * cfg.timing.Tp)
            want = np.append(F[:n, :n] @ theta[:n] + F[:n, n] * v, v)
            np.testing.assert_allclose(starts[k * q + s] @ theta, want, rtol=1e-9, atol=1e-12)


def test_local_bound_fails_for_the_resonant_axis_and_the_admitted_bound_is_used(resonant_cfg):
    """The vertex bound leaves no room for the acceleration on the 4th-order axis; the bound over the admitted
    states does, and on the second-order y axis the local bound (the default's) is kept."""
    lo_local, hi_local = sets.local_margins(resonant_cfg, 0)
    a_hi = resonant_cfg.limits.acceleration[1]
    assert hi_local[2] > a_hi  # larger than the whole limit: Y would be empty
    lo_m, hi_m = sets.intersample_margins(resonant_cfg, 0)
    assert 0 < hi_m[2] < 0.3 * a_hi and 0 < lo_m[2] < 0.3 * a_hi
    tightened = dataclasses.replace(resonant_cfg, sets=dataclasses.replace(resonant_cfg.sets, intersample="tightened"))
    np.testing.assert_array_equal(sets.intersample_margins(tightened, 1)[1], sets.local_margins(tightened, 1)[1])


@pytest.fixture(scope="module")
def resonant_set(resonant_cfg):
    return sets.admissible_set(resonant_cfg, axis=0)


def test_resonant_points_inside_stay_in_y_between_samples(resonant_set, resonant_cfg):
    """From points in the set (near its boundary too), the 4th-order trajectory stays in Y on a grid of T_p / 60
    (finer than T_f / T_p... a 25 Hz period has 200 of its points); the tightened bounds hold at the constrained points."""
    aset = resonant_set
    fine = 60
    sim = Simulator(resonant_cfg, fine=fine)
    pts = sample_inside(aset, 40, seed=2)
    z = sim.outputs(pts, aset.nbar, aset.kstar + 40)
    q = resonant_cfg.sets.intersample_points
    assert violation(z[:, :: fine // q], aset.z_lo_tight, aset.z_hi_tight).max() <= 1e-9
    assert violation(z, aset.z_lo, aset.z_hi).max() <= 1e-9
    # not vacuous: some trajectory uses most of the acceleration limit
    assert np.abs(z[..., 2]).max() > 0.8 * resonant_cfg.limits.acceleration[1]


def test_resonant_points_just_outside_violate(resonant_set, resonant_cfg):
    """A point just past a facet (rows loosened by 1e-4 one at a time) breaks the imposed bounds or V'."""
    aset = resonant_set
    sim = Simulator(resonant_cfg, fine=2 * resonant_cfg.sets.intersample_points)
    rng = np.random.default_rng(3)
    for r in rng.choice(aset.rows_after, size=10, replace=False):
        loose = dataclasses.replace(aset, h=aset.h + 1e-4 * (np.arange(aset.rows_after) == r))
        p = scipy.optimize.linprog(-loose.H[r], A_ub=loose.H, b_ub=loose.h, bounds=(None, None), method="highs").x
        assert aset.H[r] @ p > aset.h[r] + 1e-9
        z = sim.at_constrained_points(p, loose.nbar, loose.kstar + 1, resonant_cfg.sets.intersample_points)
        rho_bad = not (aset.rho_range[0] <= p[-1] <= aset.rho_range[1])
        assert rho_bad or violation(z, aset.z_lo_tight, aset.z_hi_tight)[0] > 1e-9


def test_paper_sampling_overshoots_on_the_resonant_axis(resonant_cfg):
    """Without inter-sample treatment, admitted trajectories of the lightly damped axis leave Y between the T_p
    instants (so the check above can fail)."""
    paper = dataclasses.replace(resonant_cfg, sets=dataclasses.replace(resonant_cfg.sets, intersample="paper"))
    pset = sets.admissible_set(paper, axis=0)
    sim = Simulator(paper, fine=30)
    z = sim.outputs(sample_inside(pset, 40, seed=4), pset.nbar, pset.kstar + 10)
    assert violation(z[:, ::30], pset.z_lo, pset.z_hi).max() <= 1e-9
    assert violation(z, pset.z_lo, pset.z_hi).max() > 1e-3


def test_axes_with_different_models_get_different_sets(resonant_cfg):
    """The y axis's set is its own (second order: dimension 2 + nbar + 1); a default configuration's axes share one."""
    y = sets.admissible_set(resonant_cfg, axis=1)
    assert y.n == 2 and sets.set_axes(resonant_cfg) == (0, 1)
    assert sets.set_params(resonant_cfg, 4, 0) != sets.set_params(resonant_cfg, 4, 1)
    default = load_config()
    assert sets.set_axes(default) == (0,) and sets.set_params(default, 4, 1) == sets.set_params(default, 4, 0)


def test_an_undersampled_mode_is_refused(resonant_cfg):
    """A mode too fast for T_p (here N = 1: 35.6 ms, almost a 25 Hz period) leaves no bound: one clear error."""
    from dualstage.errors import InputError

    coarse = load_config(RESONANT, overrides={"governor.nbar": 2, "timing.N": 1, "sets.intersample": "tightened", "sets.intersample_points": 1})
    with pytest.raises(InputError, match="sets"):
        sets.bounds_at_instants(coarse, 0)


@pytest.mark.slow
def test_robust_margins_over_the_admitted_states():
    """Order 6 (the resonant x axis with a second mode, 15 Hz zeta 0.1): the local polytope is unbounded, so the
    robust margins are LP maxima over the states the unshrunk set admits; no sampled state of that set and no
    perturbed plant of the bound's box strays further within a step (a second method: sampling)."""
    import scipy.optimize

    from dualstage.plant import perturbed, slow_stage

    w = 2 * np.pi * np.array([4.0, 25.0, 15.0])
    zeta = np.array([0.8, 0.05, 0.1])
    poles = [[-z * x, x * np.sqrt(1 - z**2)] for x, z in zip(w, zeta)]
    slow = {"model": "zeros_poles_gain", "zeros": [], "poles": poles, "gain": float(np.prod(w**2))}
    cfg = load_config({"plant": {"slow": slow}}, overrides={"governor.nbar": 2, "robust.natural_frequency": 0.05, "robust.damping": 0.1})
    with pytest.raises(sets.UnboundedPolytope):
        sets.local_margins(cfg)
    margin = sets.robust_margins(cfg, samples=12)
    assert np.all(np.isfinite(margin)) and np.all(margin > 0)
    base = sets.unshrunk_set(cfg, 0, cfg.governor.nbar)
    start = sets._start_maps(cfg, 0, base.nbar)[0]
    nominal = slow_stage(cfg.plant.slow)
    trues = [slow_stage(perturbed(cfg.plant.slow, fw, fz)) for fw in (-0.05, 0.05) for fz in (-0.1, 0.1)]
    rng = np.random.default_rng(5)
    worst = np.zeros(3)
    for _ in range(40):  # vertices of the admitted states, in random directions
        theta = scipy.optimize.linprog(rng.normal(size=base.dim), A_ub=base.H, b_ub=base.h, bounds=(None, None)).x
        xi = start @ theta
        for tau in np.linspace(0.0, cfg.timing.Ts, 13)[1:]:
            g = sets.output_map(nominal, tau) @ xi
            for true in trues:
                worst = np.maximum(worst, np.abs(sets.output_map(true, tau) @ xi - g))
    assert np.all(worst <= margin * (1 + 1e-6))
    assert np.all(worst >= 0.2 * margin)  # and the LP bound is not loose by orders of magnitude


def test_admitted_bound_refuses_a_repeated_pole():
    """A double pole (defective A) has no modal basis: one line naming the model's key."""
    from dualstage.errors import InputError

    cfg = load_config({"plant": {"slow": {"model": "transfer_function", "num": [400.0], "den": [1.0, 40.0, 400.0]}}}, overrides={"governor.nbar": 2})
    with pytest.raises(InputError, match="config key 'plant.slow': a repeated pole"):
        sets.admitted_margins(cfg)


def test_initial_outputs_are_those_of_the_first_command(aset):
    """z(0) = C x + D (x-bar_1 + rho), eq. (12) at k = 0, and C x + D rho without a register (the RG set)."""
    rng = np.random.default_rng(3)
    n, C, D = aset.n, aset.model.C, aset.model.D[:, 0]
    for nbar in (aset.nbar, 1, 0):
        shaped = dataclasses.replace(aset, nbar=nbar)  # the map depends only on the model and the horizon
        theta = rng.normal(size=(5, shaped.dim))
        command = theta[:, -1] + (theta[:, n] if nbar else 0.0)
        np.testing.assert_allclose(theta @ sets.initial_output_map(shaped).T, theta[:, :n] @ C.T + np.outer(command, D), atol=1e-12)


def test_normalise_scales_rows_and_drops_exact_repeats():
    """Unit rows, each distinct row once with its bound (repeats scaled by powers of two, so exactly equal when scaled)."""
    rng = np.random.default_rng(4)
    base, bound = rng.normal(size=(6, 4)), rng.uniform(1.0, 2.0, size=6)
    which = rng.permutation(np.repeat(np.arange(6), 3))
    scale = 2.0 ** rng.integers(-2, 3, size=len(which))
    H, h = sets.normalise(np.vstack([base[which] * scale[:, None], np.zeros((1, 4))]), np.r_[bound[which] * scale, 1.0])
    norms = np.linalg.norm(base, axis=1)
    want = sorted(zip(map(tuple, base / norms[:, None]), bound / norms))
    got = sorted(zip(map(tuple, H), h))
    assert len(got) == len(want) and all(np.allclose(g[0], w[0], atol=1e-15) and np.isclose(g[1], w[1]) for g, w in zip(got, want))
    # rows that share their bound and some of their entries, interleaved: grouped by the whole row, not by a part of it
    a, b = np.array([0.6, 0.0, 0.8, 0.0]), np.array([0.8, 0.0, 0.6, 0.0])
    H, h = sets.normalise(np.array([a, b, a, b, a]), np.ones(5))
    assert sorted(map(tuple, H)) == [tuple(a), tuple(b)] and np.all(h == 1.0)
    with pytest.raises(RuntimeError, match="zero row with a negative bound"):
        sets.normalise(np.zeros((1, 4)), np.array([-1.0]))


def test_normalise_takes_rows_equal_to_12_decimals_as_repeats():
    """normalise's repeats are unit rows equal to 12 decimals (rounding of the scaled entries): (1, 3e-13) is (1, 0)
    again (one row, the tighter bound kept), (1, 3e-11) is not (two rows)."""
    H, h = sets.normalise(np.array([[1.0, 0.0], [1.0, 3e-13]]), np.array([1.0, 0.5]))
    assert len(h) == 1 and h[0] == pytest.approx(0.5)
    H, h = sets.normalise(np.array([[1.0, 0.0], [1.0, 3e-11]]), np.array([1.0, 0.5]))
    assert len(h) == 2


def test_a_row_the_set_meets_exactly_is_implied():
    """_all_implied: a new row is implied if its maximum over H xi <= h is at most its bound (within
    REDUNDANCY_TOL): on the box [-1, 1]^2, x <= 1 (met on a facet) and x + y <= 2 (at a vertex) are implied,
    x <= 1 - 1e-6 is not."""
    H, h = np.array([[1.0, 0.0], [-1.0, 0.0], [0.0, 1.0], [0.0, -1.0]]), np.ones(4)
    assert sets._all_implied(H, h, np.array([[1.0, 0.0], [1.0, 1.0]]), np.array([1.0, 2.0]))
    assert not sets._all_implied(H, h, np.array([[1.0, 0.0]]), np.array([1.0 - 1e-6]))


def test_normalise_keeps_the_tighter_of_two_repeats():
    """Found by mutation testing: sorting by the bound before the row kept a looser repeat."""
    H, h = sets.normalise(np.array([[1.0, 0.0], [0.0, 1.0], [2.0, 0.0]]), np.array([2.0, 1.5, 1.0]))
    assert sorted(zip(map(tuple, H), h)) == [((0.0, 1.0), 1.5), ((1.0, 0.0), 0.5)]


def robust_deviation(cfg, taus) -> np.ndarray:
    """The largest deviation of each output, over ``taus``, of a true plant from the nominal prediction from the
    measured state: from each vertex of the local polytope, every corner and middle of the mismatch box, the
    measurement error of the worst sign, by the matrix exponential (tau = 0: the right limit, the command held)."""
    from dualstage.plant import perturbed, state_noise

    params, rb = cfg.plant.slow, cfg.robust
    vertices = sets.admissible_vertices(cfg)  # (x, v) rows
    noise = state_noise(params, rb.noise_position, rb.noise_velocity, "robust.noise_velocity")

    taus = np.asarray(taus, dtype=float)

    def outputs(sys, x, v):
        """z(tau) for every tau from state x (per tau, or one for all) with v held: expm of the augmented system, then C x(tau) + D v."""
        A, B, C, D = (np.asarray(getattr(sys, k), dtype=float) for k in "ABCD")
        n = A.shape[0]
        F = scipy.linalg.expm(taus[:, None, None] * np.block([[A, B], [np.zeros((1, n + 1))]]))
        x = np.broadcast_to(x, (len(taus), *x.shape[-2:]))
        xt = np.einsum("tvj,tij->tvi", x, F[:, :n, :n]) + v[None, :, None] * F[:, None, :n, n]
        return xt @ C.T + v[None, :, None] * D[:, 0]  # (tau, vertex, output)

    nominal = slow_stage(params)
    n = nominal.nstates
    trues = [slow_stage(perturbed(params, fw, fz)) for fw in (-rb.natural_frequency, 0.0, rb.natural_frequency)
             for fz in (-rb.damping, 0.0, rb.damping) if (fw, fz) != (0.0, 0.0)]  # fmt: skip
    worst = np.zeros(3)
    x, v = vertices[:, :n], vertices[:, n]
    Gx = np.asarray(nominal.C) @ scipy.linalg.expm(taus[:, None, None] * np.asarray(nominal.A))  # how a state error moves z(tau)
    for true in trues:
        z_true = outputs(true, x, v)
        err = z_true - outputs(nominal, x, v)
        for p in range(3):  # the measurement error that adds to the model error of output p, at each tau
            e = -np.sign(err[:, :, p])[:, :, None] * np.sign(Gx[:, p])[:, None, :] * noise
            worst[p] = max(worst[p], np.abs(z_true[:, :, p] - outputs(nominal, x + e, v)[:, :, p]).max())
    return worst


def test_robust_margin_is_the_largest_deviation_of_a_true_plant_and_a_measurement_error():
    """The robust margin (Sec. IV-A.3 extension) against trajectories (robust_deviation) at its own instants, the
    step's start (the right limit) and samples of (0, T_s]: none exceeds it, and one reaches it."""
    samples = 12
    cfg = load_config(overrides={"robust.natural_frequency": 0.1, "robust.damping": 0.1, "robust.noise_position": 2e-5, "robust.noise_velocity": 1e-3})
    margin = sets.robust_margins(cfg, samples=samples)
    np.testing.assert_allclose(robust_deviation(cfg, np.linspace(0.0, cfg.timing.Ts, samples + 1)), margin, rtol=1e-9)


def test_robust_margin_covers_every_instant_of_the_step():
    """At the default resolution the margin is not below the deviation on a grid ten times as dense, the step's start
    included. There, for the second-order servo, the acceleration's error is largest: a new command acts on it at
    once, by (w_true^2 - w^2)(v - y) - 2 (zeta_true w_true - zeta w) dy/dt. The study's bound (20 %, 20 %, 60 um)."""
    cfg = load_config(overrides={"robust.natural_frequency": 0.2, "robust.damping": 0.2, "robust.noise_position": 6e-5})
    margin = sets.robust_margins(cfg)
    dense = robust_deviation(cfg, np.linspace(0.0, cfg.timing.Ts, 10 * sets.ROBUST_SAMPLES + 1))
    assert np.all(margin >= dense * (1 - 1e-6)), (margin, dense)
    start = robust_deviation(cfg, [0.0])
    assert start[2] == pytest.approx(dense[2], rel=1e-12) and start[2] > robust_deviation(cfg, [cfg.timing.Ts / sets.ROBUST_SAMPLES])[2]


def test_the_hold_margin_is_nothing_without_the_robust_option(cfg):
    """robust_position_margin, the index predictor's hysteresis (StrokeRule.hold): 0 without the robust option (the
    nominal plan keeps no point beyond its reach), and with it the robust margin of the position (both axes share
    the default's model)."""
    assert not cfg.robust.active and sets.robust_position_margin(cfg) == 0.0
    robust = load_config(overrides={"robust.natural_frequency": 0.1, "robust.damping": 0.1, "robust.noise_position": 2e-5})
    assert robust.robust.active and sets.robust_position_margin(robust) == sets.robust_margins(robust)[0] > 0


def test_the_fallback_lp_returns_the_maximiser_or_nothing():
    """remove_redundant's second solver: max c.x over H x <= h, the point itself; None when there is no maximum."""
    H, h = np.array([[1.0, 0.0], [0.0, 1.0], [-1.0, -1.0]]), np.array([1.0, 2.0, 0.0])
    np.testing.assert_allclose(sets._retry_maximise(np.array([1.0, 1.0]), H, h), [1.0, 2.0], atol=1e-7)
    assert sets._retry_maximise(np.array([-1.0, 0.0]), H[:2], h[:2]) is None  # unbounded below in x


# -- the hull: Y at the vertices of a polygon that contains each output's path (2-state models) ----------------


def hull_cfg(base, points=2):
    return dataclasses.replace(base, sets=dataclasses.replace(base.sets, intersample="hull", intersample_points=points))


@pytest.mark.parametrize("points", [2, 3, 4])
def test_hull_vertices_bound_every_output_between_the_instants(points):
    """For random states and commands, z on a grid of T_p / 400 (an independent matrix exponential) lies between the
    least and the largest of its values at the vertices, and the vertices are not loose by more than the path's
    own bulge over its end values."""
    cfg = hull_cfg(load_config(), points)
    sys = slow_stage(cfg.plant.slow)
    G = sets.vertex_maps(cfg)  # every output's vertices (Y takes the position at the instants only)
    Gx, Gv = G[:, :, :2], G[:, :, 2]
    assert len(Gx) == points + 1 and sets.uses_hull(cfg)
    big = np.zeros((3, 3))
    big[:2, :2], big[:2, 2:] = sys.A, sys.B
    grid = np.linspace(0.0, cfg.timing.Tp, 401)
    rng = np.random.default_rng(11)
    xi = rng.normal(size=(500, 3)) * [0.02, 0.1, 0.02]
    xi[:, 2] += xi[:, 0]  # commands near the position, as the set admits
    path = []
    for t in grid:
        E = scipy.linalg.expm(big * t)
        state = xi[:, :2] @ E[:2, :2].T + xi[:, 2:] * E[:2, 2]
        path.append(state @ np.asarray(sys.C).T + xi[:, 2:] * np.asarray(sys.D)[:, 0])
    path = np.array(path)  # (grid, states, outputs)
    vertices = np.array([xi[:, :2] @ Gx[s].T + xi[:, 2:] * Gv[s] for s in range(points + 1)])
    scale = np.abs(path).max(axis=(0, 1))
    assert np.all(path.max(axis=0) <= vertices.max(axis=0) + 1e-12 * scale)
    assert np.all(path.min(axis=0) >= vertices.min(axis=0) - 1e-12 * scale)
    np.testing.assert_allclose(vertices[0], path[0], atol=1e-12 * scale.max())  # the first vertex is z(t) itself
    bulge = path.max(axis=0) - np.maximum(path[0], path[-1])
    assert bulge[:, 1].max() > 1e-5  # not vacuous: the velocity overshoots its end values
    loose = vertices.max(axis=0) - path.max(axis=0)
    assert np.median(loose[:, 1]) <= np.median(bulge[:, 1]) + 1e-12


def test_hull_set_keeps_y_between_the_instants_without_margin(small_cfg, request):
    """Points of the hull's set stay in Y on a grid of T_p / 24 and at the block ends' left limits; the velocity and
    acceleration bounds are Y itself but for the verification's tolerance (no inter-sample margin), the position's
    shrunk by the chord bound a T_p^2 / 8; and some point nearly reaches the velocity limit (not vacuous)."""
    from conftest import cached_set

    cfg = hull_cfg(small_cfg)
    aset = cached_set(request, cfg)  # at nbar = 40 the default's set: computed once per run
    margin = aset.z_hi - aset.z_hi_tight
    assert np.all(margin[1:] > 0) and np.all(margin[1:] <= 1e-4 * aset.z_hi[1:])
    assert margin[0] == pytest.approx(sets.chord_bound(cfg, 1), rel=1e-2)
    sim = Simulator(cfg, fine=24)
    pts = sample_inside(aset, 150, seed=12)
    z = sim.outputs(pts, aset.nbar, aset.kstar + 300)
    assert violation(z, aset.z_lo, aset.z_hi).max() <= 0.0
    assert violation(sim.left_limits(pts, aset.nbar), aset.z_lo, aset.z_hi).max() <= 0.0
    assert np.abs(z[..., 1]).max() > 0.99 * cfg.limits.velocity[1]
    assert sets.box_chord_bound(cfg) == 0.0 and sets.box_chord_bound(small_cfg) > 0.0


def test_hull_on_a_higher_order_axis_falls_back_to_the_margins():
    """The resonant example's 4th-order x axis has no planar paths: it keeps the margins (and the boxes their chord
    bound); its second-order y axis uses the hull."""
    cfg = hull_cfg(load_config(RESONANT, overrides={"governor.nbar": 2}))
    assert not sets.uses_hull(cfg, 0) and sets.uses_hull(cfg, 1)
    assert sets.intersample_margins(cfg, 0)[1][1] > 100 * sets.intersample_margins(cfg, 1)[1][1]
    assert sets.box_chord_bound(cfg) > 0.0
    with pytest.raises(ValueError, match="planar"):
        sets.hull_maps(slow_stage(cfg.plant.slow), cfg.timing.Tp, 1)


def test_hull_points_just_outside_a_facet_violate(small_cfg, request):
    """A point of a loosened facet (rows loosened by 1e-4 one at a time) breaks the bounds at a vertex (the states
    at the T_p instants simulated, the package's vertex maps applied) or V': no hull row is needlessly tight."""
    from conftest import cached_set

    cfg = hull_cfg(small_cfg)
    aset = cached_set(request, cfg)
    Gx, Gv = sets.offset_maps(cfg)
    q = len(Gx) - 1
    sim = Simulator(cfg, fine=1)
    rng = np.random.default_rng(13)
    for r in rng.choice(aset.rows_after, size=12, replace=False):
        loose = dataclasses.replace(aset, h=aset.h + 1e-4 * (np.arange(aset.rows_after) == r))
        p = scipy.optimize.linprog(-loose.H[r], A_ub=loose.H, b_ub=loose.h, bounds=(None, None), method="highs").x
        assert aset.H[r] @ p > aset.h[r] + 1e-9
        x, rho, z = p[: aset.n].copy(), p[-1], []
        for k in range(aset.kstar + 1):
            v = p[aset.n + k // aset.N] + rho if k < aset.nbar * aset.N else rho
            block_end = k < aset.nbar * aset.N and k % aset.N == aset.N - 1
            z += [Gx[s] @ x + Gv[s] * v for s in range(q + 1 if block_end else q)]
            x = sim.Ad @ x + sim.Bd[:, 0] * v
        rho_bad = not (aset.rho_range[0] <= rho <= aset.rho_range[1])
        assert rho_bad or violation(np.array(z)[None], aset.z_lo_tight, aset.z_hi_tight)[0] > 1e-9


@pytest.mark.parametrize("acceleration", [(-10.0, 4.0), (-4.0, 10.0)])
def test_chord_bound_is_the_worst_excursion_under_asymmetric_limits(cfg, acceleration):
    """The tightened boxes' a T_p^2 / 8: a position whose acceleration stays in [a_lo, a_hi] strays from the
    chord between two instants T_p apart by at most max(-a_lo, a_hi) T_p^2 / 8, reached by a constant
    acceleration at the larger limit (above the chord at a_lo, below it at a_hi): the bound must cover both."""
    limits = dataclasses.replace(cfg.limits, acceleration=acceleration)
    c = dataclasses.replace(cfg, limits=limits)
    Tp = cfg.timing.Tp
    t = np.linspace(0.0, Tp, 2001)
    excursions = [np.abs(0.5 * a * t * (t - Tp)).max() for a in acceleration]  # y(0) = y(T_p) = 0: the chord is 0
    assert sets.chord_bound(c, 1) >= max(excursions) * (1 - 1e-12)
    assert sets.chord_bound(c, 1) == pytest.approx(max(excursions), rel=1e-9)


# -- found by the full mutation run of issue 12 (each checked to fail with its mutant applied, pass without) ----------


def test_support_answers_bounded_lps_with_its_own_model(monkeypatch):
    """_Support: max c.theta over {H theta <= h} for many c, the maxima of a box cut by a diagonal (known by hand), from
    its one warm-started HiGHS model: the second method is for a model that fails, not for every LP (which would
    make the admitted-states margins one fresh LP each)."""

    def second_method(*args):
        raise AssertionError("the second method was needed")

    monkeypatch.setattr(sets, "_maximise", second_method)
    H = np.array([[1.0, 0.0], [-1.0, 0.0], [0.0, 1.0], [0.0, -1.0], [1.0, 1.0]])
    h = np.array([1.0, 2.0, 1.0, 3.0, 1.5])  # -2 <= x <= 1, -3 <= y <= 1, x + y <= 1.5
    c = np.array([[1.0, 0.0], [-1.0, 0.0], [0.0, -1.0], [1.0, 1.0], [1.0, -1.0], [-1.0, -1.0]])
    np.testing.assert_allclose(sets._Support(H, h).maximum(c), [1.0, 2.0, 3.0, 1.5, 4.0, 5.0], atol=1e-9)


@pytest.mark.parametrize("second", ["real", "none", "inf"])
def test_support_refuses_an_unbounded_direction_whatever_the_second_method_says(monkeypatch, second):
    """_Support on a half-plane (x <= 1), in the direction +y: HiGHS is not optimal (unbounded), so the second
    method is asked; whether it answers unbounded (inf, the real one), fails (None) or says inf itself, the
    support refuses with its message rather than return a maximum."""
    if second != "real":
        monkeypatch.setattr(sets, "_maximise", lambda c, H, h: None if second == "none" else np.inf)
    support = sets._Support(np.array([[1.0, 0.0]]), np.array([1.0]))
    with pytest.raises(RuntimeError, match="the admitted states are unbounded: the set gives no inter-sample bound"):
        support.maximum(np.array([[0.0, 1.0]]))


def test_the_analytic_centre_of_a_box_is_its_middle():
    """The log barrier of a box is a sum over its axes, each least at its interval's middle, with Hessian
    sum a a^T / slack^2 = diag(2 / half-width^2): known exactly, from a start well off the middle (and with a
    redundant row, which moves the analytic centre: it counts in the barrier)."""
    H = np.array([[1.0, 0.0], [-1.0, 0.0], [0.0, 1.0], [0.0, -1.0]])
    h = np.array([2.0, 1.0, 1.0, 3.0])  # -1 <= x <= 2, -3 <= y <= 1
    centre, hessian = sets._analytic_centre(H, h, np.array([1.9, 0.9]))
    np.testing.assert_allclose(centre, [0.5, -1.0], atol=1e-9)
    np.testing.assert_allclose(hessian, np.diag([2 / 1.5**2, 2 / 2.0**2]), rtol=1e-8)
    # x <= 5 is redundant, yet the barrier's minimum of x is where 1/(2 - x) + 1/(5 - x) = 1/(x + 1)
    centre, _ = sets._analytic_centre(np.vstack([H, [1.0, 0.0]]), np.append(h, 5.0), np.zeros(2))
    x = centre[0]
    assert 1 / (2 - x) + 1 / (5 - x) == pytest.approx(1 / (x + 1), rel=1e-8) and centre[1] == pytest.approx(-1.0, abs=1e-9)


def test_the_analytic_centre_backtracks_and_still_ends_at_the_centre(monkeypatch):
    """On a long, thin polygon (10 rows, nearly all across its short side, as the sets are long and thin), from its
    Chebyshev centre (remove_redundant's start) a Newton step is too long and is shortened (the barrier's sufficient
    decrease refused at least once). The point returned is still the analytic centre: pure Newton steps from it
    (to the barrier's gradient at rounding) move it by at most what the stopping rule allows (Newton decrement
    lambda < 1e-5: within lambda / (1 - lambda) in the barrier's local norm), far from the start; with the
    barrier's Hessian there."""
    rng = np.random.default_rng(271)
    H = rng.normal(size=(10, 2)) * [1.0, 30.0]
    H /= np.linalg.norm(H, axis=1, keepdims=True)
    h = rng.uniform(0.1, 1.0, 10)
    start, radius = sets._chebyshev_centre(H, h)
    refused = []
    below = sets._barrier_below

    def spy(*args):
        refused.append(not below(*args))
        return not refused[-1]

    monkeypatch.setattr(sets, "_barrier_below", spy)
    centre, hessian = sets._analytic_centre(H, h, start)
    assert any(refused)

    def barrier_hessian(x):
        return (H / (h - H @ x)[:, None] ** 2).T @ H

    x = centre
    for _ in range(6):
        x = x - np.linalg.solve(barrier_hessian(x), H.T @ (1.0 / (h - H @ x)))
    assert np.all(h - H @ x > 0) and np.linalg.norm(H.T @ (1.0 / (h - H @ x))) < 1e-9 * np.sum(1.0 / (h - H @ x))
    d = centre - x
    assert np.sqrt(d @ barrier_hessian(x) @ d) <= 1.1e-5 and np.linalg.norm(centre - start) > 10 * radius
    np.testing.assert_allclose(hessian, barrier_hessian(centre), rtol=1e-12)


def test_an_empty_set_or_slice_is_reported_as_empty():
    """An empty set (here 0.5 <= x <= 0) has no interior, and a plane that misses a cube (z = 5 + x / 10, no row
    of it parallel to the plane) gives an empty slice: the callers' own messages, not an infeasible LP's."""
    import types

    with pytest.raises(RuntimeError, match="empty interior"):
        sets.remove_redundant(np.array([[1.0, 0.0], [-1.0, 0.0], [0.0, 1.0], [0.0, -1.0]]), np.array([0.0, -0.5, 1.0, 1.0]))
    cube = types.SimpleNamespace(H=np.vstack([np.eye(3), -np.eye(3)]), h=np.ones(6))
    axes = np.array([[1.0, 0.0], [0.0, 1.0], [0.1, 0.0]])
    with pytest.raises(ValueError, match="the slice is empty"):
        sets.slice_polygon(cube, np.array([0.0, 0.0, 5.0]), axes)
    corners = sets.slice_polygon(cube, np.array([0.0, 0.0, 0.95]), axes)  # z <= 1 cuts x at 0.5
    np.testing.assert_allclose(corners[np.lexsort(corners.T)], [[-1, -1], [0.5, -1], [-1, 1], [0.5, 1]], atol=1e-12)


def test_the_signature_is_16_hex_digits_of_the_parameters(cfg):
    """A set's signature names its artifact in a sweep's shared folder (sets/sig-SIGNATURE.npz) and is stored in
    it: 16 hexadecimal digits, the same for the same parameters, another for any other value."""
    params = sets.set_params(cfg)
    signature = sets.params_signature(params)
    assert re.fullmatch(r"[0-9a-f]{16}", signature) and sets.params_signature(json.loads(json.dumps(params))) == signature
    assert sets.params_signature({**params, "governor.nbar": params["governor.nbar"] + 1}) != signature


def test_an_unbounded_set_keeps_its_rows_and_ends():
    """remove_redundant on sets without an analytic centre: a half-strip (x <= 0, |y| <= 1, whose barrier falls
    without bound as x -> -inf) and a strip that contains a line (|y| <= 1, a singular barrier Hessian), each
    with a redundant y <= 2: the rays start from the Chebyshev centre instead, and the same rows come out."""
    half_strip = np.array([[1.0, 0.0], [0.0, 1.0], [0.0, -1.0], [0.0, 1.0]]), np.array([0.0, 1.0, 1.0, 2.0])
    H, h = sets.remove_redundant(*half_strip)
    np.testing.assert_array_equal(H, half_strip[0][:3])
    np.testing.assert_array_equal(h, half_strip[1][:3])
    centre, _ = sets._analytic_centre(half_strip[0][:3], half_strip[1][:3], np.array([-1.0, 0.0]))
    np.testing.assert_array_equal(centre, [-1.0, 0.0])  # Newton does not converge: the start
    line = np.array([[0.0, 1.0], [0.0, -1.0], [0.0, 1.0]]), np.array([1.0, 1.0, 2.0])
    H, h = sets.remove_redundant(*line)
    np.testing.assert_array_equal(H, line[0][:2])
    np.testing.assert_array_equal(h, [1.0, 1.0])


def test_a_steady_state_margin_inside_the_position_margin_names_that_margin():
    """V' must lie inside the tightened Y: a steady_state_margin at or below the inter-sample position margin is
    the one-line error naming the key and that margin (the position's, not the velocity's 47 times larger one)."""
    cfg = load_config(overrides={"sets.intersample": "tightened", "sets.steady_state_margin": 1e-6})
    lo_m, hi_m = sets.intersample_margins(cfg)
    assert hi_m[1] > 10 * max(lo_m[0], hi_m[0])
    with pytest.raises(sets.InputError, match=rf"'sets\.steady_state_margin': must exceed the inter-sample position margin {max(lo_m[0], hi_m[0]):.3g} m "):
        sets.bounds_at_instants(cfg)


def test_the_chain_takes_each_row_once_nearest_normal_next():
    """remove_redundant decides its rows in this order: every row once (a row left out would be kept unchecked,
    one taken twice decided twice), each next the nearest normal among those left, from the first given."""
    angles = np.radians([0.0, 180.0, 10.0, 170.0, 25.0, 95.0])
    H = np.column_stack([np.cos(angles), np.sin(angles)])
    np.testing.assert_array_equal(sets._chain(H, np.arange(6)), [0, 2, 4, 5, 3, 1])
    np.testing.assert_array_equal(sets._chain(H, np.array([3, 1, 5])), [3, 1, 5])  # 170 -> 180 (10 deg) -> 95
    assert sets._chain(H, np.array([], dtype=np.intp)).size == 0


def test_every_row_kept_is_irredundant_under_asymmetric_limits():
    """remove_redundant's contract: every row it keeps is needed (without it some point of the rest exceeds its
    bound), here on a small set whose Y is not symmetric about its centre (so that the ray origins off the
    Chebyshev centre are not mirror images of each other's hits)."""
    cfg = load_config(
        overrides={"governor.nbar": 2, "timing.N": 2, "sets.intersample": "paper", "limits.velocity": [-0.1, 0.3], "limits.acceleration": [-3.0, 12.0]}
    )
    aset = sets.admissible_set(cfg)
    assert aset.rows_after < aset.rows_before  # some rows were redundant
    for i in range(aset.rows_after):
        others = np.delete(np.arange(aset.rows_after), i)
        best = scipy.optimize.linprog(-aset.H[i], A_ub=aset.H[others], b_ub=aset.h[others], bounds=(None, None), method="highs")
        assert best.status == 3 or -best.fun > aset.h[i] + 1e-9, f"row {i} is implied by the others"


def test_the_build_times_add_up_within_the_clock_s_advance(monkeypatch):
    """AdmissibleSet.timings (printed by `dualstage sets`, stored in the artifact, a sweep's set seconds): the margins,
    the recursion and the redundancy removal each take a positive time, and the total is their sum, within the
    clock's advance over the whole call (a fake clock, each reading 1.5 s after the last)."""
    import types

    readings = []

    def perf_counter():
        readings.append(100.0 + 1.5 * len(readings))
        return readings[-1]

    monkeypatch.setattr(sets, "time", types.SimpleNamespace(perf_counter=perf_counter))
    cfg = load_config(overrides={"governor.nbar": 2, "timing.N": 2, "sets.intersample": "paper"})
    t = sets.admissible_set(cfg).timings
    assert min(t["margins_s"], t["recursion_s"], t["redundancy_s"]) > 0
    assert t["total_s"] == pytest.approx(t["margins_s"] + t["recursion_s"] + t["redundancy_s"], rel=1e-12)
    assert t["total_s"] <= readings[-1] - readings[0]


def test_the_default_axis_is_x(resonant_cfg):
    """Every function of one axis defaults to axis 0, x: on the resonant example its 4th-order model, where y's is
    second order (and uses the hull), so a default that took y would give other maps, margins and sets."""
    cfg = resonant_cfg
    assert sets.axis_stage(cfg).nstates == 4 and sets.prediction_model(cfg).n == 4 and sets.admissible_set(cfg).n == 4
    assert not sets.uses_hull(cfg) and sets.uses_hull(cfg, 1)
    for default, x in [
        (sets.offset_maps(cfg), sets.offset_maps(cfg, 0)),
        (sets.box_maps(cfg), sets.box_maps(cfg, 0)),
        ((sets.vertex_maps(cfg),), (sets.vertex_maps(cfg, 0),)),
        ((sets.tolerance_margins(cfg),), (sets.tolerance_margins(cfg, 0),)),
        (sets.local_margins(cfg), sets.local_margins(cfg, 0)),
        ((sets.admissible_vertices(cfg),), (sets.admissible_vertices(cfg, None, 0),)),
        (sets.intersample_margins(cfg), sets.intersample_margins(cfg, 0)),
        (sets.bounds_at_instants(cfg), sets.bounds_at_instants(cfg, 0)),
    ]:
        for a, b in zip(default, x, strict=True):
            np.testing.assert_array_equal(a, b)
    assert sets.set_params(cfg, 4) == sets.set_params(cfg, 4, 0) != sets.set_params(cfg, 4, 1)


def test_a_path_that_cannot_be_read_as_a_set_is_one_clear_error(tmp_path):
    """A set file that exists but cannot be read (here a folder, an OSError) or is not an .npz (a ValueError): the
    one-line InputError naming the file, not numpy's traceback."""
    with pytest.raises(sets.InputError, match="not a set artifact"):
        sets.load(tmp_path)
    junk = tmp_path / "junk.npz"
    junk.write_text("not a set")
    with pytest.raises(sets.InputError, match="junk.npz: not a set artifact"):
        sets.load(junk)


def test_an_empty_or_truncated_set_file_is_one_clear_error(tmp_path):
    """An empty file (numpy's EOFError) or a set file cut short, as by a full disk or an interrupted copy (a zip
    without its directory, BadZipFile): the one-line InputError naming the file, not numpy's or zipfile's traceback."""
    empty = tmp_path / "empty.npz"
    empty.write_bytes(b"")
    with pytest.raises(sets.InputError, match="empty.npz: not a set artifact"):
        sets.load(empty)
    whole = tmp_path / "whole.npz"
    np.savez(whole, H=np.ones((400, 41)), h=np.ones(400))
    cut = tmp_path / "cut.npz"
    cut.write_bytes(whole.read_bytes()[: whole.stat().st_size // 2])
    with pytest.raises(sets.InputError, match="cut.npz: not a set artifact"):
        sets.load(cut)


def resonant_chord_case():
    """The resonant x axis at nbar = 2 with asymmetric velocity limits (the two sides' margins differ), its unshrunk
    set, the sub-interval T, and z(tau) = M (x, v) by the matrix exponential of the augmented system (not
    sets.output_map): what the admitted-margins tests below compare with."""
    cfg = load_config(RESONANT, overrides={"governor.nbar": 2, "limits.velocity": [-0.08, 0.12]})
    sys = slow_stage(cfg.plant.slow)
    A, B, C, D = (np.asarray(getattr(sys, k), dtype=float) for k in "ABCD")
    n = A.shape[0]

    def z_map(tau):
        F = scipy.linalg.expm(tau * np.block([[A, B], [np.zeros((1, n + 1))]]))
        return C @ F[:n] + np.hstack([np.zeros((3, n)), D])

    T = cfg.timing.Tp / cfg.sets.intersample_points
    return types.SimpleNamespace(cfg=cfg, base=sets.unshrunk_set(cfg, 0, 2), A=A, B=B, n=n, C=C, T=T, z_map=z_map)


def test_admitted_margins_cover_both_sides_under_asymmetric_limits():
    """The admitted-states margins bound the excess over the chord from below and from above, each on its own side:
    with asymmetric velocity limits the two differ, and each covers the LP maximum (scipy, a second solver) of that
    side's excess over the unshrunk set's states at the first sub-interval, the excess computed here by the
    matrix exponential on the points the bound's grid uses."""
    case = resonant_chord_case()
    base, n, T, z_map = case.base, case.n, case.T, case.z_map
    lo_m, hi_m = sets.admitted_margins(case.cfg, 0)
    start = np.zeros((n + 1, base.dim))  # theta -> (x, v): the state, and the first block's command x-bar_1 + rho
    start[:n, :n] = np.eye(n)
    start[n, n] = start[n, -1] = 1.0
    worst = np.zeros((2, 3))
    for tau in np.linspace(0.0, T, sets.INTERSAMPLE_GRID + 1)[1:-1]:
        excess = (z_map(tau) - (1 - tau / T) * z_map(0.0) - (tau / T) * z_map(T)) @ start
        for side, sign in enumerate((-1.0, 1.0)):
            for p in range(3):
                best = scipy.optimize.linprog(-sign * excess[p], A_ub=base.H, b_ub=base.h, bounds=(None, None), method="highs")
                assert best.status == 0
                worst[side, p] = max(worst[side, p], -best.fun)
    assert np.all(lo_m >= worst[0]) and np.all(hi_m >= worst[1])
    assert not np.allclose(lo_m, hi_m)  # the sides differ here: each must be its own


def test_admitted_margins_are_the_excess_on_their_grid_plus_a_remainder_of_its_spacing():
    """admitted_margins(grid) = the largest excess over the chord at tau_j = j T / grid, j = 1..grid - 1, over every
    sub-interval start of the first T_s (the proof's E_ij), plus K (T / grid)^2 / 8 with K of the model and those
    starts alone: with the excess computed here (matrix exponential, LPs over the unshrunk set at each start of
    _start_maps), what is left at grid 2 (T / 2) is positive and 4 times what is left at grid 4 (T / 4, T / 2, 3 T / 4)."""
    case = resonant_chord_case()
    cfg, base, T, z_map = case.cfg, case.base, case.T, case.z_map
    starts = sets._start_maps(cfg, 0, base.nbar)
    support = sets._Support(base.H, base.h)  # checked against maxima known by hand above
    left = {}
    for grid in (2, 4):
        taus = np.arange(1, grid) * T / grid
        excess = np.array([z_map(tau) - (1 - tau / T) * z_map(0.0) - (tau / T) * z_map(T) for tau in taus])  # (point, p, n + 1)
        rows = np.einsum("jpi,kid->kjpd", excess, starts).reshape(-1, base.dim)
        worst = support.maximum(np.vstack([-rows, rows])).reshape(2, -1, 3).max(axis=1)  # lower side, upper side
        left[grid] = np.array(sets.admitted_margins(cfg, 0, grid=grid)) - np.maximum(worst, 0.0)
    assert np.all(left[2] > 0)
    np.testing.assert_allclose(left[2], 4 * left[4], rtol=1e-6, atol=1e-10)


def test_a_slice_is_the_polygon_of_the_cut_counter_clockwise():
    """slice_polygon (the slice figure's): the cut of a cube-with-a-corner-off {|theta_i| <= 1, theta_0 + theta_1 <= 1.5}
    through (0, 0, 0.5) along its first two coordinates is the square with that corner cut, vertices counter-clockwise;
    a plane that misses the set is refused."""
    import types

    H = np.vstack([np.eye(3), -np.eye(3), [[1.0, 1.0, 0.0]]])
    h = np.r_[np.ones(6), 1.5]
    cube = types.SimpleNamespace(H=H, h=h)
    axes = np.eye(3)[:, :2]
    poly = sets.slice_polygon(cube, np.array([0.0, 0.0, 0.5]), axes)
    want = [(1.0, -1.0), (1.0, 0.5), (0.5, 1.0), (-1.0, 1.0), (-1.0, -1.0)]
    assert len(poly) == len(want)
    start = int(np.argmin(np.linalg.norm(poly - want[0], axis=1)))
    np.testing.assert_allclose(np.roll(poly, -start, axis=0), want, atol=1e-9)  # this order is counter-clockwise
    with pytest.raises((ValueError, RuntimeError), match="empty"):  # (a plane past a face: that row alone is empty)
        sets.slice_polygon(cube, np.array([0.0, 0.0, 2.0]), axes)


def test_a_slice_that_just_misses_or_only_touches_the_set_is_empty():
    """slice_polygon on the cube |theta_i| <= 1: a plane just past its top (z = 1.2 + x / 10 meets it nowhere, but
    only just: the slice's Chebyshev radius is -0.5, not below -1) and one that touches it along an edge only (the
    points (1 - s, y, 1 + s): s = 0, a segment without interior) are both the empty slice, refused with that
    message rather than handed to the half-space intersection."""
    import types

    cube = types.SimpleNamespace(H=np.vstack([np.eye(3), -np.eye(3)]), h=np.ones(6))
    tilted = np.array([[1.0, 0.0], [0.0, 1.0], [0.1, 0.0]])
    assert sets._chebyshev_centre(*sets.normalise(cube.H @ tilted, cube.h - cube.H @ [0.0, 0.0, 1.2]))[1] == pytest.approx(-0.5)
    with pytest.raises(ValueError, match="the slice is empty"):
        sets.slice_polygon(cube, np.array([0.0, 0.0, 1.2]), tilted)
    with pytest.raises(ValueError, match="the slice is empty"):
        sets.slice_polygon(cube, np.array([1.0, 0.0, 1.0]), np.array([[-1.0, 0.0], [0.0, 1.0], [1.0, 0.0]]))


def test_quiet_stdout_silences_file_descriptor_1_for_the_moment_only(capfd):
    """What HiGHS prints from C++ on fd 1 while it is made is dropped; fd 1 and fd 2 work as before afterwards."""
    import os

    with sets._quiet_stdout():
        os.write(1, b"banner\n")
    os.write(1, b"out\n")
    os.write(2, b"err\n")
    out, err = capfd.readouterr()
    assert out == "out\n" and err == "err\n"


def test_inner_positions_are_the_positions_between_the_instants(cfg):
    """inner_positions (where the stroke boxes hold besides the T_p instants): with ``tightened`` and 3 points per
    T_p, the position at T_p / 3 and 2 T_p / 3 of the first interval, from state x under the first block's command,
    by the matrix exponential of the servo."""
    c = dataclasses.replace(cfg, sets=dataclasses.replace(cfg.sets, intersample="tightened", intersample_points=3))
    sys = slow_stage(c.plant.slow)
    A, B, C = (np.asarray(getattr(sys, k), dtype=float) for k in "ABC")
    n, nbar = A.shape[0], 2
    dim = n + nbar + 1
    X = np.hstack([np.eye(n), np.zeros((n, nbar + 1))])
    E = np.zeros((1, dim))
    E[0, n] = E[0, -1] = 1.0  # x-bar_1 + rho
    rows = sets.inner_positions(X, E, sets.box_maps(c))
    assert len(rows) == 2
    theta = np.random.default_rng(14).normal(size=(6, dim)) * 0.05
    v = theta[:, n] + theta[:, -1]
    for s, row in enumerate(rows, start=1):
        F = scipy.linalg.expm(s * c.timing.Tp / 3 * np.block([[A, B], [np.zeros((1, n + 1))]]))
        want = (theta[:, :n] @ F[:n, :n].T + v[:, None] * F[:n, n]) @ C[0]
        np.testing.assert_allclose(theta @ row, want, rtol=1e-10, atol=1e-14)


def test_hull_refuses_a_path_straight_within_the_relative_tolerance():
    """hull_maps needs each output's path to curve: det(C A; C A^2) is compared with HULL_TOL times the rows' norms (a
    relative test, whatever the model's time scale). Poles at -100 and -200 and an output all but along one mode
    (relative curvature 2e-10): refused, though its raw determinant is far above HULL_TOL."""
    import control

    A = np.diag([-100.0, -200.0])
    sys = control.ss(A, [[100.0], [200.0]], [[1.0, 1e-10]], [[0.0]])
    with pytest.raises(ValueError, match="no curvature"):
        sets.hull_maps(sys, 1e-3, 1)


def test_box_points_and_the_hull_position_rows(cfg):
    """The stroke boxes hold at the set's q points per T_p with ``tightened`` and at HULL_BOX_POINTS with ``hull``
    (q = 3 here, so the two differ); with the hull the position is imposed at the T_p instant only: its inner
    vertices are copies of the instant's map."""
    tight = dataclasses.replace(cfg, sets=dataclasses.replace(cfg.sets, intersample="tightened", intersample_points=3))
    hull = hull_cfg(cfg, 3)
    assert sets.box_points(tight) == 3 and sets.box_points(hull) == sets.HULL_BOX_POINTS != 3
    Gx, Gv = sets.offset_maps(hull)
    for s in range(1, len(Gx) - 1):
        np.testing.assert_array_equal(Gx[s][0], Gx[0][0])
        assert Gv[s][0] == Gv[0][0]


def local_vertex_case(cfg):
    """The x axis's servo (A, B, C, D, order n), the interval T between constrained points, and the local polytope's
    vertices split into states x and commands v: what the local-margins tests evaluate by the matrix exponential."""
    sys = slow_stage(cfg.plant.slow)
    A, B, C, D = (np.asarray(getattr(sys, k), dtype=float) for k in "ABCD")
    n, T = A.shape[0], cfg.timing.Tp / sets.constraint_points(cfg)[0]
    vertices = sets.admissible_vertices(cfg, T)
    return A, B, C, D, n, T, vertices[:, :n], vertices[:, n]


@pytest.mark.parametrize("overrides", [{}, {"plant.slow.natural_frequency_hz": 8.0, "plant.slow.damping": 0.3}], ids=["default", "8 Hz, zeta 0.3"])
def test_local_margins_bound_the_excess_between_their_samples(overrides):
    """local_margins (`tightened`) is an upper bound, not a sample: at least the excess over the chord on a grid of
    T / 20000 at every vertex of the local polytope (an independent evaluation), and loose by at most 2 % (the
    default servo: 0.03 %; 8 Hz, zeta 0.3: 1.3 %)."""
    cfg = load_config(overrides={"sets.intersample": "tightened", **overrides})
    lo, hi = sets.local_margins(cfg)
    A, B, C, D, n, T, x, v = local_vertex_case(cfg)

    tau = np.linspace(0.0, T, 20001)
    F = scipy.linalg.expm(tau[:, None, None] * np.block([[A, B], [np.zeros((1, n + 1))]]))  # the augmented exponential at each tau
    state = np.einsum("vj,tij->tvi", x, F[:, :n, :n]) + v[None, :, None] * F[:, None, :n, n]  # (tau, vertex, state), the command held
    z = state @ C.T + v[None, :, None] * D[:, 0]
    e = z - (1 - tau / T)[:, None, None] * z[0] - (tau / T)[:, None, None] * z[-1]  # every output's excess over the chord, from each vertex
    dense_hi, dense_lo = e.max(axis=(0, 1)), (-e).max(axis=(0, 1))
    assert np.all(hi >= dense_hi) and np.all(lo >= dense_lo)
    assert np.all(hi <= dense_hi * 1.02 + 1e-15) and np.all(lo <= dense_lo * 1.02 + 1e-15)


def test_the_admitted_margins_remainder_is_a_bound_on_the_curvature_times_d2_over_8():
    """The remainder of admitted_margins (its margin less the excess on its grid, here grid 2: tau = T / 2) is
    K d^2 / 8, d = T / grid, with K a bound on |z_i''| over the admitted states that is sound and not grossly
    loose: at least the largest |z_i''(sigma)| = |C_i A e^(A sigma) (A x + B v)| of the unshrunk set's states at
    every sub-interval start (LPs, sigma on 11 points of [0, T]), and at most 8 times it (the modal bound here is
    3.2, 1.5 and 1.5 times it). So the d^2 / 8 of the interpolation error is the factor, not another."""
    case = resonant_chord_case()
    cfg, base, A, B, C, T, z_map = case.cfg, case.base, case.A, case.B, case.C, case.T, case.z_map
    starts = sets._start_maps(cfg, 0, base.nbar)
    support = sets._Support(base.H, base.h)
    excess = (z_map(T / 2) - z_map(0.0) / 2 - z_map(T) / 2)[None]  # (point, p, n + 1)
    rows = np.einsum("jpi,kid->kjpd", excess, starts).reshape(-1, base.dim)
    worst = support.maximum(np.vstack([-rows, rows])).reshape(2, -1, 3).max(axis=1)  # lower side, upper side
    K = (np.array(sets.admitted_margins(cfg, 0, grid=2)) - np.maximum(worst, 0.0)) / ((T / 2) ** 2 / 8)

    curvature = np.array([C @ A @ scipy.linalg.expm(A * s) @ np.hstack([A, B]) for s in np.linspace(0.0, T, 11)])
    rows = np.einsum("spi,kid->kspd", curvature, starts).reshape(-1, base.dim)
    largest = support.maximum(np.vstack([rows, -rows])).reshape(2, -1, 3).max(axis=(0, 1))  # max |z_i''| sampled
    np.testing.assert_allclose(K[0], K[1], rtol=1e-9)  # one remainder for both sides
    assert np.all(K >= largest) and np.all(K <= 8 * largest), (K, largest)


def test_each_axis_s_parameters_name_its_own_model(resonant_cfg):
    """set_params (what an artifact stores, and its signature): on the resonant example, whose axes differ, the x
    axis's name plant.slow (the 4th-order model) and the y axis's plant.slow_y (second order), not each other's."""
    plant = resonant_cfg.to_dict()["plant"]
    assert plant["slow"] != plant["slow_y"]
    assert sets.set_params(resonant_cfg, 4, 0)["plant.slow"] == plant["slow"]
    assert sets.set_params(resonant_cfg, 4, 1)["plant.slow"] == plant["slow_y"]


def test_robust_margins_that_close_y_to_a_single_value_are_the_robust_error():
    """Y shrunk to one value (hi == lo: no interior) is refused as an empty Y is, and named the robust option's doing
    when its margins did it. A velocity error bound equal to the velocity limit, 0.1 m/s of +-0.1 ('paper': no
    inter-sample margin), closes the velocity's bounds to exactly 0 <= dy/dt <= 0: its margin is the bound itself,
    at the step's start, where the measured velocity's map is (0, 1), and smaller later (the servo damps it)."""
    v = load_config().limits.velocity[1]
    cfg = load_config(overrides={"sets.intersample": "paper", "robust.noise_velocity": v, "governor.nbar": 2, "sets.steady_state_margin": 0.01})
    assert cfg.limits.velocity == (-v, v) and sets.robust_margins(cfg)[1] == v  # exactly: hi - lo = 0.0
    with pytest.raises(sets.InputError, match=r"config key 'robust': the robust margins \(with the inter-sample ones\) leave Y empty on the x axis"):
        sets.bounds_at_instants(cfg)


def test_robust_margins_fall_back_to_the_admitted_states_where_the_local_bound_closes_y(monkeypatch):
    """robust_margins takes the model error's bound over the local polytope's vertices unless those margins leave Y
    empty (lo + m >= hi - m on some output): then over the states the unshrunk set admits, as for an unbounded
    polytope. Vertices made 1e4 times larger close Y; the margins are then the unbounded polytope's, which leave
    Y open and differ from the true vertices' (which are used as they are)."""
    cfg = load_config(overrides={"governor.nbar": 2, "robust.damping": 0.2, "robust.natural_frequency": 0.2})
    vertices = sets.admissible_vertices(cfg)

    def margins(stand_in):
        monkeypatch.setattr(sets, "_ROBUST", {})
        monkeypatch.setattr(sets, "admissible_vertices", stand_in)
        return sets.robust_margins(cfg, samples=12)

    def unbounded(cfg, axis=0):
        raise sets.UnboundedPolytope("a stand-in")

    local, admitted = margins(lambda cfg, axis=0: vertices), margins(unbounded)
    lo, hi = cfg.limits.z_lo, cfg.limits.z_hi
    assert np.all(lo + admitted < hi - admitted) and not np.array_equal(local, admitted)
    np.testing.assert_array_equal(margins(lambda cfg, axis=0: 1e4 * vertices), admitted)


def test_hull_refuses_end_tangents_that_meet_behind_the_piece(monkeypatch):
    """A piece's hull vertex is where its end tangents meet, X = G(a) + s G'(a) = G(b) - t G'(b): the triangle
    contains the arc only if s > 0 and t > 0. True tangents meet so (hull_maps's proof), but computed ones need not:
    poles -10 and -1, C = (1, 0.1), D = 1 and one piece of 5.6e-10 s gave t = -8.8e-9 with a relative residual of
    2e-15 on one machine (the turn, 6e-10 rad, is below the rounding of the end values): why the sign is checked.
    Here, on a piece of 10 ms that is accepted with its true tangents, the end tangent is replaced by the one that
    meets the start tangent at s = T_p, t = -T_p / 2 exactly: refused, though t > -1 and the residual is rounding."""
    import control

    sys = control.ss(np.diag([-10.0, -1.0]), [[10.0], [1.0]], [[1.0, 0.1]], [[1.0]])
    Tp = 1e-2
    assert sets.hull_maps(sys, Tp, 1).shape == (3, 1, 3)
    true_rate = sets.output_rate

    def rate(s, tau):  # the true rate at the start, at the end one with gap = T_p G'(0) - (T_p / 2) G'(T_p)
        if tau == 0.0:
            return true_rate(s, tau)
        return (sets.output_map(s, tau) - sets.output_map(s, 0.0) - tau * true_rate(s, 0.0)) / (-tau / 2)

    monkeypatch.setattr(sets, "output_rate", rate)
    with pytest.raises(ValueError, match="the end tangents of piece 1 of output 0 do not meet ahead of it"):
        sets.hull_maps(sys, Tp, 1)


# -- found by the review of the sets survivors (each checked to fail with its mutant applied, pass without) --------------


def test_normalise_puts_the_rows_in_the_order_of_their_entries_first_entry_first():
    """normalise gives its rows in one order, lexicographic in their unit entries with the first entry first (an
    exact repeat once, with the tighter bound): the order of a set's rows, of its artifact's, and of the rows every
    LP over it sees (the Chebyshev centre of a default set at nbar 8, not unique, moves by up to 0.018 in theta with another order).
    Rows whose order by the first entry and by the last differ; and a small set's rows, which remove_redundant
    keeps in that order."""
    H = np.array([[3.0, 4.0], [1.0, 0.0], [0.0, -2.0], [-1.0, 0.0], [3.0, -4.0], [0.0, 1.0], [3.0, 0.0]])
    h = np.array([5.0, 2.0, 2.0, 1.0, 5.0, 1.0, 3.0])  # [3, 0] <= 3 repeats [1, 0] <= 2, and is the tighter
    Hn, hn = sets.normalise(H, h)
    np.testing.assert_array_equal(Hn, [[-1.0, 0.0], [0.0, -1.0], [0.0, 1.0], [0.6, -0.8], [0.6, 0.8], [1.0, 0.0]])
    np.testing.assert_array_equal(hn, np.ones(6))
    cfg = load_config(overrides={"governor.nbar": 2, "timing.N": 2, "sets.intersample": "paper"})
    rows = [tuple(r) for r in np.round(sets.admissible_set(cfg).H, 12)]
    assert rows == sorted(rows)


def test_hull_refuses_an_output_whose_path_is_straight_to_the_last_bit():
    """The velocity of a double integrator (a pure mass) under a held command is a straight line in time: C A = 0
    exactly, so det(C A; C A^2) and the tolerance's product of norms are both 0. No curvature: refused, as a path
    straight within the relative tolerance is (the test is <=, not <)."""
    import control

    sys = control.ss([[0.0, 1.0], [0.0, 0.0]], [[0.0], [1.0]], [[0.0, 1.0]], [[0.0]])
    with pytest.raises(ValueError, match="output 0's path has no curvature"):
        sets.hull_maps(sys, 1e-2, 2)


@pytest.mark.parametrize("nbar", [0, 2])
def test_tolerance_margins_take_the_longest_row_of_the_register_and_of_the_tail(nbar):
    """tolerance_margins = tolerances.verify times each output's largest raw row norm over theta, of the register's
    rows (q points per T_p, the block ends' left limits) and of the tail's (q points per T_p, up to sets.max_steps
    sub-steps after the register): here every row over theta from the independent simulator applied to the unit
    vectors. At nbar = 2 the longest position row is the tail's (the command's drop to rho); at nbar = 0 (the RG
    set) there is only the tail."""
    cfg = load_config(overrides={"governor.nbar": 2, "sets.intersample": "tightened"})
    q, n0 = cfg.sets.intersample_points, nbar * cfg.timing.N
    sim = Simulator(cfg, fine=q)
    z = sim.at_constrained_points(np.eye(2 + nbar + 1), nbar, n0 + cfg.sets.max_steps + 1, q)  # (unit vector, point, output)
    norms = np.sqrt((z**2).sum(axis=0))  # (point, output): the raw norm of each row over theta
    tail = norms[n0 * q : len(norms) - nbar]
    np.testing.assert_allclose(sets.tolerance_margins(cfg, 0, nbar), cfg.tolerances.verify * norms.max(axis=0), rtol=1e-9)
    register = np.vstack([norms[: n0 * q], norms[len(norms) - nbar :]])
    assert tail[:, 0].max() > 1.01 * register[:, 0].max(initial=0.0)  # not vacuous: the tail's row is the longest


def test_local_margins_remainder_keeps_its_factor_at_least_1_for_a_contractive_model():
    """local_margins adds to the sampled excess max|e''| d^2 / 8 with |e''| <= |C_i A| max(1, e^(mu T)) |w|: for
    sigma in [0, T], |e^(A sigma)| <= e^(mu sigma), which for mu < 0 is largest (1) at sigma = 0, not e^(mu T).
    A 0.05 Hz servo, whose coordinates here are contractive (mu < 0): the margins less the excess on their grid
    (4 samples, an independent matrix exponential at the local polytope's vertices) are |C_i A| |w| d^2 / 8 itself."""
    wn = 2 * np.pi * 0.05
    slow = {"model": "transfer_function", "num": [wn**2], "den": [1.0, 2 * 0.9 * wn, wn**2]}
    cfg = load_config({"plant": {"slow": slow}}, overrides={"governor.nbar": 2, "sets.intersample": "tightened", "sets.intersample_points": 1})
    sys = slow_stage(cfg.plant.slow)
    A, B, C, D = (np.asarray(getattr(sys, k), dtype=float) for k in "ABCD")
    n, T, samples = A.shape[0], cfg.timing.Tp, 4
    mu = np.linalg.eigvalsh((A + A.T) / 2).max()
    assert np.exp(mu * T) < 1 - 1e-3  # contractive, by more than the tolerance below

    def z_map(tau):  # z(tau) = M (x, v), from expm of the augmented system
        F = scipy.linalg.expm(tau * np.block([[A, B], [np.zeros((1, n + 1))]]))
        return C @ F[:n] + np.hstack([np.zeros((3, n)), D])

    vertices = sets.admissible_vertices(cfg, T)
    e = np.array([(z_map(t) - (1 - t / T) * z_map(0.0) - (t / T) * z_map(T)) @ vertices.T for t in np.arange(1, samples) * T / samples])
    w = np.linalg.norm(vertices @ np.hstack([A, B]).T, axis=1).max()
    remainder = np.linalg.norm(C @ A, axis=1) * w * (T / samples) ** 2 / 8
    lo, hi = sets.local_margins(cfg, samples=samples)
    np.testing.assert_allclose(hi - np.maximum(e.max(axis=(0, 2)), 0.0), remainder, rtol=1e-9)
    np.testing.assert_allclose(lo - np.maximum((-e).max(axis=(0, 2)), 0.0), remainder, rtol=1e-9)


@pytest.mark.parametrize("pairs", [3, 4])
def test_an_unbounded_local_polytope_names_the_model_s_order(pairs):
    """Six rows (z(t), z(t + T) in Y) cannot pin the n + 1 variables (x, v) of a model of order 6 or more: the
    UnboundedPolytope names the model's order n (2 states per pole pair here), not a count of the maps' n + 1 columns."""
    w = 2 * np.pi * np.array([4.0, 25.0, 15.0, 9.0])[:pairs]
    zeta = np.array([0.8, 0.05, 0.1, 0.3])[:pairs]
    poles = [[-z * x, x * np.sqrt(1 - z**2)] for x, z in zip(w, zeta)]
    slow = {"model": "zeros_poles_gain", "zeros": [], "poles": poles, "gain": float(np.prod(w**2))}
    cfg = load_config({"plant": {"slow": slow}}, overrides={"governor.nbar": 2})
    with pytest.raises(sets.UnboundedPolytope, match=rf"^the local polytope of a model of order {2 * pairs} is unbounded$"):
        sets.admissible_vertices(cfg)


@pytest.mark.parametrize("samples", [2, 3])
def test_local_margins_sample_every_inner_point_of_their_grid(samples):
    """local_margins(cfg, axis, samples) is the largest excess over the chord at every inner point of its grid,
    tau_j = j T / samples for j = 1..samples - 1 (T: the interval between constrained points), over the vertices of
    the local polytope, plus its remainder |C_i A| max(1, e^(mu T)) max|A x + B v| (T / samples)^2 / 8 (as its
    docstring defines it), here evaluated independently by the matrix exponential. With samples = 2 the grid's only
    inner point, tau = T / 2, is its last one: a grid that dropped it would leave only the remainder (with 3 the
    maxima are at T / 3 here, where the last point, 2 T / 3, has more than half of them)."""
    cfg = load_config(overrides={"sets.intersample": "tightened"})
    A, B, C, D, n, T, x, v = local_vertex_case(cfg)
    aug = np.block([[A, B], [np.zeros((1, n + 1))]])

    def z(tau):  # (vertex, output) with the command held from each vertex
        F = scipy.linalg.expm(tau * aug)
        return (x @ F[:n, :n].T + v[:, None] * F[:n, n]) @ C.T + v[:, None] * D[:, 0]

    z0, z1 = z(0.0), z(T)
    e = np.array([z(j * T / samples) - (1 - j / samples) * z0 - (j / samples) * z1 for j in range(1, samples)])
    mu = np.linalg.eigvalsh((A + A.T) / 2).max()
    w = np.linalg.norm(x @ A.T + v[:, None] * B[:, 0], axis=1).max()
    remainder = np.linalg.norm(C @ A, axis=1) * max(1.0, np.exp(mu * T)) * w * (T / samples) ** 2 / 8
    lo, hi = sets.local_margins(cfg, 0, samples)
    assert np.all(e[-1].max(axis=0) > 0.5 * e.max(axis=(0, 1)))  # the last inner point is (near) a maximiser
    np.testing.assert_allclose(hi, np.maximum(e.max(axis=(0, 1)), 0.0) + remainder, rtol=1e-9, atol=1e-15)
    np.testing.assert_allclose(lo, np.maximum((-e).max(axis=(0, 1)), 0.0) + remainder, rtol=1e-9, atol=1e-15)


def test_adopt_margins_files_them_as_the_x_axis_s_by_default(monkeypatch):
    """adopt_margins(cfg, aset) without an axis takes the artifact's robust margins as the x axis's: axis 0 is the
    default of every function of one axis (test_the_default_axis_is_x). With a y model of its own (a 6 Hz servo,
    whose margins differ), robust_margins(cfg) is then served from the x axis's artifact, not recomputed, and the
    y axis's are not taken from it (a default of 1 would file x's margins under y's key)."""
    slow_y = {"model": "second_order", "natural_frequency_hz": 6.0, "damping": 0.7}
    cfg = load_config({"plant": {"slow_y": slow_y}}, overrides={"governor.nbar": 2, "robust.natural_frequency": 0.1, "robust.noise_position": 2e-5})
    assert sets.set_axes(cfg) == (0, 1) and sets.set_params(cfg, 2, 0) != sets.set_params(cfg, 2, 1)
    aset = sets.admissible_set(cfg)  # the x axis's
    assert aset.params == sets.set_params(cfg, 2, 0) and aset.robust[0] > 0
    assert not np.array_equal(sets.robust_margins(cfg, axis=1), aset.robust)

    def recomputed(*args):
        raise AssertionError("the robust margins were recomputed")

    monkeypatch.setattr(sets, "_ROBUST", {})
    monkeypatch.setattr(sets, "_robust_margins", recomputed)
    sets.adopt_margins(cfg, aset)
    assert sets.robust_margins(cfg) is aset.robust
    assert sets.robust_margins(cfg, axis=0) is aset.robust
    with pytest.raises(AssertionError, match="recomputed"):
        sets.robust_margins(cfg, axis=1)


def test_admissible_set_refuses_a_negative_horizon():
    """admissible_set(cfg, nbar) refuses nbar < 0 before it computes anything, -1 included (nbar = -1 would otherwise
    build a set of n + nbar + 1 = 2 variables from a horizon of -N points); nbar = 0, the RG set, is built."""
    cfg = load_config(overrides={"governor.nbar": 2})
    for nbar in (-1, -2):
        with pytest.raises(ValueError, match=rf"^nbar must be >= 0 \(got {nbar}\)$"):
            sets.admissible_set(cfg, nbar)
    assert sets.admissible_set(cfg, 0).nbar == 0


def test_vertices_keep_a_degenerate_vertex_that_rounding_puts_outside():
    """_vertices accepts a candidate within tol (1 + |b_i|) of every row: a relative tolerance, because the solve's
    rounding grows with the bounds. Here three rows meet at p = (70000, 50000) (bounds of order 1e4 to 1e5); every
    pair of them solves to a point that rounding puts outside some row by far more than tol / (1 + |b_i|) (an absolute
    tolerance shrinking with the bound would drop it) and by far less than tol (1 + |b_i|): the vertex p must still
    be returned."""
    tol, s, c = 1e-9, 1e5, 1.3
    p = np.array([0.7, 0.5]) * s
    th, far = c + np.array([-0.4, 0.0, 0.4]), c + np.pi + np.array([-1.5, 1.5])
    N, F = np.c_[np.cos(th), np.sin(th)], np.c_[np.cos(far), np.sin(far)]
    A, b = np.vstack([N, F]), np.r_[N @ p, F @ p + s]
    for pair in ((0, 1), (0, 2), (1, 2)):  # the test's premise: every pair's solution is just outside, in rounding
        excess = A @ np.linalg.solve(N[list(pair)], b[list(pair)]) - b
        assert np.max(excess * (1 + np.abs(b))) > 10 * tol and np.all(excess <= 1e-3 * tol * (1 + np.abs(b)))
    vertices = sets._vertices(A, b, tol)
    assert np.any(np.linalg.norm(vertices - p, axis=1) < 1e-9 * s)
    assert np.all(A @ vertices.T <= b[:, None] + tol * (1 + np.abs(b[:, None])))
