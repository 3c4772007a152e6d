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


@pytest.fixture(scope="session")
def resources(cfg, request):
    """Admissible sets computed once for the whole session, and kept between sessions in pytest's cache.

    A cached set is keyed by its parameters and by the source of the modules
    that compute it, so an edit there recomputes it; ``-p no:cacheprovider``
    (as in CI) computes every set afresh.
    """
    from dualstage.controllers import Resources

    cache = getattr(request.config, "cache", None)
    return Resources(cfg) if cache is None else CachedResources(cfg, cache.mkdir("dualstage-sets"))


class CachedResources:
    """Resources whose sets are read from (or written to) a cache folder; see ``resources``."""

    def __init__(self, cfg, folder: Path):
        self.cfg, self.folder, self._sets = cfg, folder, {}
        package = Path(dualstage.__file__).parent
        self._code = hashlib.sha256(b"".join((package / name).read_bytes() for name in SET_SOURCES)).hexdigest()[:12]

    def admissible_set(self, nbar: int, axis: int = 0):
        from dualstage import sets
        from dualstage.controllers import Resources

        axis = axis if axis in sets.set_axes(self.cfg) else 0  # axes with one model share one set
        if (axis, nbar) not in self._sets:
            sig = sets.params_signature(sets.set_params(self.cfg, nbar, axis))
            path = self.folder / f"nbar{nbar}-{sig}-{self._code}.npz"
            if not path.exists():
                sets.save(sets.admissible_set(self.cfg, nbar, axis), path)
            # read back through the checked path a --set-file takes
            self._sets[(axis, nbar)] = Resources(self.cfg, [path]).admissible_set(nbar, axis)
        return self._sets[(axis, nbar)]


@pytest.fixture(scope="session")
def ecg_run(cfg, small_pattern, small_reference, resources):
    """One ECG run on the small pattern (fast QP path), by the experiment entry point: a rundir.Run, not written."""
    from dualstage import experiment

    return experiment.run(cfg, small_pattern, "ecg", source="small.csv", reference=small_reference, resources=resources)
