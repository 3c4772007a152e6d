"""Slow- and fast-stage models of one axis, eqs. (8)-(9), and their exact discretisation.

The paper gives no matrices. The default slow stage is a closed-loop
second-order servo with unit DC gain,

    G(s) = w_n^2 / (s^2 + 2 zeta w_n s + w_n^2),

state x = (y, dy/dt), input the position command u, outputs
z = (y, dy/dt, d2y/dt2). The acceleration has a direct feedthrough
(D = [0, 0, w_n^2]): a step in the command is a step in acceleration, which is
what makes the acceleration limit bite. Any other stable model of relative
degree >= 2 (a transfer function, zeros-poles-gain or state space, checked and
realised by :mod:`dualstage.realization`) gets the same three outputs from its
state-space derivatives. The fast stage is a first-order lag (overdamped, no
overshoot) that tracks r - y_s.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import TYPE_CHECKING, NamedTuple

import numpy as np
import scipy.linalg

from . import realization
from .config import FastStage, SlowModel, SlowStage
from .errors import InputError

if TYPE_CHECKING:
    import control

OUTPUTS = ("position", "velocity", "acceleration")
FAR_ZERO = 1e8  # a computed zero this many times farther out than every pole is one at infinity (rounding)
REAL_POLE_TOL = 1e-9  # a pole with |Im p| below this fraction of |p| is real (eigenvalues of a real matrix, rounded)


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


class Stage(NamedTuple):
    """A continuous-time stage as numpy matrices, dx/dt = A x + B u, z = C x + D u.

    What a run needs of a stage. python-control's import (about a second a process, with
    scipy.signal and matplotlib) is paid only by :func:`slow_stage` and :func:`fast_stage`, the same
    models as ``control.StateSpace`` objects, not by every job of a sweep.
    """

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray

    @property
    def nstates(self) -> int:
        return self.A.shape[0]


def slow_model(params: SlowModel) -> Stage:
    """The slow stage of one axis, outputs z = (y, dy/dt, d2y/dt2): C_z = (C, CA, CA^2), D_z = (0, 0, CAB)."""
    r = position_model(params)
    C, D = realization.derivative_outputs(r)
    return Stage(r.A, r.B, C, D)


def slow_stage(params: SlowModel) -> control.StateSpace:
    """Continuous-time slow-stage servo of one axis, outputs (position, velocity, acceleration).

    Parameters
    ----------
    params
        The second-order servo (natural frequency [Hz], damping ratio) or any
        checked model (``plant.slow`` / ``plant.slow_y`` of the configuration).

    Returns
    -------
    control.StateSpace
        :func:`slow_model` with its signals named: one input (position command),
        three outputs z = (y, dy/dt, d2y/dt2). The second-order servo has state
        (y, dy/dt).
    """
    import control

    m = slow_model(params)
    states = ["y", "ydot"] if isinstance(params, SlowStage) else [f"x{i}" for i in range(m.nstates)]
    return control.ss(m.A, m.B, m.C, m.D, inputs=["u"], outputs=list(OUTPUTS), states=states)


def position_model(params: SlowModel) -> realization.Realisation:
    """The model from command to position, y = C x + D u (numpy matrices), in coordinates whose first state is y.

    The simulator, the controllers and the run tables read an axis's position
    as its state 0; a configured realisation is first balanced (every state
    as controllable as observable: the admissible set's LPs see states of
    comparable scale, where a companion form's span decades) and then brought
    to C = e_1 by x' = T x, T = [C; an orthonormal basis of C's null space]
    (invertible as C != 0), which leaves the transfer function unchanged.
    """
    if isinstance(params, SlowStage):
        return realization.second_order(params.natural_frequency_hz, params.damping)
    if params.realised:
        return realization.Realisation(*(np.array(m, dtype=float) for m in (params.A, params.B, params.C, params.D)))
    A, B, C, D = balanced_realisation(*(np.array(m, dtype=float) for m in (params.A, params.B, params.C, params.D)))
    T = np.vstack([C, scipy.linalg.null_space(C).T])
    A = np.linalg.solve(T.T, (T @ A).T).T  # T A T^-1
    C = np.zeros_like(C)
    C[0, 0] = 1.0
    return realization.Realisation(A, T @ B, C, D)


def balanced_realisation(A, B, C, D):
    """The internally balanced realisation (equal, diagonal Gramians) of a stable minimal model."""
    Wc = scipy.linalg.solve_continuous_lyapunov(A, -B @ B.T)
    Wo = scipy.linalg.solve_continuous_lyapunov(A.T, -C.T @ C)
    Lc = np.linalg.cholesky((Wc + Wc.T) / 2)
    Lo = np.linalg.cholesky((Wo + Wo.T) / 2)
    U, hsv, Vt = np.linalg.svd(Lo.T @ Lc)
    T = (U / np.sqrt(hsv)).T @ Lo.T
    Ti = Lc @ Vt.T / np.sqrt(hsv)
    return T @ A @ Ti, T @ B, C @ Ti, D


def axis_models(cfg) -> tuple[SlowModel, SlowModel]:
    """The slow-stage models of the x and y axes (``plant.slow``, ``plant.slow_y``)."""
    return cfg.plant.slow_axis(0), cfg.plant.slow_axis(1)


def axes_differ(cfg) -> bool:
    """Whether the two axes have different slow-stage models (then each has its own admissible set)."""
    x, y = axis_models(cfg)
    return x != y


def state_dims(cfg) -> tuple[int, int]:
    """The state dimension of each axis's slow stage."""
    return tuple(position_model(m).A.shape[0] for m in axis_models(cfg))


