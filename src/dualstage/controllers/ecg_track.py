"""Beyond the paper: the tracking ECG, the ECG with its cost on the predicted positions (docs/beyond-the-paper.md).

The same decision variables w = (x-bar_1..x-bar_nbar, rho), the same P-tilde,
stroke boxes S_k, index prediction and desired sequence (21) as the paper's
ECG (:mod:`.ecg`), but the cost asks the *position* to follow r, not the
command:

    q sum_(l=1..nbar+1) (y(t_k+l) - r(t_k+l))^2  +  R (r(t_k+nbar) - rho)^2
      + q_du sum_(i=0..nbar) (v_i - v_(i-1))^2

with r(t_k+nbar+1) = r(t_k+nbar), v_i = x-bar_(i+1) + rho the command held on
[t_k+i, t_k+i+1) (v_nbar = rho) and v_(-1) the last command applied. The
predicted positions are affine in (x, w), so the Hessian is constant and
DAQP is set up once, as for the ECG. The small rate term (our choice) damps
the command's chatter between steps, as the MPC baseline's does, and keeps
the ECG's fixed point: at rest at an admissible r with the last command r,
every term is zero at x-bar = 0, rho = r, and the Hessian is positive
definite, so that is the unique optimum (tests/test_ecg_track.py).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .base import register
from .ecg import RegisterPlanner, check_eq21, register_plan
from .mpc import tracking_terms
from .planning import PlanModel


@dataclass(frozen=True)
class Params:
    tracking_weight: float = 1.0  # q [1/m^2]: predicted positions against the desired sequence (21)
    end_weight: float = 0.01  # R [1/m^2]: rho against r(t_k+nbar), as the ECG's R (eq. 17)
    rate_weight: float = 0.001  # q_du [1/m^2]: change of command between T_s steps (config: why this value)
    eq21: str = "interval_end"  # the reading of eq. (21) (planning.EQ21_READINGS); faster on every shipped pattern

    def __post_init__(self):
        if not self.tracking_weight > 0:
            raise ValueError(f"tracking_weight: must be > 0 (got {self.tracking_weight})")
        if not self.end_weight > 0:
            raise ValueError(f"end_weight: must be > 0 (got {self.end_weight})")
        if not self.rate_weight >= 0:
            raise ValueError(f"rate_weight: must be >= 0 (got {self.rate_weight})")
        check_eq21(self.eq21)


def tracking_plan(model, params: Params) -> PlanModel:
    """The tracking cost over the ECG's plan w = (x-bar, rho) (see the module docstring)."""
    nbar = model.nbar
    nv = nbar + 1
    hessian, Fx, Fr = tracking_terms(model.pos_x, model.pos_w, params.tracking_weight)
    hessian = hessian.copy()
    hessian[nbar, nbar] += 2.0 * params.end_weight
    Fr = Fr.copy()
    Fr[nbar, nbar] -= 2.0 * params.end_weight
    commands = np.eye(nv)  # v_0..v_nbar from w
    commands[:, -1] = 1.0
    diff = (np.eye(nv) - np.eye(nv, k=-1)) @ commands  # v_i - v_(i-1); v_(-1) enters the linear term
    hessian += 2.0 * params.rate_weight * diff.T @ diff
    f_last = -2.0 * params.rate_weight * diff[0]
    return register_plan(model, hessian, Fx, Fr, f_last)


@register
class TrackingECG(RegisterPlanner):
    kind = "ecg_track"
    Params = Params

    def plan_for(self, model) -> PlanModel:
        return tracking_plan(model, self.params)
