"""Baseline: frequency separation (Staroselsky & Stelson, ACC 1988; the paper's ref. [9]), plain and tuned.

The pattern is time-parametrised at a point rate (the target r(t) = c_j for
t in [j, j + 1) / rate; at most one point per T_f), the slow stage takes its
low-frequency part (a Butterworth low-pass, zero-phase since the pattern is
known in advance), and the slow stage's limits are imposed afterwards, by
saturating the sampled command: position to V', then its rate of change to
v_max and its second difference to a_max. The fast stage takes the
remainder, and (the shared machining rule) can machine a point only when it
is within stroke. Open loop: nothing here checks that the stroke is kept, so
at a high point rate the slow stage falls behind and the machine can get
stuck on a point it has passed. ``bisect`` searches the fastest rate at which
the run completes, before the run (:meth:`FrequencySplit.tune`, by
:func:`dualstage.tuning.fastest_completing`).

``pause`` (beyond the paper's baseline, what a practitioner would add): the
point clock that runs the time parametrisation stops while the next point to
machine is out of the stroke of the measured slow-stage position, and the
slow stage is sent to that point meanwhile, so no point is stranded.

``freqsplit_tuned`` (our strengthening): the pausing split with its cut-off,
order and point rate tuned per pattern, by closed-loop runs before the real
one (its :meth:`~TunedFrequencySplit.tune`, by
:func:`dualstage.tuning.fastest_setting`), with the saturation derated
(the servo overshoots a saturated command): the fastest completing setting
that keeps every limit on the T_f grid.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any

import numpy as np

from .base import STATUS_OPEN_LOOP, Controller, Decision, Observation, Problem, register


@dataclass(frozen=True)
class Params:
    rate: float = 0.0  # points per second; 0 = 1/T_f, the full machining rate
    cutoff_hz: float = 0.5  # low-pass cut-off [Hz]
    order: int = 2  # Butterworth order
    zero_phase: bool = True  # filter forwards and backwards (the pattern is known in advance)
    bisect: bool = False  # search the fastest completing rate up to `rate` (dualstage.tuning)
    pause: bool = False  # the point clock stops while the next point is out of stroke
    derate: float = 1.0  # the saturation allows this fraction of v_max and a_max (the servo overshoots its command)

    def __post_init__(self):
        if not 0 < self.derate <= 1:
            raise ValueError(f"derate: must be in (0, 1] (got {self.derate})")
        if not self.rate >= 0:
            raise ValueError(f"rate: must be >= 0 points/s (got {self.rate})")
        if not self.cutoff_hz > 0:
            raise ValueError(f"cutoff_hz: must be > 0 (got {self.cutoff_hz})")
        if not (isinstance(self.order, int) and 1 <= self.order <= 8):
            raise ValueError(f"order: must be an integer in [1, 8] (got {self.order!r})")


def point_rate(params: Params, cfg) -> float:
    """The point rate [points/s]: the parameter, or the full machining rate 1/T_f; never above it."""
    full = 1.0 / cfg.timing.Tf
    return full if params.rate == 0 else min(params.rate, full)


def filtered_path(points: np.ndarray, rate: float, params: Params) -> tuple[np.ndarray, np.ndarray]:
    """(t_j, low-pass filtered points) of the pattern time-parametrised at ``rate``."""
    from scipy import signal

    J = len(points)
    t_points = np.arange(J) / rate
    nyquist = rate / 2
    sos = signal.butter(params.order, min(params.cutoff_hz, 0.99 * nyquist), fs=rate, output="sos")
    if params.zero_phase and J > 3 * (2 * len(sos) + 1):
        low = signal.sosfiltfilt(sos, points, axis=0)
    else:  # causal, starting at rest at the first point
        zi = signal.sosfilt_zi(sos)[:, None, :] * points[0][None, :, None]
        low = signal.sosfilt(sos, points, axis=0, zi=np.moveaxis(zi, 2, 1))[0]
    return t_points, low


class Saturator:
    """The command's rate of change limited to ``vel``, its second difference to ``acc``, one T_s at a time."""

    def __init__(self, start: np.ndarray, vel: tuple, acc: tuple, Ts: float):
        self.prev, self.rate = np.asarray(start, dtype=float).copy(), np.zeros(len(start))
        self.vel, self.acc, self.Ts = vel, acc, Ts

    def __call__(self, target: np.ndarray) -> np.ndarray:
        want = np.clip((target - self.prev) / self.Ts, self.vel[0], self.vel[1])
        self.rate = np.clip(want, self.rate + self.acc[0] * self.Ts, self.rate + self.acc[1] * self.Ts)
        self.prev = self.prev + self.rate * self.Ts
        return self.prev


def saturate(v: np.ndarray, start: np.ndarray, vel: tuple, acc: tuple, Ts: float) -> np.ndarray:
    """Limit the command's rate of change to ``vel`` and its second difference to ``acc`` (sequentially)."""
    sat = Saturator(start, vel, acc, Ts)
    return np.array([sat(target) for target in v])


