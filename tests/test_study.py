"""Model mismatch and noise: the robust option and the sweep."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from dualstage import experiment, sets, study, workflow
from dualstage.config import Mismatch, Study
from dualstage.controllers import make
from dualstage.controllers.base import STATUS_OPEN_LOOP, Controller, Decision
from dualstage.simulate import simulate


def test_robust_margins_grow_with_the_bound(cfg):
    margins = [
        sets.robust_margins(dataclasses.replace(cfg, robust=dataclasses.replace(cfg.robust, natural_frequency=b)))
        for b in (0.05, 0.1, 0.2)
    ]
    assert np.all(np.diff(np.array(margins), axis=0) > 0)
    noise = sets.robust_margins(dataclasses.replace(cfg, robust=dataclasses.replace(cfg.robust, noise_position=1e-4)))
    assert noise[0] == pytest.approx(1e-4, rel=0.05)  # a position error shows up as itself at first


def test_mismatch_does_not_freeze_the_loop(cfg, resources, small_pattern, small_reference):
    """A plant 20 % faster than the model: the measured state leaves the set, and the loop carries on."""
    mis = dataclasses.replace(cfg, simulation=dataclasses.replace(cfg.simulation, mismatch=Mismatch(0.2, 0.0)))
    run = simulate(make("ecg", "ecg", cfg.controllers["ecg"].params, mis, resources), small_pattern, small_reference, mis)
    assert len(run.machined["j"]) == len(small_pattern)
    assert np.any(run.steps["status"] != "optimal")  # the mismatch is felt


@pytest.mark.slow
def test_sweep_nominal_against_robust(cfg, small_pattern):
    """With the plant 20 % faster and 20 % less damped, the nominal set is exceeded, the robust one is not."""
    small = dataclasses.replace(cfg, study=Study("pcb", "ecg", (0.0, 0.2), (-0.2,), (0.0,), cfg.study.robust_bound))
    table = study.sweep(small, small_pattern)
    assert len(table) == 4 and set(table.set) == {"nominal", "robust"}
    worst = table[(table.natural_frequency_error == 0.2)].set_index("set")
    assert worst.loc["nominal", "max_excess_rel"] > 0.01
    assert worst.loc["robust", "max_excess_rel"] == 0.0
    assert table.complete.all()
    md = study.markdown(table)
    assert "| +20% | -20% | 0 | robust | yes |" in md and "| noise [µm] |" in md


def test_the_robust_variant_records_its_own_values(cfg, small_pattern):
    """The robust option is a dataclasses.replace variant: run.json, the set's params and the workflow's
    signature carry its bound and its V', not the nominal ones (they once recorded the nominal ``robust``)."""
    robust = study.robust_config(cfg)
    bound = dataclasses.asdict(cfg.study.robust_bound)
    assert robust.robust != cfg.robust and robust.sets.steady_state_margin > cfg.sets.steady_state_margin
    assert sets.set_params(robust)["robust"] == bound != sets.set_params(cfg)["robust"]
    assert sets.set_params(robust)["sets"]["steady_state_margin"] == robust.sets.steady_state_margin
    assert workflow.signature(robust, "robust", "sets") != workflow.signature(cfg, "robust", "sets")
    # a short run on a short horizon (a quick set): what run.json records
    short = dataclasses.replace(
        robust, governor=dataclasses.replace(robust.governor, nbar=3), simulation=dataclasses.replace(robust.simulation, time_limit_s=0.2)
    )
    run = experiment.run(short, small_pattern, cfg.study.controller)
    assert run.info["config"]["robust"] == bound
    assert run.info["config"]["sets"]["steady_state_margin"] == robust.sets.steady_state_margin
    assert run.info["config"]["simulation"]["time_limit_s"] == 0.2


