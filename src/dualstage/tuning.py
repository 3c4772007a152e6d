"""The fastest setting at which a controller completes a pattern: by bisection on a rate parameter, or over a list.

Used by the frequency split's pre-run searches (:meth:`Controller.tune
<dualstage.controllers.base.Controller.tune>`): ``bisect: true`` searches its
point rate between the slowest rate that fits the time limit and the
configured one; ``freqsplit_tuned`` tries a list of settings. Each candidate
is a full run of the shared experiment (:func:`dualstage.experiment.run`),
cut off when it can no longer matter; completion need not be monotone in the
rate, so the answer is the fastest completing rate the bisection found, with
its history.
"""

from __future__ import annotations

import dataclasses
import logging
import time
from typing import Any

import numpy as np

from .config import Config, ControllerSpec

log = logging.getLogger(__name__)
SETTLE_S = 2.0  # after the open-loop command ends, the slow stage settles within this long (4 Hz servo)
TRIAL = "tuning"  # the name a trial run goes by


def trial(cfg: Config, problem, kind: str, params, resources, time_limit_s: float) -> dict[str, Any]:
    """The metrics of one closed-loop trial of controller ``kind`` with ``params``, cut off at ``time_limit_s``."""
    from .experiment import run

    short = dataclasses.replace(cfg, simulation=dataclasses.replace(cfg.simulation, time_limit_s=time_limit_s))
    spec = ControllerSpec(TRIAL, kind, params)
    return run(short, problem.points, spec, source=TRIAL, reference=problem.reference, resources=resources).metrics


def _time(m: dict[str, Any]) -> float | None:
    return m["machining_time_s"] if m["n_machined"] else None


def fastest_completing(kind: str, params, problem, cfg: Config, resources, hi: float, rel_tol: float = 0.02, max_runs: int = 14):
    """Bisect the ``rate`` of controller ``kind`` with ``params`` between J / (0.9 T_limit) and ``hi``.

    Returns
    -------
    (float | None, list[dict])
        The fastest completing rate found (None if even the slowest fails) and
        every candidate tried: rate, complete, machining time.
    """
    J = len(problem.points)
    lo = J / (0.9 * cfg.simulation.time_limit_s)
    history = []

    def completes(rate: float) -> bool:
        t0 = time.perf_counter()
        limit = min(cfg.simulation.time_limit_s, J / rate + SETTLE_S)  # nothing changes once the command ends
        m = trial(cfg, problem, kind, dataclasses.replace(params, rate=rate, bisect=False), resources, limit)
        history.append({"rate": rate, "complete": m["complete"], "machining_time_s": _time(m)})
        log.info(
            "rate search, run %d (at most %d): %.4g points/s %s (%.1f s)", len(history), max_runs, rate,
            "completes" if m["complete"] else f"stops after point {m['n_machined']} of {J}", time.perf_counter() - t0,
        )  # fmt: skip
        return m["complete"]

    if completes(hi):
        return hi, history
    if not completes(lo):
        return None, history
    while hi / lo > 1 + rel_tol and len(history) < max_runs:
        mid = float(np.sqrt(lo * hi))  # rates span decades: bisect in log
        if completes(mid):
            lo = mid
        else:
            hi = mid
    return lo, history


def fastest_setting(kind: str, candidates, problem, cfg: Config, resources):
    """The candidate Params of controller ``kind`` that machines ``problem`` fastest within every limit.

    Each candidate is a closed-loop run, cut off at the best machining time
    found so far (it could not win); a run counts if it machines every point
    with no excess over the limits on the T_f grid. Returns (the best Params,
    or the one that machined most if none counts; the search record: every
    candidate's parameters, completion, time).
    """
    best, best_time, record = None, cfg.simulation.time_limit_s, []
    most = (-1, candidates[0])
    for params in candidates:
        m = trial(cfg, problem, kind, params, resources, best_time)
        within = all(v <= 0 for v in m["max_excess_tf"].values())
        t = _time(m)
        record.append({**dataclasses.asdict(params), "complete": m["complete"], "within_limits": within, "machining_time_s": t})
        if m["complete"] and within and t < best_time:
            best, best_time = params, t
        most = max(most, (m["n_machined"], params), key=lambda c: c[0])
    return (best if best is not None else most[1]), {"completes": best is not None, "machining_time_s": best_time, "history": record}
