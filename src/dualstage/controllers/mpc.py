"""Baseline: bounded tracking-error MPC, in the spirit of Di Cairano & Goldsmith (ACC 2016, the paper's [12]).

It optimises the slow-stage command sequence u_0..u_(nbar-1) (one per T_s)
directly, over the ECG's horizon and prediction model (T_p = T_s/N):

    minimise    sum_l q (y(t_k+l) - r(t_k+l))^2 + sum_i q_du (u_i - u_(i-1))^2
    subject to  z(n) in Y at every T_p instant n < nbar N          (the same Y as the ECG's set)
                (x(nbar N), u_(nbar-1)) in O_inf of the reference governor   (terminal set)
                y(t_k+l) in S_k, l = 1..nbar+1                  (the bounded tracking error)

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

from .base import Controller, Decision, Observation, Problem, register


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
    hessian: np.ndarray
    horizon: int


def mpc_model(cfg, params: Params, terminal) -> MpcModel:
    """Build the condensed QP from the prediction model, Y (tightened as the ECG's) and the terminal set."""
    from ..sets import bounds_at_instants, normalise, prediction_model, remove_redundant

    model = prediction_model(cfg)
    A, B, C, D = model.A, model.B, model.C, model.D
    n, N = model.n, cfg.timing.N
    H = params.horizon or cfg.governor.nbar
    lo, hi = bounds_at_instants(cfg)
    dim = n + H
    X = np.hstack([np.eye(n), np.zeros((n, H))])  # x(sub-step) over (x0, u)
    rows, bounds, pos = [], [], []
    for step in range(H + 1):  # the last step holds u_(H-1): it only gives the position at t_k+H+1
        E = np.zeros((1, dim))
        E[0, n + min(step, H - 1)] = 1.0
        for _ in range(N):
            if step < H:
                Z = C @ X + D @ E
                rows += [Z, -Z]
                bounds += [hi, -lo]
            X = A @ X + B @ E
        pos.append(X[0])
        if step == H - 1:  # the terminal state (x(H N), u_(H-1)) in O_inf of the reference governor
            T = np.vstack([X, E])
            rows.append(terminal.H @ T)
            bounds.append(terminal.h)
    Gall, gall = normalise(np.vstack(rows), np.concatenate(bounds))
    Gall, gall = remove_redundant(Gall, gall)
    pos = np.array(pos)
    P = pos[:, n:]
    diff = np.eye(H) - np.eye(H, k=-1)  # u_i - u_(i-1); u_(-1) enters the linear term
    hessian = 2.0 * (params.tracking_weight * P.T @ P + params.rate_weight * diff.T @ diff)
    return MpcModel(Gx=Gall[:, :n], Gu=Gall[:, n:], g=gall, pos_x=pos[:, :n], pos_u=P, hessian=hessian, horizon=H)


@register
class BoundedTrackingErrorMPC(Controller):
    kind = "mpc"
    Params = Params
    enforces_constraints = True

    @classmethod
    def horizons(cls, cfg, params):
        return (0,)  # the terminal set: the reference governor's

    def __init__(self, name, params, cfg, resources):
        from .. import governor

        super().__init__(name, params, cfg, resources)
        self.g = governor
        self.model = mpc_model(cfg, params, resources.admissible_set(0))
        m = self.model
        tol = cfg.tolerances
        self.qps = [governor.DenseQP(m.hessian, np.vstack([m.Gu, m.pos_u]), tol.solver, tol.verify) for _ in range(2)]
        self.verify_tol = cfg.tolerances.verify
        self.rule = governor.StrokeRule.from_config(cfg)
        governor.warm_up()

    def reset(self, problem: Problem) -> None:
        self.points = np.ascontiguousarray(problem.points)
        self.c_hat = problem.reference
        self.plan = np.repeat(problem.x0[:, :1], self.model.horizon, axis=1)  # hold the start
        self.last = problem.x0[:, 0].copy()

    def _positions(self, x, u):
        return np.r_[x[0], self.model.pos_x @ x + self.model.pos_u @ u]

    def _violation(self, x, u, lo, hi):
        m = self.model
        y = m.pos_x @ x + m.pos_u @ u
        return float(max((m.Gx @ x + m.Gu @ u - m.g).max(), (y - hi).max(), (lo - y).max()))

    def step(self, obs: Observation) -> Decision:
        m, g = self.model, self.g
        shifted = self.plan if obs.k == 0 else np.hstack([self.plan[:, 1:], self.plan[:, -1:]])
        Y = np.array([self._positions(obs.x[a], shifted[a]) for a in range(2)])
        tg = g.targets(self.points, self.c_hat, obs.j, Y, self.rule)
        r = np.hstack([tg.r[:, 1:], tg.r[:, -1:]])  # desired positions at t_k+1..t_k+L
        plan = np.empty_like(shifted)
        statuses = []
        for a in range(2):
            x, lo, hi = obs.x[a], tg.box_lo[a], tg.box_hi[a]
            f = 2.0 * self.params.tracking_weight * m.pos_u.T @ (m.pos_x @ x - r[a])
            f[0] -= 2.0 * self.params.rate_weight * self.last[a]
            offset = m.pos_x @ x
            upper = np.r_[m.g - m.Gx @ x, hi - offset]
            lower = np.r_[np.full(len(m.g), -np.inf), lo - offset]
            u = self.qps[a].solve(f, lower, upper)
            plan[a], status = g.choose(u, shifted[a], lambda p: self._violation(x, p, lo, hi), self.verify_tol)
            statuses.append(status)
        self.plan = plan
        self.last = plan[:, 0].copy()
        predicted = np.array([self._positions(obs.x[a], plan[a]) for a in range(2)])
        return Decision(command=plan[:, 0].copy(), status=g.worst(statuses), predicted=predicted, planned=tg.J)
