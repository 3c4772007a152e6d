"""Baseline: frequency separation (Staroselsky & Stelson, ACC 1988; the paper's ref. [9]).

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
the run completes (see :mod:`dualstage.tuning`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .base import STATUS_OPEN_LOOP, Controller, Decision, Observation, Problem, register


@dataclass(frozen=True)
class Params:
    rate: float = 0.0  # points per second; 0 = 1/T_f, the full machining rate
    cutoff_hz: float = 0.5  # low-pass cut-off [Hz]
    order: int = 2  # Butterworth order
    zero_phase: bool = True  # filter forwards and backwards (the pattern is known in advance)
    bisect: bool = False  # search the fastest completing rate up to `rate` (dualstage.tuning)

    def __post_init__(self):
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


def slow_command(points: np.ndarray, start: np.ndarray, rate: float, params: Params, cfg) -> np.ndarray:
    """The slow-stage command at t_k = k T_s for the whole run, shape (steps, 2), from rest at ``start``."""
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
    Ts = cfg.timing.Ts
    steps = int(np.ceil(t_points[-1] / Ts)) + 2
    t_k = np.arange(steps) * Ts
    v = np.column_stack([np.interp(t_k, t_points, low[:, a]) for a in range(2)])
    lo, hi = cfg.reference_range
    v = np.clip(v, lo, hi)
    return saturate(v, start, cfg.limits.velocity, cfg.limits.acceleration, Ts)


def saturate(v: np.ndarray, start: np.ndarray, vel: tuple, acc: tuple, Ts: float) -> np.ndarray:
    """Limit the command's rate of change to ``vel`` and its second difference to ``acc`` (sequentially)."""
    out = np.empty_like(v)
    prev, rate = start.astype(float), np.zeros(v.shape[1])
    for k in range(len(v)):
        want = (v[k] - prev) / Ts
        want = np.clip(want, vel[0], vel[1])
        rate = np.clip(want, rate + acc[0] * Ts, rate + acc[1] * Ts)
        prev = prev + rate * Ts
        out[k] = prev
    return out


@register
class FrequencySplit(Controller):
    kind = "freqsplit"
    Params = Params

    def reset(self, problem: Problem) -> None:
        self.rate = point_rate(self.params, self.cfg)
        self.commands = slow_command(problem.points, problem.x0[:, 0], self.rate, self.params, self.cfg)

    def step(self, obs: Observation) -> Decision:
        return Decision(command=self.commands[min(obs.k, len(self.commands) - 1)].copy(), status=STATUS_OPEN_LOOP)
