"""Shared fixtures: the default configuration and small, seeded inputs."""

from __future__ import annotations

from pathlib import Path

import pytest
from hypothesis import settings

from dualstage.config import load_config

# property tests are deterministic: the same examples on every run (and in CI)
settings.register_profile("dualstage", derandomize=True, print_blob=True)
settings.load_profile("dualstage")

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="session")
def cfg():
    """The paper's configuration (config/config.yaml)."""
    return load_config()


@pytest.fixture(scope="session")
def small_pattern(cfg):
    """A short paper-like pattern (300 points along 0.15 m): a run of a few seconds."""
    from dualstage.patterns import make_pattern

    params = {**cfg.patterns["paper_like"].params, "n_points": 300, "path_length": 0.15}
    return make_pattern("small", "paper_like", params, cfg.reference_range)


@pytest.fixture(scope="session")
def small_reference(cfg, small_pattern):
    from dualstage.reference import minimal_motion_reference

    return minimal_motion_reference(small_pattern, cfg.stroke.half_width)


@pytest.fixture(scope="session")
def resources(cfg):
    """Admissible sets computed once for the whole session."""
    from dualstage.controllers import Resources

    return Resources(cfg)


@pytest.fixture(scope="session")
def ecg_run(cfg, small_pattern, small_reference, resources):
    """One ECG run on the small pattern (fast QP path), by the experiment entry point: a rundir.Run, not written."""
    from dualstage import experiment

    return experiment.run(cfg, small_pattern, "ecg", source="small.csv", reference=small_reference, resources=resources)
