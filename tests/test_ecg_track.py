"""The tracking ECG: its cost is the one stated, it keeps the ECG's fixed point, and it keeps every limit."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg

from dualstage import governor as g
from dualstage.controllers import make
from dualstage.controllers.ecg_track import Params
from dualstage.plant import rest_state, slow_stage


@pytest.fixture(scope="module")
def ctrl(cfg, resources):
    return make("ecg_track", "ecg_track", cfg.controllers["ecg_track"].params, cfg, resources)


def positions_by_simulation(cfg, x, w):
    """y(t_k+1..t_k+nbar+1) of one axis from (x, w), by the matrix exponential of the servo (independent of the set)."""
    sys = slow_stage(cfg.plant.slow)
    n = sys.nstates
    big = np.zeros((n + 1, n + 1))
    big[:n, :n], big[:n, n:] = sys.A, sys.B
    E = scipy.linalg.expm(big * cfg.timing.Ts)
    nbar = len(w) - 1
    out = []
    for ell in range(nbar + 1):
        v = w[ell] + w[-1] if ell < nbar else w[-1]
        x = E[:n, :n] @ x + E[:n, n] * v
        out.append(x[0])
    return np.array(out)


def stated_cost(cfg, p, x, w, r, last):
    """The module docstring's cost, term by term."""
    nbar = len(w) - 1
    y = positions_by_simulation(cfg, x, w)
    r_future = np.r_[r[1:], r[-1]]
    v = np.r_[w[:-1] + w[-1], w[-1]]
    dv = np.diff(np.r_[last, v])
    return p.tracking_weight * np.sum((y - r_future) ** 2) + p.end_weight * (r[nbar] - w[-1]) ** 2 + p.rate_weight * np.sum(dv**2)


def test_qp_is_the_stated_cost(cfg, ctrl):
    """0.5 w'Hw + f'w differs from the stated cost by a constant (the same for every w)."""
    pm, p = ctrl.plan_model, ctrl.params
    rng = np.random.default_rng(0)
    nbar = cfg.governor.nbar
    x = np.array([0.11, 0.03])
    r = 0.1 + np.cumsum(rng.uniform(0, 0.002, nbar + 1))
    last = 0.105
    f = pm.Fx @ x + pm.Fr @ r + pm.f_last * last
    gaps = []
    for _ in range(6):
        w = rng.normal(0, 0.01, nbar + 1) + np.r_[np.zeros(nbar), 0.12]
        gaps.append(stated_cost(cfg, p, x, w, r, last) - (0.5 * w @ pm.hessian @ w + f @ w))
    assert np.ptp(gaps) < 1e-10 * max(1.0, abs(gaps[0]))
    assert np.all(np.linalg.eigvalsh(pm.hessian) > 0)  # strictly convex: a unique optimum


def test_fixed_point_and_convergence(cfg, ctrl, resources):
    """At rest at a constant admissible r (last command r), the optimum is x-bar = 0, rho = r (the ECG's fixed point);
    from rest elsewhere, the closed loop reaches it: x-bar -> 0, rho = v = r."""
    nbar = cfg.governor.nbar
    pm = ctrl.plan_model
    no_box = np.full(len(pm.box_w), g.UNBOUNDED)
    model = ctrl.models[0]

    def solve(x, r_value, last):
        r = np.full(nbar + 1, r_value)
        lower, upper = g.constraint_bounds(model, x, -no_box, no_box)
        f = pm.Fx @ x + pm.Fr @ r + pm.f_last * last
        return ctrl.qps[0].solve(f, np.maximum(lower, -1e30), upper)

    r = 0.15
    w = solve(rest_state(r), r, r)
    np.testing.assert_allclose(w[:-1], 0.0, atol=1e-9)
    assert w[-1] == pytest.approx(r, abs=1e-9)

    aset = resources.admissible_set(nbar)
    x, last = rest_state(0.10), 0.10
    history = []
    for _ in range(300):
        w = solve(x, r, last)
        last = w[0] + w[-1]
        history.append(np.abs(w[:-1]).max())
        for _ in range(aset.N):
            x = aset.model.A @ x + aset.model.B[:, 0] * last
    assert history[0] > 1e-3  # it used the register to move
    assert history[-1] < 1e-9 and abs(w[-1] - r) < 1e-9 and abs(last - r) < 1e-9


def test_params_validated():
    with pytest.raises(ValueError, match="end_weight"):
        Params(end_weight=0.0)
    with pytest.raises(ValueError, match="eq21"):
        Params(eq21="later")


def test_faster_than_the_paper_ecg_on_the_small_pattern(cfg, resources, small_pattern, small_reference, ecg_run):
    from dualstage import experiment

    run = experiment.run(cfg, small_pattern, "ecg_track", reference=small_reference, resources=resources)
    assert run.metrics["complete"]
    assert run.metrics["machining_time_s"] < 0.9 * ecg_run.metrics["machining_time_s"]
    assert (run.steps["status"] == "optimal").all()


def test_params_accept_their_ranges_edges_included():
    """The weights q and R are positive, the rate weight q_du may be 0 (no rate term)."""
    assert Params(rate_weight=0.0).rate_weight == 0.0
    small = Params(tracking_weight=1e-12, end_weight=1e-12)
    assert (small.tracking_weight, small.end_weight) == (1e-12, 1e-12)
    assert Params(eq21="machined_by").eq21 == "machined_by"


@pytest.mark.parametrize(
    "field, value",
    [("tracking_weight", 0.0), ("tracking_weight", -1.0), ("end_weight", 0.0), ("end_weight", -0.01), ("rate_weight", -1e-3), ("eq21", "later")],
)
def test_params_refuse_values_outside_them_by_name(field, value):
    with pytest.raises(ValueError, match=f"^{field}: must be"):
        Params(**{field: value})


def test_the_machined_by_entry_differs_only_in_its_reading(cfg):
    """config.yaml's ``ecg_track_eq21_machined_by`` is "the same" controller with eq. (21) read as the formula: it sets
    only ``eq21``, so its weights are the defaults, which must be the shipped ``ecg_track``'s."""
    import dataclasses

    shipped = cfg.controllers["ecg_track"].params
    assert Params() == dataclasses.replace(shipped, eq21="interval_end")
    assert cfg.controllers["ecg_track_eq21_machined_by"].params == dataclasses.replace(shipped, eq21="machined_by")
    with pytest.raises(dataclasses.FrozenInstanceError):
        Params().rate_weight = -1.0
