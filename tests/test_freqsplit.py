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


def test_the_causal_filter_starts_at_rest_at_the_first_point():
    """Without zero phase (or on a pattern too short for it) the low-pass starts in the steady state of the first
    point: its first output is that point, and a pattern that stays put comes out unchanged."""
    from dualstage.controllers.freqsplit import filtered_path

    points = np.array([[0.1, 0.2], [0.15, 0.1], [0.2, 0.3], [0.12, 0.25], [0.3, 0.05]])
    for params in (Params(zero_phase=False), Params()):  # five points: too short for the zero-phase filter
        _, low = filtered_path(points, 100.0, params)
        np.testing.assert_allclose(low[0], points[0], rtol=0, atol=1e-12)
        _, still = filtered_path(np.repeat(points[:1], 5, axis=0), 100.0, params)
        np.testing.assert_allclose(still, np.repeat(points[:1], 5, axis=0), rtol=0, atol=1e-12)


def pausing_split(cfg, resources, points):
    """A pausing split reset on ``points`` (at rest at the first), and its start state."""
    ctrl = make("f", "freqsplit", Params(pause=True), cfg, resources)
    x0 = initial_state(points)
    ctrl.reset(Problem(points, points, x0))
    return ctrl, x0


def test_pause_waits_on_the_measured_position_only(cfg, resources):
    """The clock waits while the next point is out of stroke of the measured slow-stage *position* (the state's
    first column): a point within stroke is not waited for whatever the velocity, one 2 delta away is."""
    from dualstage.controllers import Observation

    points = np.column_stack([0.1 + 1e-3 * np.arange(5), np.full(5, 0.12)])
    ctrl, x0 = pausing_split(cfg, resources, points)
    moving = x0.copy()
    moving[:, 1] = 1.0  # 1 m/s on both axes, at the first point
    assert not ctrl._waiting(Observation(k=0, t=0.0, x=moving, j=0))
    away = x0.copy()
    away[1, 0] += 2 * cfg.stroke.delta
    assert ctrl._waiting(Observation(k=0, t=0.0, x=away, j=0))


def test_pause_after_the_last_point_follows_the_clock(cfg, resources):
    """With every point machined (j = J) there is nothing to wait for: the pausing split steps as the plain one
    does (no index past the pattern), wherever the slow stage is."""
    from dualstage.controllers import Observation

    points = np.column_stack([0.1 + 1e-3 * np.arange(5), np.full(5, 0.12)])
    ctrl, x0 = pausing_split(cfg, resources, points)
    plain = make("f", "freqsplit", Params(), cfg, resources)
    plain.reset(Problem(points, points, x0))
    away = x0.copy()
    away[:, 0] += 2 * cfg.stroke.delta
    for k in range(3):
        obs = Observation(k=k, t=k * cfg.timing.Ts, x=away, j=len(points))
        np.testing.assert_array_equal(ctrl.step(obs).command, plain.step(obs).command)
    assert ctrl.clock == plain.clock == 2 * cfg.timing.Ts


def test_filter_orders_are_one_to_eight():
    """Orders 1 to 8 are valid, both ends included, for the plain split and for the tuned one's grid; 0 and 9 are
    refused."""
    from dualstage.controllers.freqsplit import TunedParams

    assert Params(order=1).order == 1 and Params(order=8).order == 8 and TunedParams(orders=(1, 8)).orders == (1, 8)
    for bad in (0, 9):
        with pytest.raises(ValueError, match=rf"order: must be an integer in \[1, 8\] \(got {bad}\)"):
            Params(order=bad)
        with pytest.raises(ValueError, match=r"orders: must be a non-empty list of integers in \[1, 8\]"):
            TunedParams(orders=(bad,))


