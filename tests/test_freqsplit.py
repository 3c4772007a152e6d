"""The frequency-split baseline and the rate bisection."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from dualstage import experiment
from dualstage.controllers import Problem, make
from dualstage.controllers.freqsplit import Params, point_rate, saturate
from dualstage.simulate import initial_state, simulate
from dualstage.tuning import fastest_completing


def test_saturation_limits_rate_and_second_difference():
    Ts = 0.01
    v = np.column_stack([np.r_[np.zeros(5), np.ones(50)], np.sin(np.arange(55))])
    out = saturate(v, np.zeros(2), (-0.1, 0.1), (-10.0, 10.0), Ts)
    rate = np.diff(np.vstack([np.zeros(2), out]), axis=0) / Ts
    assert np.abs(rate).max() <= 0.1 + 1e-12
    assert np.abs(np.diff(np.vstack([np.zeros(2), rate]), axis=0) / Ts).max() <= 10.0 + 1e-9


def test_full_rate(cfg):
    assert point_rate(Params(), cfg) == pytest.approx(1 / cfg.timing.Tf)
    assert point_rate(Params(rate=1e9), cfg) == pytest.approx(1 / cfg.timing.Tf)  # never above one point per tick


def test_slow_rate_completes_a_line_and_full_rate_gets_stuck(cfg, resources):
    """A 0.1 m line of 200 points: at 50 points/s the slow stage follows, at 1/T_f it cannot."""
    line = np.column_stack([np.linspace(0.08, 0.18, 200), np.full(200, 0.12)])
    slow = simulate(make("f", "freqsplit", Params(rate=50.0), cfg, resources), line, line, cfg)
    assert len(slow.machined["j"]) == 200
    fast_cfg = dataclasses.replace(cfg, simulation=dataclasses.replace(cfg.simulation, time_limit_s=3.0))
    fast = simulate(make("f", "freqsplit", Params(), fast_cfg, resources), line, line, fast_cfg)
    assert len(fast.machined["j"]) < 200


@pytest.mark.slow
def test_bisection_finds_the_edge(cfg, resources, small_pattern, small_reference):
    problem = Problem(small_pattern, small_reference, initial_state(small_reference))
    params = cfg.controllers["freqsplit_fastest"].params
    best, history = fastest_completing("freqsplit", params, problem, cfg, resources, hi=1 / cfg.timing.Tf)
    assert best is not None and any(h["complete"] and h["rate"] == best for h in history)
    faster = [h for h in history if h["rate"] > best]
    assert faster and not any(h["complete"] for h in faster)  # everything faster that was tried failed
    assert min(h["rate"] for h in faster) / best <= 1.02 + 1e-9  # to the bisection's tolerance


def test_pause_fetches_a_stranded_point(cfg, resources, small_pattern, small_reference):
    """At the full point rate the plain split strands a point; the pausing one completes the same pattern."""
    short = dataclasses.replace(cfg, simulation=dataclasses.replace(cfg.simulation, time_limit_s=20.0))
    plain = simulate(make("f", "freqsplit", Params(), short, resources), small_pattern, small_reference, short)
    paused = simulate(make("f", "freqsplit", Params(pause=True, derate=0.9), short, resources), small_pattern, small_reference, short)
    assert len(plain.machined["j"]) < len(small_pattern) == len(paused.machined["j"])


@pytest.mark.slow
def test_tuned_split_picks_the_fastest_setting_within_limits(cfg, resources, small_pattern, small_reference):
    """freqsplit_tuned runs the setting its search found fastest among those completing within every limit."""
    spec = cfg.controllers["freqsplit_tuned"]
    run = experiment.run(cfg, small_pattern, spec.name, reference=small_reference, resources=resources)
    tuning, m = run.info["tuning"], run.metrics
    history = tuning["history"]
    assert tuning["completes"] and len(history) == len(spec.params.cutoffs_hz) * len(spec.params.orders) * spec.params.rates * len(spec.params.derates)
    valid = [h for h in history if h["complete"] and h["within_limits"]]
    fastest = min(valid, key=lambda h: h["machining_time_s"])
    assert fastest["machining_time_s"] == pytest.approx(m["machining_time_s"])
    assert tuning["value"] == fastest["rate"] and tuning["setting"]["cutoff_hz"] == fastest["cutoff_hz"]
    assert m["complete"] and max(m["max_excess_tf"].values()) <= 0
    assert run.info["params"] == dataclasses.asdict(spec.params)  # the configured parameters; the choice is under tuning


@pytest.mark.slow
def test_rate_search_is_the_controllers_own_hook(cfg, resources, small_pattern, small_reference):
    """freqsplit_fastest searches its rate in tune() (no caller-specific branch): the run is at the rate found."""
    run = experiment.run(cfg, small_pattern, "freqsplit_fastest", reference=small_reference, resources=resources)
    tuning = run.info["tuning"]
    assert tuning["parameter"] == "rate" and tuning["completes"] and run.metrics["complete"]
    at_best = [h for h in tuning["history"] if h["rate"] == tuning["value"]]
    assert at_best and at_best[0]["machining_time_s"] == pytest.approx(run.metrics["machining_time_s"])
    assert run.info["params"]["bisect"] is True  # run.json keeps the configured parameters
    plain = experiment.run(cfg, small_pattern, "freqsplit", reference=small_reference, resources=resources)
    assert "tuning" not in plain.info  # a controller that searches nothing records nothing


def test_the_defaults_are_valid_and_bad_values_refused():
    """Both kinds work with no parameters given; a zero cut-off (no pass band) is refused."""
    from dualstage.controllers.freqsplit import TunedParams

    tuned = TunedParams()
    assert all(0 < d <= 1 for d in tuned.derates) and Params().cutoff_hz > 0
    with pytest.raises(ValueError, match=r"cutoff_hz: must be > 0 \(got 0.0\)"):
        Params(cutoff_hz=0.0)
    assert TunedParams(derates=(1.0,)).derates == (1.0,) and Params(derate=1.0).derate == 1.0  # no derating: allowed
    for bad in (1.5, 0.0):
        with pytest.raises(ValueError, match="derates: must be a non-empty list of values in"):
            TunedParams(derates=(bad,))
    assert TunedParams(rates=2).rates == 2  # the two ends of the rate range
    with pytest.raises(ValueError, match=r"rates: must be an integer >= 2 \(got 1\)"):
        TunedParams(rates=1)


def test_a_rate_search_settles_the_rate_once(cfg, resources):
    """tune() searches once: the rate found is the controller's, and it does not search again."""
    points = np.column_stack([0.1 + 1e-3 * np.arange(5), np.full(5, 0.12)])  # within the stroke of the start: the full rate completes
    problem = Problem(points, points, initial_state(points))
    ctrl = make("f", "freqsplit", Params(bisect=True), cfg, resources)
    record = ctrl.tune(problem)
    assert record["completes"] and record["value"] == pytest.approx(1 / cfg.timing.Tf) and len(record["history"]) == 1
    assert ctrl.params.rate == record["value"] and ctrl.tune(problem) is None


