from __future__ import annotations

import numpy as np
import pytest

from dualstage.config import SlowStage
from dualstage.plant import dc_gain, discretize, fast_stage, slow_stage


@pytest.fixture(scope="module")
def sys(cfg):
    return slow_stage(cfg.plant.slow)


def test_unit_dc_gain_and_outputs(sys):
    """Position tracks a constant command (Sec. III); velocity and acceleration settle to 0."""
    np.testing.assert_allclose(dc_gain(sys), [1.0, 0.0, 0.0], atol=1e-12)
    assert sys.noutputs == 3 and sys.ninputs == 1 and sys.nstates == 2


def test_poles_match_parameters(cfg, sys):
    wn = 2 * np.pi * cfg.plant.slow.natural_frequency_hz
    zeta = cfg.plant.slow.damping
    poles = np.linalg.eigvals(sys.A)
    np.testing.assert_allclose(np.abs(poles), wn, rtol=1e-12)
    np.testing.assert_allclose(-poles.real / np.abs(poles), zeta, rtol=1e-12)


@pytest.mark.parametrize("params", [SlowStage(4.0, 0.8), SlowStage(2.0, 1.2)], ids=["default", "overdamped"])
def test_outputs_are_derivatives_of_the_position(params):
    """Velocity and acceleration outputs equal the derivatives of the position, found independently.

    The step response from rest of w^2 / ((s - p1)(s - p2)) is
    y(t) = 1 + (p2 e^(p1 t) - p1 e^(p2 t)) / (p1 - p2) (textbook, either
    damping); it is differentiated numerically (central differences) and
    compared with the model's outputs z = C x + D u along its own exact
    trajectory.
    """
    sys = slow_stage(params)
    w, zeta = 2 * np.pi * params.natural_frequency_hz, params.damping
    p1, p2 = np.roots([1.0, 2 * zeta * w, w * w]).astype(complex)

    def y(t):
        return (1 + (p2 * np.exp(p1 * t) - p1 * np.exp(p2 * t)) / (p1 - p2)).real

    def derivative(f, t, h):  # central differences, Richardson-extrapolated: O(h^4)
        d1 = lambda s: (f(t + s) - f(t - s)) / (2 * s)  # noqa: E731
        return d1(h) + (d1(h) - d1(2 * h)) / 3

    h = 1e-4
    for t in (0.01, 0.05, 0.13, 0.4):
        z = sys.C @ discretize(sys, t).B[:, 0] + sys.D[:, 0]  # from rest, unit command held since 0
        assert z[0] == pytest.approx(y(t), abs=1e-12)
        assert z[1] == pytest.approx(derivative(y, t, h), rel=1e-7, abs=1e-9)
        assert z[2] == pytest.approx(derivative(lambda s: derivative(y, s, h), t, h), rel=1e-6, abs=1e-6)


def test_exact_zoh(cfg, sys):
    """Discretisation is the held-command solution of the ODE (integrated independently, not by a matrix
    exponential), and T_f steps compose to T_s."""
    from scipy.integrate import solve_ivp

    Ts, M = cfg.timing.Ts, cfg.timing.M
    d = discretize(sys, Ts)
    n = sys.nstates
    A, B = np.asarray(sys.A), np.asarray(sys.B)[:, 0]

    def held(x0, u):
        return solve_ivp(lambda t, x: A @ x + B * u, (0.0, Ts), x0, method="DOP853", rtol=1e-12, atol=1e-14).y[:, -1]

    for i in range(n):
        np.testing.assert_allclose(d.A[:, i], held(np.eye(n)[i], 0.0), atol=1e-9)
    np.testing.assert_allclose(d.B[:, 0], held(np.zeros(n), 1.0), atol=1e-9)
    f = discretize(sys, cfg.timing.Tf)
    np.testing.assert_allclose(np.linalg.matrix_power(f.A, M), d.A, atol=1e-9)
    p = discretize(sys, cfg.timing.Tp)
    np.testing.assert_allclose(np.linalg.matrix_power(p.A, cfg.timing.N), d.A, atol=1e-12)


