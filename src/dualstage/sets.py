"""The ECG's constraint-admissible set P-tilde, eqs. (2)-(5) and (12)-(14).

Variables, in this order: the plant state x (n), the free register blocks
x-bar_1..x-bar_nbar (one per T_s, each held for N sub-steps of T_p) and the
constant rho. The command at sub-step k is v(k) = x-bar_(floor(k/N)+1) + rho
while the register lasts (k < nbar N) and rho afterwards. The constrained
output z = (y, dy/dt, d2y/dt2) must lie in Y at every sub-step:

    P-tilde = {theta : z(k; theta) in Y for all k >= 0, rho in V'}.

How the set is made finite (Gilbert-Tan, with a sound stopping test)
---------------------------------------------------------------------
The usual test -- stop at the first k where the rows of step k+1 are implied
by those of steps 0..k -- is a proof only for a time-invariant system: it
rests on the successor of a point of O_k being in O_k again. In the reduced
variables (x, x-bar_1..x-bar_nbar, rho) the system is *not* shift invariant:
a one-sub-step shift breaks the grouping of the register into blocks of N,
so redundancy at one sub-step says nothing about the next. After
n0 = nbar N sub-steps, however, the register is empty and what is left is
the time-invariant autonomous system xi = (x, rho), xi+ = [[A, B], [0, 1]] xi,
z = [C, D] xi. So the rows of sub-steps 0..n0-1 are all kept (they are the
exact block-structured constraints), and the tail is the reference-governor
set O_inf of xi with rho in V', built by the Gilbert-Tan recursion in the
three variables of xi. There the stopping test *is* a proof: if O_(k+1) = O_k
(every row of step k+1 is implied, checked by LP over all of xi, not only
reachable xi), then for xi in O_k its successor satisfies the rows 0..k of
O_(k+1) = O_k, hence xi is in O_(k+2), and by induction in O_inf. It
terminates because A is Schur, (C, A) observable and V' lies in int V.
Then P-tilde = {theta : rows of 0..n0-1, xi(n0; theta) in O_inf^xi}, with
``kstar = n0 + k_xi`` the last sub-step whose rows are needed.

Rows are scaled to unit norm (raw acceleration rows carry w_n^2, several
hundred) and redundant ones are removed (:func:`remove_redundant`).
"""

from __future__ import annotations

import contextlib
import hashlib
import itertools
import os
import sys
import json
import time
import zipfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import highspy
import numpy as np
import scipy.optimize
import scipy.sparse

from .config import Config
from .errors import InputError
from .io import atomic_file
from .plant import DiscreteModel, axes_differ, discretize, perturbed, slow_model, state_noise

REDUNDANCY_TOL = 1e-9  # a row is redundant if no point of the rest exceeds it by more (unit rows)
# the analytic centre's Newton method (remove_redundant's ray origin): it converges in under ten steps on the shipped sets
NEWTON_STEPS = 50
NEWTON_TOL = 1e-10  # the Newton decrement squared at which the centre is taken (twice the barrier's excess over its minimum)
NEWTON_INSIDE = 0.99  # a step goes at most this fraction of the way to the nearest row
NEWTON_ARMIJO = 0.25  # the backtracking's sufficient decrease
RAY_CHUNK = 512  # remove_redundant's rays per matrix product: (m, 512) arrays, 15 MB each at m = 3050
EIGEN_RTOL = 1e-12  # curvatures of the barrier this far below its largest are taken as flat (unbounded directions)
NEWTON_HALVINGS = 60  # a step this many times halved (by 1e-18) that still does not decrease the barrier: give up


@dataclass(frozen=True)
class AdmissibleSet:
    """P-tilde = {theta = (x, x-bar_1..x-bar_nbar, rho) : H theta <= h} and where it came from."""

    H: np.ndarray
    h: np.ndarray
    model: DiscreteModel  # the T_p prediction model (12); rows of C/D: position, velocity, acceleration
    z_lo: np.ndarray  # bounds of Y
    z_hi: np.ndarray
    z_lo_tight: np.ndarray  # bounds imposed at the T_p instants (Y shrunk by the inter-sample margin)
    z_hi_tight: np.ndarray
    rho_range: tuple[float, float]  # V'
    N: int
    nbar: int
    kstar: int
    rows_before: int
    rows_after: int
    timings: dict[str, float]
    params: dict[str, Any] = field(default_factory=dict)
    robust: np.ndarray | None = None  # the robust margins its bounds include (:func:`robust_margins`; zeros without the
    # robust option; None: not stated, as in an artifact from before they were stored: recomputed where needed)

    @property
    def n(self) -> int:
        return self.model.n

    @property
    def dim(self) -> int:
        return self.n + self.nbar + 1

    def contains(self, theta: np.ndarray, tol: float = 0.0) -> np.ndarray:
        """Whether the point(s) theta (..., dim) lie in the set, up to ``tol`` (unit rows)."""
        return np.all(np.asarray(theta) @ self.H.T <= self.h + tol, axis=-1)

    @property
    def signature(self) -> str:
        return params_signature(self.params)


# -- the prediction model and its outputs -----------------------------------------------------


def prediction_model(cfg: Config, axis: int = 0) -> DiscreteModel:
    """The slow stage of one axis (0: x, 1: y) sampled with a zero-order hold at T_p = T_s / N, eq. (12)."""
    return discretize(axis_stage(cfg, axis), cfg.timing.Tp)


def axis_stage(cfg: Config, axis: int = 0):
    """The continuous-time slow stage of one axis (``plant.slow``, or ``plant.slow_y`` for y)."""
    return slow_model(cfg.plant.slow_axis(axis))


def set_axes(cfg: Config) -> tuple[int, ...]:
    """The axes that need their own admissible set: (0,) when both axes share a model, else (0, 1)."""
    return (0, 1) if axes_differ(cfg) else (0,)


def constraint_points(cfg: Config) -> tuple[int, bool]:
    """(q, left_limits): Y is imposed at q points per T_p interval and, if ``left_limits``, also at the
    acceleration's left limit at each block end (the old command's), see :func:`constrained_outputs`."""
    if cfg.sets.intersample == "paper":
        return 1, False
    return cfg.sets.intersample_points, True


def uses_hull(cfg: Config, axis: int = 0) -> bool:
    """Whether the axis's constrained points are the vertices of :func:`hull_maps` (``hull``, a 2-state model)
    rather than q instants per T_p with the margins of :func:`intersample_margins` (``tightened``, or a
    higher-order model, whose output paths are not planar)."""
    return cfg.sets.intersample == "hull" and axis_stage(cfg, axis).nstates == 2


