"""One experiment: a configuration, a pattern and a controller in; a run (and its run directory) out.

The one place the steps of a closed-loop run are put together -- the
minimal-motion reference (20), the admissible sets, the controller and its
pre-run search (:meth:`~dualstage.controllers.base.Controller.tune`), the
two-time-scale simulation, the metrics and run.json, the run directory and
its recording. ``dualstage run``, the workflow (through it), the mismatch
study, the frequency split's rate search, the tests and the benchmarks all
call :func:`run`::

    from dualstage import experiment
    from dualstage.config import load_config

    cfg = load_config(overrides={"stroke.delta": 0.02})
    run = experiment.run(cfg, "data/excellon/hackrf-one.drl", "ecg", out="runs/hackrf/ecg")
    run.metrics["machining_time_s"]

A variant of the configuration (``dataclasses.replace``) or of a controller's
parameters (a :class:`~dualstage.config.ControllerSpec`) runs and records
its own values. Runs that share sets share one
:class:`~dualstage.controllers.Resources` (``resources=``). More in
docs/design.md "One experiment entry point".
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from .config import Config, ControllerSpec, plain

if TYPE_CHECKING:
    from .controllers import Controller, Resources
    from .rundir import Run


def run(
    cfg: Config,
    pattern: str | Path | np.ndarray,
    controller: str | ControllerSpec | Controller,
    out: str | Path | None = None,
    *,
    source: str | None = None,
    reference: np.ndarray | None = None,
    set_files: tuple[str, ...] | list[str] = (),
    resources: Resources | None = None,
    progress: bool = False,
    recording: bool = True,
) -> Run:
    """Machine ``pattern`` with ``controller`` under ``cfg``; write the run directory ``out`` if given.

    Parameters
    ----------
    pattern
        A pattern file (CSV or Excellon, read and checked against V') or the points, shape (J, 2).
    controller
        A configured controller's name, a :class:`ControllerSpec` (a variant's parameters), or a
        controller object (an external one, or one instrumented by a benchmark), not yet reset.
    source
        What run.json names as the pattern (default: the file, or ``"<array>"``); its stem is
        ``pattern_name``.
    reference
        The minimal-motion reference of the points, if already computed (else computed here).
    set_files
        Admissible-set artifacts from ``dualstage sets`` (checked against ``cfg``); a horizon
        without one is computed in process.
    resources
        Sets shared with other runs of the same set parameters (instead of ``set_files``).
    progress
        A progress bar on stderr while the pattern is machined.
    recording
        Write the rerun recording into the run directory.

    Returns
    -------
    dualstage.rundir.Run
        Its ``info`` is run.json (metrics, the controller's ``params``, the pre-run ``tuning``
        record if any); ``path`` is ``out`` (None if nothing was written).
    """
    from . import rundir
    from .controllers import Controller, Problem, Resources, make
    from .reference import minimal_motion_reference
    from .simulate import initial_state, simulate

    if isinstance(pattern, (str, Path)):
        from .patterns import read_pattern_file

        source = str(pattern) if source is None else source
        points = read_pattern_file(pattern, cfg.reference_range)
    else:
        source, points = ("<array>" if source is None else source), np.asarray(pattern, dtype=float)
    reference = minimal_motion_reference(points, cfg.stroke.half_width) if reference is None else reference
    resources = Resources(cfg, set_files) if resources is None else resources
    if isinstance(controller, Controller):
        ctrl, params = controller, controller.params
    else:
        spec = cfg.controllers[controller] if isinstance(controller, str) else controller
        ctrl, params = make(spec.name, spec.kind, spec.params, cfg, resources), spec.params
    x0 = initial_state(reference, cfg)
    tuning = ctrl.tune(Problem(points=points, reference=reference, x0=x0))
    t0 = time.perf_counter()
    result = simulate(ctrl, points, reference, cfg, progress=progress)
    wall = time.perf_counter() - t0
    run = rundir.assemble(result, points, reference, x0, cfg, ctrl.name, source, Path(source).stem)
    run.info["metrics"]["wall_time_s"] = wall
    if params is not None:  # an external controller may have none (run.json then has no params, as before)
        run.info["params"] = plain(params)
    if tuning:
        run.info["tuning"] = tuning
    if out is not None:
        rundir.write(run, out, recording=recording)
    return run