@pytest.mark.parametrize("config", ["config/config.yaml", "config/examples/resonant_stage.yaml"])
def test_run_models_are_python_control_s(config):
    """The numpy models a run uses (slow_model, fast_model, discretize) are python-control's: the matrices of
    slow_stage and fast_stage, and control.c2d's zero-order hold to the last bit, at T_p, T_f and an odd step."""
    import control

    from dualstage.config import load_config
    from dualstage.plant import fast_model, slow_model

    cfg = load_config(config)
    pairs = [(slow_model(cfg.plant.slow_axis(a)), slow_stage(cfg.plant.slow_axis(a))) for a in (0, 1)]
    pairs.append((fast_model(cfg.plant.fast), fast_stage(cfg.plant.fast)))
    for ours, theirs in pairs:
        for name in "ABCD":
            np.testing.assert_array_equal(getattr(ours, name), getattr(theirs, name))
        assert ours.nstates == theirs.nstates
        for dt in (cfg.timing.Tp, cfg.timing.Tf, cfg.timing.Ts / 7):
            d, c = discretize(ours, dt), control.c2d(theirs, dt, method="zoh")
            for name in "ABCD":
                np.testing.assert_array_equal(getattr(d, name), getattr(c, name))


def test_a_run_does_not_import_python_control():
    """A run's modules leave python-control (and the scipy.signal and matplotlib it imports) out: about a second
    of every job of a sweep."""
    import subprocess
    import sys as system

    code = ("import sys, dualstage.cli, dualstage.experiment, dualstage.simulate, dualstage.sets, dualstage.rundir, dualstage.recording, "
            "dualstage.controllers.ecg, dualstage.controllers.ecg_track, dualstage.controllers.mpc, dualstage.controllers.offline; "
            "print(sorted(m for m in ('control', 'matplotlib', 'scipy.signal') if m in sys.modules))")  # fmt: skip
    out = subprocess.run([system.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "[]"


def test_limits_bite(cfg, sys):
    """A command step of 2 stroke lengths from rest breaks the acceleration limit (so the ECG has work)."""
    step = 2 * cfg.stroke.delta
    assert (sys.D[2, 0] * step) > cfg.limits.acceleration[1]


def test_fast_stage_overdamped(cfg):
    f = fast_stage(cfg.plant.fast)
    poles = np.linalg.eigvals(f.A)
    assert np.all(poles.imag == 0) and np.all(poles.real < 0)
    assert dc_gain(f)[0] == pytest.approx(1.0)
    assert cfg.plant.fast.time_constant_s < cfg.timing.Tf  # settles within one machining tick


def test_other_parameters():
    s = slow_stage(SlowStage(natural_frequency_hz=2.0, damping=1.2))
    np.testing.assert_allclose(dc_gain(s), [1.0, 0.0, 0.0], atol=1e-12)


# -- any stable model, per axis (plant.slow.model, plant.slow_y) -------------------------------------

W25, Z25 = 2 * np.pi * 25.0, 0.05  # a lightly damped structural mode
W4, Z4 = 2 * np.pi * 4.0, 0.8
# (s^2 + 2 zeta w s + w^2) of the two modes, and their product: a fourth-order unit-DC-gain servo
DEN4 = np.polymul([1.0, 2 * Z4 * W4, W4**2], [1.0, 2 * Z25 * W25, W25**2])
NUM4 = [float(DEN4[-1])]


def _model(spec):
    from dualstage.config import load_config

    return load_config(overrides={"plant.slow": spec}).plant.slow


def _same_response(a, b):
    """Two three-output models agree: same DC gain and frequency response at a few frequencies."""
    import control

    for w in (0.3, 10.0, W25, 700.0):
        np.testing.assert_allclose(control.evalfr(a, 1j * w), control.evalfr(b, 1j * w), rtol=1e-9, atol=1e-12)


def test_second_order_written_as_transfer_function_is_the_same_model(cfg):
    """The default servo as num/den, as zeros-poles-gain and as state space gives the same z = (y, y', y'')."""
    wn, z = 2 * np.pi * cfg.plant.slow.natural_frequency_hz, cfg.plant.slow.damping
    ref = slow_stage(cfg.plant.slow)
    p = complex(-z * wn, wn * np.sqrt(1 - z * z))
    for spec in (
        {"model": "transfer_function", "num": [wn * wn], "den": [1.0, 2 * z * wn, wn * wn]},
        {"model": "zeros_poles_gain", "zeros": [], "poles": [[p.real, p.imag]], "gain": wn * wn},
        {"model": "state_space", "A": ref.A.tolist(), "B": ref.B[:, 0].tolist(), "C": [1.0, 0.0], "D": 0.0},
    ):
        _same_response(slow_stage(_model(spec)), ref)


def test_fourth_order_outputs_are_derivatives_of_the_position():
    """Velocity and acceleration of a 4th-order model equal s Y(s) and s^2 Y(s) of its transfer function."""
    import control

    sys = slow_stage(_model({"model": "transfer_function", "num": NUM4, "den": DEN4.tolist()}))
    assert sys.nstates == 4 and sys.noutputs == 3
    np.testing.assert_allclose(dc_gain(sys), [1.0, 0.0, 0.0], atol=1e-9)
    g = control.tf(NUM4, DEN4.tolist())
    for w in (1.0, W4, W25, 300.0):
        s = 1j * w
        expect = complex(control.evalfr(g, s)) * np.array([1.0, s, s * s])
        np.testing.assert_allclose(control.evalfr(sys, s)[:, 0], expect, rtol=1e-9)
    # a 4th-order model without zeros has relative degree 4: the acceleration has no feedthrough
    assert sys.D[2, 0] == 0.0


def test_rest_state_is_the_steady_state_of_any_model():
    """At the rest state with the command held at the position, nothing moves: A x + B u = 0, y = u."""
    from dualstage.plant import rest_state

    m = _model({"model": "transfer_function", "num": NUM4, "den": DEN4.tolist()})
    sys = slow_stage(m)
    x = rest_state(0.07, m)
    np.testing.assert_allclose(sys.A @ x + sys.B[:, 0] * 0.07, 0.0, atol=1e-9)
    np.testing.assert_allclose(sys.C @ x + sys.D[:, 0] * 0.07, [0.07, 0.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(rest_state(0.07, SlowStage(4.0, 0.8)), rest_state(0.07))


def test_non_minimal_model_is_reduced_with_a_note(caplog):
    """A pole-zero cancellation (s + 7) is removed: order 3 -> 2, the same transfer function, a logged note."""
    wn = 2 * np.pi * 4.0
    den2 = [1.0, 1.6 * wn, wn * wn]
    with caplog.at_level("WARNING", logger="dualstage.config"):
        m = _model({"model": "transfer_function", "num": np.polymul([wn * wn], [1.0, 7.0]).tolist(),
                    "den": np.polymul(den2, [1.0, 7.0]).tolist()})  # fmt: skip
    assert m.order == 2 and "not minimal" in m.notes[0] and "reduced to order 2" in caplog.text
    _same_response(slow_stage(m), slow_stage(SlowStage(4.0, 0.8)))


def test_normalize_scales_the_dc_gain_and_says_so(caplog):
    with caplog.at_level("WARNING", logger="dualstage.config"):
        m = _model({"model": "transfer_function", "num": [2 * NUM4[0]], "den": DEN4.tolist(), "normalize": True})
    np.testing.assert_allclose(dc_gain(slow_stage(m))[0], 1.0, rtol=1e-12)
    assert "DC gain 2 scaled to 1" in caplog.text


def test_perturbed_general_model_scales_time():
    """A natural-frequency error e on a general model is G(s / (1 + e))."""
    import control

    from dualstage.plant import perturbed

    m = _model({"model": "transfer_function", "num": NUM4, "den": DEN4.tolist()})
    fast = slow_stage(perturbed(m, 0.1, 0.0))
    for w in (2.0, W25):  # the same position response 10 % faster; its derivatives scale by 1.1 and 1.1^2
        expect = control.evalfr(slow_stage(m), 1j * w)[:, 0] * np.array([1.0, 1.1, 1.21])
        np.testing.assert_allclose(control.evalfr(fast, 1j * w * 1.1)[:, 0], expect, rtol=1e-9)


def _observability(sys):
    A, C = np.asarray(sys.A), np.asarray(sys.C)[:1]
    return np.vstack([C @ np.linalg.matrix_power(A, i) for i in range(A.shape[0])])


@pytest.mark.parametrize("fw, fz", [(0.0, 0.2), (0.1, -0.2), (-0.2, 0.2)])
def test_perturbed_general_model_per_mode(fw, fz):
    """Each pair's frequency and damping ratio scaled, DC gain 1, in the nominal model's coordinates (the
    same state: the same output and free derivatives), and on a second-order model in another form exactly
    the servo's perturbation."""
    import control

    from dualstage.plant import perturbed

    m = _model({"model": "transfer_function", "num": NUM4, "den": DEN4.tolist()})
    p = slow_stage(perturbed(m, fw, fz))
    pairs = sorted((abs(q), -q.real / abs(q)) for q in p.poles() if q.imag > 0)
    np.testing.assert_allclose(pairs, [(W4 * (1 + fw), Z4 * (1 + fz)), (W25 * (1 + fw), Z25 * (1 + fz))], rtol=1e-9)
    np.testing.assert_allclose(dc_gain(p), [1.0, 0.0, 0.0], atol=1e-9)
    nominal = slow_stage(m)
    np.testing.assert_allclose(_observability(p), _observability(nominal), rtol=1e-9, atol=1e-9 * np.abs(_observability(nominal)).max())
    servo = _model({"model": "transfer_function", "num": [W4**2], "den": [1.0, 2 * Z4 * W4, W4**2]})
    exact = slow_stage(perturbed(SlowStage(4.0, 0.8), fw, fz))
    general = slow_stage(perturbed(servo, fw, fz))
    for w in (3.0, 30.0):
        np.testing.assert_allclose(control.evalfr(general, 1j * w)[:, 0], control.evalfr(exact, 1j * w)[:, 0], rtol=1e-9)


def test_perturbed_model_with_a_zero():
    """The zero moves with the frequency scaling only, the relative degree stays (no spurious zero at infinity)."""
    import control

    from dualstage.plant import perturbed, position_model

    m = _model({"model": "zeros_poles_gain", "zeros": [-60.0], "poles": [-30.0, [-20.0, 25.0]], "gain": 30 * 1025 / 60})
    r = position_model(perturbed(m, 0.1, 0.2))
    num = control.ss2tf(control.ss(r.A, r.B, r.C, r.D)).num[0][0]
    num = num[np.abs(num) > 1e-9 * np.abs(num).max()]  # rounding of the coordinate change
    np.testing.assert_allclose(np.roots(num), [-66.0], rtol=1e-9)
    assert abs((r.C @ r.B)[0, 0]) < 1e-9 * np.linalg.norm(r.C) * np.linalg.norm(r.B)


def test_per_axis_models():
    from dualstage.config import load_config

    cfg = load_config(overrides={"plant.slow_y": {"natural_frequency_hz": 3.0, "damping": 0.7}})
    assert cfg.plant.slow_axis(0) == SlowStage(4.0, 0.8) and cfg.plant.slow_axis(1) == SlowStage(3.0, 0.7)
    assert load_config().plant.slow_axis(1) == SlowStage(4.0, 0.8)


@pytest.mark.parametrize(
    "spec, key, words",
    [
        ({"model": "transfer_function", "num": [1.0], "den": [1.0, -1.0, 1.0]}, "plant.slow", "unstable"),
        ({"model": "transfer_function", "num": [1.0], "den": [1.0, 1.0, 0.0]}, "plant.slow", "unstable"),
        ({"model": "transfer_function", "num": [3.0], "den": [1.0, 2.0, 1.0]}, "plant.slow", "DC gain 3"),
        ({"model": "transfer_function", "num": [1.0, 1.0], "den": [1.0, 2.0, 1.0]}, "plant.slow", "relative degree 1"),
        ({"model": "transfer_function", "num": [1.0, 3.0, 1.0], "den": [1.0, 2.0, 1.0]}, "plant.slow", "relative degree 0"),
        ({"model": "transfer_function", "num": [1.0, 0, 0, 1], "den": [1.0, 2.0, 1.0]}, "plant.slow.num", "improper"),
        ({"model": "transfer_function", "num": [0.0], "den": [1.0, 2.0, 1.0]}, "plant.slow.num", "all zero"),
        ({"model": "transfer_function", "num": [1.0], "den": [0.0, 2.0]}, "plant.slow.den", "degree >= 1"),
        ({"model": "transfer_function", "num": [1.0]}, "plant.slow.den", "required"),
        ({"model": "transfer_function", "num": [1.0], "den": [1.0, 2.0, 1.0], "damping": 0.5}, "plant.slow.damping",
         "not a key of model transfer_function"),
        ({"model": "zeros_poles_gain", "zeros": [], "poles": [[-1.0, -2.0]], "gain": 5.0}, "plant.slow.poles.0", "im > 0"),
        ({"model": "zeros_poles_gain", "zeros": [], "poles": [-1.0, [0.5, 2.0]], "gain": 1.0}, "plant.slow", "unstable"),
        ({"model": "zeros_poles_gain", "zeros": [], "poles": [-1.0, -2.0], "gain": 0.0}, "plant.slow.gain", "nonzero"),
        ({"model": "zeros_poles_gain", "zeros": [-1.0, -2.0, -3.0], "poles": [-1.0], "gain": 1.0}, "plant.slow.zeros", "improper"),
        ({"model": "state_space", "A": [[-1.0, 0.0]], "B": [1.0], "C": [1.0], "D": 0}, "plant.slow.A", "square"),
        ({"model": "state_space", "A": [[0, 1], [-4, -2]], "B": [1.0, 2.0, 3.0], "C": [1, 0], "D": 0}, "plant.slow.B", "2x1"),
        ({"model": "state_space", "A": [[0, 1], [-4, -2]], "B": [0, 4], "C": [1, 0], "D": [1, 2]}, "plant.slow.D", "1x1"),
        ({"model": "state_space", "A": [[0, 1], [-4, -2]], "B": [0, 4], "C": [[1, 0], [0]], "D": 0}, "plant.slow.C", "matrix"),
        ({"model": "state_space", "A": [[0, 1], [-4, -2]], "B": [0, 4], "C": [0, 1], "D": 0}, "plant.slow", "relative degree 1"),
        ({"model": "state_space", "A": [[-1, 0], [0, -2]], "B": [0, 1], "C": [1, 0], "D": 0}, "plant.slow", "constant gain"),
        ({"model": "state_space", "A": [[0, 1], [-4, -2]], "B": [0, 4], "C": [1, 0], "D": 0, "num": [1]}, "plant.slow.num",
         "not a key of model state_space"),
        ({"model": "third_order"}, "plant.slow.model", "must be one of"),
        ({"model": "transfer_function", "num": "one", "den": [1, 1]}, "plant.slow.num", "type"),
    ],
)  # fmt: skip
def test_bad_models_name_the_key(spec, key, words):
    from dualstage.config import load_config
    from dualstage.errors import ConfigError

    for where in ("plant.slow", "plant.slow_y"):
        with pytest.raises(ConfigError) as err:
            load_config(overrides={where: spec})
        msg = str(err.value)
        assert f"config key '{key.replace('plant.slow', where, 1)}'" in msg and words in msg and "\n" not in msg


def test_bad_model_fails_fast_without_python_control():
    """Validation is numpy only: a bad model is reported before python-control is imported."""
    import subprocess
    import sys

    code = (
        "import sys\nfrom dualstage.config import load_config\nfrom dualstage.errors import ConfigError\n"
        "try:\n    load_config(overrides={'plant.slow': {'model': 'transfer_function', 'num': [1], 'den': [1, -1]}})\n"
        "except ConfigError:\n    pass\nassert 'control' not in sys.modules, 'python-control was imported'\n"
    )
    subprocess.run([sys.executable, "-c", code], check=True)


@pytest.mark.parametrize("order", [2, 4, 6, 8])
def test_minimality_is_decided_right_across_decades(order):
    """Random stable models with poles from 1 to 3000 rad/s stay of full order; one cancelled pole is removed."""
    from dualstage.realization import realise

    rng = np.random.default_rng(order)
    for _ in range(5):
        w = np.exp(rng.uniform(np.log(1.0), np.log(3000.0), order // 2))
        z = rng.uniform(0.02, 0.9, order // 2)
        poles = [[float(-zi * wi), float(wi * np.sqrt(1 - zi * zi))] for wi, zi in zip(w, z)]
        gain = float(np.prod(w**2))
        spec = {"model": "zeros_poles_gain", "zeros": [], "poles": poles, "gain": gain}
        r = realise(spec, "plant.slow")
        assert r.A.shape == (order, order) and r.notes == ()
        cancel = -float(np.exp(rng.uniform(0.0, np.log(3000.0))))
        r = realise({**spec, "zeros": [cancel], "poles": [*poles, cancel], "gain": gain}, "plant.slow")
        assert r.A.shape == (order, order) and "reduced to order" in r.notes[0]
        np.testing.assert_allclose(np.sort_complex(np.linalg.eigvals(r.A)),
                                   np.sort_complex(np.linalg.eigvals(realise(spec, "plant.slow").A)), rtol=1e-6)  # fmt: skip