def test_a_search_that_finds_nothing_keeps_the_slowest_rate_tried(cfg, resources):
    """When no rate completes, the run is at the slowest rate tried (the most likely to get furthest), recorded as such."""
    short = dataclasses.replace(cfg, simulation=dataclasses.replace(cfg.simulation, time_limit_s=0.2))
    points = np.array([[0.08, 0.08], [0.18, 0.18]])  # 0.14 m apart: more than the slow stage travels in 0.2 s
    problem = Problem(points, points, initial_state(points))
    ctrl = make("f", "freqsplit", Params(bisect=True), short, resources)
    record = ctrl.tune(problem)
    rates = [h["rate"] for h in record["history"]]
    assert not record["completes"] and not any(h["complete"] for h in record["history"])
    assert record["value"] == ctrl.params.rate == min(rates) == pytest.approx(len(points) / (0.9 * 0.2))


def test_the_default_filter_has_no_lag():
    """The pattern is known in advance, so by default the low-pass is zero-phase: a ramp comes out as the ramp
    (away from its ends), where a causal filter would trail it by its group delay."""
    from dualstage.controllers.freqsplit import filtered_path

    rate = 200.0
    points = np.column_stack([np.linspace(0.05, 0.25, 2000), np.full(2000, 0.1)])
    t, low = filtered_path(points, rate, Params())
    middle = slice(800, 1200)
    np.testing.assert_allclose(low[middle], points[middle], atol=1e-5)  # what is left of the end transients
    _, causal = filtered_path(points, rate, Params(zero_phase=False))
    assert np.abs(causal[middle, 0] - points[middle, 0]).min() > 1e-3  # the causal one lags (by about 9 mm here)


def test_the_tuned_split_tries_rates_from_the_slowest_that_fits_the_time_limit_to_the_full_rate(cfg, resources, small_pattern, small_reference, monkeypatch):
    """The rates tried are log-spaced from J / (0.9 T_limit) (the whole pattern within 0.9 of the time limit) to 1/T_f."""
    from dualstage import tuning
    from dualstage.controllers.freqsplit import TunedParams

    tried = []

    def record(kind, candidates, problem, cfg, resources):
        tried.extend(candidates)
        return candidates[0], {"completes": True, "history": []}

    monkeypatch.setattr(tuning, "fastest_setting", record)
    params = TunedParams(rates=5, cutoffs_hz=(1.0,), derates=(0.9,))
    ctrl = make("t", "freqsplit_tuned", params, cfg, resources)
    ctrl.tune(Problem(small_pattern, small_reference, initial_state(small_reference)))
    rates = sorted({c.rate for c in tried})
    J, T = len(small_pattern), cfg.simulation.time_limit_s
    np.testing.assert_allclose(rates, np.geomspace(J / (0.9 * T), 1 / cfg.timing.Tf, 5), rtol=1e-12)


def test_parameters_are_frozen_and_hashable():
    """A controller's parameters are part of the validated configuration: they cannot change after the check."""
    from dualstage.controllers.freqsplit import TunedParams

    for params in (Params(), TunedParams()):
        with pytest.raises(dataclasses.FrozenInstanceError):
            params.order = 3
        assert hash(params) == hash(dataclasses.replace(params))


def test_the_tuned_defaults_are_the_shipped_entry(cfg):
    """An entry without parameters is the shipped freqsplit_tuned (the pausing variant, the same grid): config.yaml
    and TunedParams's defaults say the same."""
    from dualstage.controllers.freqsplit import TunedParams

    def fields(params):
        return {k: tuple(v) if isinstance(v, list) else v for k, v in dataclasses.asdict(params).items()}

    assert fields(TunedParams()) == fields(cfg.controllers["freqsplit_tuned"].params)
    assert TunedParams().pause is True
