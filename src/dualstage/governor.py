"""The extended command governor's QP (eqs. 17-18), its index prediction and stroke boxes (Sec. IV-A.2).

Per axis, at t_k, with state x and free variables w = (x-bar_1..x-bar_nbar, rho):

    minimise    N Q ||x-bar - Delta r||^2 + R (r(t_k+nbar) - rho)^2         (17)
    subject to  (x, w) in P-tilde
                lo_l <= y(t_k+l) <= hi_l,  l = 1..nbar+1     (stroke boxes S_k)

(Q-bar = Q I_(nbar N) weighs each block offset N times, once per sub-step of
the register.) The command held on [t_k, t_k+1) is v = x-bar_1 + rho (18).

The stroke boxes come from the predicted indexes j(k+l|k) (both axes share
them): the points machined in interval [t_k+l, t_k+l+1) must all lie within
the stroke of the slow stage at both ends of the interval, which under
assumption (15) keeps them within the stroke throughout (``sets.intersample:
paper``). Assumption (15) need not hold (the slow stage can turn round inside
an interval), so otherwise the boxes hold at points inside every T_p interval
too (:class:`StrokeRule`; with the default ``hull``, where the position's path
lies within its values there): that keeps every planned point within
delta - margin at every tick, not only at t_k+l.

Two QP paths solve the same formulation: :class:`FastQP` (DAQP, set up once;
per step only the linear term and the bounds change, warm-started from the
last active set) and :class:`ReferenceQP` (cvxpy with Parameters, DPP, solved
by Clarabel), the slow, independent check.
"""

from __future__ import annotations

from dataclasses import dataclass

import daqp
import numba
import numpy as np

from .config import Config, Tolerances
from .controllers.base import STATUS_FALLBACK, STATUS_LATE, STATUS_OPTIMAL, STATUS_UNVERIFIED
from .sets import AdmissibleSet, box_chord_bound, box_maps, box_points, inner_positions, robust_position_margin

UNBOUNDED = 1e3  # [m]: stands for "no stroke box" (positions are O(0.1 m))
DAQP_OPTIMAL = (1, 2)  # exit flags of an optimal (2: soft constraints met) solution
DAQP_ACTIVE_UPPER, DAQP_ACTIVE_LOWER = 1, 3  # DAQP's sense flags: active (1), at the lower bound (+2)


@dataclass(frozen=True)
class GovernorModel:
    """The parts of the QP that do not change between steps (of one axis)."""

    Hx: np.ndarray  # P-tilde rows, state part (m, n)
    Hw: np.ndarray  # P-tilde rows, free part (m, nbar + 1)
    h: np.ndarray
    pos_x: np.ndarray  # y(t_k+l) = pos_x[l-1] x + pos_w[l-1] w, l = 1..nbar+1
    pos_w: np.ndarray
    box_x: np.ndarray  # the same at the stroke boxes' instants (StrokeRule.stride of them per T_s)
    box_w: np.ndarray
    hessian: np.ndarray  # of 0.5 w' H w
    block_weight: float  # N Q
    end_weight: float  # R
    nbar: int

    @property
    def n(self) -> int:
        return self.Hx.shape[1]


def governor_model(aset: AdmissibleSet, cfg: Config, axis: int = 0) -> GovernorModel:
    """Build the constant QP data from the admissible set (of ``axis``) and the weights Q, R of eq. (17)."""
    n, nbar, N = aset.n, aset.nbar, aset.N
    A, B = aset.model.A, aset.model.B
    maps = box_maps(cfg, axis)
    per = len(maps[0]) - 1  # box points per T_p interval: the inner ones and the instant
    # positions at the T_p instants: N sub-steps per block, command x-bar_(l) + rho, then rho
    X = np.hstack([np.eye(n), np.zeros((n, nbar + 1))])
    sub = []
    for ell in range(nbar + 1):
        E = np.zeros((1, n + nbar + 1))
        E[0, -1] = 1.0
        if ell < nbar:
            E[0, n + ell] = 1.0
        for _ in range(N):
            sub += inner_positions(X, E, maps)
            X = A @ X + B @ E
            sub.append(X[0])
    sub = np.array(sub)
    pos, box = sub[per * N - 1 :: per * N], box_instants(sub, per * N, StrokeRule.from_config(cfg).stride)
    block_weight = N * cfg.governor.Q
    end_weight = cfg.governor.R
    hessian = 2.0 * np.diag(np.r_[np.full(nbar, block_weight), end_weight])
    return GovernorModel(
        Hx=aset.H[:, :n],
        Hw=aset.H[:, n:],
        h=aset.h,
        pos_x=pos[:, :n],
        pos_w=pos[:, n:],
        box_x=box[:, :n],
        box_w=box[:, n:],
        hessian=hessian,
        block_weight=block_weight,
        end_weight=end_weight,
        nbar=nbar,
    )