def padded(states: list[np.ndarray]) -> np.ndarray:
    """The states of both axes as one array (2, n), n the larger order: axis a's state in row a, zero after its own.

    Axes of different order keep one array shape everywhere (observations, the
    simulator, the compiled planning kernels); the padding entries are never
    read as state, and models padded with zero columns (:func:`pad_columns`)
    ignore them.
    """
    n = max(len(s) for s in states)
    out = np.zeros((len(states), n))
    for a, s in enumerate(states):
        out[a, : len(s)] = s
    return out


def pad_columns(M: np.ndarray, n: int) -> np.ndarray:
    """M (..., k) with zero columns appended up to n (a map over an axis's state, applied to a padded state)."""
    return np.concatenate([M, np.zeros(M.shape[:-1] + (n - M.shape[-1],))], axis=-1)


def perturbed(params: SlowModel, natural_frequency: float, damping: float) -> SlowModel:
    """The model with relative errors in its natural frequency and damping (model mismatch), mode by mode.

    For the second-order servo, w_n and zeta are scaled. Any other model is
    perturbed the same way per mode, the usual reading of "the stage is 10 %
    stiffer and 20 % less damped than modelled": each complex pole pair's
    natural frequency |p| is scaled by (1 + natural_frequency) and its damping
    ratio -Re p / |p| by (1 + damping); a real pole (a lag, no damping ratio)
    and every zero move with the frequency scaling only; the gain is set again
    for unit DC gain (the position still settles at the command). Without a
    damping error this is the time scaling G(s / (1 + e)); for a second-order
    model written in another form it is exactly the servo's scaling.
    """
    if isinstance(params, SlowStage):
        return SlowStage(params.natural_frequency_hz * (1.0 + natural_frequency), params.damping * (1.0 + damping))
    if natural_frequency == 0.0 and damping == 0.0:
        return params
    r = position_model(params)
    k = 1.0 + natural_frequency
    nominal_poles = np.linalg.eigvals(r.A)
    poles = np.concatenate([_mode_perturbed(p, k, 1.0 + damping) for p in nominal_poles if p.imag >= 0.0])
    import control  # only for a model of higher order with a mismatch

    zeros = np.asarray(control.ss(r.A, r.B, r.C, r.D).zeros())
    zeros = zeros[np.abs(zeros) < FAR_ZERO * np.abs(nominal_poles).max()] * k  # the solver's zeros at infinity dropped
    num, den = np.atleast_1d(np.poly(zeros)).real, np.poly(poles).real
    A, B, C, D = realization.companion(num * den[-1] / num[-1], den)  # DC gain num(0) / den(0) = 1
    A, B, C = realization.balanced(A, B, C)
    # In the nominal model's coordinates, so that a state means the same to the controller and to the
    # simulated plant: x_nominal = O_nominal^-1 O x, O = (C, CA, ..., CA^(n-1)), which equates the output
    # and its first n - 1 derivatives (their free parts); the rows scaled alike on both sides.
    O_nom, O = _observability(r.A, r.C), _observability(A, C)
    scale = np.linalg.norm(O_nom, axis=1, keepdims=True)
    T = np.linalg.solve(O_nom / scale, O / scale)
    A, B = np.linalg.solve(T.T, (T @ A).T).T, T @ B
    matrix = lambda m: tuple(tuple(float(v) for v in row) for row in m)  # noqa: E731
    return dataclasses.replace(params, A=matrix(A), B=matrix(B), C=matrix(r.C), D=matrix(r.D), realised=True)


