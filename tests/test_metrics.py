from __future__ import annotations

import numpy as np
import pytest

from dualstage.metrics import lower_bound


def test_lower_bound_by_travel():
    """Targets 0.1 m apart on x, stroke 0.02: the stage must travel at least 0.1 - 2*0.02 ... per leg."""
    points = np.array([[0.0, 0.0], [0.1, 0.0], [0.0, 0.0]])
    b = lower_bound(points, np.array([0.0, 0.0]), delta=0.02, v_max=0.1, Tf=1e-4)
    # from 0 to within 0.02 of 0.1 (0.08), then back to within 0.02 of 0 (0.02): 0.08 + 0.06
    assert b["least_travel_m"]["x"] == pytest.approx(0.14)
    assert b["lower_bound_s"] == pytest.approx(1.4)
    assert b["lower_bound_rate_s"] == pytest.approx(2e-4)


def test_lower_bound_by_rate():
    points = np.zeros((1001, 2))
    b = lower_bound(points, np.zeros(2), delta=0.02, v_max=0.1, Tf=1e-4)
    assert b["lower_bound_s"] == pytest.approx(0.1) and b["lower_bound_travel_s"] == 0.0


def test_runs_respect_the_bound(ecg_run, small_pattern, cfg):
    b = lower_bound(small_pattern, small_pattern[0], cfg.stroke.delta, cfg.limits.velocity[1], cfg.timing.Tf)
    assert b["lower_bound_s"] <= ecg_run.machined["t"][-1]