@register
class FrequencySplit(Controller):
    kind = "freqsplit"
    Params = Params

    def tune(self, problem: Problem) -> dict[str, Any] | None:
        """With ``bisect``: the fastest completing point rate up to the configured one becomes the rate."""
        if not self.params.bisect:
            return None
        from ..tuning import fastest_completing

        best, history = fastest_completing(self.kind, self.params, problem, self.cfg, self.resources, point_rate(self.params, self.cfg))
        rate = best if best is not None else history[-1]["rate"]
        self.params = dataclasses.replace(self.params, rate=rate, bisect=False)
        return {"parameter": "rate", "value": rate, "completes": best is not None, "history": history}

    def reset(self, problem: Problem) -> None:
        self.rate = point_rate(self.params, self.cfg)
        self.points = problem.points
        self.t_points, self.low = filtered_path(problem.points, self.rate, self.params)
        lim, d = self.cfg.limits, self.params.derate
        self.sat = Saturator(problem.x0[:, 0], tuple(d * v for v in lim.velocity), tuple(d * a for a in lim.acceleration), self.cfg.timing.Ts)
        self.clock = 0.0  # where the time parametrisation is [s]

    def step(self, obs: Observation) -> Decision:
        if self.params.pause and self._waiting(obs):  # the clock stops; the stage fetches the next point
            target = self.points[obs.j]
        else:
            self.clock += self.cfg.timing.Ts if obs.k > 0 else 0.0
            target = np.array([np.interp(self.clock, self.t_points, self.low[:, a]) for a in range(2)])
        return Decision(command=self.sat(np.clip(target, *self.cfg.reference_range)).copy(), status=STATUS_OPEN_LOOP)

    def _waiting(self, obs: Observation) -> bool:
        """Whether the next point to machine is out of the stroke of the measured slow-stage position."""
        if obs.j >= len(self.points):
            return False
        return bool(np.any(np.abs(self.points[obs.j] - obs.x[:, 0]) > self.cfg.stroke.delta))


@dataclass(frozen=True)
class TunedParams:
    cutoffs_hz: tuple = (0.5, 1.0, 2.0)  # low-pass cut-offs tried [Hz]
    orders: tuple = (2,)  # Butterworth orders tried
    rates: int = 4  # point rates tried, log-spaced from J / (0.9 time_limit_s) to 1/T_f
    derates: tuple = (0.9, 0.75)  # saturation deratings tried
    pause: bool = True  # tune the pausing variant

    def __post_init__(self):
        if not (self.cutoffs_hz and all(c > 0 for c in self.cutoffs_hz)):
            raise ValueError(f"cutoffs_hz: must be a non-empty list of values > 0 (got {self.cutoffs_hz!r})")
        if not (self.orders and all(isinstance(o, int) and 1 <= o <= 8 for o in self.orders)):
            raise ValueError(f"orders: must be a non-empty list of integers in [1, 8] (got {self.orders!r})")
        if not (self.derates and all(0 < d <= 1 for d in self.derates)):
            raise ValueError(f"derates: must be a non-empty list of values in (0, 1] (got {self.derates!r})")
        if not (isinstance(self.rates, int) and self.rates >= 2):
            raise ValueError(f"rates: must be an integer >= 2 (got {self.rates!r})")


@register
class TunedFrequencySplit(Controller):
    """The pausing frequency split, tuned per pattern before the run (our strengthening of the baseline)."""

    kind = "freqsplit_tuned"
    Params = TunedParams
    chosen: Params | None = None  # the setting tune() found

    def tune(self, problem: Problem) -> dict[str, Any]:
        """The fastest completing setting within every limit, over the configured grid (closed-loop trials)."""
        from ..tuning import fastest_setting

        p = self.params
        lo, hi = len(problem.points) / (0.9 * self.cfg.simulation.time_limit_s), 1.0 / self.cfg.timing.Tf
        candidates = [
            Params(rate=float(rate), cutoff_hz=float(c), order=int(o), pause=p.pause, derate=float(d))
            for d in sorted(p.derates, reverse=True) for rate in np.geomspace(hi, lo, p.rates) for c in p.cutoffs_hz for o in p.orders
        ]  # fmt: skip
        self.chosen, found = fastest_setting(FrequencySplit.kind, candidates, problem, self.cfg, self.resources)
        return {"parameter": "rate", "value": self.chosen.rate, "setting": dataclasses.asdict(self.chosen), **found}

    def reset(self, problem: Problem) -> None:
        if self.chosen is None:  # made without dualstage.experiment: search now, nothing to run without it
            self.tune(problem)
        self.inner = FrequencySplit(self.name, self.chosen, self.cfg, self.resources)
        self.inner.reset(problem)

    def step(self, obs: Observation) -> Decision:
        return self.inner.step(obs)
