"""The extended command governor controller (controllers/ecg.py): its parameters and fault injection."""

from __future__ import annotations

import dataclasses

import pytest

from dualstage.controllers.ecg import Params


def test_params_accept_their_ranges_edges_included():
    """The fault fraction is a probability (0 and 1 allowed), the deadline a duration (0: none)."""
    for fraction in (0.0, 1.0):
        assert Params(fault_fraction=fraction).fault_fraction == fraction
    assert Params(deadline_s=0.0).deadline_s == 0.0
    assert Params(qp="reference", eq21="interval_end", fault_kind="timeout").fault_kind == "timeout"


@pytest.mark.parametrize(
    "field, value",
    [("fault_fraction", -0.25), ("fault_fraction", 1.25), ("deadline_s", -1e-3), ("qp", "slow"), ("eq21", "later"), ("fault_kind", "crash")],
)
def test_params_refuse_values_outside_them_by_name(field, value):
    with pytest.raises(ValueError, match=f"^{field}: must be"):
        Params(**{field: value})


def test_params_cannot_change_after_their_check(cfg):
    """The parameters are checked once, when made: a field set later would bypass the check, so none can be.
    An entry without parameters is the shipped ``ecg`` (the paper's)."""
    assert Params() == cfg.controllers["ecg"].params
    with pytest.raises(dataclasses.FrozenInstanceError):
        Params().fault_fraction = 2.0


def test_a_missed_deadline_discards_the_answer(cfg, resources, small_pattern, small_reference):
    """A solve slower than ``deadline_s`` is late: its answer is discarded and the shifted plan applied (Sec. IV's
    fallback), so with a deadline no solve can meet no step is optimal; without one, every step is."""
    from dualstage.controllers import make
    from dualstage.simulate import simulate

    short = dataclasses.replace(cfg, simulation=dataclasses.replace(cfg.simulation, time_limit_s=20 * cfg.timing.Ts))
    statuses = {}
    for deadline in (0.0, 1e-9):  # 1 ns: shorter than any solve
        run = simulate(make("ecg", "ecg", Params(deadline_s=deadline), short, resources), small_pattern, small_reference, short)
        statuses[deadline] = set(run.steps["status"])
    assert statuses[0.0] == {"optimal"}
    assert statuses[1e-9] <= {"fallback_timeout", "fallback_unverified"} and "fallback_timeout" in statuses[1e-9]


def test_qp_selects_the_solver_path(cfg, resources, small_pattern, small_reference, monkeypatch):
    """``qp: reference`` solves every step's QP on the reference path (cvxpy + Clarabel), ``fast`` (the default)
    never touches it (DAQP)."""
    from dualstage import governor
    from dualstage.controllers import make
    from dualstage.simulate import simulate

    calls = []
    solve = governor.ReferenceQP.solve
    monkeypatch.setattr(governor.ReferenceQP, "solve", lambda self, *args: calls.append(1) or solve(self, *args))
    short = dataclasses.replace(cfg, simulation=dataclasses.replace(cfg.simulation, time_limit_s=5 * cfg.timing.Ts))
    counts = {}
    for qp in ("fast", "reference"):
        calls.clear()
        run = simulate(make("ecg", "ecg", Params(qp=qp), short, resources), small_pattern, small_reference, short)
        counts[qp] = len(calls), 2 * len(run.steps["status"])  # one QP per axis per step
    assert counts["fast"][0] == 0
    assert counts["reference"][0] == counts["reference"][1] > 0


def test_direct_path_plans_as_the_timed_one(cfg, resources, small_pattern, small_reference):
    """With nothing injected and no deadline the ECG calls DAQP directly (``plain``); a deadline no solve can miss
    takes the timed path: the two apply the same commands at every step of a run."""
    import numpy as np

    from dualstage.controllers import make
    from dualstage.simulate import simulate

    runs = {}
    for deadline in (0.0, 1e9):
        ctrl = make("ecg", "ecg", Params(deadline_s=deadline), cfg, resources)
        assert ctrl.plain == (deadline == 0.0)
        runs[deadline] = simulate(ctrl, small_pattern, small_reference, cfg)
    assert len(runs[0.0].steps["k"]) > 50
    for col in ("vx", "vy", "j"):
        np.testing.assert_array_equal(runs[0.0].steps[col], runs[1e9].steps[col])


def test_a_deadline_every_solve_meets_changes_nothing(cfg, resources, small_pattern, small_reference):
    """A deadline of 10 s (a solve takes well under a millisecond): the timed path measures each solve's own duration,
    so no answer is late and every step is optimal, with the same commands as without a deadline."""
    import numpy as np

    from dualstage.controllers import make
    from dualstage.simulate import simulate

    short = dataclasses.replace(cfg, simulation=dataclasses.replace(cfg.simulation, time_limit_s=10 * cfg.timing.Ts))
    runs = {d: simulate(make("ecg", "ecg", Params(deadline_s=d), short, resources), small_pattern, small_reference, short) for d in (0.0, 10.0)}
    assert set(runs[10.0].steps["status"]) == {"optimal"}
    np.testing.assert_array_equal(runs[10.0].steps["vx"], runs[0.0].steps["vx"])


@pytest.mark.parametrize("deadline", [0.0, 10.0])
def test_a_failed_solve_in_time_is_a_failure_not_a_timeout(cfg, resources, small_pattern, small_reference, deadline):
    """A solve that fails within its deadline (none, on the direct path ``plain``; 10 s, on the timed path) applies the
    shifted plan with the status ``fallback`` (a solver failure), never ``fallback_timeout``."""
    from dualstage.controllers import make
    from dualstage.simulate import simulate

    short = dataclasses.replace(cfg, simulation=dataclasses.replace(cfg.simulation, time_limit_s=5 * cfg.timing.Ts))
    ctrl = make("ecg", "ecg", Params(deadline_s=deadline), short, resources)
    assert ctrl.plain == (deadline == 0.0)
    ctrl.qps[0] = type("Failing", (), {"solve": lambda self, f, lower, upper: None})()  # DAQP's failure: no plan
    run = simulate(ctrl, small_pattern, small_reference, short)
    assert len(run.steps["status"]) > 3 and set(run.steps["status"]) == {"fallback"}


def test_faults_named_without_a_seed_draw_from_seed_0():
    """An injected run that names no ``fault_seed`` draws its faults from seed 0, the project's default seed, so it
    is the same run in every version (the parameter is not in config.yaml's shipped entry)."""
    assert Params(fault_fraction=0.2) == Params(fault_fraction=0.2, fault_seed=0)
