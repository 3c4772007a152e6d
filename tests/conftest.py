"""Shared fixtures: the default configuration and small, seeded inputs."""

from __future__ import annotations

import hashlib
from pathlib import Path

import pytest
from hypothesis import settings

import dualstage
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


# the modules an admissible set is computed by: a change to any of them invalidates the cached sets
SET_SOURCES = ("sets.py", "plant.py", "realization.py")


def cached_resources(cfg, request):
    """Admissible sets of ``cfg`` computed once for the whole session, and kept between sessions in pytest's cache.

    A cached set is keyed by its parameters and by the source of the modules
    that compute it, so an edit there recomputes it; ``-p no:cacheprovider``
    (as in CI) computes every set afresh.
    """
    from dualstage.controllers import Resources

    class CachedResources(Resources):
        def compute(self, nbar, axis):
            from dualstage import sets

            path = folder / f"nbar{nbar}-{sets.params_signature(sets.set_params(cfg, nbar, axis))}-{code}.npz"
            if not path.exists():
                sets.save(super().compute(nbar, axis), path)
            aset = sets.load(path)
            sets.check_params(aset.params, sets.set_params(cfg, nbar, axis), path)  # as a --set-file is checked
            return aset

    cache = getattr(request.config, "cache", None)
    if cache is None:
        return Resources(cfg)
    folder = cache.mkdir("dualstage-sets")
    package = Path(dualstage.__file__).parent
    code = hashlib.sha256(b"".join((package / name).read_bytes() for name in SET_SOURCES)).hexdigest()[:12]
    return CachedResources(cfg)


@pytest.fixture(scope="session")
def resources(cfg, request):
    """The default configuration's sets (:func:`cached_resources`)."""
    return cached_resources(cfg, request)


@pytest.fixture(scope="session")
def resonant(request):
    """The shipped example with axes that differ (x: 4th order, 25 Hz zeta 0.05 mode; y: 6 Hz second order)."""
    cfg = load_config("config/examples/resonant_stage.yaml")
    return cfg, cached_resources(cfg, request)


@pytest.fixture(scope="session")
def ecg_run(cfg, small_pattern, small_reference, resources):
    """One ECG run on the small pattern (fast QP path), by the experiment entry point: a rundir.Run, not written."""
    from dualstage import experiment

    return experiment.run(cfg, small_pattern, "ecg", source="small.csv", reference=small_reference, resources=resources)
