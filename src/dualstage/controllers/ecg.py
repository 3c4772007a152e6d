"""The extended command governor of the paper (Sec. IV), one QP per axis per step.

Each step: predict the machined indexes from the previous plan shifted by one
block (maximal, at most M per interval, eq. 15); build the desired sequence
(21) and the stroke boxes S_k; solve (17) per axis; verify the answer
against P-tilde and S_k; apply v = x-bar_1 + rho (18). If a solve fails or
its answer does not verify, apply the previous plan shifted by one block,
which recursive feasibility makes admissible, and say so in the status.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from .base import Controller, Decision, Observation, Problem, register


@dataclass(frozen=True)
class Params:
    qp: str = "fast"  # 'fast' (DAQP, the default) or 'reference' (cvxpy + Clarabel)
    deadline_s: float = 0.0  # a solve that takes longer is discarded as late (0: no deadline)
    fault_fraction: float = 0.0  # fault injection: this fraction of solves fails ...
    fault_kind: str = "fail"  # ... as a solver failure ('fail') or as a missed deadline ('timeout')
    fault_seed: int = 0

    def __post_init__(self):
        if self.qp not in ("fast", "reference"):
            raise ValueError(f"qp: must be fast or reference (got {self.qp!r})")
        if not self.deadline_s >= 0:
            raise ValueError(f"deadline_s: must be >= 0 s (got {self.deadline_s})")
        if not 0.0 <= self.fault_fraction <= 1.0:
            raise ValueError(f"fault_fraction: must be in [0, 1] (got {self.fault_fraction})")
        if self.fault_kind not in ("fail", "timeout"):
            raise ValueError(f"fault_kind: must be fail or timeout (got {self.fault_kind!r})")


@register
class ExtendedCommandGovernor(Controller):
    kind = "ecg"
    Params = Params
    enforces_constraints = True

    @classmethod
    def horizons(cls, cfg, params):
        return (cfg.governor.nbar,)

    def __init__(self, name, params, cfg, resources):
        from .. import governor  # solvers are loaded only when a controller is built

        super().__init__(name, params, cfg, resources)
        self.g = governor
        self.aset = resources.admissible_set(cfg.governor.nbar)
        self.model = governor.governor_model(self.aset, cfg)
        self.qps = [governor.QP_PATHS[params.qp](self.model, cfg.tolerances) for _ in range(2)]
        self.verify_tol = cfg.tolerances.verify
        self.rule = governor.StrokeRule.from_config(cfg)
        governor.warm_up()

    def reset(self, problem: Problem) -> None:
        self.points = np.ascontiguousarray(problem.points)
        self.c_hat = problem.reference
        nbar = self.model.nbar
        self.plan = np.array([self.g.hold(problem.x0[a, 0], nbar) for a in range(2)])
        self.faults = np.random.default_rng(self.params.fault_seed)

    def step(self, obs: Observation) -> Decision:
        g, model = self.g, self.model
        shifted = self.plan if obs.k == 0 else np.array([g.shift(w) for w in self.plan])
        Y = np.array([g.predicted_positions(model, obs.x[a], shifted[a]) for a in range(2)])
        tg = g.targets(self.points, self.c_hat, obs.j, Y, self.rule)
        plan = np.empty_like(shifted)
        statuses = []
        for a in range(2):
            x, lo, hi = obs.x[a], tg.box_lo[a], tg.box_hi[a]
            w, late = self._solve(a, x, tg.r[a], lo, hi)
            plan[a], status = g.choose(w, shifted[a], lambda p: g.violation(model, x, p, lo, hi), self.verify_tol, late)
            statuses.append(status)
        self.plan = plan
        command = plan[:, 0] + plan[:, -1]
        predicted = np.array([g.predicted_positions(model, obs.x[a], plan[a]) for a in range(2)])
        return Decision(command=command, status=g.worst(statuses), predicted=predicted, planned=tg.J)

    def _solve(self, axis, x, r, box_lo, box_hi):
        """(plan or None, whether it missed its deadline); injected faults act here."""
        p = self.params
        injected = p.fault_fraction > 0 and self.faults.random() < p.fault_fraction
        if injected and p.fault_kind == "fail":
            return None, False
        t0 = time.perf_counter()
        w = self.qps[axis].solve(x, r, box_lo, box_hi)
        late = (injected and p.fault_kind == "timeout") or (p.deadline_s > 0 and time.perf_counter() - t0 > p.deadline_s)
        return (None, True) if late else (w, False)
