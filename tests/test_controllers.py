"""Contract tests: the same checks over every registered controller."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from dualstage import experiment
from dualstage.config import ControllerSpec, load_config
from dualstage.controllers import REGISTRY, Decision, Observation, Problem, make, params_from
from dualstage.errors import ConfigError
from dualstage.simulate import initial_state


SLOW_KINDS = {"mpc", "offline", "freqsplit", "freqsplit_tuned"}  # seconds each: a large set, a whole-pattern LP, a rate search
KINDS = [pytest.param(k, marks=pytest.mark.slow) if k in SLOW_KINDS else k for k in sorted(REGISTRY)]


def configured(cfg, kind):
    """The configured controller of this kind, or the kind with default parameters."""
    for spec in cfg.controllers.values():
        if spec.kind == kind:
            return spec.name, spec.params
    return kind, REGISTRY[kind].Params()


@pytest.mark.parametrize("kind", KINDS)
def test_step_contract(kind, cfg, resources, small_pattern, small_reference):
    name, params = configured(cfg, kind)
    ctrl = make(name, kind, params, cfg, resources)
    x0 = initial_state(small_reference)
    problem = Problem(points=small_pattern, reference=small_reference, x0=x0)
    record = ctrl.tune(problem)  # the pre-run hook, in the order dualstage.experiment calls it
    assert record is None or {"parameter", "value", "completes", "history"} <= set(record)
    ctrl.reset(problem)
    d = ctrl.step(Observation(k=0, t=0.0, x=x0.copy(), j=0))
    assert isinstance(d, Decision) and isinstance(d.status, str)
    assert np.asarray(d.command).shape == (2,) and np.all(np.isfinite(d.command))


@pytest.mark.parametrize("kind", KINDS)
def test_runs_the_small_pattern(kind, cfg, resources, small_pattern, small_reference):
    """Every controller makes progress; one that claims to enforce the constraints completes within them."""
    name, params = configured(cfg, kind)
    run = experiment.run(cfg, small_pattern, ControllerSpec(name, kind, params), reference=small_reference, resources=resources)
    assert set(run.steps) >= {"k", "t", "vx", "vy", "yx", "yy", "j", "solve_s", "status"}
    assert run.info["controller"] == name and run.metrics["n_machined"] > 0
    if REGISTRY[kind].enforces_constraints:
        assert run.metrics["complete"]
        assert max(run.metrics["max_excess_tf"].values()) <= 0.0
        assert run.metrics["fallbacks"] == 0


def test_unknown_kind_and_parameter():
    def error(key, problem):
        return ConfigError(f"{key}: {problem}")

    with pytest.raises(ConfigError, match="unknown controller kind 'nope'"):
        params_from("nope", {}, error)
    with pytest.raises(ConfigError, match="did you mean ecg_track"):
        params_from("ecg_trak", {}, error)
    with pytest.raises(ConfigError, match="colour: unknown parameter"):
        params_from("ecg", {"colour": 1}, error)


def test_params_are_frozen(cfg):
    with pytest.raises(dataclasses.FrozenInstanceError):
        cfg.controllers["ecg"].params.qp = "reference"


def test_horizons(cfg):
    assert REGISTRY["ecg"].horizons(cfg, cfg.controllers["ecg"].params) == (cfg.governor.nbar,)


def test_stale_set_file_is_refused(tmp_path, cfg):
    from dualstage import sets
    from dualstage.controllers import Resources
    from dualstage.errors import InputError

    other = load_config(overrides={"governor.nbar": 3, "limits.acceleration": [-5.0, 5.0]})
    sets.save(sets.admissible_set(other), tmp_path / "s.npz")
    with pytest.raises(InputError, match="built from other parameters"):
        Resources(load_config(overrides={"governor.nbar": 3}), [str(tmp_path / "s.npz")])


BEYOND_THE_PAPER = ("ecg_track", "ecg_track_eq21_machined_by", "ecg_eq21_interval_end", "freqsplit_tuned")


@pytest.mark.slow
@pytest.mark.parametrize("name", BEYOND_THE_PAPER)
def test_beyond_the_paper_keeps_every_limit_on_every_pattern(name, cfg, resources):
    """Every shipped pattern machined completely, no limit exceeded on the true T_f trajectory (independent re-simulation)."""
    from test_simulate import check_on_fine_grid

    from dualstage.patterns import make_pattern

    spec = cfg.controllers[name]
    for pattern in cfg.patterns.values():
        points = make_pattern(pattern.name, pattern.family, pattern.params, cfg.reference_range)
        run = experiment.run(cfg, points, name, resources=resources)
        if REGISTRY[spec.kind].enforces_constraints:
            assert (run.steps["status"] == "optimal").all(), pattern.name
        check_on_fine_grid(cfg, run, points)


@pytest.fixture(scope="module")
def resonant_patterns(resonant):
    """The example's two patterns (select.patterns: paper_like, 4000 points, and pcb), with their references."""
    from dualstage.patterns import make_pattern
    from dualstage.reference import minimal_motion_reference

    cfg, _ = resonant
    out = {}
    for name in cfg.select.patterns:
        spec = cfg.patterns[name]
        points = make_pattern(name, spec.family, dict(spec.params), cfg.reference_range)
        out[name] = points, minimal_motion_reference(points, cfg.stroke.half_width)
    return out


RESONANT_RUNS = [(c, p) for c in ("ecg", "ecg_track", "mpc", "offline", "freqsplit_tuned") for p in ("paper_like", "pcb")] + [("freqsplit", "pcb")]


@pytest.mark.slow
@pytest.mark.parametrize("name, pattern", RESONANT_RUNS)
def test_every_controller_completes_the_resonant_stage_within_its_limits(name, pattern, resonant, resonant_patterns):
    """The shipped example, both of its patterns in full, each axis its own model and set: the pattern machined
    completely, no limit exceeded on the true T_f trajectory of either axis (independent re-simulation, each axis
    with its own model). The plain split at the example's rate completes pcb (no constant rate completes
    paper_like: docs/your-machine.md)."""
    from test_simulate import check_on_fine_grid

    cfg, resources = resonant
    assert set(cfg.select.patterns) == {"paper_like", "pcb"}
    points, reference = resonant_patterns[pattern]
    spec = cfg.controllers[name]
    ctrl = make(name, spec.kind, spec.params, cfg, resources)
    run = experiment.run(cfg, points, ctrl, reference=reference, resources=resources)
    if ctrl.enforces_constraints:
        assert (run.steps["status"] == "optimal").all()
    check_on_fine_grid(cfg, run, points)


def test_axes_with_one_model_share_one_set(cfg, resources):
    """The y axis asks for the x axis's set when the models are equal (one set, computed once)."""
    assert resources.admissible_set(cfg.governor.nbar, 1) is resources.admissible_set(cfg.governor.nbar, 0)
