from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg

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
    """Discretisation equals the matrix exponential, and T_f steps compose to T_s."""
    Ts, M = cfg.timing.Ts, cfg.timing.M
    d = discretize(sys, Ts)
    n = sys.nstates
    big = np.zeros((n + 1, n + 1))
    big[:n, :n], big[:n, n:] = sys.A, sys.B
    E = scipy.linalg.expm(big * Ts)
    np.testing.assert_allclose(d.A, E[:n, :n], atol=1e-12)
    np.testing.assert_allclose(d.B, E[:n, n:], atol=1e-12)
    f = discretize(sys, cfg.timing.Tf)
    np.testing.assert_allclose(np.linalg.matrix_power(f.A, M), d.A, atol=1e-9)
    p = discretize(sys, cfg.timing.Tp)
    np.testing.assert_allclose(np.linalg.matrix_power(p.A, cfg.timing.N), d.A, atol=1e-12)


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
