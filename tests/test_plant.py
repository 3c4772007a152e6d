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


def test_acceleration_output_is_derivative_of_velocity(sys):
    """Row 3 of (C, D) is d/dt of row 2: check on a random state and input."""
    rng = np.random.default_rng(0)
    x, u = rng.normal(size=2), rng.normal()
    xdot = sys.A @ x + sys.B[:, 0] * u
    z = sys.C @ x + sys.D[:, 0] * u
    assert z[2] == pytest.approx(xdot[1])
    assert z[1] == pytest.approx(xdot[0])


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