def test_the_command_follows_the_filtered_path_on_the_Ts_grid(cfg, resources):
    """Open loop, the plain split's command at t_k is the filtered path at t_k = k T_s: the time parametrisation
    starts at the first point at k = 0 and advances T_s a step (here the path is slow enough that the saturation
    never engages)."""
    from dualstage.controllers import Observation
    from dualstage.controllers.freqsplit import filtered_path

    rate, Ts = 50.0, cfg.timing.Ts
    points = np.column_stack([0.1 + 1e-5 * np.arange(40), 0.12 - 2e-5 * np.arange(40)])  # 0.5 and 1 mm/s
    x0 = initial_state(points)
    ctrl = make("f", "freqsplit", Params(rate=rate), cfg, resources)
    ctrl.reset(Problem(points, points, x0))
    t, low = filtered_path(points, rate, Params(rate=rate))
    for k in range(int(t[-1] / Ts)):
        command = ctrl.step(Observation(k=k, t=k * Ts, x=x0, j=0)).command
        np.testing.assert_allclose(command, [np.interp(k * Ts, t, low[:, a]) for a in range(2)], rtol=0, atol=1e-12)


def test_the_zero_phase_filter_is_the_butterworth_forwards_and_backwards():
    """The default low-pass is scipy's Butterworth of the given order and cut-off run forwards and backwards, from
    the shortest pattern that filter takes (more points than its padding, 9 for one second-order section) on; a
    pattern of at most 3 (2 n_sections + 1) points is filtered causally instead (no error)."""
    from scipy import signal

    from dualstage.controllers.freqsplit import filtered_path

    rate = 100.0
    rng = np.random.default_rng(3)
    for J, cutoff, order in ((10, 40.0, 2), (60, 40.0, 2), (60, 2.0, 3), (60, 5.0, 1)):  # 40 Hz: below 0.99 Nyquist
        points = 0.1 + 1e-3 * rng.standard_normal((J, 2))
        _, low = filtered_path(points, rate, Params(cutoff_hz=cutoff, order=order))
        want = signal.sosfiltfilt(signal.butter(order, cutoff, fs=rate, output="sos"), points, axis=0)
        np.testing.assert_allclose(low, want, rtol=0, atol=1e-12)
    for J, order in ((9, 2), (15, 3)):  # 3 (2 n_sections + 1) points or fewer (order 3: two sections)
        short = 0.1 + 1e-3 * rng.standard_normal((J, 2))
        _, low = filtered_path(short, rate, Params(cutoff_hz=40.0, order=order))
        _, causal = filtered_path(short, rate, Params(cutoff_hz=40.0, order=order, zero_phase=False))
        np.testing.assert_array_equal(low, causal)


def test_a_cut_off_above_nyquist_passes_the_pattern():
    """A cut-off at or above the Nyquist frequency (rate / 2, where a digital Butterworth has none) is taken just
    below it: a 40 Hz oscillation of a pattern at 100 points/s passes almost unchanged (away from the ends)."""
    from dualstage.controllers.freqsplit import filtered_path

    rate, n = 100.0, np.arange(400)
    points = np.column_stack([0.1 + 1e-3 * np.cos(2 * np.pi * 40.0 * n / rate), np.full(len(n), 0.12)])
    for cutoff in (50.0, 1e3):
        _, low = filtered_path(points, rate, Params(cutoff_hz=cutoff))
        np.testing.assert_allclose(low[100:300], points[100:300], rtol=0, atol=1e-6)


def test_the_plain_defaults_are_the_shipped_entry(cfg):
    """A freqsplit entry without parameters is the shipped plain split (config.yaml's values are Params's
    defaults: full point rate, 0.5 Hz, second order, zero phase, no search, no pause, no derating)."""
    assert Params() == cfg.controllers["freqsplit"].params
    assert dataclasses.replace(Params(), bisect=True) == cfg.controllers["freqsplit_fastest"].params


def test_the_tuned_grid_refuses_a_cut_off_of_zero_or_below():
    from dualstage.controllers.freqsplit import TunedParams

    for bad in ((0.0,), (1.0, -0.5), ()):
        with pytest.raises(ValueError, match="cutoffs_hz: must be a non-empty list of values > 0"):
            TunedParams(cutoffs_hz=bad)


