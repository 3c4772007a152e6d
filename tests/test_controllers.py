"""Contract tests: the same checks over every registered controller."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from dualstage import experiment
from dualstage.config import load_config
from dualstage.controllers import REGISTRY, Decision, Observation, Problem, make, params_from
from dualstage.errors import ConfigError
from dualstage.simulate import initial_state


SLOW_KINDS = {"mpc", "offline", "freqsplit", "freqsplit_tuned"}  # seconds each: a large set, a whole-pattern LP, a rate search
# the controllers `prepared` shares with test_offline / between the two contract tests: one xdist worker each
SHARED = {"offline": "offline", "mpc": "mpc"}
KINDS = [
    pytest.param(k, marks=[pytest.mark.slow, *([pytest.mark.xdist_group(SHARED[k])] if k in SHARED else [])]) if k in SLOW_KINDS else k
    for k in sorted(REGISTRY)
]


@pytest.mark.parametrize("kind", KINDS)
def test_step_contract(kind, prepared, small_pattern, small_reference):
    ctrl, record = prepared(kind)  # made, tuned and reset on the small pattern
    x0 = initial_state(small_reference)
    problem = Problem(points=small_pattern, reference=small_reference, x0=x0)
    assert record is None or {"parameter", "value", "completes", "history"} <= set(record)
    ctrl.reset(problem)  # again: another test may have run it since
    d = ctrl.step(Observation(k=0, t=0.0, x=x0.copy(), j=0))
    assert isinstance(d, Decision) and isinstance(d.status, str)
    assert np.asarray(d.command).shape == (2,) and np.all(np.isfinite(d.command))


@pytest.mark.parametrize("kind", KINDS)
def test_runs_the_small_pattern(kind, cfg, resources, prepared, small_pattern, small_reference):
    """Every controller makes progress; one that claims to enforce the constraints completes within them."""
    ctrl, _ = prepared(kind)  # the contract test's controller (an offline plan or the MPC's rows are not made again)
    name = ctrl.name
    run = experiment.run(cfg, small_pattern, ctrl, reference=small_reference, resources=resources)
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


def test_unknown_parameter_names_the_allowed_ones():
    """The message lists every parameter the kind takes (what the user should have written)."""

    def error(key, problem):
        return ConfigError(f"{key}: {problem}")

    allowed = sorted(f.name for f in dataclasses.fields(REGISTRY["ecg"].Params))
    with pytest.raises(ConfigError) as info:
        params_from("ecg", {"colour": 1}, error)
    assert f"(allowed: {', '.join(allowed)})" in str(info.value)


def test_a_kind_is_registered_once():
    """Registering the same class again is harmless; another class under a taken kind is refused (and changes nothing)."""
    from dualstage.controllers.base import register

    ecg = REGISTRY["ecg"]
    assert register(ecg) is ecg and REGISTRY["ecg"] is ecg
    impostor = type("Impostor", (ecg,), {"kind": "ecg"})
    with pytest.raises(ValueError, match="controller kind 'ecg' registered twice"):
        register(impostor)
    assert REGISTRY["ecg"] is ecg


def test_a_set_file_serves_its_horizon_without_a_computation(tmp_path, cfg, resources):
    """A set given as a file is the one used: nothing is computed for its nbar (on either axis, as they share a model)."""
    from dualstage import sets
    from dualstage.controllers import Resources

    nbar = cfg.governor.nbar
    sets.save(resources.admissible_set(nbar), tmp_path / "s.npz")

    class NoCompute(Resources):
        def compute(self, nbar, axis):
            raise AssertionError(f"computed nbar {nbar} axis {axis}, though a file was given")

    given = NoCompute(cfg, [str(tmp_path / "s.npz")])
    expect = resources.admissible_set(nbar)
    for axis in (0, 1):
        got = given.admissible_set(nbar, axis)
        assert np.array_equal(got.H, expect.H) and np.array_equal(got.h, expect.h)
    with pytest.raises(AssertionError, match="computed nbar 2"):
        given.admissible_set(2)  # a horizon no file was given for is computed


def test_a_set_is_computed_for_its_own_axis_and_horizon(cfg):
    """Axes with one model ask for the x axis's set once; axes that differ ask for each axis's (nbar, axis)."""
    from dualstage.controllers import Resources

    class Recording(Resources):
        def compute(self, nbar, axis):
            calls.append((nbar, axis))
            return (nbar, axis)

    calls = []
    shared = Recording(cfg)
    assert shared.admissible_set(5, 1) == (5, 0) and shared.admissible_set(5, 0) == (5, 0)
    assert calls == [(5, 0)]
    slow_y = {"model": "second_order", "natural_frequency_hz": 2.5, "damping": 1.0}
    calls = []
    differ = Recording(load_config(overrides={"plant.slow_y": slow_y}))
    assert differ.admissible_set(5, 1) == (5, 1) and differ.admissible_set(5, 0) == (5, 0)
    assert differ.admissible_set(6) == (6, 0)  # no axis named: the x axis's
    assert calls == [(5, 1), (5, 0), (6, 0)]


def test_what_a_controller_is_given_and_returns_is_frozen(small_pattern, small_reference):
    """Problem, Observation and Decision cannot be changed after the fact (the run's record is what was decided)."""
    x0 = initial_state(small_reference)
    for value, field in [
        (Problem(points=small_pattern, reference=small_reference, x0=x0), "x0"),
        (Observation(k=0, t=0.0, x=x0, j=0), "j"),
        (Decision(command=np.zeros(2), status="optimal"), "status"),
    ]:
        with pytest.raises(dataclasses.FrozenInstanceError):
            setattr(value, field, None)


def test_bad_parameter_values_are_config_errors():
    """A parameter of the wrong type (a TypeError inside Params) and several unknown ones: one clear error each."""

    def error(key, problem):
        return ConfigError(f"{key}: {problem}")

    with pytest.raises(ConfigError, match="not supported between"):
        params_from("freqsplit", {"rate": "fast"}, error)
    with pytest.raises(ConfigError, match=r"^derate: must be in \(0, 1\] \(got 2.0\)"):  # Params' "<key>: <problem>"
        params_from("freqsplit", {"derate": 2.0}, error)
    with pytest.raises(ConfigError, match="^colour: unknown parameter"):  # the first unknown key, in sorted order
        params_from("ecg", {"zebra": 1, "colour": 2}, error)


def test_a_stale_set_file_says_what_differs_from_the_x_axis(tmp_path):
    """Axes with different models: a file that is neither's is refused, naming what differs from the x axis's set."""
    from dualstage import sets
    from dualstage.controllers import Resources
    from dualstage.errors import InputError

    slow_y = {"plant.slow_y": {"model": "second_order", "natural_frequency_hz": 2.5, "damping": 1.0}, "governor.nbar": 1}
    other = load_config(overrides={**slow_y, "limits.acceleration": [-5.0, 5.0]})
    sets.save(sets.admissible_set(other, axis=0), tmp_path / "s.npz")
    with pytest.raises(InputError, match=r"built from other parameters \(limits differ\)"):
        Resources(load_config(overrides=slow_y), [str(tmp_path / "s.npz")])


def test_only_the_controllers_that_check_admissibility_claim_the_constraints():
    """A controller claims to enforce Y and the stroke only by saying so: the open-loop frequency split does not
    (the contract tests would hold it to a guarantee it does not give), the ECG family does."""
    from dualstage.controllers.base import Controller

    class Bare(Controller):
        kind, Params = "bare-test", REGISTRY["ecg"].Params

        def reset(self, problem): ...

        def step(self, obs): ...

    assert not Bare.enforces_constraints
    assert not REGISTRY["freqsplit"].enforces_constraints and not REGISTRY["freqsplit_tuned"].enforces_constraints
    assert REGISTRY["ecg"].enforces_constraints and REGISTRY["mpc"].enforces_constraints
    # the tracking ECG and the offline plan (the yardstick) guarantee Y and the stroke too: the contract runs hold them to it
    assert REGISTRY["ecg_track"].enforces_constraints and REGISTRY["offline"].enforces_constraints


def test_resources_build_what_they_cache_once_per_key(cfg):
    """Resources.cached builds once per key and returns that object to every later caller; another key, or
    another Resources, builds its own."""
    from dualstage.controllers import Resources

    built = []

    def build(tag):
        return lambda: built.append(tag) or object()

    shared = Resources(cfg)
    first = shared.cached(("mpc", 1), build("a"))
    assert shared.cached(("mpc", 1), build("b")) is first and built == ["a"]
    other = shared.cached(("mpc", 2), build("c"))
    assert other is not first and built == ["a", "c"]
    assert Resources(cfg).cached(("mpc", 1), build("d")) is not first and built == ["a", "c", "d"]
