"""The shared planner of the ECG-like controllers: the paper's ECG, the tracking ECG and the MPC baseline.

Each of them, per axis, re-plans a vector w every T_s with one QP

    minimise    0.5 w' H w + f' w,      f = F_x x + F_r r + f_last v_(k-1)
    subject to  A_x x + A_w w <= b                    (P-tilde, or the MPC's rows)
                lo_i <= y(s_i) <= hi_i                (stroke boxes S_k at the box instants s_i:
                                                       t_k+l, or every T_p instant; governor.StrokeRule)
                y(t_k+l) = pos_x[l-1] x + pos_w[l-1] w, y(s_i) = box_x[i-1] x + box_w[i-1] w

and applies the command v = c' w. What differs between them is only the data
of :class:`PlanModel` (what w means, the shift that carries the last plan one
T_s on, the cost): the step itself -- shift, predicted positions, index
prediction, desired sequence (21), stroke boxes, QP bounds and linear term,
solve, verification, fallback, the :class:`~.base.Decision` -- is here, once.

The per-step work other than the QP runs in compiled kernels
(:func:`dualstage.governor.prepare` before the solves, ``finish`` after), so
that the step's time is mostly the solver's (benchmarks/bench_governor.py
reports the split).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from .base import STATUS_OPTIMAL, Controller, Decision, Observation, Problem

EQ21_READINGS = ("machined_by", "interval_end")
"""Eq. (21), r(t_k+l) = c-hat at: the first point not yet machined by t_k+l (``machined_by``, the formula
with j(k+l|k) the last point machined by t_k+l), or the first point after those machined within
[t_k+l, t_k+l+1) (``interval_end``, the paper's sentence "the first point outside of the sequence to be
machined within the current sampling period")."""


@dataclass(frozen=True)
class PlanModel:
    """Everything a planning controller's QP of one axis needs that does not change between steps."""

    Ax: np.ndarray  # admissibility rows, state part (m, n)
    Aw: np.ndarray  # ... plan part (m, nv)
    b: np.ndarray
    pos_x: np.ndarray  # y(t_k+l) = pos_x[l-1] x + pos_w[l-1] w, l = 1..L
    pos_w: np.ndarray
    box_x: np.ndarray  # the same at the stroke boxes' instants (governor.StrokeRule.stride per T_s)
    box_w: np.ndarray
    hessian: np.ndarray  # H of 0.5 w'Hw (constant: DAQP is set up once)
    Fx: np.ndarray  # f = Fx x + Fr r + f_last v_(k-1); r: the desired sequence r(t_k..t_k+L-1)
    Fr: np.ndarray
    f_last: np.ndarray
    shift: np.ndarray  # the previous plan carried one T_s on: w_shifted = shift @ w
    command: np.ndarray  # v = command @ w
    hold: np.ndarray  # position * hold: the plan that holds a position from rest there (admissible if it is in V')

    @property
    def A(self) -> np.ndarray:
        """The stacked constraint matrix of the QP: admissibility rows, then the positions at the box instants (S_k)."""
        return np.vstack([self.Aw, self.box_w])


def row_successors(pm: PlanModel, cfg, axis: int = 0) -> np.ndarray:
    """For each row of the QP's constraints, the row that is the same constraint one T_s later (-1: none).

    A plan applied for T_s takes (x, w) to (x', shift w) with x' = A_N x + B_N v;
    a row a over (x', w') then reads, over (x, w), as a [[A_N, B_N c'], [0, shift]].
    Row j is row i's successor if that image of j is row i (unit rows, same
    bound). The stroke boxes move one T_s earlier. A good successor guess
    lets the QP start from the constraints that were active, in their new
    places, instead of from the same row numbers (which by then mean other instants).
    """
    from ..sets import prediction_model

    model = prediction_model(cfg, axis)
    n, nv = pm.Ax.shape[1], pm.Aw.shape[1]
    A_N, B_N = np.eye(n), np.zeros((n, 1))
    for _ in range(cfg.timing.N):
        A_N, B_N = model.A @ A_N, model.A @ B_N + model.B
    advance = np.block([[A_N, B_N @ pm.command[None, :]], [np.zeros((nv, n)), pm.shift]])
    rows = np.hstack([pm.Ax, pm.Aw])
    image = rows @ advance
    norms = np.linalg.norm(image, axis=1)
    ok = norms > 1e-12
    image[ok] /= norms[ok, None]
    match = rows @ image.T  # cosine of row i with the image of row j
    best = np.argmax(match, axis=0)
    same_bound = np.abs(pm.b[best] - pm.b / np.where(ok, norms, 1.0)) <= 1e-9 * np.maximum(1.0, np.abs(pm.b[best]))
    found = ok & (match[best, np.arange(len(best))] > 1 - 1e-10) & same_bound
    m, B = len(pm.b), pm.box_w.shape[0]
    stride = B // pm.pos_w.shape[0]
    successor = np.full(m + B, -1, dtype=np.int64)
    successor[best[found]] = np.flatnonzero(found)
    successor[m + stride :] = np.arange(m, m + B - stride)  # y(s_i) is y(s_(i - stride)) one T_s later
    return successor


def padded_plans(plans: list[PlanModel]) -> list[PlanModel]:
    """The axes' plan models with a common state dimension and row count, so the compiled kernels run both at once.

    A lower-order axis's state is padded with zeros (:func:`dualstage.plant.padded`):
    its maps get zero columns there. An axis with fewer admissibility rows
    gets rows 0 <= 1, which no plan can violate and no solver makes active.
    """
    from ..plant import pad_columns

    n = max(pm.Ax.shape[1] for pm in plans)
    m = max(len(pm.b) for pm in plans)
    out = []
    for pm in plans:
        extra = m - len(pm.b)
        out.append(
            dataclasses.replace(
                pm,
                Ax=np.vstack([pad_columns(pm.Ax, n), np.zeros((extra, n))]),
                Aw=np.vstack([pm.Aw, np.zeros((extra, pm.Aw.shape[1]))]),
                b=np.r_[pm.b, np.ones(extra)],
                pos_x=pad_columns(pm.pos_x, n),
                box_x=pad_columns(pm.box_x, n),
                Fx=pad_columns(pm.Fx, n),
            )
        )
    return out


def padded_successors(successor: np.ndarray, rows: int, padded_rows: int) -> np.ndarray:
    """A :func:`row_successors` map of ``rows`` admissibility rows, for the plan padded to ``padded_rows``."""
    moved = np.where(successor >= rows, successor + padded_rows - rows, successor)
    return np.r_[moved[:rows], np.full(padded_rows - rows, -1, dtype=np.int64), moved[rows:]]


class PlanningController(Controller):
    """A controller that re-plans w by one QP per axis per T_s (subclasses build the :class:`PlanModel`).

    Subclasses set ``self.plan_model`` (and may override :meth:`solve`) in
    ``__init__`` after calling :meth:`setup`; ``eq21`` (a Params field, if
    the kind has one) picks the reading of eq. (21).
    """

    enforces_constraints = True
    shifted_warm_start = True  # warm-start DAQP from the last active set carried one T_s on (row_successors)

    def setup(self, plan_models: list[PlanModel]) -> None:
        """Set up the QPs and the kernels' arrays from the plan model of each axis (x, y)."""
        from .. import governor  # solvers and compiled kernels are loaded only when a controller is built

        self.g = governor
        tol = self.cfg.tolerances
        padded = padded_plans(plan_models)
        self.plan_model = pm = padded[0]
        self.A = [np.ascontiguousarray(p.A) for p in padded]
        if np.array_equal(self.A[0], self.A[1]):  # one model for both axes: one copy, still in cache for the second
            self.A[1] = self.A[0]
        self.qps = []
        for a, (plan, p) in enumerate(zip(plan_models, padded)):
            successor = padded_successors(row_successors(plan, self.cfg, a), len(plan.b), len(p.b)) if self.shifted_warm_start else None
            self.qps.append(governor.DenseQP(p.hessian, self.A[a], tol.solver, tol.verify, successor))
        self.verify_tol = tol.verify
        rule = governor.StrokeRule.from_config(self.cfg)
        self.rule = (rule.reach, rule.half_box, rule.M, rule.stride, rule.hold)
        self.after = getattr(self.params, "eq21", EQ21_READINGS[0]) == "interval_end"
        stack = lambda keys: tuple(np.array([getattr(p, k) for p in padded], dtype=float) for k in keys)  # noqa: E731
        Ax, b, box_x, box_w, Fx, Fr, f_last = stack(("Ax", "b", "box_x", "box_w", "Fx", "Fr", "f_last"))
        transposed = lambda M: np.ascontiguousarray(M.transpose(0, 2, 1))  # noqa: E731
        self.arrays = (transposed(Ax), b, box_x, transposed(box_x), box_w, Fx, Fr, f_last, governor.shift_source(pm.shift))
        self.positions = stack(("pos_x", "pos_w"))
        self.buffers = governor.step_buffers(len(pm.b), pm.box_w.shape[0], pm.Aw.shape[1], rule.stride)
        self._compile()  # prepare compiles the index predictor and the boxes it calls

    def _compile(self) -> None:
        """Compile the kernels for these array types now, not in the first control step."""
        pm = self.plan_model
        nv, n = pm.Aw.shape[1], pm.Ax.shape[1]
        pts = np.zeros((2, 2))
        g = self.g
        L = pm.pos_w.shape[0]
        g.prepare(True, np.zeros((2, nv)), np.zeros((2, n)), np.zeros(2), self.arrays, pts, pts, 0, 1.0, 1.0, 1, self.rule[3], self.after, self.buffers, 0.0, np.zeros(L + 1, dtype=np.int64))
        lower, upper = self.buffers[5:7]
        g.excess(self.A[0], np.zeros(nv), lower[0], upper[0])
        g.carry_active(np.zeros(len(lower[0])), np.full(len(lower[0]), -1), np.zeros(len(lower[0]), dtype=np.int32))
        g.finish(np.zeros((2, n)), np.zeros((2, nv)), *self.positions, np.ascontiguousarray(pm.command, dtype=float))

    def reset(self, problem: Problem) -> None:
        self.points = np.ascontiguousarray(problem.points, dtype=float)
        self.c_hat = np.ascontiguousarray(problem.reference, dtype=float)
        start = problem.x0[:, 0]
        self.plan = start[:, None] * self.plan_model.hold[None, :]
        self.last = start.astype(float).copy()
        self.command_vec = np.ascontiguousarray(self.plan_model.command, dtype=float)
        self.nothing_held = np.zeros(self.plan_model.pos_w.shape[0] + 1, dtype=np.int64)
        self.last_J = self.nothing_held

    def solve(self, axis: int, x, f, lower, upper, r, box_lo, box_hi):
        """(the QP's plan or None, whether it was late): DAQP; the ECG overrides it for faults and its cvxpy path."""
        return self.qps[axis].solve(f, lower, upper), False

    def step(self, obs: Observation) -> Decision:
        g = self.g
        x = obs.x
        reach, half, M, stride, hold = self.rule
        J = g.prepare(obs.k == 0, self.plan, x, self.last, self.arrays, self.points, self.c_hat, obs.j, reach, half, M, stride, self.after, self.buffers, hold, self.last_J)
        shifted, _, r, box_lo, box_hi, lower, upper, f = self.buffers
        plan = np.empty_like(shifted)
        status = STATUS_OPTIMAL
        for a in range(2):
            w, late = self.solve(a, x[a], f[a], lower[a], upper[a], r[a], box_lo[a], box_hi[a])
            if w is None:  # the fallback, checked (a QP path returns only a verified plan)
                lo, up = lower[a], upper[a]
                w, fallback = g.choose(w, shifted[a], lambda p: g.excess(self.A[a], p, lo, up), self.verify_tol, late)
                status = g.worst((status, fallback))
            plan[a] = w
        self.plan = plan
        predicted, command = g.finish(x, plan, *self.positions, self.command_vec)
        self.last = command
        self.last_J = J if status == STATUS_OPTIMAL else self.nothing_held  # hold only what a solved plan was made for
        return Decision(command=command, status=status, predicted=predicted, planned=J)
