"""The extended command governor of the paper (Sec. IV), one QP per axis per step.

Each step: predict the machined indexes from the previous plan shifted by one
block (maximal, at most M per interval, eq. 15); build the desired sequence
(21) and the stroke boxes S_k; solve (17) per axis; verify the answer
against P-tilde and S_k; apply v = x-bar_1 + rho (18). If a solve fails or
its answer does not verify, apply the previous plan shifted by one block,
which recursive feasibility makes admissible, and say so in the status.
The step is the shared planner's (:mod:`.planning`); this module gives it
the plan w = (x-bar, rho) and the cost (17).
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from .base import register
from .planning import EQ21_READINGS, PlanModel, PlanningController


@dataclass(frozen=True)
class Params:
    qp: str = "fast"  # 'fast' (DAQP, the default) or 'reference' (cvxpy + Clarabel)
    eq21: str = "machined_by"  # the reading of eq. (21): 'machined_by' or 'interval_end' (planning.EQ21_READINGS)
    deadline_s: float = 0.0  # a solve that takes longer is discarded as late (0: no deadline)
    fault_fraction: float = 0.0  # fault injection: this fraction of solves fails ...
    fault_kind: str = "fail"  # ... as a solver failure ('fail') or as a missed deadline ('timeout')
    fault_seed: int = 0

    def __post_init__(self):
        if self.qp not in ("fast", "reference"):
            raise ValueError(f"qp: must be fast or reference (got {self.qp!r})")
        check_eq21(self.eq21)
        if not self.deadline_s >= 0:
            raise ValueError(f"deadline_s: must be >= 0 s (got {self.deadline_s})")
        if not 0.0 <= self.fault_fraction <= 1.0:
            raise ValueError(f"fault_fraction: must be in [0, 1] (got {self.fault_fraction})")
        if self.fault_kind not in ("fail", "timeout"):
            raise ValueError(f"fault_kind: must be fail or timeout (got {self.fault_kind!r})")


def check_eq21(reading: str) -> None:
    if reading not in EQ21_READINGS:
        raise ValueError(f"eq21: must be one of {', '.join(EQ21_READINGS)} (got {reading!r})")


def register_plan(model, hessian: np.ndarray, Fx: np.ndarray, Fr: np.ndarray, f_last: np.ndarray) -> PlanModel:
    """The plan w = (x-bar_1..x-bar_nbar, rho) over P-tilde, with a given cost (the ECG's and the tracking ECG's)."""
    nbar = model.nbar
    nv = nbar + 1
    shift = np.zeros((nv, nv))  # x-bar_2..x-bar_nbar, a zero block, the same rho (governor.shift)
    shift[np.arange(nbar - 1), np.arange(1, nbar)] = 1.0
    shift[nbar, nbar] = 1.0
    command = np.zeros(nv)
    command[0] += 1.0  # v = x-bar_1 + rho (18)
    command[-1] += 1.0
    hold = np.zeros(nv)
    hold[-1] = 1.0
    return PlanModel(
        Ax=model.Hx, Aw=model.Hw, b=model.h, pos_x=model.pos_x, pos_w=model.pos_w,
        box_x=model.box_x, box_w=model.box_w, hessian=hessian,
        Fx=Fx, Fr=Fr, f_last=f_last, shift=shift, command=command, hold=hold,
    )  # fmt: skip


def ecg_plan(model) -> PlanModel:
    """Cost (17): f = -2 (N Q (r_0..r_(nbar-1) - r_nbar), R r_nbar) is linear in r alone (governor.linear_term)."""
    nbar = model.nbar
    Fr = np.zeros((nbar + 1, nbar + 1))
    Fr[:nbar, :nbar] = np.eye(nbar)
    Fr[:nbar, nbar] = -1.0
    Fr *= -2.0 * model.block_weight
    Fr[nbar, nbar] = -2.0 * model.end_weight
    return register_plan(model, model.hessian, np.zeros((nbar + 1, model.n)), Fr, np.zeros(nbar + 1))


class RegisterPlanner(PlanningController):
    """A planner over the ECG's plan w = (x-bar, rho) and P-tilde of horizon governor.nbar (the paper's ECG and
    the tracking ECG); subclasses give the cost (:meth:`plan_for`)."""

    @classmethod
    def horizons(cls, cfg, params):
        return (cfg.governor.nbar,)

    def __init__(self, name, params, cfg, resources):
        from .. import governor  # solvers are loaded only when a controller is built

        super().__init__(name, params, cfg, resources)
        self.models = [governor.governor_model(resources.admissible_set(cfg.governor.nbar, a), cfg, a) for a in range(2)]
        self.setup([self.plan_for(m) for m in self.models])

    def plan_for(self, model) -> PlanModel:
        raise NotImplementedError


@register
class ExtendedCommandGovernor(RegisterPlanner):
    kind = "ecg"
    Params = Params
    shifted_warm_start = False  # few constraints are active at its optimum: DAQP's own warm start needs ~1 iteration

    def __init__(self, name, params, cfg, resources):
        from .. import governor

        super().__init__(name, params, cfg, resources)
        self.reference_qps = [governor.ReferenceQP(m, cfg.tolerances) for m in self.models] if params.qp == "reference" else None
        self.plain = self.reference_qps is None and params.fault_fraction == 0 and params.deadline_s == 0  # nothing to inject or time

    def plan_for(self, model) -> PlanModel:
        return ecg_plan(model)

    def reset(self, problem):
        super().reset(problem)
        self.faults = np.random.default_rng(self.params.fault_seed)

    def solve(self, axis, x, f, lower, upper, r, box_lo, box_hi):
        """(plan or None, whether it missed its deadline); injected faults act here."""
        if self.plain:
            return self.qps[axis].solve(f, lower, upper), False
        p = self.params
        injected = p.fault_fraction > 0 and self.faults.random() < p.fault_fraction
        if injected and p.fault_kind == "fail":
            return None, False
        t0 = time.perf_counter()
        if self.reference_qps is None:
            w = self.qps[axis].solve(f, lower, upper)
        else:
            w = self.reference_qps[axis].solve(x, r, box_lo, box_hi)
        late = (injected and p.fault_kind == "timeout") or (p.deadline_s > 0 and time.perf_counter() - t0 > p.deadline_s)
        return (None, True) if late else (w, False)