def _observability(A: np.ndarray, C: np.ndarray) -> np.ndarray:
    rows = [C[0]]
    for _ in range(A.shape[0] - 1):
        rows.append(rows[-1] @ A)
    return np.array(rows)


def _mode_perturbed(pole: complex, frequency: float, damping: float) -> np.ndarray:
    """The pole (a real one) or the pole pair (pole in the upper half plane) with w scaled and zeta scaled."""
    w = abs(pole)
    if pole.imag <= REAL_POLE_TOL * w:
        return np.array([pole.real * frequency])
    zeta = -pole.real / w * damping
    w *= frequency
    root = np.sqrt(complex(1.0 - zeta**2))  # imaginary past critical damping: two real poles
    return np.array([w * (-zeta + 1j * root), w * (-zeta - 1j * root)])


def fast_model(params: FastStage) -> Stage:
    """The fast stage of one axis: a first-order lag from r - y_s to y_f."""
    tau = params.time_constant_s
    return Stage(np.array([[-1.0 / tau]]), np.array([[1.0 / tau]]), np.array([[1.0]]), np.array([[0.0]]))


def fast_stage(params: FastStage) -> control.StateSpace:
    """:func:`fast_model` as a ``control.StateSpace``, input e = r - y_s, output y_f."""
    import control

    return control.ss(*fast_model(params), inputs=["e"], outputs=["y_f"])


def discretize(sys, dt: float) -> DiscreteModel:
    """Exact zero-order-hold discretisation at period ``dt`` of a :class:`Stage` or a ``control.StateSpace``:
    exp([[A, B], [0, 0]] dt) = [[A_d, B_d], [0, I]], the matrix exponential python-control's c2d takes too."""
    A, B = np.asarray(sys.A, dtype=float), np.asarray(sys.B, dtype=float)
    n, m = B.shape
    block = np.zeros((n + m, n + m))
    block[:n, :n], block[:n, n:] = A, B
    E = scipy.linalg.expm(block * dt)
    return DiscreteModel(A=E[:n, :n], B=E[:n, n:], C=np.asarray(sys.C, dtype=float), D=np.asarray(sys.D, dtype=float), dt=float(dt))


def dc_gain(sys: control.StateSpace) -> np.ndarray:
    """Steady-state output per unit constant input, (C (-A)^-1 B + D)."""
    import control

    return np.asarray(control.dcgain(sys), dtype=float).reshape(-1)


def rest_state(position: float, params: SlowModel | None = None) -> np.ndarray:
    """State of a slow-stage axis at rest at ``position``: the steady state for the constant command ``position``.

    Without ``params``, the default second-order servo's: (y, dy/dt) = (position, 0).
    """
    if params is None or isinstance(params, SlowStage):  # exactly, not through a solve
        return np.array([position, 0.0])
    return realization.rest_state(position_model(params), position)


def as_matrices(sys: Stage | control.StateSpace) -> dict[str, list]:
    """The state-space matrices as nested lists (for run.json and artifacts)."""
    return {k: np.asarray(getattr(sys, k), dtype=float).tolist() for k in ("A", "B", "C", "D")}


def state_noise(params: SlowModel, position: float, velocity: float, key: str) -> np.ndarray:
    """Standard deviations (or bounds) of the measurement errors of each state of an axis.

    The second-order servo's state is (y, dy/dt): both are measured. Any other
    model's state is (y, coordinates without a physical meaning): the position
    is measured, and a velocity error (``key``) has no state to act on.
    """
    if isinstance(params, SlowStage):
        return np.array([position, velocity])
    if velocity != 0.0:
        raise InputError(f"config key '{key}': a velocity measurement error is defined for the second-order slow stage only (got {velocity})")
    out = np.zeros(position_model(params).A.shape[0])
    out[0] = position
    return out