def box_instants(sub: np.ndarray, N: int, stride: int) -> np.ndarray:
    """The rows of ``sub`` (N per T_s: the constrained points after t_k, sets.offset_maps) at the stroke boxes' points, ``stride`` per T_s."""
    return sub[N // stride - 1 :: N // stride]


def shift(w: np.ndarray) -> np.ndarray:
    """The previous plan one block later: x-bar_2..x-bar_nbar, a zero block, the same rho."""
    out = np.empty_like(w)
    out[:-2] = w[1:-1]
    out[-2] = 0.0
    out[-1] = w[-1]
    return out


def predicted_positions(model: GovernorModel, x: np.ndarray, w: np.ndarray) -> np.ndarray:
    """y(t_k), y(t_k+1), ..., y(t_k+nbar+1) of one axis under plan w from state x."""
    return np.r_[x[0], model.pos_x @ x + model.pos_w @ w]


def linear_term(model: GovernorModel, r: np.ndarray) -> np.ndarray:
    """f of 0.5 w'Hw + f'w for the desired sequence r(t_k..t_k+nbar) of eq. (16)."""
    delta_r = r[:-1] - r[-1]
    return -2.0 * np.r_[model.block_weight * delta_r, model.end_weight * r[-1]]


def cost(model: GovernorModel, w: np.ndarray, r: np.ndarray) -> float:
    """The objective of eq. (17), up to the constant."""
    return float(0.5 * w @ model.hessian @ w + linear_term(model, r) @ w)


def desired_reference(c_hat: np.ndarray, J: np.ndarray, after: bool = False) -> np.ndarray:
    """Eq. (21): r(t_k+l) = c-hat at the first point not machined by t_k+l (``after``: by t_k+l+1); shape (2, L).

    The reference the compiled step (:func:`prepare`) is tested against.
    """
    idx = np.minimum(J[1:] if after else J[:-1], len(c_hat) - 1)
    return c_hat[idx].T


@numba.njit(cache=True)
def predict_indexes(points, j0, Y, M, reach, stride, half=np.inf, hold=0.0, last=None):  # pragma: no cover - compiled
    """Predicted machined counts J_0 = j0, J_1, ..., J_L at t_k..t_k+L (both axes).

    Greedy and maximal: interval l takes the following points, at most M,
    while each is within ``reach`` of the slow stage at every box instant of
    the interval on both axes (Y: predicted positions at t_k and at ``stride``
    box instants per T_s, the last at t_k+l+1; shape (2, L stride + 1)), and
    while the points that share its first box instant (interval l's and
    l-1's) spread at most 2 ``half`` per axis: else a stroke box is empty.
    ``last`` (the last step's J) and ``hold``: a point the last plan was made
    to machine by the end of this interval fits within ``reach + hold`` (the
    robust option's hysteresis: under mismatch the shifted plan, predicted
    from the measured state, strays from the boxes it was planned in).
    """
    L = (Y.shape[1] - 1) // stride
    J = np.empty(L + 1, dtype=np.int64)
    J[0] = j0
    total = points.shape[0]
    for ell in range(L):
        start = J[ell - 1] if ell else j0  # the points whose box instants include this interval's first
        x_lo, x_hi, y_lo, y_hi = np.inf, -np.inf, np.inf, -np.inf
        for i in range(start, J[ell]):
            x_lo, x_hi, y_lo, y_hi = min(x_lo, points[i, 0]), max(x_hi, points[i, 0]), min(y_lo, points[i, 1]), max(y_hi, points[i, 1])
        top0, bottom0, top1, bottom1 = -np.inf, np.inf, -np.inf, np.inf  # the span of the interval's box instants
        for i in range(ell * stride, (ell + 1) * stride + 1):  # (indexed, not sliced: a view per interval costs more than the scan)
            top0, bottom0 = max(top0, Y[0, i]), min(bottom0, Y[0, i])
            top1, bottom1 = max(top1, Y[1, i]), min(bottom1, Y[1, i])
        kept = j0 if last is None else last[min(ell + 2, L)]  # the last plan's count by this interval's end
        j = J[ell]
        stop = min(total, J[ell] + M)
        while j < stop:
            px, py = points[j, 0], points[j, 1]
            r = reach + hold if j < kept else reach
            if px < top0 - r or px > bottom0 + r or py < top1 - r or py > bottom1 + r:
                break
            x_lo, x_hi, y_lo, y_hi = min(x_lo, px), max(x_hi, px), min(y_lo, py), max(y_hi, py)
            if x_hi - x_lo > 2 * half or y_hi - y_lo > 2 * half:
                break
            j += 1
        J[ell + 1] = j
    return J


@numba.njit(cache=True)
def stroke_boxes(points, J, half, unbounded, stride):  # pragma: no cover - compiled
    """Bounds on y at the box instants after t_k (``stride`` per T_s, the last at t_k+l+1); shape (2, L stride) each.

    Interval l's points (J_l, J_l+1] require every box instant of the
    interval, both ends included, within ``half`` of every one of them:
    max c - half <= y <= min c + half.
    """
    L = J.shape[0] - 1
    lo = np.empty((2, L * stride))
    hi = np.empty((2, L * stride))
    fill_stroke_boxes(points, J, half, unbounded, stride, lo, hi)
    return lo, hi


@numba.njit(cache=True)
def fill_stroke_boxes(points, J, half, unbounded, stride, lo, hi):  # pragma: no cover - compiled
    """:func:`stroke_boxes` written into ``lo`` and ``hi`` (the step's buffers)."""
    L = J.shape[0] - 1
    lo[:] = -unbounded
    hi[:] = unbounded
    for ell in range(L):
        if J[ell + 1] == J[ell]:
            continue
        for a in range(2):
            cmin = points[J[ell], a]
            cmax = cmin
            for j in range(J[ell] + 1, J[ell + 1]):
                c = points[j, a]
                cmin = min(cmin, c)
                cmax = max(cmax, c)
            box_lo, box_hi = cmax - half, cmin + half
            # from the interval's start, t_k+l (t_k itself is the measured position), to its end, t_k+l+1
            for i in range(max(ell * stride - 1, 0), (ell + 1) * stride):
                lo[a, i] = max(lo[a, i], box_lo)
                hi[a, i] = min(hi[a, i], box_hi)


INFINITE = 1e30  # DAQP's "no bound"


# The step's kernels sum short products in any order (vectorised); a sum of n products changes by at most
# ~n eps sum |a_i w_i| (~1e-15 here), far below every tolerance they are compared with.
SUMS = {"reassoc", "contract"}


def step_buffers(m: int, B: int, nv: int, stride: int) -> tuple[np.ndarray, ...]:
    """What :func:`prepare` writes, allocated once per controller: shifted, Y, r, box_lo, box_hi, lower, upper, f.

    The admissibility rows have no lower bound: lower[:, :m] is -INFINITE here, once.
    """
    L = B // stride
    shapes = ((2, nv), (2, B + 1), (2, L), (2, B), (2, B), (2, m + B), (2, m + B), (2, nv))
    buffers = tuple(np.zeros(shape) for shape in shapes)
    buffers[5][:, :m] = -INFINITE
    return buffers


@numba.njit(cache=True, fastmath=SUMS)
def prepare(first, plan, x, last, model_arrays, points, c_hat, j, reach, half, M, stride, after, buffers, hold, last_J):  # pragma: no cover - compiled
    """A planning step up to its QPs (:mod:`dualstage.controllers.planning`), both axes at once; returns J.

    The shifted plan, the predicted positions from it, the indexes J
    (:func:`predict_indexes`), the desired sequence r of eq. (21) in the
    reading ``after`` (False: c-hat at J_l; True: at J_(l+1)), the boxes
    (:func:`stroke_boxes`), the QP's bounds and its linear term, written into
    ``buffers`` (:func:`step_buffers`: shifted (2, nv), Y (2, B + 1), r (2, L),
    box_lo (2, B), box_hi (2, B), lower (2, m + B), upper (2, m + B), f (2, nv)).
    ``hold`` and ``last_J`` (the last step's J): :func:`predict_indexes`'s hysteresis.

    ``model_arrays`` = (Ax_t, b, box_x, box_x_t, box_w, Fx, Fr, f_last, source), each but
    the last stacked per axis (axis a's in [a]: the axes may differ; ``_t``: the
    matrix transposed), the positions at the B = L ``stride`` box instants; the shift that carries a
    plan one T_s on is a selection: shifted[i] = plan[source[i]] (0 where
    source[i] < 0; :func:`shift_source`).
    """
    Ax_t, b, box_x, box_x_t, box_w, Fx, Fr, f_last, source = model_arrays
    shifted, Y, r, box_lo, box_hi, lower, upper, f = buffers
    B = box_x.shape[1]
    L = B // stride
    m = b.shape[1]
    n = x.shape[1]
    nv = plan.shape[1]
    for a in range(2):
        for i in range(nv):
            if first:
                shifted[a, i] = plan[a, i]
            else:
                shifted[a, i] = plan[a, source[i]] if source[i] >= 0 else 0.0
        positions_into(x[a], shifted[a], box_x[a], box_w[a], Y[a])
    J = predict_indexes(points, j, Y, M, reach, stride, half, hold, last_J)
    fill_stroke_boxes(points, J, half, UNBOUNDED, stride, box_lo, box_hi)
    last_point = c_hat.shape[0] - 1
    for ell in range(L):
        idx = min(J[ell + 1] if after else J[ell], last_point)
        r[0, ell], r[1, ell] = c_hat[idx, 0], c_hat[idx, 1]
    for a in range(2):
        for i in range(nv):
            s = f_last[a, i] * last[a]
            for k in range(n):
                s += Fx[a, i, k] * x[a, k]
            for k in range(L):
                s += Fr[a, i, k] * r[a, k]
            f[a, i] = s
        # b - A_x x and the boxes' offsets box_x x column by column (A_x and box_x stored transposed), so
        # that the long loops are the contiguous ones; the offsets accumulate in lower[a, m:] before it
        # takes the boxes' lower bounds; lower[a, :m] stays -INFINITE (step_buffers)
        upper[a, :m] = b[a]
        lower[a, m:] = 0.0
        for k in range(n):
            xk = x[a, k]
            for i in range(m):
                upper[a, i] -= Ax_t[a, k, i] * xk
            for i in range(B):
                lower[a, m + i] += box_x_t[a, k, i] * xk
        for i in range(B):
            offset = lower[a, m + i]
            upper[a, m + i] = box_hi[a, i] - offset
            lower[a, m + i] = box_lo[a, i] - offset
    return J


def shift_source(shift: np.ndarray) -> np.ndarray:
    """The plan's shift (a 0/1 matrix with at most one 1 per row) as the selection :func:`prepare` applies."""
    ones = shift == 1.0
    if not (np.all(ones | (shift == 0.0)) and np.all(ones.sum(axis=1) <= 1)):
        raise ValueError("a plan's shift must select one earlier entry (or none) per entry")
    return np.where(ones.any(axis=1), ones.argmax(axis=1), -1).astype(np.int64)


@numba.njit(cache=True, fastmath=SUMS)
def excess(A, w, lower, upper):  # pragma: no cover - compiled
    """Largest violation of lower <= A w <= upper over every row (<= 0: met; inf if w is not finite)."""
    for k in range(w.shape[0]):
        if not np.isfinite(w[k]):
            return np.inf
    worst = -np.inf
    for i in range(A.shape[0]):
        s = 0.0
        for k in range(A.shape[1]):
            s += A[i, k] * w[k]
        worst = max(worst, s - upper[i], lower[i] - s)
    return worst


@numba.njit(cache=True)
def carry_active(lam, successor, sense):  # pragma: no cover - compiled
    """The last active set carried one T_s on (:class:`DenseQP`): row i active at its bound -> row successor[i]."""
    sense[:] = 0
    for i in range(lam.shape[0]):
        to = successor[i]
        if lam[i] != 0.0 and to >= 0:
            sense[to] = DAQP_ACTIVE_UPPER if lam[i] > 0 else DAQP_ACTIVE_LOWER


@numba.njit(cache=True, fastmath=SUMS)
def finish(x, plan, pos_x, pos_w, command):  # pragma: no cover - compiled
    """Predicted positions y(t_k..t_k+L) (2, L + 1) and the commands (2,) of the applied plan (pos_x, pos_w per axis)."""
    Y = np.empty((2, pos_x.shape[1] + 1))
    v = np.zeros(2)
    for a in range(2):
        positions_into(x[a], plan[a], pos_x[a], pos_w[a], Y[a])
        for k in range(plan.shape[1]):
            v[a] += command[k] * plan[a, k]
    return Y, v


@numba.njit(cache=True, fastmath=SUMS)
def positions_into(x, w, maps_x, maps_w, out):  # pragma: no cover - compiled
    """out = (y now, maps_x[i] x + maps_w[i] w for every i): one axis's predicted positions under plan w."""
    out[0] = x[0]
    for i in range(maps_x.shape[0]):
        s = 0.0
        for k in range(x.shape[0]):
            s += maps_x[i, k] * x[k]
        for k in range(w.shape[0]):
            s += maps_w[i, k] * w[k]
        out[i + 1] = s


@dataclass(frozen=True)
class Targets:
    """What the index prediction gives a step: predicted indexes, desired sequence (21) and boxes S_k."""

    J: np.ndarray  # predicted machined counts at t_k..t_k+L
    r: np.ndarray  # desired reference of both axes at t_k..t_k+L-1, shape (2, L)
    box_lo: np.ndarray  # bounds on the positions at the box instants after t_k, shape (2, L stride)
    box_hi: np.ndarray


def targets(points: np.ndarray, c_hat: np.ndarray, j: int, Y: np.ndarray, rule: StrokeRule, after: bool = False, last: np.ndarray | None = None) -> Targets:
    """Index prediction from predicted positions Y (2, L stride + 1) at t_k and the box instants, then eq. (21) and the boxes.

    The reference the compiled step (:func:`prepare`) is tested against.
    """
    J = predict_indexes(points, j, Y, rule.M, rule.reach, rule.stride, rule.half_box, rule.hold, last)
    box_lo, box_hi = stroke_boxes(points, J, rule.half_box, UNBOUNDED, rule.stride)
    return Targets(J=J, r=desired_reference(c_hat, J, after), box_lo=box_lo, box_hi=box_hi)


@dataclass(frozen=True)
class StrokeRule:
    """The index predictor's reach and the stroke boxes' half width (tolerances chosen together; README)."""

    reach: float  # a point fits an interval if within this of its box instants: half_box + accept
    half_box: float  # S_k: |y_s - c_j| <= delta - margin (- a T_p^2 / 8 with boxes at the T_p instants)
    M: int  # at most M points per interval
    stride: int  # box points per T_s: 1 (t_k+l only, assumption (15)) or sets.box_points N
    hold: float = 0.0  # a point the last plan was for fits within reach + hold (the robust option's position margin)

    @classmethod
    def from_config(cls, cfg: Config) -> "StrokeRule":
        """Boxes at the T_s instants with ``sets.intersample: paper``, else at :func:`dualstage.sets.box_points`
        points of every T_p interval, shrunk by :func:`dualstage.sets.box_chord_bound` (0 with the hull: the
        path lies within its values there; else a (T_p / q)^2 / 8), so a point within half_box of all of them
        is within delta - margin between them."""
        tol = cfg.tolerances
        half = cfg.stroke.delta - tol.stroke_box_margin
        stride = 1
        if cfg.sets.intersample != "paper":
            stride = box_points(cfg) * cfg.timing.N
            half -= box_chord_bound(cfg)
        return cls(half + tol.accept, half, cfg.timing.M, stride, robust_position_margin(cfg))


def choose(candidate, shifted: np.ndarray, violation, tol: float, late: bool = False) -> tuple[np.ndarray, str]:
    """The QP's plan if it has one, else the previous plan shifted on (recursive feasibility).

    A QP path returns only a plan it has verified against its constraints to
    ``tolerances.verify`` (:class:`DenseQP`, :class:`ReferenceQP`), so only
    the fallback is checked here: ``violation(plan)`` is its largest
    constraint violation, and the status says which was applied and whether
    the fallback verified.
    """
    if candidate is not None:
        return candidate, STATUS_OPTIMAL
    if violation(shifted) > tol:
        return shifted, STATUS_UNVERIFIED
    return shifted, STATUS_LATE if late else STATUS_FALLBACK


STATUS_ORDER = (STATUS_UNVERIFIED, STATUS_FALLBACK, STATUS_LATE, STATUS_OPTIMAL)  # least reassuring first


def worst(statuses) -> str:
    """The status of a step from those of its axes: the least reassuring one."""
    return min(statuses, key=STATUS_ORDER.index)


def constraint_bounds(model: GovernorModel, x: np.ndarray, box_lo: np.ndarray, box_hi: np.ndarray):
    """Bounds of the stacked constraints [Hw; box_w] w for state x: (lower, upper)."""
    offset = model.box_x @ x
    upper = np.r_[model.h - model.Hx @ x, box_hi - offset]
    lower = np.r_[np.full(len(model.h), -np.inf), box_lo - offset]
    return lower, upper


def violation(model: GovernorModel, x: np.ndarray, w: np.ndarray, box_lo: np.ndarray, box_hi: np.ndarray) -> float:
    """Largest violation of P-tilde (unit rows) and of the stroke boxes [m] by plan w (<= 0: admissible)."""
    pset = model.Hx @ x + model.Hw @ w - model.h
    y = model.box_x @ x + model.box_w @ w
    return float(max(pset.max(), (y - box_hi).max(), (box_lo - y).max()))


class DenseQP:
    """A QP  min 0.5 w'Hw + f'w  s.t.  lower <= A w <= upper  in DAQP, set up once.

    H and A are fixed; each :meth:`solve` updates only f and the bounds and
    warm-starts from the last active set: DAQP's own (the same rows), or, with
    ``successor`` (row i's constraint one T_s later is row successor[i], -1:
    none), the last active set carried one step on, as the plan is. Shared by
    every planning controller (:mod:`dualstage.controllers.planning`).
    """

    def __init__(self, hessian: np.ndarray, A: np.ndarray, tol: float, check_tol: float, successor: np.ndarray | None = None):
        self.qp = daqp.Model()
        self.A = np.ascontiguousarray(A)
        m = A.shape[0]
        n = hessian.shape[0]
        self.cold = np.zeros(m, dtype=np.int32)
        flag, _ = self.qp.setup(hessian, np.zeros(n), self.A, np.full(m, 1e30), np.full(m, -1e30), self.cold)
        if flag < 0:
            raise RuntimeError(f"DAQP setup failed (exit flag {flag})")
        self.qp.settings = {"primal_tol": tol}
        self.check_tol = check_tol
        self.successor = successor
        self.lam = None  # the last optimum's multipliers (> 0: upper bound active, < 0: lower)
        self.carried = np.zeros(m, dtype=np.int32)  # the warm start's sense, rewritten every step

    def _shifted_start(self) -> np.ndarray | None:
        if self.successor is None or self.lam is None:
            return None
        carry_active(self.lam, self.successor, self.carried)
        return self.carried

    def solve(self, f: np.ndarray, lower: np.ndarray, upper: np.ndarray) -> np.ndarray | None:
        """The optimum, or None if the solver did not find a point that meets the constraints.

        A warm start from an active set left by an infeasible problem (a
        measured state outside the set, under model mismatch) can end in a
        point DAQP calls optimal that is not feasible; the answer is checked
        (to ``check_tol``, the acceptance tolerance of a QP answer) and, if it
        fails, solved once more from a cold start.
        """
        for sense in (self._shifted_start(), self.cold):
            self.qp.update(f=f, bupper=upper, blower=lower, sense=sense)
            w, _, flag, info = self.qp.solve()
            if flag in DAQP_OPTIMAL and excess(self.A, w, lower, upper) <= self.check_tol:
                self.lam = info["lam"]
                return w
        self.lam = None
        return None


class FastQP:
    """The QP of eq. (17) in DAQP (:class:`DenseQP`): per step only f and the bounds change."""

    def __init__(self, model: GovernorModel, tol: Tolerances):
        self.model = model
        self.qp = DenseQP(model.hessian, np.vstack([model.Hw, model.box_w]), tol.solver, tol.verify)

    def solve(self, x: np.ndarray, r: np.ndarray, box_lo: np.ndarray, box_hi: np.ndarray) -> np.ndarray | None:
        """The optimal plan w, or None if the solver did not find one."""
        lower, upper = constraint_bounds(self.model, x, box_lo, box_hi)
        return self.qp.solve(linear_term(self.model, r), np.maximum(lower, -INFINITE), upper)


class ReferenceQP:
    """The same QP in cvxpy (Parameters, DPP), solved by Clarabel: the independent reference path."""

    def __init__(self, model: GovernorModel, tol: Tolerances):
        import cvxpy as cp  # only this path needs it (slow to import)

        self.cp = cp
        self.model = model
        nbar = model.nbar
        self.w = cp.Variable(nbar + 1)
        self.rhs = cp.Parameter(len(model.h))  # h - Hx x
        self.lo = cp.Parameter(len(model.box_w))  # box bounds minus the state's part
        self.hi = cp.Parameter(len(model.box_w))
        self.delta_r = cp.Parameter(nbar)
        self.r_end = cp.Parameter()
        objective = model.block_weight * cp.sum_squares(self.w[:-1] - self.delta_r) + model.end_weight * cp.square(
            self.r_end - self.w[-1]
        )
        constraints = [model.Hw @ self.w <= self.rhs, model.box_w @ self.w >= self.lo, model.box_w @ self.w <= self.hi]
        self.problem = cp.Problem(cp.Minimize(objective), constraints)
        assert self.problem.is_dpp()
        self.options = {"tol_feas": tol.solver, "tol_gap_abs": tol.solver, "tol_gap_rel": tol.solver}
        self.verify_tol = tol.verify

    def solve(self, x: np.ndarray, r: np.ndarray, box_lo: np.ndarray, box_hi: np.ndarray) -> np.ndarray | None:
        offset = self.model.box_x @ x
        self.rhs.value = self.model.h - self.model.Hx @ x
        self.lo.value = box_lo - offset
        self.hi.value = box_hi - offset
        self.delta_r.value = r[:-1] - r[-1]
        self.r_end.value = float(r[-1])
        cp = self.cp
        try:
            self.problem.solve(solver=cp.CLARABEL, **self.options)
        except cp.SolverError:
            return None
        if self.problem.status not in (cp.OPTIMAL, cp.OPTIMAL_INACCURATE) or self.w.value is None:
            return None
        w = np.array(self.w.value)
        return w if violation(self.model, x, w, box_lo, box_hi) <= self.verify_tol else None

