"""The fastest setting at which a controller completes a pattern: by bisection on a rate parameter, or over a list.

Used for the frequency-split baseline (``bisect: true``): its point rate is
searched between the slowest rate that fits the time limit and the
configured one. Each candidate is a full run of the shared simulator;
completion need not be monotone in the rate, so the answer is the fastest
completing rate the bisection found, with its history.
"""

from __future__ import annotations

import dataclasses
import logging
import time

import numpy as np

from .controllers import make
from .simulate import simulate

log = logging.getLogger(__name__)
SETTLE_S = 2.0  # after the open-loop command ends, the slow stage settles within this long (4 Hz servo)


def fastest_completing(spec, points, reference, cfg, resources, hi: float, rel_tol: float = 0.02, max_runs: int = 14):
    """Bisect the ``rate`` of controller ``spec`` between J / (0.9 T_limit) and ``hi``.

    Returns
    -------
    (float | None, list[dict])
        The fastest completing rate found (None if even the slowest fails) and
        every candidate tried: rate, complete, machining time.
    """
    J = len(points)
    lo = J / (0.9 * cfg.simulation.time_limit_s)
    history = []

    def completes(rate: float) -> bool:
        t0 = time.perf_counter()
        params = dataclasses.replace(spec.params, rate=rate, bisect=False)
        limit = min(cfg.simulation.time_limit_s, J / rate + SETTLE_S)  # nothing changes once the command ends
        short = dataclasses.replace(cfg, simulation=dataclasses.replace(cfg.simulation, time_limit_s=limit))
        run = simulate(make(spec.name, spec.kind, params, short, resources), points, reference, short)
        done = len(run.machined["j"]) == J
        history.append({"rate": rate, "complete": done, "machining_time_s": float(run.machined["t"][-1]) if len(run.machined["t"]) else None})
        log.info(
            "rate search, run %d (at most %d): %.4g points/s %s (%.1f s)", len(history), max_runs, rate,
            "completes" if done else f"stops after point {len(run.machined['j'])} of {J}", time.perf_counter() - t0,
        )  # fmt: skip
        return done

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


def fastest_setting(cls, candidates, problem, cfg, resources):
    """The candidate Params of controller class ``cls`` that machines ``problem`` fastest within every limit.

    Each candidate is a closed-loop run of the shared simulator, cut off at
    the best machining time found so far (it could not win); a run counts if
    it machines every point with no excess over the limits on the T_f grid.
    Returns (the best Params, or the one that machined most if none counts;
    the search record: every candidate's parameters, completion, time).
    """
    best, best_time, record = None, cfg.simulation.time_limit_s, []
    most = (-1, candidates[0])
    for params in candidates:
        short = dataclasses.replace(cfg, simulation=dataclasses.replace(cfg.simulation, time_limit_s=best_time))
        run = simulate(cls("tuning", params, short, resources), problem.points, problem.reference, short)
        done = len(run.machined["j"]) == len(problem.points)
        within = all(run.steps[f"excess_{q}_tf"].max() <= 0 for q in ("pos", "vel", "acc"))
        t = float(run.machined["t"][-1]) if len(run.machined["t"]) else None
        record.append({**dataclasses.asdict(params), "complete": done, "within_limits": within, "machining_time_s": t})
        if done and within and t < best_time:
            best, best_time = params, t
        most = max(most, (len(run.machined["j"]), params), key=lambda m: m[0])
    return (best if best is not None else most[1]), {"completes": best is not None, "machining_time_s": best_time, "history": record}
