"""Slow- and fast-stage models of one axis, eqs. (8)-(9), and their exact discretisation.

The paper gives no matrices. The slow stage is modelled as a closed-loop
second-order servo with unit DC gain,

    G(s) = w_n^2 / (s^2 + 2 zeta w_n s + w_n^2),

state x = (y, dy/dt), input the position command u, outputs
z = (y, dy/dt, d2y/dt2). The acceleration has a direct feedthrough
(D = [0, 0, w_n^2]): a step in the command is a step in acceleration, which is
what makes the acceleration limit bite. The fast stage is a first-order lag
(overdamped, no overshoot) that tracks r - y_s.
"""

from __future__ import annotations

from dataclasses import dataclass

import control
import numpy as np

from .config import FastStage, SlowStage

OUTPUTS = ("position", "velocity", "acceleration")


@dataclass(frozen=True)
class DiscreteModel:
    """x(t+1) = A x(t) + B v(t),  z(t) = C x(t) + D v(t), sampled at ``dt`` with a ZOH."""

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    dt: float

    @property
    def n(self) -> int:
        return self.A.shape[0]


def slow_stage(params: SlowStage) -> control.StateSpace:
    """Continuous-time slow-stage servo of one axis, outputs (position, velocity, acceleration).

    Parameters
    ----------
    params
        Natural frequency [Hz] and damping ratio of the closed-loop servo.

    Returns
    -------
    control.StateSpace
        State (y, dy/dt), one input (position command), three outputs.
    """
    wn = 2.0 * np.pi * params.natural_frequency_hz
    zeta = params.damping
    A = np.array([[0.0, 1.0], [-(wn**2), -2.0 * zeta * wn]])
    B = np.array([[0.0], [wn**2]])
    C = np.vstack([np.eye(2), A[1]])
    D = np.array([[0.0], [0.0], [wn**2]])
    return control.ss(A, B, C, D, inputs=["u"], outputs=list(OUTPUTS), states=["y", "ydot"])


def perturbed(params: SlowStage, natural_frequency: float, damping: float) -> SlowStage:
    """The servo with relative errors in its natural frequency and damping (model mismatch)."""
    return SlowStage(params.natural_frequency_hz * (1.0 + natural_frequency), params.damping * (1.0 + damping))


def fast_stage(params: FastStage) -> control.StateSpace:
    """Continuous-time fast stage of one axis: first-order lag from r - y_s to y_f."""
    tau = params.time_constant_s
    return control.ss([[-1.0 / tau]], [[1.0 / tau]], [[1.0]], [[0.0]], inputs=["e"], outputs=["y_f"])


def discretize(sys: control.StateSpace, dt: float) -> DiscreteModel:
    """Exact zero-order-hold discretisation (matrix exponential) at period ``dt``."""
    d = control.c2d(sys, dt, method="zoh")
    return DiscreteModel(
        A=np.asarray(d.A, dtype=float),
        B=np.asarray(d.B, dtype=float),
        C=np.asarray(d.C, dtype=float),
        D=np.asarray(d.D, dtype=float),
        dt=float(dt),
    )


def dc_gain(sys: control.StateSpace) -> np.ndarray:
    """Steady-state output per unit constant input, (C (-A)^-1 B + D)."""
    return np.asarray(control.dcgain(sys), dtype=float).reshape(-1)


def rest_state(position: float) -> np.ndarray:
    """State of a slow-stage axis at rest at ``position`` (unit DC gain)."""
    return np.array([position, 0.0])


def as_matrices(sys: control.StateSpace) -> dict[str, list]:
    """The state-space matrices as nested lists (for run.json and artifacts)."""
    return {k: np.asarray(getattr(sys, k), dtype=float).tolist() for k in ("A", "B", "C", "D")}