def test_the_robust_option_holds_the_points_the_last_plan_was_for(cfg):
    """With the robust option a point the last step's plan was made to machine still fits its interval when the
    shifted plan, predicted from the measured state, strays from its box by less than the robust position margin
    (as a mismatched plant's does); a point no plan was made for needs the usual reach. Without that
    hysteresis the resonant example's robust set lost a footprint every other step and stalled."""
    from dualstage import governor as g

    robust = dataclasses.replace(cfg, robust=cfg.study.robust_bound)
    nominal, rule = g.StrokeRule.from_config(cfg), g.StrokeRule.from_config(robust)
    margin = sets.robust_position_margin(robust)
    assert margin == max(sets.robust_margins(robust, axis=a)[0] for a in (0, 1)) > cfg.tolerances.stroke_box_margin
    assert nominal.hold == sets.robust_position_margin(cfg) == 0.0 and rule.hold == margin
    assert (rule.reach, rule.half_box) == (nominal.reach, nominal.half_box)  # the boxes and the reach are the nominal ones
    points = np.array([[0.10, 0.10], [0.11, 0.10]])
    Y = np.full((2, 3 * rule.stride + 1), 0.10)
    Y[0] = points[:, 0].min() + rule.half_box + 0.5 * margin  # half a margin beyond the box's upper edge on x
    planned = np.array([0, 0, 2, 2])  # the last step's J: both points by the end of its second interval
    predict = lambda last: g.predict_indexes(points, 0, Y, rule.M, rule.reach, rule.stride, rule.half_box, rule.hold, last)  # noqa: E731
    np.testing.assert_array_equal(predict(planned), [0, 2, 2, 2])  # one interval on: the first
    np.testing.assert_array_equal(predict(None), [0, 0, 0, 0])  # no plan was made for them: out of reach


def test_the_index_prediction_leaves_no_stroke_box_empty(cfg):
    """Two points further apart than a box is wide (2 half_box), held within reach + hold of one position (the
    robust option): they cannot share a box instant, so the second waits an interval (else its box is
    empty and the QP infeasible, as on pcb's 48 mm pad rows)."""
    from dualstage import governor as g

    rule = g.StrokeRule.from_config(dataclasses.replace(cfg, robust=cfg.study.robust_bound))
    gap = 2 * rule.half_box + 0.5 * rule.hold
    points = np.array([[0.10, 0.10], [0.10 + gap, 0.10]])
    Y = np.full((2, 3 * rule.stride + 1), 0.10)
    Y[0] = 0.10 + gap / 2
    J = g.predict_indexes(points, 0, Y, rule.M, rule.reach, rule.stride, rule.half_box, rule.hold, np.array([0, 2, 2, 2]))
    np.testing.assert_array_equal(J, [0, 1, 1, 2])
    lo, hi = g.stroke_boxes(points, J, rule.half_box, g.UNBOUNDED, rule.stride)
    assert np.all(lo <= hi)


def test_only_a_solved_plan_s_points_are_held(cfg, resources, small_pattern, small_reference):
    """The points held for the next step are those of a step whose QPs were solved: after a fallback the
    applied plan was not made for them, and holding them kept a QP infeasible step after step (the default
    study's robust set stalled at point 702 with 3129 fallbacks at omega_n -10 %, zeta +20 %, noise 20 µm)."""
    from dualstage.controllers.base import Observation, Problem
    from dualstage.simulate import initial_state

    x0 = initial_state(small_reference, cfg)
    for fraction, held in ((0.0, True), (1.0, False)):  # every solve failing: every step falls back
        params = dataclasses.replace(cfg.controllers["ecg"].params, fault_fraction=fraction)
        ctrl = make("ecg", "ecg", params, cfg, resources)
        ctrl.reset(Problem(points=small_pattern, reference=small_reference, x0=x0))
        decision = ctrl.step(Observation(k=0, t=0.0, x=x0, j=0))
        assert decision.planned[-1] > 0  # points were predicted
        assert np.array_equal(ctrl.last_J, decision.planned) == held and np.any(ctrl.last_J > 0) == held


@pytest.mark.slow
def test_the_robust_set_passes_the_resonant_example_s_stall_point():
    """pcb's points 1000-1029 on the resonant example with a short horizon (quick sets), the robust set, plants
    within its box: every other step used to drop the footprint from point 1013 on (its plan at the box's
    edge, the mismatched plant's next prediction just beyond it), so the plan alternated and the run stopped
    at 13 of 30 points. Each now completes with no limit exceeded on the T_f grid."""
    from dualstage.config import load_config
    from dualstage.controllers import Resources
    from dualstage.patterns import make_pattern

    cfg = load_config("config/examples/resonant_stage.yaml")
    cfg = study.robust_config(dataclasses.replace(cfg, governor=dataclasses.replace(cfg.governor, nbar=5)))
    pcb = cfg.patterns["pcb"]
    points = make_pattern("pcb", pcb.family, pcb.params, cfg.reference_range)[1000:1030]
    resources = Resources(cfg)
    for fw, fz in ((0.0, 0.2), (0.05, 0.2)):
        sim = dataclasses.replace(cfg.simulation, mismatch=Mismatch(fw, fz), time_limit_s=4.0)
        run = experiment.run(dataclasses.replace(cfg, simulation=sim), points, "ecg", resources=resources, recording=False)
        assert run.metrics["complete"], (fw, fz, run.metrics["n_machined"])
        assert max(run.metrics["max_excess_tf"].values()) <= 0.0