def test_the_tuned_search_tries_the_least_derated_fastest_settings_first(cfg, resources, small_pattern, small_reference, monkeypatch):
    """The grid is searched from the least derating and the fastest rate down (the likeliest fastest first, so
    the cut-off at the best time so far stops the slower trials early, and on a tie the least derated, fastest
    setting wins): derates non-increasing, and within one derating the rates non-increasing."""
    from dualstage import tuning
    from dualstage.controllers.freqsplit import TunedParams

    tried = []

    def record(kind, candidates, problem, cfg, resources):
        tried.extend(candidates)
        return candidates[0], {"completes": True, "history": []}

    monkeypatch.setattr(tuning, "fastest_setting", record)
    params = TunedParams(rates=3, cutoffs_hz=(1.0, 0.5), derates=(0.75, 1.0, 0.9))
    make("t", "freqsplit_tuned", params, cfg, resources).tune(Problem(small_pattern, small_reference, initial_state(small_reference)))
    assert len(tried) == 3 * 2 * 3
    derates = [c.derate for c in tried]
    assert derates == sorted(derates, reverse=True) and derates[0] == 1.0
    for d in (1.0, 0.9, 0.75):
        rates = [c.rate for c in tried if c.derate == d]
        assert rates == sorted(rates, reverse=True) and rates[0] == pytest.approx(1 / cfg.timing.Tf)


def test_a_tuned_split_made_without_experiment_searches_once_at_reset(cfg, resources, small_pattern, small_reference, monkeypatch):
    """Made and reset directly (no dualstage.experiment to call tune() first), the tuned split searches at its
    first reset and runs the setting found; a reset after a search (tune() called, or a second reset) does not
    search again."""
    from dualstage import tuning
    from dualstage.controllers.freqsplit import TunedParams

    calls = []

    def record(kind, candidates, problem, cfg, resources):
        calls.append(len(candidates))
        return candidates[-1], {"completes": True, "history": []}

    monkeypatch.setattr(tuning, "fastest_setting", record)
    problem = Problem(small_pattern, small_reference, initial_state(small_reference))
    params = TunedParams(rates=2, cutoffs_hz=(1.0,), derates=(0.9,))
    ctrl = make("t", "freqsplit_tuned", params, cfg, resources)
    ctrl.reset(problem)
    assert calls == [2] and ctrl.inner.params == ctrl.chosen and ctrl.chosen.rate == pytest.approx(len(small_pattern) / (0.9 * cfg.simulation.time_limit_s))
    ctrl.reset(problem)
    tuned = make("t", "freqsplit_tuned", params, cfg, resources)
    tuned.tune(problem)
    tuned.reset(problem)
    assert calls == [2, 2] and tuned.inner.params == tuned.chosen


def test_pause_does_not_wait_for_a_point_exactly_delta_away(cfg, resources):
    """The stroke is |y_f| <= delta (eq. 11): a next point exactly delta from the measured position is within it, not
    waited for; a hair further is. (delta = 2^-5 m here, so that the differences are exact in binary.)"""
    from dualstage.controllers import Observation

    exact = dataclasses.replace(cfg, stroke=dataclasses.replace(cfg.stroke, delta=2.0**-5))
    points = np.array([[0.125, 0.125], [0.126, 0.125]])
    ctrl, x0 = pausing_split(exact, resources, points)
    at = x0.copy()
    at[0, 0] = 0.125 - 2.0**-5
    assert abs(points[0, 0] - at[0, 0]) == exact.stroke.delta
    assert not ctrl._waiting(Observation(k=0, t=0.0, x=at, j=0))
    at[0, 0] = np.nextafter(at[0, 0], 0.0)
    assert ctrl._waiting(Observation(k=0, t=0.0, x=at, j=0))


def test_plain_parameters_out_of_range_are_refused():
    """derate in (0, 1] and rate >= 0 (0: the full rate): the ends and beyond are refused with the allowed range."""
    assert Params(derate=1e-3).derate == 1e-3 and Params(rate=0.0).rate == 0.0
    for bad in (0.0, -0.5, 1.5):
        with pytest.raises(ValueError, match=rf"derate: must be in \(0, 1\] \(got {bad}\)"):
            Params(derate=bad)
    for bad in (-0.5, -1.0, -2.0):
        with pytest.raises(ValueError, match=rf"rate: must be >= 0 points/s \(got {bad}\)"):
            Params(rate=bad)
