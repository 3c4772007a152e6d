"""Shared fixtures: the default configuration and small, seeded inputs."""

from __future__ import annotations

import contextlib
import fcntl
import hashlib
import os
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


def set_folder(request):
    """Where the session keeps the sets it computes, shared by the xdist workers of a run.

    pytest's cache (``.pytest_cache/d/dualstage-sets/``) keeps them between sessions; with
    ``-p no:cacheprovider`` (as in CI's fast runs) the run's own temporary folder does, so every set is
    computed afresh, but once per run rather than once per worker.
    """
    cache = getattr(request.config, "cache", None)
    if cache is not None:
        return cache.mkdir("dualstage-sets")
    base = request.getfixturevalue("tmp_path_factory").getbasetemp()
    folder = (base.parent if os.environ.get("PYTEST_XDIST_WORKER") else base) / "dualstage-sets"  # a worker's basetemp is popen-gwN/ in the run's
    folder.mkdir(exist_ok=True)
    return folder


@contextlib.contextmanager
def locked(path):
    """Hold an exclusive lock on ``path`` + ".lock": one xdist worker computes a shared file, the others wait for it."""
    with open(f"{path}.lock", "w") as f:
        fcntl.flock(f, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(f, fcntl.LOCK_UN)


def cached_set(request, cfg, nbar=None, axis=0, compute=None):
    """The admissible set of ``cfg`` (``sets.admissible_set(cfg, nbar, axis)``, or ``compute()``), computed once
    for the whole run (every xdist worker) and kept in :func:`set_folder`.

    A cached set is keyed by its parameters and by the source of the modules
    that compute it, so an edit there recomputes it; it is checked against
    the configuration as a --set-file is.
    """
    from dualstage import sets

    nbar = cfg.governor.nbar if nbar is None else nbar
    package = Path(dualstage.__file__).parent
    code = hashlib.sha256(b"".join((package / name).read_bytes() for name in SET_SOURCES)).hexdigest()[:12]
    path = set_folder(request) / f"nbar{nbar}-{sets.params_signature(sets.set_params(cfg, nbar, axis))}-{code}.npz"
    with locked(path):
        if not path.exists():
            sets.save(compute() if compute else sets.admissible_set(cfg, nbar, axis), path)  # atomically: never half a file
    aset = sets.load(path)
    sets.check_params(aset.params, sets.set_params(cfg, nbar, axis), path)
    return aset


def cached_resources(cfg, request):
    """The sets of ``cfg`` for controllers, each from :func:`cached_set`."""
    from dualstage.controllers import Resources

    class CachedResources(Resources):
        def compute(self, nbar, axis):
            return cached_set(request, cfg, nbar, axis, compute=lambda: super(CachedResources, self).compute(nbar, axis))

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


def configured(cfg, kind):
    """The configured controller of this kind, or the kind with default parameters: (name, params)."""
    from dualstage.controllers import REGISTRY

    for spec in cfg.controllers.values():
        if spec.kind == kind:
            return spec.name, spec.params
    return kind, REGISTRY[kind].Params()


@pytest.fixture(scope="session")
def prepared(cfg, resources, small_pattern, small_reference):
    """``prepared(kind)``: the configured controller of ``kind``, made, tuned and reset on the small pattern once
    per session (xdist worker), and tune's record. Making and tuning cost seconds for some (the offline plan: four
    closed-loop warm runs and its LPs; the MPC's rows; a rate search): the tests that only step or run it share it
    (each run resets it; their xdist_group keeps them on one worker)."""
    from dualstage.controllers import Problem, make
    from dualstage.simulate import initial_state

    made = {}

    def get(kind):
        if kind not in made:
            name, params = configured(cfg, kind)
            ctrl = make(name, kind, params, cfg, resources)
            problem = Problem(points=small_pattern, reference=small_reference, x0=initial_state(small_reference))
            record = ctrl.tune(problem)  # the pre-run hook, in the order dualstage.experiment calls it
            ctrl.reset(problem)
            made[kind] = ctrl, record
        return made[kind]

    return get

