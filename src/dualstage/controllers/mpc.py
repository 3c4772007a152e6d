"""Baseline: bounded tracking-error MPC, in the spirit of Di Cairano & Goldsmith (ACC 2016, the paper's [12]).

It optimises the slow-stage command sequence u_0..u_(nbar-1) (one per T_s)
directly, over the ECG's horizon and prediction model (T_p = T_s/N):

    minimise    sum_l q (y(t_k+l) - r(t_k+l))^2 + sum_i q_du (u_i - u_(i-1))^2
    subject to  z in Y at the ECG set's constrained points of every T_p interval of the horizon
                (x(nbar N), u_(nbar-1)) in O_inf of the reference governor   (terminal set)
                y in S_k at the box instants of l = 1..nbar+1   (the bounded tracking error;
                                                                 governor.StrokeRule)

with the ECG's index prediction, desired sequence (21) and stroke boxes. The
terminal set is the admissible set of :mod:`dualstage.sets` with nbar = 0:
from a state in it, holding the last command forever is admissible, so the
previous solution shifted by one step (holding u_(nbar-1) once more) is
always feasible (recursive feasibility), and it is the fallback. The QP is
condensed (variables u only), its rows made irredundant once over (x, u)
(the same removal as the ECG's set), and solved by DAQP set up once, like
the ECG's fast path, so their controller times compare fairly.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .base import register
from .planning import PlanModel, PlanningController


@dataclass(frozen=True)
class Params:
    horizon: int = 0  # number of T_s steps optimised; 0 takes governor.nbar (the ECG's)
    tracking_weight: float = 1.0  # q [1/m^2]: position tracking of the desired sequence (21)
    rate_weight: float = 0.01  # q_du [1/m^2]: change of command between steps

    def __post_init__(self):
        if not (isinstance(self.horizon, int) and self.horizon >= 0):
            raise ValueError(f"horizon: must be an integer >= 0 (got {self.horizon!r})")
        if not self.tracking_weight > 0:
            raise ValueError(f"tracking_weight: must be > 0 (got {self.tracking_weight})")
        if not self.rate_weight >= 0:
            raise ValueError(f"rate_weight: must be >= 0 (got {self.rate_weight})")


@dataclass(frozen=True)
class MpcModel:
    """Condensed prediction over the horizon: everything that does not change between steps."""

    Gx: np.ndarray  # constraint rows G_x x + G_u u <= g (unit rows, irredundant over (x, u))
    Gu: np.ndarray
    g: np.ndarray
    pos_x: np.ndarray  # y(t_k+l) = pos_x[l-1] x + pos_u[l-1] u, l = 1..L
    pos_u: np.ndarray
    box_x: np.ndarray  # the same at the stroke boxes' instants (governor.StrokeRule.stride per T_s)
    box_u: np.ndarray
    horizon: int


def mpc_model(cfg, params: Params, terminal, axis: int = 0) -> MpcModel:
    """Build the condensed prediction and rows of one axis from its prediction model, Y (tightened as the ECG's) and its terminal set."""
    from ..governor import StrokeRule, box_instants
    from ..sets import bounds_at_instants, box_maps, constrained_outputs, constraint_points, inner_positions, normalise, offset_maps, prediction_model, remove_redundant

    model = prediction_model(cfg, axis)
    A, B = model.A, model.B
    n, N = model.n, cfg.timing.N
    H = params.horizon or cfg.governor.nbar
    lo, hi = bounds_at_instants(cfg, axis, H - 1)  # its plan is an ECG plan of H - 1 blocks (sets.admitted_margins)
    maps, (_, left_limits), boxes = offset_maps(cfg, axis), constraint_points(cfg), box_maps(cfg, axis)
    dim = n + H
    X = np.hstack([np.eye(n), np.zeros((n, H))])  # x(sub-step) over (x0, u)
    rows, bounds, at_tp = [], [], []
    for step in range(H + 1):  # the last step holds u_(H-1): it only gives the position at t_k+H+1
        E = np.zeros((1, dim))
        E[0, n + min(step, H - 1)] = 1.0
        for sub in range(N):
            if step < H:  # Y at the same points as the ECG's set (sets.constrained_outputs), block ends included
                for Z in constrained_outputs(X, E, maps, left_limits and sub == N - 1):
                    rows += [Z, -Z]
                    bounds += [hi, -lo]
            at_tp += inner_positions(X, E, boxes)  # the stroke boxes' points inside the T_p interval
            X = A @ X + B @ E
            at_tp.append(X[0])
        if step == H - 1:  # the terminal state (x(H N), u_(H-1)) in O_inf of the reference governor
            T = np.vstack([X, E])
            rows.append(terminal.H @ T)
            bounds.append(terminal.h)
    Gall, gall = normalise(np.vstack(rows), np.concatenate(bounds))
    Gall, gall = remove_redundant(Gall, gall)
    at_tp = np.array(at_tp)
    per = N * (len(boxes[0]) - 1)  # box points per T_s
    pos, box = at_tp[per - 1 :: per], box_instants(at_tp, per, StrokeRule.from_config(cfg).stride)
    return MpcModel(Gx=Gall[:, :n], Gu=Gall[:, n:], g=gall, pos_x=pos[:, :n], pos_u=pos[:, n:], box_x=box[:, :n], box_u=box[:, n:], horizon=H)


def tracking_terms(pos_x: np.ndarray, pos_w: np.ndarray, weight: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Hessian and linear-term maps of  weight * sum_l (y(t_k+l) - r(t_k+l))^2,  l = 1..L, y = pos_x x + pos_w w.

    The desired positions are r(t_k+1..t_k+L-1) and, for the last instant,
    r(t_k+L-1) again (the desired sequence (21) has L values, r(t_k..t_k+L-1)):
    r_future = select @ r. Returns (H, F_x, F_r) with f = F_x x + F_r r.
    """
    L = pos_x.shape[0]
    select = np.eye(L, k=1)
    select[-1, -1] = 1.0
    return 2.0 * weight * pos_w.T @ pos_w, 2.0 * weight * pos_w.T @ pos_x, -2.0 * weight * pos_w.T @ select


def mpc_plan(m: MpcModel, params: Params) -> PlanModel:
    """The MPC as a plan w = u_0..u_(H-1): it shifts by dropping u_0 and holding u_(H-1) once more."""
    H = m.horizon
    hessian, Fx, Fr = tracking_terms(m.pos_x, m.pos_u, params.tracking_weight)
    diff = np.eye(H) - np.eye(H, k=-1)  # u_i - u_(i-1); u_(-1), the last command, enters the linear term
    hessian = hessian + 2.0 * params.rate_weight * diff.T @ diff
    f_last = np.zeros(H)
    f_last[0] = -2.0 * params.rate_weight
    shift = np.eye(H, k=1)
    shift[-1, -1] = 1.0
    command = np.zeros(H)
    command[0] = 1.0
    return PlanModel(
        Ax=m.Gx, Aw=m.Gu, b=m.g, pos_x=m.pos_x, pos_w=m.pos_u, box_x=m.box_x, box_w=m.box_u, hessian=hessian,
        Fx=Fx, Fr=Fr, f_last=f_last, shift=shift, command=command, hold=np.ones(H),
    )  # fmt: skip


@register
class BoundedTrackingErrorMPC(PlanningController):
    kind = "mpc"
    Params = Params

    @classmethod
    def horizons(cls, cfg, params):
        return (0,)  # the terminal set: the reference governor's

    def __init__(self, name, params, cfg, resources):
        super().__init__(name, params, cfg, resources)
        from ..sets import set_axes

        built = {a: resources.cached((self.kind, params, a), lambda a=a: mpc_model(cfg, params, resources.admissible_set(0, a), a)) for a in set_axes(cfg)}
        self.models = [built.get(a, built[0]) for a in range(2)]  # axes with one model share it, as their sets do: built once
        self.setup([mpc_plan(m, params) for m in self.models])