class _StepDown(Controller):
    """A stand-in controller: one position step of DROP on x, held (the servo's velocity dips, then settles)."""

    kind = "step_down"
    DROP = 0.006

    def reset(self, problem):
        self.command = problem.x0[:, 0] - np.array([self.DROP, 0.0])

    def step(self, obs):
        return Decision(command=self.command.copy(), status=STATUS_OPEN_LOOP)


@pytest.mark.parametrize("drop, velocity", [(0.006, (-0.05, 0.1)), (-0.006, (-0.1, 0.05))], ids=["below", "above"])
def test_the_velocity_excess_is_relative_to_the_limit_it_exceeds(cfg, monkeypatch, drop, velocity):
    """Limits v in [-0.05, 0.1] m/s: a step down whose velocity dips past v_lo (and nowhere near v_hi) exceeds
    the lower limit by (max |v| - 0.05) / 0.05 of it, which the table's velocity_excess_rel must report; and the
    mirror image, a step up past v_hi = 0.05 with v_lo = -0.1, by the same share of v_hi. (It once divided by
    v_hi whatever the side: half the share below.)"""
    v_lo, v_hi = velocity
    tight = min(-v_lo, v_hi)
    monkeypatch.setattr(_StepDown, "DROP", drop)
    lim = dataclasses.replace(cfg.limits, velocity=(v_lo, v_hi))
    small = dataclasses.replace(
        cfg,
        limits=lim,
        study=Study("pcb", "ecg", (0.0,), (0.0,), (0.0,), cfg.study.robust_bound),
        simulation=dataclasses.replace(cfg.simulation, time_limit_s=0.3),
    )
    runs = []
    real_run = experiment.run

    def run(run_cfg, points, controller, **kw):
        runs.append(real_run(run_cfg, points, _StepDown("step_down", None, run_cfg, None), **kw))
        return runs[-1]

    monkeypatch.setattr(study.experiment, "run", run)
    points = np.array([[0.10, 0.10], [0.12, 0.10]])
    table = study.sweep(small, points)
    assert len(runs) == 2
    for r, row in zip(runs, table.itertuples()):
        assert tight < r.metrics["max_velocity_tf"] < max(-v_lo, v_hi)  # the excess is on the tighter side only
        expected = (r.metrics["max_velocity_tf"] - tight) / tight  # the excess relative to the limit it exceeds
        assert r.metrics["max_excess_tf"]["vel"] == pytest.approx(r.metrics["max_velocity_tf"] - tight)
        assert row.velocity_excess_rel == pytest.approx(expected, rel=1e-9)


@pytest.mark.parametrize("acceleration", [(-5.0, 10.0), (-10.0, 5.0)])
def test_each_excess_is_a_share_of_the_tighter_of_its_two_limits(cfg, monkeypatch, acceleration):
    """study.sweep divides a run's largest excess (either side: the run keeps the larger) by the tighter of the
    quantity's two limits, the position's by the range: stand-in runs with known excesses of position, velocity and
    acceleration under velocity limits (-0.05, 0.1) and either asymmetric acceleration limits."""
    from types import SimpleNamespace

    limits = dataclasses.replace(cfg.limits, velocity=(-0.05, 0.1), acceleration=acceleration)
    small = dataclasses.replace(cfg, limits=limits, study=Study("pcb", "ecg", (0.0,), (0.0,), (0.0,), cfg.study.robust_bound))
    metrics = {"max_excess_tf": {"pos": 0.001, "vel": 0.01, "acc": 2.0}, "complete": True, "n_machined": 2, "machining_time_s": 1.0, "fallbacks": 0, "statuses": {}}
    monkeypatch.setattr(study.experiment, "run", lambda *args, **kwargs: SimpleNamespace(metrics=metrics))
    table = study.sweep(small, np.array([[0.10, 0.10], [0.12, 0.10]]))
    span = limits.position[1] - limits.position[0]
    for row in table.itertuples():
        assert row.velocity_excess_rel == pytest.approx(0.01 / 0.05, rel=1e-12)
        assert row.acceleration_excess_rel == pytest.approx(2.0 / 5.0, rel=1e-12)
        assert row.max_excess_rel == pytest.approx(max(0.001 / span, 0.2, 0.4), rel=1e-12)