def offset_maps(cfg: Config, axis: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """Gx[s], Gv[s], s = 0..q, for a command v held over a T_p interval from t: s < q its constrained points, s = q its end.

    ``tightened`` (and ``paper``, q = 1): z(t + s T_p / q) = Gx[s] x(t) + Gv[s] v
    (exact). ``hull`` on a 2-state model: the vertices of :func:`hull_maps`
    (Gx[0] x + Gv[0] v = z(t), the s = q map the end z(t + T_p)) for the
    velocity and the acceleration; the position at the T_p instant only
    (its inner vertices are copies of it, which :func:`normalise` drops),
    with the chord margin of :func:`intersample_margins`: its vertex rows
    would be many, and all but never active. At a block end (s = q) only
    the acceleration needs its left limit: the position and the velocity
    there are the next interval's first values (copies again).
    """
    G = vertex_maps(cfg, axis)
    if uses_hull(cfg, axis):
        G[1:-1, 0] = G[0, 0]
        G[-1, :2] = G[0, :2]  # position and velocity are continuous: at a block end only the acceleration has a left limit
    n = G.shape[2] - 1
    return G[:, :, :n], G[:, :, n]


def box_maps(cfg: Config, axis: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """Like :func:`offset_maps` at the :func:`box_points` points, with the position's own vertices (where the stroke
    boxes hold, :func:`inner_positions`)."""
    G = vertex_maps(cfg, axis, box_points(cfg))
    n = G.shape[2] - 1
    return G[:, :, :n], G[:, :, n]


HULL_BOX_POINTS = 2  # the T_p instant and one tangent vertex: the position's hull over T_p, already exact


def box_points(cfg: Config) -> int:
    """The stroke boxes' points per T_p interval: the set's q constrained points (``tightened``: their chord bound
    falls with q), or with ``hull`` the position path's own hull over T_p (:data:`HULL_BOX_POINTS`; more vertices
    gave the same machining times on the shipped patterns, docs/beyond-the-paper.md)."""
    return HULL_BOX_POINTS if cfg.sets.intersample == "hull" else constraint_points(cfg)[0]


def vertex_maps(cfg: Config, axis: int = 0, q: int | None = None) -> np.ndarray:
    """[G_s], s = 0..q: every output at the q evenly spaced points and the end (``tightened``, ``paper``), or
    the :func:`hull_maps` vertices (``hull``, 2-state model); shape (q + 1, p, n + 1)."""
    q = constraint_points(cfg)[0] if q is None else q
    sys = axis_stage(cfg, axis)
    if uses_hull(cfg, axis):
        return hull_maps(sys, cfg.timing.Tp, q - 1)
    return np.array([output_map(sys, s * cfg.timing.Tp / q) for s in range(q + 1)])


def inner_positions(X: np.ndarray, E: np.ndarray, maps) -> list[np.ndarray]:
    """The position rows (over the set's variables) at the points s = 1..len - 2 of ``maps`` (:func:`box_maps`) inside
    one T_p interval with state X theta and command E theta: where the stroke boxes hold besides the T_p instants."""
    Gx, Gv = maps
    return [Gx[s][0] @ X + Gv[s][0] * E[0] for s in range(1, len(Gx) - 1)]


def box_chord_bound(cfg: Config) -> float:
    """How far the position can stray beyond the range of its values at the stroke boxes' points of a T_p interval.

    0 where every axis uses the hull (the position path lies in the convex
    hull of its values at the vertices, :func:`hull_maps`); else
    :func:`chord_bound` over T_p / :func:`box_points`.
    """
    if all(uses_hull(cfg, axis) for axis in set_axes(cfg)):
        return 0.0
    return chord_bound(cfg, box_points(cfg))


def chord_bound(cfg: Config, q: int) -> float:
    """a (T_p / q)^2 / 8: the largest distance of a C^2 path with |acceleration| <= a (the largest Y allows; the
    hull keeps it so between the instants too) from its chord over T_p / q."""
    a = max(-cfg.limits.acceleration[0], cfg.limits.acceleration[1])
    return a * (cfg.timing.Tp / q) ** 2 / 8


def constrained_outputs(X: np.ndarray, E: np.ndarray, maps, block_end: bool) -> list[np.ndarray]:
    """The output maps (over the set's variables) constrained in one T_p interval with state X theta, command E theta.

    z at the q points s T_p / q, s = 0..q-1, of the interval; at a block end
    also z at its end under this interval's command (s = q): the position
    and velocity are continuous there, but the acceleration's left limit
    (old command) differs from the next interval's first value (new command),
    and only with both constrained does every sub-interval have both of its
    end values in Y (the premise of the inter-sample margin).
    """
    Gx, Gv = maps
    last = len(Gx) if block_end else len(Gx) - 1
    return [Gx[s] @ X + Gv[s][:, None] @ E for s in range(last)]


def register_constraint_outputs(model: DiscreteModel, maps, N: int, nbar: int, left_limits: bool) -> np.ndarray:
    """The constrained output maps of the register's sub-steps 0..nbar N - 1 (:func:`constrained_outputs`); shape (count, p, dim)."""
    A, B = model.A, model.B
    n, dim = model.n, model.n + nbar + 1
    X = np.hstack([np.eye(n), np.zeros((n, nbar + 1))])
    out = []
    for k in range(nbar * N):
        E = np.zeros((1, dim))
        E[0, -1] = 1.0
        E[0, n + k // N] = 1.0
        out += constrained_outputs(X, E, maps, left_limits and k % N == N - 1)
        X = A @ X + B @ E
    return np.array(out).reshape(-1, model.C.shape[0], dim)


def tail_map(model: DiscreteModel, N: int, nbar: int) -> np.ndarray:
    """The map theta -> xi = (x(nbar N), rho) at the moment the register runs out."""
    A, B = model.A, model.B
    n, dim = model.n, model.n + nbar + 1
    X = np.hstack([np.eye(n), np.zeros((n, nbar + 1))])
    for k in range(nbar * N):
        E = np.zeros((1, dim))
        E[0, -1] = 1.0
        E[0, n + k // N] = 1.0
        X = A @ X + B @ E
    rho = np.zeros((1, dim))
    rho[0, -1] = 1.0
    return np.vstack([X, rho])


# -- inter-sample excursion -------------------------------------------------------------------

MODAL_COND = 1e6  # a modal basis worse conditioned than this is a repeated pole (the modal bound needs A diagonalisable)
INTERSAMPLE_GRID = 8  # points per sub-interval of the admitted-states bound (its remainder falls as 1/grid^2)


class UnboundedPolytope(RuntimeError):
    """The local polytope of :func:`admissible_vertices` is unbounded (a model of order > 4 has more states than its rows pin)."""


def intersample_margins(cfg: Config, axis: int = 0, nbar: int | None = None, samples: int = 400) -> tuple[np.ndarray, np.ndarray]:
    """How far each output can stray beyond the chord of its values at consecutive constrained points.

    The constrained points are T = T_p / q apart (:func:`constraint_points`).
    Shrinking Y by these margins at the constrained points keeps the true
    trajectory inside Y between them: both end values of every sub-interval
    are constrained (at a block end, the left limit too), so each lies in the
    shrunk Y, and the excursion is at most chord + margin <= the limit. The
    margin is the largest excess over a superset of the (x(t), v) that can
    start a sub-interval; two sound supersets are used:

    * :func:`local_margins`, the polytope {z(t) in Y, z(t + T) in Y}, when it
      is bounded and its margins leave Y non-empty (second-order models; the
      default configuration's);
    * :func:`admitted_margins`, the states the admissible set itself admits,
      otherwise (higher-order, lightly damped models, where the local
      polytope is unbounded or far too large).

    Returns
    -------
    (numpy.ndarray, numpy.ndarray)
        Margins for the lower and upper bounds of (y, dy/dt, d2y/dt2), >= 0.
    """
    if uses_hull(cfg, axis):  # the vertices bound the velocity's and acceleration's paths: only the verification's tolerance
        m = tolerance_margins(cfg, axis, margin_horizon(cfg, nbar))
        m[0] += chord_bound(cfg, 1)  # the position, imposed at the T_p instants only (offset_maps)
        return m, m
    key = (cfg.plant.slow_axis(axis), cfg.timing, cfg.limits, cfg.sets, cfg.reference_range, margin_horizon(cfg, nbar), samples)
    if key not in _MARGINS:
        z_lo, z_hi = cfg.limits.z_lo, cfg.limits.z_hi
        try:
            lo_m, hi_m = local_margins(cfg, axis, samples)
            if np.any(z_lo + lo_m >= z_hi - hi_m):
                raise UnboundedPolytope("the local bound leaves Y empty")
        except UnboundedPolytope:
            lo_m, hi_m = admitted_margins(cfg, axis, nbar)
        _MARGINS[key] = (lo_m, hi_m)
    return _MARGINS[key]


_MARGINS: dict = {}  # margins by the values they depend on: the admitted-states bound builds a set of its own


def tolerance_margins(cfg: Config, axis: int = 0, nbar: int | None = None) -> np.ndarray:
    """tolerances.verify times the largest raw norm of each output's rows (register and tail, over theta).

    A plan is applied if it meets every unit row to ``tolerances.verify``, so
    it can take an output that far times the row's raw norm past the bound
    imposed on it. With the hull (no inter-sample margin) Y is shrunk by this
    much so that such a plan stays within Y itself. The MPC's rows over
    (x, u) are no longer than the same rows over theta (u_i = x-bar_(i+1) + rho).
    """
    nbar = cfg.governor.nbar if nbar is None else nbar
    model = prediction_model(cfg, axis)
    maps = offset_maps(cfg, axis)
    p = model.C.shape[0]
    norms = np.linalg.norm(register_constraint_outputs(model, maps, cfg.timing.N, nbar, True), axis=2).max(axis=0, initial=0.0)
    n, Gx, Gv = model.n, *maps
    A_xi = np.block([[model.A, model.B], [np.zeros((1, n)), np.ones((1, 1))]])
    Z = np.vstack([np.hstack([Gx[s], Gv[s][:, None]]) for s in range(len(Gx) - 1)])  # z at the points over xi
    T = tail_map(model, cfg.timing.N, nbar)
    for _ in range(cfg.sets.max_steps + 1):  # the tail's rows, as far as its recursion may go
        norms = np.maximum(norms, np.linalg.norm(Z @ T, axis=1).reshape(-1, p).max(axis=0))
        Z = Z @ A_xi
    return cfg.tolerances.verify * norms


def margin_horizon(cfg: Config, nbar: int | None) -> int:
    """The horizon whose admitted states the margins cover: governor.nbar, or a longer one asked for."""
    return max(cfg.governor.nbar, 0 if nbar is None else nbar)


def local_margins(cfg: Config, axis: int = 0, samples: int = 400) -> tuple[np.ndarray, np.ndarray]:
    """The inter-sample margins over the local polytope {(x, v) : z(t) in Y, z(t + T) in Y}.

    The largest excess of z_i(t + s T) over the chord (1 - s) z_i(t) + s z_i(t + T)
    over that polytope (a superset of what the governor admits) is a linear
    program; its optimum is at a vertex, so all vertices are enumerated once
    and every s of a fine grid is evaluated on them. Between two grid points
    (d = T / samples apart) the excess e lies below the chord of its grid
    values plus max|e''| d^2 / 8, and e'' = z_i'' = C_i A e^(A sigma) w with
    w = A x + B v (the chord is linear), so |e''| <= |C_i A| max(1,
    e^(mu T)) |w| (mu: the logarithmic 2-norm of A, which bounds
    |e^(A sigma)| for sigma in [0, T]), |w| largest at a vertex: added to
    both margins, that makes them upper bounds, not samples.

    Raises
    ------
    UnboundedPolytope
        The polytope is unbounded (order > 4: more variables than independent rows).
    """
    sys = axis_stage(cfg, axis)
    z_lo, z_hi = cfg.limits.z_lo, cfg.limits.z_hi
    Tp = cfg.timing.Tp / constraint_points(cfg)[0]  # the interval between constrained points
    G0, G1 = output_map(sys, 0.0), output_map(sys, Tp)
    vertices = admissible_vertices(cfg, Tp, axis)
    taus = np.linspace(0.0, Tp, samples + 1)[1:-1]
    lo_margin = np.zeros(len(z_lo))
    hi_margin = np.zeros(len(z_hi))
    for tau in taus:
        s = tau / Tp
        excess = (output_map(sys, tau) - (1 - s) * G0 - s * G1) @ vertices.T  # (p, n_vertices)
        hi_margin = np.maximum(hi_margin, excess.max(axis=1))
        lo_margin = np.maximum(lo_margin, (-excess).max(axis=1))
    A, B, C = (np.asarray(getattr(sys, k), dtype=float) for k in "ABC")
    mu = np.linalg.eigvalsh((A + A.T) / 2).max()
    w = np.linalg.norm(vertices @ np.hstack([A, B]).T, axis=1).max()
    remainder = np.linalg.norm(C @ A, axis=1) * max(1.0, np.exp(mu * Tp)) * w * (Tp / samples) ** 2 / 8
    return lo_margin + remainder, hi_margin + remainder


def admitted_margins(cfg: Config, axis: int = 0, nbar: int | None = None, grid: int = INTERSAMPLE_GRID) -> tuple[np.ndarray, np.ndarray]:
    """The inter-sample margins over the states the admissible set admits (any order, lightly damped modes).

    Claim: with m_i = max_j E_ij + K_i d^2 / 8 (below), every trajectory the
    set P-tilde of Y shrunk by m admits stays in Y between constrained points.

    Proof. Let P0 be the set built with Y itself imposed at the constrained
    points (no margin). Shrinking Y shrinks the set, so P-tilde is a subset
    of P0. P0 is invariant under the governor's shift (register one block on,
    a zero block appended, rho kept: the shifted plan's constraints are a
    subset of the original's), and the controller applies at each T_s the
    first block of a plan in P-tilde. So every sub-interval of the run starts
    at some xi = (x, v) = S_ks theta, theta in P0, with S_ks the map to the
    state at t + k T_p + s T (k < N, s < q) and the first block's command:
    xi lies in W, the union over k, s of S_ks P0. For such xi and a command
    held over [0, T], e(tau) = z_i(tau) - chord(tau) is smooth with
    e(0) = e(T) = 0. On the grid tau_j = j d, d = T / grid, e(tau_j) <= E_ij
    = max over W of e(tau_j) (an LP per k, s, j, one HiGHS model). Between
    two grid points e lies below the chord of its end values plus
    max|e''| d^2 / 8 (the interpolation error of a linear interpolant), and
    e'' = z_i'' = C_i A e^(A sigma) (A x + B v) as the chord is linear. With
    A = V Lambda V^-1 and |e^(lambda sigma)| <= 1 for Re lambda < 0,
    |z_i''| <= sum_k |(C_i A V)_k| |a_k|, a = V^-1 (A x + B v), and |a_k| is
    bounded by the LP maxima of its real and imaginary parts over W: that is
    K_i. So z_i(tau) <= chord(tau) + m_i <= hi_i - m_i + m_i = hi_i, as both
    ends are at most hi_i - m_i; the lower bounds likewise. Sound for
    trajectories of plans within the horizon (:func:`margin_horizon`): the
    ECG, the tracking ECG and the MPC (its plan is an ECG plan of one block
    fewer).
    """
    sys = axis_stage(cfg, axis)
    A, B, C, D = (np.asarray(getattr(sys, k), dtype=float) for k in "ABCD")
    n, q = A.shape[0], constraint_points(cfg)[0]
    T = cfg.timing.Tp / q
    base = unshrunk_set(cfg, axis, margin_horizon(cfg, nbar))
    starts = _start_maps(cfg, axis, base.nbar)  # (count, n + 1, dim): theta -> xi at each sub-interval start
    G0, GT = output_map(sys, 0.0), output_map(sys, T)
    taus = np.linspace(0.0, T, grid + 1)[1:-1]
    E = np.array([output_map(sys, t) - (1 - t / T) * G0 - (t / T) * GT for t in taus])  # (grid - 1, p, n + 1)
    support = _Support(base.H, base.h)
    rows = np.einsum("jpi,kid->kjpd", E, starts)  # excess at (start k, point j, output p) over theta
    excess = support.maximum(np.concatenate([rows, -rows]).reshape(-1, base.dim)).reshape(2, -1, C.shape[0])
    lam, V = np.linalg.eig(A)
    if np.linalg.cond(V) > MODAL_COND:
        raise InputError(
            f"config key 'plant.{'slow_y' if axis else 'slow'}': a repeated pole (its modes are not independent) leaves "
            "no inter-sample bound for this model; separate the poles slightly"
        )
    modes = np.linalg.solve(V, np.hstack([A, B]))  # a = modes @ xi
    amp = np.concatenate([modes.real, -modes.real, modes.imag, -modes.imag])
    amp_rows = np.einsum("mi,kid->kmd", amp, starts).reshape(-1, base.dim)
    reach = support.maximum(amp_rows).reshape(len(starts), 4, n).max(axis=0)
    a_max = np.hypot(reach[:2].max(axis=0), reach[2:].max(axis=0))
    K = np.abs(C @ A @ V) @ a_max
    remainder = K * (T / grid) ** 2 / 8
    lo_m = np.maximum(excess[1].max(axis=0), 0.0) + remainder
    hi_m = np.maximum(excess[0].max(axis=0), 0.0) + remainder
    return lo_m, hi_m


def _start_maps(cfg: Config, axis: int, nbar: int) -> np.ndarray:
    """Maps theta -> (x, v) at the start of every sub-interval of the first T_s (k < N sub-steps, q points each)."""
    sys = axis_stage(cfg, axis)
    model = prediction_model(cfg, axis)
    q, N = constraint_points(cfg)[0], cfg.timing.N
    n, dim = model.n, model.n + nbar + 1
    inner = [discretize(sys, s * cfg.timing.Tp / q) if s else None for s in range(q)]
    E = np.zeros((1, dim))
    E[0, -1] = 1.0
    if nbar:
        E[0, n] = 1.0  # the first block's command, x-bar_1 + rho
    X = np.hstack([np.eye(n), np.zeros((n, nbar + 1))])
    out = []
    for _ in range(N):
        for d in inner:
            Xs = X if d is None else d.A @ X + d.B @ E
            out.append(np.vstack([Xs, E]))
        X = model.A @ X + model.B @ E
    return np.array(out)


class _Support:
    """max c.theta over {H theta <= h} for many c: one HiGHS model, only the cost changes (the dual simplex starts warm)."""

    def __init__(self, H: np.ndarray, h: np.ndarray):
        m, dim = H.shape
        with _quiet_stdout():
            self.highs = highspy.Highs()
        self.highs.setOptionValue("output_flag", False)
        self.highs.addVars(dim, np.full(dim, -highspy.kHighsInf), np.full(dim, highspy.kHighsInf))
        Hc = scipy.sparse.csr_matrix(H)
        self.highs.addRows(m, np.full(m, -highspy.kHighsInf), h, Hc.nnz, Hc.indptr[:-1].astype(np.int32), Hc.indices.astype(np.int32), Hc.data)
        self.highs.changeObjectiveSense(highspy.ObjSense.kMaximize)
        self.H, self.h, self.dim = H, h, dim

    def maximum(self, rows: np.ndarray) -> np.ndarray:
        """The maxima, the costs taken in a chain of nearest directions (:func:`_chain`): each LP starts near its optimum."""
        cols = np.arange(self.dim, dtype=np.int32)
        out = np.empty(len(rows))
        norms = np.linalg.norm(rows, axis=1, keepdims=True)
        for i in _chain(rows / np.where(norms > 0, norms, 1.0), np.arange(len(rows))):
            c = rows[i]
            self.highs.changeColsCost(self.dim, cols, c)
            self.highs.run()
            if self.highs.getModelStatus() != highspy.HighsModelStatus.kOptimal:
                best = _maximise(c, self.H, self.h)  # a second method before giving up
                if best is None or not np.isfinite(best):
                    raise RuntimeError("the admitted states are unbounded: the set gives no inter-sample bound")
                out[i] = best
            else:
                out[i] = self.highs.getInfo().objective_function_value
        return out


def output_map(sys, tau: float) -> np.ndarray:
    """G(tau) with z(t + tau) = G(tau) [x(t); v] for a command v held from t (exact)."""
    n = sys.nstates
    d = discretize(sys, tau) if tau > 0 else None
    Ad = d.A if d else np.eye(n)
    Bd = d.B if d else np.zeros((n, 1))
    return np.asarray(sys.C) @ np.hstack([Ad, Bd]) + np.hstack([np.zeros_like(np.asarray(sys.C)), np.asarray(sys.D)])


def output_rate(sys, tau: float) -> np.ndarray:
    """dG/dtau = C [A e^(A tau), e^(A tau) B]: the rate of :func:`output_map` (the feedthrough D is constant)."""
    n = sys.nstates
    Ad = discretize(sys, tau).A if tau > 0 else np.eye(n)
    A, B, C = (np.asarray(getattr(sys, k), dtype=float) for k in "ABC")
    return C @ np.hstack([A @ Ad, Ad @ B])


HULL_TOL = 1e-9  # relative residual of two tangent lines' intersection (they lie in one plane)


def hull_maps(sys, Tp: float, pieces: int) -> np.ndarray:
    """Maps [G(0), X_1..X_pieces, G(T_p)], each (p, n + 1), whose values bound a 2-state model's outputs over a T_p interval.

    Claim: for a command v held over [0, T_p] from state x, every output
    z_i(tau) with tau in [0, T_p] lies between the least and the largest of
    the values X[s]_i (x; v), s = 0..pieces + 1. So imposing Y at these maps
    (both end values and the ``pieces`` inner vertices) keeps z_i in Y on
    the whole interval, with no margin and no assumption on the state.

    Proof. z_i(tau) = G_i(tau) (x; v) with G_i(tau) = phi(tau) [I, A^-1 B]
    + (0, D_i - C_i A^-1 B), phi(tau) = C_i e^(A tau) (the command's part
    integrated): G_i is an affine image of the plane curve phi (n = 2), so
    it suffices that phi([0, T_p]) lies in the convex hull of the matching
    points. phi' = C_i A e^(A tau), phi'' = C_i A^2 e^(A tau), so
    det(phi', phi'') = det(C_i A; C_i A^2) e^(tr(A) tau): the curvature never
    changes sign (checked non-zero below), the tangent turns monotonically.
    Over a piece of length d = T_p / pieces it turns by less than pi: for a
    complex pole pair phi is a linear image of a logarithmic spiral, whose
    tangent turns by exactly d Im(lambda) (< pi, checked), and a linear map
    keeps directions within an open half plane within one; for real poles
    the tangent's modal components keep their signs (less than pi / 2; a
    repeated pole: the direction of c1 + tau c2, less than pi). A convex arc
    whose tangent turns by less than pi lies in the triangle of its two end
    points and the intersection X of its end tangents, which lies ahead of
    the start (X = phi(a) + s phi'(a), s > 0) and behind the end
    (X = phi(b) - t phi'(b), t > 0; checked). The tangent at an inner
    division point tau_j passes through X_j and X_(j+1), with phi(tau_j)
    between them, so the polygon phi(0), X_1..X_pieces, phi(T_p) contains
    every piece's triangle, hence the curve. Its excess over the curve's
    true extremum is about a pieces^-2 share of the path's own bulge
    between T_p instants, and it scales with the state (no worst case).
    """
    A = np.asarray(sys.A, dtype=float)
    if A.shape[0] != 2:
        raise ValueError(f"hull_maps: the output paths of a model of order {A.shape[0]} are not planar (2 states only)")
    if pieces < 1:
        raise ValueError(f"hull_maps: pieces must be >= 1 (got {pieces})")
    d = Tp / pieces
    if d * np.abs(np.linalg.eigvals(A).imag).max() >= np.pi:
        raise ValueError("hull_maps: the tangent turns by pi or more over a piece; use more pieces")
    C = np.asarray(sys.C, dtype=float)
    taus = np.linspace(0.0, Tp, pieces + 1)
    G = [output_map(sys, t) for t in taus]
    dG = [output_rate(sys, t) for t in taus]
    out = [G[0]]
    for j in range(1, pieces + 1):
        X = np.empty_like(G[0])
        for i in range(C.shape[0]):
            if abs(np.linalg.det(np.vstack([C[i] @ A, C[i] @ A @ A]))) <= HULL_TOL * np.linalg.norm(C[i] @ A) * np.linalg.norm(C[i] @ A @ A):
                raise ValueError(f"hull_maps: output {i}'s path has no curvature (straight); use 'tightened'")
            M = np.column_stack([dG[j - 1][i], dG[j][i]])
            gap = G[j][i] - G[j - 1][i]
            (s, t), *_ = np.linalg.lstsq(M, gap, rcond=None)
            X[i] = G[j - 1][i] + s * dG[j - 1][i]
            if not (s > 0 and t > 0) or np.linalg.norm(M @ (s, t) - gap) > HULL_TOL * np.linalg.norm(gap):
                raise ValueError(f"hull_maps: the end tangents of piece {j} of output {i} do not meet ahead of it")
        out.append(X)
    out.append(G[-1])
    return np.array(out)


def admissible_vertices(cfg: Config, interval: float | None = None, axis: int = 0) -> np.ndarray:
    """Vertices of {(x, v) : z(t) in Y and z(t + T) in Y}, v held (T: ``interval``, default T_p): a bounded
    superset of the admitted states (:class:`UnboundedPolytope` if it is not bounded)."""
    sys = axis_stage(cfg, axis)
    z_lo, z_hi = cfg.limits.z_lo, cfg.limits.z_hi
    G0, G1 = output_map(sys, 0.0), output_map(sys, cfg.timing.Tp if interval is None else interval)
    if np.linalg.matrix_rank(np.vstack([G0, G1])) < G0.shape[1]:  # the rows come in +- pairs: rank is boundedness
        raise UnboundedPolytope(f"the local polytope of a model of order {G0.shape[1] - 1} is unbounded")
    A_poly = np.vstack([G0, -G0, G1, -G1])
    b_poly = np.concatenate([z_hi, -z_lo, z_hi, -z_lo])
    return _vertices(A_poly, b_poly)


ROBUST_SAMPLES = 60  # instants per T_s at which the robust margins are evaluated


def robust_margins(cfg: Config, samples: int = ROBUST_SAMPLES, axis: int = 0, nbar: int | None = None) -> np.ndarray:
    """How far the true outputs can stray from the nominal prediction during one T_s (both sides alike).

    The controller re-plans every T_s from the measured state, so within a
    step the true output differs from the nominal prediction (from the
    measured state) by (a) the model error, z_true(tau; x, v) - z_model(tau; x, v),
    for every true plant with |relative error| <= cfg.robust bounds in omega_n
    and zeta (the corners and middles of that box; per mode for a model of
    higher order, :func:`dualstage.plant.perturbed`), and (b) the measurement
    error, G_x(tau) (x - x_measured), with |errors| <= the noise bounds. (a) is
    linear in (x, v), the state and the command held over the step; it is
    maximised over a superset of the (x, v) a step can start from, chosen as
    for the inter-sample margins (:func:`intersample_margins`): the vertices
    of :func:`admissible_vertices` where that polytope is bounded and its
    margins leave Y non-empty (second-order models), otherwise the states the
    admissible set built without margins admits, with the first block's
    command (LPs; ``nbar``: a horizon longer than governor.nbar to cover).
    (b) by the triangle inequality, both over tau in [0, T_s] (tau = 0 as
    the right limit, the new command held). Recursive feasibility is not
    guaranteed with mismatch: a step whose QP is infeasible falls back to
    the shifted plan.
    """
    key = _robust_key(cfg, samples, axis, nbar)
    if key not in _ROBUST:
        _ROBUST[key] = _robust_margins(cfg, samples, axis, nbar)
    return _ROBUST[key]


_ROBUST: dict = {}  # margins by the values they depend on (the admitted-states bound solves LPs over a set)


def _robust_key(cfg: Config, samples: int, axis: int, nbar: int | None) -> tuple:
    return (cfg.plant.slow_axis(axis), cfg.timing, cfg.limits, cfg.sets, cfg.reference_range, cfg.robust, margin_horizon(cfg, nbar), samples)


def adopt_margins(cfg: Config, aset: AdmissibleSet, axis: int = 0) -> None:
    """Take the robust margins an artifact carries as those of ``cfg`` (its parameters checked against it by the
    caller), so that :func:`robust_position_margin` (the index predictor's hysteresis) does not recompute them: for
    a higher-order model that is a set build and LPs. An artifact from before they were stored adds nothing."""
    if aset.robust is not None and cfg.robust.active:
        _ROBUST.setdefault(_robust_key(cfg, ROBUST_SAMPLES, axis, aset.nbar), aset.robust)


def robust_position_margin(cfg: Config) -> float:
    """The robust option's position margin, the larger of the axes' (0 without ``robust``).

    The index predictor's hysteresis (:class:`dualstage.governor.StrokeRule`
    ``hold``): within a step the true position stays within this of the
    nominal prediction, so the next step's shifted plan, predicted from the
    measured state, strays from the boxes it was planned in by about that
    much; a point the last plan was made for keeps its interval within the
    reach plus this, instead of being dropped (which made the desired
    sequence, and the plan, alternate between two steps and stall).
    """
    if not cfg.robust.active:
        return 0.0
    return float(max(robust_margins(cfg, axis=axis)[0] for axis in range(len(AXIS_NAMES))))


def _robust_margins(cfg: Config, samples: int, axis: int, nbar: int | None) -> np.ndarray:
    rb = cfg.robust
    params = cfg.plant.slow_axis(axis)
    nominal = slow_model(params)
    # tau = 0 too, the right limit under the new command: there a command acts on the acceleration at once, and the
    # model error of a second-order servo's acceleration is largest
    taus = np.linspace(0.0, cfg.timing.Ts, samples + 1)
    trues = [
        slow_model(perturbed(params, fw, fz))
        for fw in (-rb.natural_frequency, 0.0, rb.natural_frequency)
        for fz in (-rb.damping, 0.0, rb.damping)
        if (fw, fz) != (0.0, 0.0)
    ]
    noise = state_noise(params, rb.noise_position, rb.noise_velocity, "robust.noise_velocity")
    n = nominal.nstates
    G = [output_map(nominal, tau) for tau in taus]
    errors = np.array([[output_map(true, tau) - g for true in trues] for tau, g in zip(taus, G)]).reshape(len(taus), len(trues), 3, n + 1)
    noise_part = np.array([np.abs(g[:, :n]) @ noise for g in G])  # (taus, outputs)
    try:
        vertices = admissible_vertices(cfg, axis=axis)
        model_part = np.abs(errors @ vertices.T).max(axis=(1, 3), initial=0.0)  # (taus, outputs)
        margin = (model_part + noise_part).max(axis=0)
        if np.any(cfg.limits.z_lo + margin >= cfg.limits.z_hi - margin):
            raise UnboundedPolytope("the local bound leaves Y empty")
    except UnboundedPolytope:
        base = unshrunk_set(cfg, axis, margin_horizon(cfg, nbar))
        start = _start_maps(cfg, axis, base.nbar)[0]  # theta -> (x, v) at the step's start
        rows = (errors @ start).reshape(-1, base.dim)
        reach = _Support(base.H, base.h).maximum(np.concatenate([rows, -rows])).reshape(2, len(taus), len(trues), 3)
        model_part = np.maximum(reach.max(axis=(0, 2), initial=0.0), 0.0)
        margin = (model_part + noise_part).max(axis=0)
    return margin


def unshrunk_set(cfg: Config, axis: int, nbar: int) -> AdmissibleSet:
    """The set with Y itself imposed at the constrained points, rows not reduced: a superset of every shrunk one
    (the admitted states of :func:`admitted_margins` and :func:`robust_margins`), built once per configuration."""
    key = (cfg.plant.slow_axis(axis), cfg.timing, cfg.limits, cfg.sets, cfg.reference_range, nbar)
    if key not in _UNSHRUNK:
        _UNSHRUNK[key] = _build(cfg, axis, nbar, cfg.limits.z_lo, cfg.limits.z_hi, reduce=False)
    return _UNSHRUNK[key]


_UNSHRUNK: dict = {}


def _vertices(A: np.ndarray, b: np.ndarray, tol: float = 1e-9) -> np.ndarray:
    """All vertices of the bounded polytope {w : A w <= b} (small dimension, few rows)."""
    dim = A.shape[1]
    found = []
    for rows in itertools.combinations(range(A.shape[0]), dim):
        sub = A[list(rows)]
        if abs(np.linalg.det(sub)) < 1e-12:
            continue
        w = np.linalg.solve(sub, b[list(rows)])
        if np.all(A @ w <= b + tol * (1 + np.abs(b))):
            found.append(w)
    if not found:
        raise RuntimeError("inter-sample polytope has no vertex: Y is empty or unbounded")
    return np.array(found)


# -- the set -----------------------------------------------------------------------------------


def bounds_at_instants(cfg: Config, axis: int = 0, nbar: int | None = None) -> tuple[np.ndarray, np.ndarray]:
    """The bounds imposed at the T_p instants: Y shrunk by the inter-sample margins (unless 'paper')
    and by the robust margins (if ``robust`` asks for them); ``nbar``: a horizon longer than governor.nbar to cover."""
    z_lo, z_hi = cfg.limits.z_lo, cfg.limits.z_hi
    lo_m = hi_m = np.zeros(3)
    if cfg.sets.intersample != "paper":
        lo_m, hi_m = intersample_margins(cfg, axis, nbar)
    if cfg.robust.active:
        extra = robust_margins(cfg, axis=axis, nbar=nbar)
        lo_m, hi_m = lo_m + extra, hi_m + extra
    lo, hi = z_lo + lo_m, z_hi - hi_m
    if cfg.sets.steady_state_margin <= max(lo_m[0], hi_m[0]):
        raise InputError(
            f"config key 'sets.steady_state_margin': must exceed the inter-sample position margin "
            f"{max(lo_m[0], hi_m[0]):.3g} m so that V' lies inside the tightened Y (got {cfg.sets.steady_state_margin}); "
            "raise it, or shorten T_p (a larger timing.N)"
        )
    if np.any(hi <= lo) and cfg.robust.active:
        raise InputError(
            f"config key 'robust': the robust margins (with the inter-sample ones) leave Y empty on the {AXIS_NAMES[axis]} axis "
            f"({', '.join(f'{q} {m:.3g}' for q, m in zip(('position', 'velocity', 'acceleration'), hi_m))} of limits "
            f"{', '.join(f'{v:.3g}' for v in z_hi)}); use smaller bounds"
        )
    if np.any(hi <= lo):
        raise InputError("config key 'sets.intersample': the inter-sample margins leave Y empty; use a smaller T_p (larger N)")
    return lo, hi


AXIS_NAMES = ("x", "y")


def set_params(cfg: Config, nbar: int | None = None, axis: int = 0) -> dict[str, Any]:
    """The configuration values the set depends on (stored in the artifact, checked when it is read).

    The axis enters only through its model, so when both axes share one the
    same artifact serves both.
    """
    d = cfg.to_dict()
    model = d["plant"]["slow_y"] if axis == 1 and axes_differ(cfg) else d["plant"]["slow"]
    return {
        "timing": {"Ts": d["timing"]["Ts"], "N": d["timing"]["N"]},
        "limits": d["limits"],
        "plant.slow": model,
        "governor.nbar": cfg.governor.nbar if nbar is None else nbar,
        "sets": d["sets"],
        "robust": d["robust"],
    }


def params_signature(params: dict[str, Any]) -> str:
    return hashlib.sha256(json.dumps(params, sort_keys=True).encode()).hexdigest()[:16]


def admissible_set(cfg: Config, nbar: int | None = None, axis: int = 0) -> AdmissibleSet:
    """Compute P-tilde (5) of one axis (``nbar`` overrides ``governor.nbar``; 0 gives the RG set).

    Returns
    -------
    AdmissibleSet
        Irredundant, unit-norm rows H theta <= h.
    """
    t0 = time.perf_counter()
    nbar = cfg.governor.nbar if nbar is None else int(nbar)
    if nbar < 0:
        raise ValueError(f"nbar must be >= 0 (got {nbar})")
    lo, hi = bounds_at_instants(cfg, axis, nbar)
    robust = robust_margins(cfg, axis=axis, nbar=nbar) if cfg.robust.active else np.zeros(len(lo))  # cached: computed for lo, hi
    return _build(cfg, axis, nbar, lo, hi, time.perf_counter() - t0, robust=robust)


def _build(
    cfg: Config, axis: int, nbar: int, lo: np.ndarray, hi: np.ndarray, t_margins: float = 0.0, reduce: bool = True, robust: np.ndarray | None = None
) -> AdmissibleSet:
    """P-tilde with the bounds [lo, hi] imposed at the constrained points (``reduce``: redundant rows removed)."""
    t0 = time.perf_counter() - t_margins
    N = cfg.timing.N
    model = prediction_model(cfg, axis)
    z_lo, z_hi = cfg.limits.z_lo, cfg.limits.z_hi
    rho_lo, rho_hi = cfg.reference_range

    n0 = nbar * N
    dim = model.n + nbar + 1
    maps = offset_maps(cfg, axis)
    _, left_limits = constraint_points(cfg)
    # rows of the register's sub-steps 0..n0-1, in theta: z at the constrained points of each T_p interval
    Phi = register_constraint_outputs(model, maps, N, nbar, left_limits)
    zlo_rep, zhi_rep = np.tile(lo, len(Phi)), np.tile(hi, len(Phi))
    Phi = Phi.reshape(-1, dim) if len(Phi) else np.zeros((0, dim))
    H_reg = np.vstack([Phi, -Phi])
    h_reg = np.concatenate([zhi_rep, -zlo_rep])
    # the tail in xi = (x, rho): O_inf of the reference governor, at the same points of every T_p interval
    H_xi, h_xi, k_xi = _tail_set(model, maps, lo, hi, (rho_lo, rho_hi), cfg.sets.max_steps)
    T = tail_map(model, N, nbar)
    H_all = np.vstack([H_reg, H_xi @ T])
    h_all = np.concatenate([h_reg, h_xi])
    t_recursion = time.perf_counter() - t0 - t_margins

    H_all, h_all = normalise(H_all, h_all)
    rows_before = len(h_all)
    H, h = remove_redundant(H_all, h_all) if reduce else (H_all, h_all)
    t_total = time.perf_counter() - t0
    return AdmissibleSet(
        H=H,
        h=h,
        model=model,
        z_lo=z_lo,
        z_hi=z_hi,
        z_lo_tight=lo,
        z_hi_tight=hi,
        rho_range=(rho_lo, rho_hi),
        N=N,
        nbar=nbar,
        kstar=n0 + k_xi,
        rows_before=rows_before,
        rows_after=len(h),
        timings={
            "margins_s": t_margins,
            "recursion_s": t_recursion,
            "redundancy_s": t_total - t_margins - t_recursion,
            "total_s": t_total,
        },
        params=set_params(cfg, nbar, axis),
        robust=robust,
    )


def _tail_set(model: DiscreteModel, maps, lo: np.ndarray, hi: np.ndarray, rho_range: tuple[float, float], max_steps: int):
    """Gilbert-Tan recursion for xi = (x, rho), xi+ = [[A, B], [0, 1]] xi, z(s) = [Gx[s], Gv[s]] xi in [lo, hi]
    at the q constrained points s of each T_p interval (the command is constant: no left limits), rho in V'."""
    n = model.n
    Gx, Gv = maps
    q = len(Gx) - 1
    A_xi = np.block([[model.A, model.B], [np.zeros((1, n)), np.ones((1, 1))]])
    C_xi = np.vstack([np.hstack([Gx[s], Gv[s][:, None]]) for s in range(q)])
    lo, hi = np.tile(lo, q), np.tile(hi, q)
    e_rho = np.zeros(n + 1)
    e_rho[-1] = 1.0
    H = [e_rho, -e_rho]
    h = [rho_range[1], -rho_range[0]]
    M = C_xi.copy()  # z(k) = M xi
    for k in range(max_steps + 1):
        new_H = np.vstack([M, -M])
        new_h = np.concatenate([hi, -lo])
        if k > 0 and _all_implied(np.array(H), np.array(h), new_H, new_h):
            Hn, hn = normalise(np.array(H), np.array(h))
            return Hn, hn, k - 1
        H.extend(new_H)
        h.extend(new_h)
        M = M @ A_xi
    raise RuntimeError(
        f"O_inf not finitely determined within sets.max_steps = {max_steps} sub-steps; "
        "raise it, or widen sets.steady_state_margin"
    )


def _all_implied(H: np.ndarray, h: np.ndarray, new_H: np.ndarray, new_h: np.ndarray) -> bool:
    """Whether every new row is implied by H xi <= h (an LP per row, stopping at the first that is not)."""
    for a, b in zip(new_H, new_h):
        best = _maximise(a, H, h)
        if best is None or best > b + REDUNDANCY_TOL * max(1.0, abs(b)):
            return False
    return True


def _maximise(c: np.ndarray, H: np.ndarray, h: np.ndarray) -> float | None:
    """max c.x subject to H x <= h, by HiGHS' dual simplex, retried with its interior point method."""
    for method in ("highs-ds", "highs-ipm"):
        res = scipy.optimize.linprog(-c, A_ub=H, b_ub=h, bounds=(None, None), method=method)
        if res.status == 0:
            return -res.fun
        if res.status == 3:  # unbounded: the row is not implied
            return np.inf
    return None


# -- rows --------------------------------------------------------------------------------------


def normalise(H: np.ndarray, h: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Scale rows to unit norm and drop rows that repeat another exactly (keeping the tighter bound)."""
    norms = np.linalg.norm(H, axis=1)
    keep = norms > 0
    if not np.all(h[~keep] >= 0):
        raise RuntimeError("a zero row with a negative bound: the constraint set is empty")
    H, h = H[keep] / norms[keep, None], h[keep] / norms[keep]
    key = np.round(H, 12)
    order = np.lexsort((h, *key.T[::-1]))  # the row's entries are the primary keys (equal rows adjacent), h breaks ties: tightest first
    key, H, h = key[order], H[order], h[order]
    first = np.ones(len(h), dtype=bool)
    first[1:] = np.any(key[1:] != key[:-1], axis=1)
    return H[first], h[first]


def remove_redundant(H: np.ndarray, h: np.ndarray, rays: int = 4000, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """Drop the rows of H x <= h (unit rows) that are implied by the others.

    1. An interior point: the analytic centre (Newton's method on the log
       barrier, from the Chebyshev centre, one LP), with the barrier's
       Hessian there, whose inverse is the shape of the set around it (the
       Dikin ellipsoid; the sets are long and thin).
    2. Ray shooting: the first row a ray from an interior point crosses is
       irredundant. Rays go along every row's normal, along its normal in the
       ellipsoid's metric (the ray that would meet it first were the set the
       ellipsoid) and along random directions shaped like the ellipsoid; one
       matrix product. On the resonant example's set this decides 674 of the
       1704 irredundant rows, where rays shaped by the spread of the first
       hits from the Chebyshev centre decided 91.
    3. Every other row i is decided by LPs (Clarkson's method): maximise
       a_i x with the known irredundant rows at their bounds and the
       undecided ones relaxed by 1. If the maximum does not exceed h_i, row i
       is implied (the relaxed set contains the true one, and by convexity no
       point of the true set without row i can exceed h_i either). If it
       does, the ray from the centre to the maximiser crosses an irredundant
       row first: that row is tightened and row i tested again.

    The LPs are solved in dual form, min h.y s.t. H^T y = a_i, y >= 0, in
    one HiGHS model: it has as many rows as x has dimensions, a new a_i only
    changes the right-hand side (the last basis stays dual feasible, so the
    dual simplex starts warm), and the maximiser x is the LP's row dual. The
    rows go in a chain of nearest normals (:func:`_chain`), so that the
    next LP starts near its optimum: a third of the simplex iterations.
    An LP that fails is retried with a fresh solver; a row that still cannot
    be decided is kept (keeping a row never makes the set wrong), never dropped.
    """
    m, dim = H.shape
    centre, radius = _chebyshev_centre(H, h)
    if radius <= 0 or np.any(h - H @ centre <= 0):  # a ball within the LP's tolerance is no interior either
        raise RuntimeError("the constraint set has an empty interior")
    centre, hessian = _analytic_centre(H, h, centre)
    irredundant = np.zeros(m, dtype=bool)

    def first_hit(origin: np.ndarray, directions: np.ndarray) -> np.ndarray:
        """The row each ray from ``origin`` crosses first (rays that cross none are left out), RAY_CHUNK rays at a
        time: an (m, rays) array of 2 m + 4000 rays would take gigabytes at m = 7500 (nbar = 80)."""
        slack, rows = h - H @ origin, []
        for k in range(0, len(directions), RAY_CHUNK):
            rate = H @ directions[k : k + RAY_CHUNK].T  # (m, chunk)
            with np.errstate(divide="ignore", invalid="ignore"):
                t = np.where(rate > 1e-12, slack[:, None] / rate, np.inf)
            rows.append(np.argmin(t, axis=0)[np.isfinite(t.min(axis=0))])
        return np.concatenate(rows)

    # the ellipsoid's shape and a square root of it, by the Hessian's eigenvectors: a pseudo-inverse, since an
    # unbounded set's barrier can be flat along a direction (a line in the set), where no ray meets a row anyway
    curvature, axes = np.linalg.eigh(hessian)
    inverse = np.where(curvature > curvature.max() * EIGEN_RTOL, 1.0 / np.where(curvature > 0, curvature, 1.0), 0.0)
    shape, root = (axes * inverse) @ axes.T, axes * np.sqrt(inverse)
    rng = np.random.default_rng(seed)
    irredundant[first_hit(centre, np.vstack([H, H @ shape, rng.normal(size=(rays, dim)) @ root.T]))] = True

    with _quiet_stdout():  # HiGHS prints a banner from C++ when the first instance is made
        highs = highspy.Highs()
    highs.setOptionValue("output_flag", False)
    cost = np.where(irredundant, h, h + 1.0)
    highs.addVars(m, np.zeros(m), np.full(m, highspy.kHighsInf))
    cols = np.arange(m, dtype=np.int32)
    highs.changeColsCost(m, cols, cost)
    dims = np.arange(dim, dtype=np.int32)
    highs.addRows(dim, H[0], H[0], dim * m, dims * m, np.tile(cols, dim), np.ascontiguousarray(H.T).ravel())

    redundant = np.zeros(m, dtype=bool)
    for i in _chain(H, np.flatnonzero(~irredundant)):
        while not irredundant[i] and not redundant[i]:
            highs.changeRowsBounds(dim, dims, H[i], H[i])
            highs.run()
            if highs.getModelStatus() == highspy.HighsModelStatus.kOptimal:
                x = np.array(highs.getSolution().row_dual)
            else:
                x = _retry_maximise(H[i], H, cost)
                if x is None:
                    irredundant[i] = True  # undecided: keep it
                    break
            if H[i] @ x <= h[i] + REDUNDANCY_TOL:
                redundant[i] = True
                break
            j = first_hit(centre, (x - centre)[None, :])
            j = int(j[0]) if j.size else i
            if irredundant[j]:  # no progress (a near tie at x, rounding): the same LP would come back; keep i
                irredundant[i] = True
                break
            irredundant[j] = True
            cost[j] = h[j]
            highs.changeColCost(j, h[j])
    keep = ~redundant
    return H[keep], h[keep]


@contextlib.contextmanager
def _quiet_stdout():
    """Silence the process's file descriptor 1 (C and C++ output included) for a moment."""
    sys.stdout.flush()
    saved = os.dup(1)
    try:
        with open(os.devnull, "wb") as null:
            os.dup2(null.fileno(), 1)
        yield
    finally:
        os.dup2(saved, 1)
        os.close(saved)


def _retry_maximise(c: np.ndarray, H: np.ndarray, h: np.ndarray) -> np.ndarray | None:
    for method in ("highs-ipm", "highs-ds"):
        res = scipy.optimize.linprog(-c, A_ub=H, b_ub=h, bounds=(None, None), method=method)
        if res.status == 0:
            return res.x
    return None


def _analytic_centre(H: np.ndarray, h: np.ndarray, start: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The minimiser of -sum log(h - H x) (damped Newton from ``start``, strictly inside) and the barrier's Hessian there.

    Every step stays strictly inside (a fraction of the way to the nearest row) and decreases the barrier
    (backtracking). It stops when the Newton decrement is small. If it does not get there (an unbounded set,
    whose barrier has no minimum; a singular Hessian, as for a set that contains a line; a step that cannot
    decrease the barrier in floating point) it returns ``start`` and the Hessian there: any interior point
    is a valid origin for the rays.
    """
    x = start
    for _ in range(NEWTON_STEPS):
        slack = h - H @ x
        gradient = H.T @ (1.0 / slack)
        try:
            step = -np.linalg.solve(_barrier_hessian(H, slack), gradient)
        except np.linalg.LinAlgError:
            break
        decrement = -gradient @ step  # the Newton decrement squared
        if not np.isfinite(decrement):
            break
        if decrement < NEWTON_TOL:
            return x, _barrier_hessian(H, slack)
        rate = H @ step
        t = min(1.0, NEWTON_INSIDE * np.min(np.divide(slack, rate, out=np.full_like(slack, np.inf), where=rate > 0)))
        level = -np.log(slack).sum()
        for _ in range(NEWTON_HALVINGS):
            if _barrier_below(H, h, x + t * step, level - NEWTON_ARMIJO * t * decrement):
                break
            t /= 2
        else:
            break
        x = x + t * step
    return start, _barrier_hessian(H, h - H @ start)


def _barrier_hessian(H: np.ndarray, slack: np.ndarray) -> np.ndarray:
    return (H / slack[:, None] ** 2).T @ H


def _barrier_below(H: np.ndarray, h: np.ndarray, x: np.ndarray, level: float) -> bool:
    slack = h - H @ x
    return bool(np.all(slack > 0) and -np.log(slack).sum() <= level)


def _chain(H: np.ndarray, rows: np.ndarray) -> np.ndarray:
    """``rows`` in a greedy chain from the first: each next row the one left whose (unit) normal is nearest the last's.

    O(k^2 dim) for k rows: 0.15 s for 5000 rows of 20 dimensions, small beside the LP each row then takes.
    """
    if rows.size == 0:
        return rows
    normals = H[rows]
    left = np.ones(rows.size, dtype=bool)
    order = np.empty(rows.size, dtype=np.intp)
    last = 0
    for k in range(rows.size):
        order[k], left[last] = last, False
        if k + 1 < rows.size:
            last = int(np.argmax(np.where(left, normals @ normals[last], -np.inf)))
    return rows[order]


def _chebyshev_centre(H: np.ndarray, h: np.ndarray) -> tuple[np.ndarray, float]:
    """The centre and radius of the largest ball in {x : H x <= h} (unit rows).

    The radius is free: an empty set has a negative one (the point nearest to meeting every row), so the
    callers' ``radius <= 0`` reports an empty set as it reports a flat one, rather than an infeasible LP.
    """
    m, dim = H.shape
    c = np.zeros(dim + 1)
    c[-1] = -1.0
    A = np.hstack([H, np.ones((m, 1))])
    res = scipy.optimize.linprog(c, A_ub=A, b_ub=h, bounds=(None, None), method="highs")
    if res.status != 0:
        raise RuntimeError(f"Chebyshev centre LP failed: {res.message}")
    return res.x[:dim], float(res.x[-1])


# -- geometry ---------------------------------------------------------------------------------


def initial_output_map(aset: AdmissibleSet) -> np.ndarray:
    """z(0) = G theta: the outputs at the first instant, command x-bar_1 + rho (rho alone if nbar = 0)."""
    n, dim = aset.n, aset.dim
    E = np.zeros((1, dim))
    E[0, -1] = 1.0
    if aset.nbar:
        E[0, n] = 1.0
    return np.hstack([aset.model.C, np.zeros((aset.model.C.shape[0], dim - n))]) + aset.model.D @ E


def slice_polygon(aset: AdmissibleSet, base: np.ndarray, axes: np.ndarray) -> np.ndarray:
    """The 2-D slice {p : base + axes p in P-tilde} as polygon vertices in counter-clockwise order.

    Parameters
    ----------
    base
        A point of theta-space, shape (dim,).
    axes
        Two directions in theta-space, shape (dim, 2).
    """
    from scipy.spatial import HalfspaceIntersection

    A = aset.H @ axes
    b = aset.H @ base - aset.h  # A p + b <= 0
    centre, radius = _chebyshev_centre(*normalise(A, -b))
    if radius <= 0:
        raise ValueError("the slice is empty")
    pts = HalfspaceIntersection(np.column_stack([A, b]), centre).intersections
    angle = np.arctan2(*(pts - pts.mean(axis=0)).T[::-1])
    return pts[np.argsort(angle)]


# -- artifact ---------------------------------------------------------------------------------


def save(aset: AdmissibleSet, path: str | Path) -> None:
    """Write the set as an .npz (atomically)."""
    with atomic_file(path) as tmp:
        with open(tmp, "wb") as f:
            np.savez(
                f,
                H=aset.H,
                h=aset.h,
                Ap=aset.model.A,
                Bp=aset.model.B,
                Cp=aset.model.C,
                Dp=aset.model.D,
                Tp=aset.model.dt,
                z_lo=aset.z_lo,
                z_hi=aset.z_hi,
                z_lo_tight=aset.z_lo_tight,
                z_hi_tight=aset.z_hi_tight,
                rho_range=np.array(aset.rho_range),
                N=aset.N,
                nbar=aset.nbar,
                kstar=aset.kstar,
                rows_before=aset.rows_before,
                rows_after=aset.rows_after,
                timings=json.dumps(aset.timings),
                params=json.dumps(aset.params, sort_keys=True),
                signature=aset.signature,
                **({} if aset.robust is None else {"robust_margins": aset.robust}),
            )


def check_params(params: dict[str, Any], expect: dict[str, Any], path: str | Path) -> None:
    """InputError if an artifact's parameters are not ``expect`` (stale, or from another configuration)."""
    if params_signature(params) != params_signature(expect):
        differ = sorted(k for k in set(params) | set(expect) if params.get(k) != expect.get(k))
        raise InputError(f"{path}: built from other parameters ({', '.join(differ)} differ); rebuild it")


def load(path: str | Path, expect: dict[str, Any] | None = None) -> AdmissibleSet:
    """Read a set artifact; with ``expect`` (see :func:`set_params`), refuse one built from other parameters."""
    path = Path(path)
    try:
        with np.load(path, allow_pickle=False) as z:
            d = {k: z[k] for k in z.files}
    except FileNotFoundError:
        raise InputError(f"{path}: no such set artifact (build it with `dualstage sets --out {path}`)") from None
    except (OSError, ValueError, EOFError, zipfile.BadZipFile) as err:  # unreadable, not an .npz, empty, truncated
        raise InputError(f"{path}: not a set artifact ({err})") from None
    needed = {"H", "h", "Ap", "Bp", "Cp", "Dp", "Tp", "params", "N", "nbar", "kstar"}
    if not needed <= set(d):
        raise InputError(f"{path}: not a set artifact (missing {', '.join(sorted(needed - set(d)))})")
    params = json.loads(str(d["params"]))
    if expect is not None:
        check_params(params, expect, path)
    model = DiscreteModel(d["Ap"], d["Bp"], d["Cp"], d["Dp"], float(d["Tp"]))
    return AdmissibleSet(
        H=d["H"],
        h=d["h"],
        model=model,
        z_lo=d["z_lo"],
        z_hi=d["z_hi"],
        z_lo_tight=d["z_lo_tight"],
        z_hi_tight=d["z_hi_tight"],
        rho_range=tuple(d["rho_range"].tolist()),
        N=int(d["N"]),
        nbar=int(d["nbar"]),
        kstar=int(d["kstar"]),
        rows_before=int(d["rows_before"]),
        rows_after=int(d["rows_after"]),
        timings=json.loads(str(d["timings"])),
        params=params,
        robust=d["robust_margins"] if "robust_margins" in d else None,  # absent: written before they were stored
    )
