"""The offline planner: the whole pattern known in advance, one slow-stage command sequence that machines it.

An achievable reference for the online controllers, not a controller a
machine could run point by point: :meth:`OfflinePlanner.reset` plans the
whole run, :meth:`OfflinePlanner.step` replays it.

A *schedule* assigns the points, in order, to T_s intervals (at most M an
interval): interval k machines points [J_k, J_(k+1)). For a fixed schedule,
whether slow-stage commands u_0..u_(K-1) (one per T_s, both axes apart)
exist that machine it is a linear program over the whole pattern, per axis:

    x(i+1) = A x(i) + B u_(floor(i/N))            the T_p prediction model (12)
    z(i; u_k) in Y_t  for i = kN..(k+1)N           every T_p instant of interval k, with its own command,
                                                  including the left limit at t_(k+1), and at the set's
                                                  inner points of every T_p sub-step (sets.offset_maps);
                                                  Y_t is Y shrunk as the admissible set's
                                                  (sets.bounds_at_instants), so the chord argument covers
                                                  every interval between constrained points
    max_j c_j - h <= y(i) <= min_j c_j + h         the stroke box of interval k at its N+1 instants
    (x(KN), u_(K-1)) in O_inf                      holding the last command forever is admissible

with h = delta - stroke_box_margin - a T_p^2 / 8: a C^2 function strays at
most a T_p^2 / 8 from the chord between two instants T_p apart (a = the
largest |acceleration| Y allows), so every point of the interval lies within
delta - margin of the slow stage at every tick of it, wherever it is
machined. The box constraints are made elastic (one slack per interval and
axis, L1 cost), so the LP always has a solution and tells where the schedule
is too fast.

The schedule is found in two phases (a heuristic over the integer
assignment; each test is the convex program above):

1. *grow*: start from an optimistic schedule (each point at the least time
   its travel and the point rate allow, intervals cut at M points or when
   the points would not fit one stroke box); while some interval needs slack,
   split every such interval in two (one empty interval before it if it has
   one point) and solve again;
2. *compress*: remove empty intervals and merge neighbours (at most M points,
   fitting one box) while the LP stays feasible, testing candidates in
   batches and halving a batch that fails.

Complexity: the LP has about K (2 + nN) variables and K N (4 p + 4) rows
(p = 3 outputs, n = 2 states), banded; each round solves it for both axes
(HiGHS). The number of rounds grows slowly with the pattern (the split is
done everywhere at once, compression in batches); benchmarks/bench_offline.py
measures 1e3 to 1e5 points.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .base import REGISTRY, STATUS_OPTIMAL, Controller, Decision, Observation, Problem, register

STATUS_HOLDING = "holding"  # after the plan: its last command, held


@dataclass(frozen=True)
class Params:
    max_rounds: int = 5000  # give up growing (or compressing) the schedule after this many LP rounds
    compress: bool = True  # phase 2 (remove and merge intervals while feasible)
    window: int = 8  # a merge is tested on a window of this many T_s intervals either side
    warm_start: str = ""  # a configured planning controller whose schedule in planned machining starts the search ("": none)

    def __post_init__(self):
        if not (isinstance(self.max_rounds, int) and self.max_rounds >= 1):
            raise ValueError(f"max_rounds: must be an integer >= 1 (got {self.max_rounds!r})")
        if not (isinstance(self.window, int) and self.window >= 0):
            raise ValueError(f"window: must be an integer >= 0 (got {self.window!r})")
        if not isinstance(self.compress, bool):
            raise ValueError(f"compress: must be true or false (got {self.compress!r})")
        if not isinstance(self.warm_start, str):
            raise ValueError(f"warm_start: must be the name of a configured controller, or empty (got {self.warm_start!r})")


@dataclass
class Plan:
    """A feasible schedule and its commands."""

    J: np.ndarray  # interval k machines points J[k]..J[k+1]-1; shape (K + 1,)
    u: np.ndarray  # commands, shape (2, K)
    x: np.ndarray  # states at the interval boundaries t_0..t_K, shape (2, K + 1, n)
    rounds: dict  # LP solves (both axes) of each phase
    seconds: dict = None  # wall time of each phase
    grown: int = 0  # intervals after growing, before compressing

    @property
    def y(self) -> np.ndarray:
        """Positions at the interval boundaries, shape (2, K + 1)."""
        return self.x[:, :, 0]


class AxisLP:
    """The LP of one axis for any schedule of K intervals, in HiGHS (highspy), one model per K kept and re-solved.

    Variables: the commands u_0..u_(K-1), the states x(0..KN) at the T_p
    instants, one slack per interval. Everything that depends on the schedule,
    the start and the end -- the boxes, x(0), x(KN) or the terminal set --
    is a bound (an empty interval's box is unbounded), so the matrix depends on
    K alone: a model is built once per K and re-solved with new bounds from
    the last basis (HiGHS' hot start), which is what makes the many small
    window LPs of compression cheap.
    """

    KEEP = 64  # models kept (by K): the window sizes, and a few whole-pattern ones

    def __init__(self, cfg, terminal, axis: int = 0):
        from ..sets import bounds_at_instants, offset_maps, prediction_model

        m = prediction_model(cfg, axis)
        self.A, self.B, self.C, self.D = m.A, m.B[:, 0], m.C, m.D[:, 0]
        self.n, self.N = m.n, cfg.timing.N
        lo, hi = bounds_at_instants(cfg, axis)  # Y shrunk for the set's constrained points: impose it at the same points
        Gx, Gv = offset_maps(cfg, axis)
        self.inner = [(Gx[s], Gv[s]) for s in range(1, len(Gx) - 1)]  # the points inside each T_p sub-step
        tol = cfg.tolerances.verify  # an LP vertex sits on its bounds: keep it off Y by the acceptance tolerance
        self.z_lo, self.z_hi = lo + tol, hi - tol
        self.T_H, self.T_h = terminal.H, terminal.h - tol
        self.lp_tol = cfg.tolerances.solver
        self.models: dict[int, tuple] = {}

    def _model(self, K: int):
        """(HiGHS model, first box row, first terminal row) for K intervals, built once."""
        import highspy
        import scipy.sparse as sp

        if K in self.models:
            return self.models[K]
        N, n = self.N, self.n
        xcol = lambda inst, c: K + inst * n + c  # noqa: E731 - the column of state c at T_p instant inst
        scol = K + (K * N + 1) * n
        nvar = scol + K
        rows, cols, vals, lo, hi = [], [], [], [], []
        count = 0

        def add(r, c, v):
            rows.append(r), cols.append(c), vals.append(v)

        # dynamics: x(i+1) - A x(i) - B u_k = 0, i = 0..KN-1
        i = np.arange(K * N)
        for r in range(n):
            row = count + i * n + r
            add(row, xcol(i + 1, r), np.ones(len(i)))
            add(row, i // N, np.full(len(i), -self.B[r]))
            for c in range(n):
                add(row, xcol(i, c), np.full(len(i), -self.A[r, c]))
        count += K * N * n
        lo.append(np.zeros(K * N * n)), hi.append(np.zeros(K * N * n))

        def outputs(inst, kk, G, g, z_lo, z_hi):
            nonlocal count
            p = G.shape[0]
            for q in range(p):
                row = count + np.arange(len(inst)) * p + q
                for c in range(n):
                    add(row, xcol(inst, c), np.full(len(inst), G[q, c]))
                add(row, kk, np.full(len(inst), g[q]))
            count += len(inst) * p
            lo.append(np.tile(z_lo, len(inst))), hi.append(np.tile(z_hi, len(inst)))

        # Y at every instant of every interval with that interval's command (N + 1 per interval: the last is
        # the left limit at t_(k+1)), and at the set's inner points of every T_p sub-step
        kk = np.repeat(np.arange(K), N + 1)
        inst = kk * N + np.tile(np.arange(N + 1), K)
        outputs(inst, kk, self.C, self.D, self.z_lo, self.z_hi)
        k_in = np.repeat(np.arange(K), N)
        for Gx, Gv in self.inner:
            outputs(k_in * N + np.tile(np.arange(N), K), k_in, Gx, Gv, self.z_lo, self.z_hi)
        # stroke boxes, elastic: y(i) - s_k <= hi_k and y(i) + s_k >= lo_k at the N + 1 instants of interval k
        box_row = count
        for sign in (-1.0, 1.0):
            row = count + np.arange(len(inst))
            add(row, xcol(inst, 0), np.ones(len(inst)))
            add(row, scol + kk, np.full(len(inst), sign))
            count += len(inst)
        lo.append(np.full(2 * len(inst), -highspy.kHighsInf)), hi.append(np.full(2 * len(inst), highspy.kHighsInf))
        # the terminal set on (x(KN), u_(K-1)) (unbounded when the end state is given)
        term_row = count
        for q in range(len(self.T_h)):
            for c in range(n):
                add(count, xcol(K * N, c), self.T_H[q, c])
            add(count, K - 1, self.T_H[q, n])
            count += 1
        lo.append(np.full(len(self.T_h), -highspy.kHighsInf)), hi.append(np.full(len(self.T_h), highspy.kHighsInf))
        A = sp.csc_matrix((np.concatenate([np.atleast_1d(v) for v in vals]),
                           (np.concatenate([np.atleast_1d(r) for r in rows]), np.concatenate([np.atleast_1d(c) for c in cols]))),
                          shape=(count, nvar))  # fmt: skip
        lp = highspy.HighsLp()
        lp.num_col_, lp.num_row_ = nvar, count
        lp.col_cost_ = np.r_[np.zeros(scol), np.ones(K)]
        lp.col_lower_ = np.r_[np.full(scol, -highspy.kHighsInf), np.zeros(K)]
        lp.col_upper_ = np.full(nvar, highspy.kHighsInf)
        lp.row_lower_, lp.row_upper_ = np.concatenate(lo), np.concatenate(hi)
        lp.a_matrix_.format_ = highspy.MatrixFormat.kColwise
        lp.a_matrix_.start_, lp.a_matrix_.index_, lp.a_matrix_.value_ = A.indptr, A.indices, A.data
        h = highspy.Highs()
        for key, value in (("output_flag", False), ("primal_feasibility_tolerance", self.lp_tol), ("dual_feasibility_tolerance", self.lp_tol)):  # fmt: skip
            h.setOptionValue(key, value)
        h.passModel(lp)
        if len(self.models) >= self.KEEP:
            self.models.pop(next(iter(self.models)))
        self.models[K] = (h, box_row, term_row)
        return self.models[K]

    def solve(self, x0: np.ndarray, J: np.ndarray, box_lo: np.ndarray, box_hi: np.ndarray, x_end: np.ndarray | None = None):
        """(commands u (K,), states at the boundaries (K + 1, n), slack per interval (K,)) or None on failure.

        The run ends in the terminal set, or, given ``x_end``, exactly in that state (a window of a plan).
        """
        import highspy

        K, N, n = len(J) - 1, self.N, self.n
        h, box_row, term_row = self._model(K)
        inf = highspy.kHighsInf
        ends = np.r_[np.arange(n), K * N * n + np.arange(n)] + K
        end_lo, end_hi = (np.full(n, -inf), np.full(n, inf)) if x_end is None else (x_end, x_end)
        h.changeColsBounds(2 * n, ends, np.r_[x0, end_lo], np.r_[x0, end_hi])
        boxed = J[1:] > J[:-1]  # an empty interval: no box
        lo_k, hi_k = np.where(boxed, box_lo, -inf), np.where(boxed, box_hi, inf)
        hi_i, lo_i = np.repeat(hi_k, N + 1), np.repeat(lo_k, N + 1)
        B = len(hi_i)
        h.changeRowsBounds(2 * B, np.arange(box_row, box_row + 2 * B),
                           np.r_[np.full(B, -inf), lo_i], np.r_[hi_i, np.full(B, inf)])  # fmt: skip
        T = len(self.T_h)
        h.changeRowsBounds(T, np.arange(term_row, term_row + T), np.full(T, -inf), self.T_h if x_end is None else np.full(T, inf))
        h.run()
        if h.getModelStatus() != highspy.HighsModelStatus.kOptimal:
            return None
        x = np.asarray(h.getSolution().col_value)
        states = x[K : K + (K * N + 1) * n].reshape(K * N + 1, n)
        return x[:K], states[::N], x[K + (K * N + 1) * n :]


def stroke_boxes(points: np.ndarray, J: np.ndarray, half: float) -> tuple[np.ndarray, np.ndarray]:
    """Per interval and axis: max c - half, min c + half over its points (an empty interval: unbounded)."""
    K = len(J) - 1
    lo, hi = np.full((K, 2), -np.inf), np.full((K, 2), np.inf)
    full = J[1:] > J[:-1]
    starts = J[:-1][full] - J[0]  # the next non-empty interval starts where this one ends
    if len(starts):
        seg = points[J[0] : J[-1]]
        lo[full] = np.maximum.reduceat(seg, starts, axis=0) - half
        hi[full] = np.minimum.reduceat(seg, starts, axis=0) + half
    return lo, hi


def optimistic_schedule(points: np.ndarray, x0: np.ndarray, cfg, span: float) -> np.ndarray:
    """Each point at the least time its own axis travel (least travel, per direction) and the rate allow."""
    from ..reference import least_travel

    v_lo, v_hi = cfg.limits.velocity
    t = (np.arange(len(points)) + 1) * cfg.timing.Tf
    for a in range(2):
        steps = np.diff(np.r_[x0[a, 0], least_travel(points[:, a], x0[a, 0], cfg.stroke.delta)[1]])
        t = np.maximum(t, np.cumsum(np.where(steps > 0, steps / v_hi, -steps / v_lo)))
    return cut(points, np.floor(t / cfg.timing.Ts).astype(np.int64), cfg.timing.M, span)


def cut(points: np.ndarray, want: np.ndarray, M: int, span: float) -> np.ndarray:
    """Boundaries J of intervals: point j no earlier than interval want[j], at most M a box no wider than span."""
    J = [0]
    k, lo, hi = 0, None, None
    for j, (w, c) in enumerate(zip(want.tolist(), points.tolist())):
        nlo = c if lo is None else [min(a, b) for a, b in zip(lo, c)]
        nhi = c if hi is None else [max(a, b) for a, b in zip(hi, c)]
        if w > k or j - J[-1] >= M or max(b - a for a, b in zip(nlo, nhi)) > span:
            J.extend([j] * (max(w, k + 1) - k))
            k = max(w, k + 1)
            nlo, nhi = c, c
        lo, hi = nlo, nhi
    J.append(len(points))
    return np.asarray(J, dtype=np.int64)


class Planner:
    """Grow then compress a schedule of the whole pattern (module docstring)."""

    def __init__(self, cfg, terminals, params: Params):
        self.cfg, self.params = cfg, params
        self.lps = [AxisLP(cfg, terminal, a) for a, terminal in enumerate(terminals)]  # x, y
        from ..governor import chord_bound

        self.half = cfg.stroke.delta - cfg.tolerances.stroke_box_margin - chord_bound(cfg)  # boxes at every T_p instant
        self.span = 2 * self.half - cfg.stroke.eps  # a box keeps eps of room, as the reference does (eq. 20)
        self.slack_tol = cfg.tolerances.accept

    def _solve(self, points, x0, J, x_end=None):
        """Both axes' LPs for schedule J from states x0 (2, n): (u, x, slack per interval, worst axis)."""
        lo, hi = stroke_boxes(points, J, self.half)
        from ..plant import pad_columns

        n = [lp.n for lp in self.lps]  # an axis's own state: x0 and x_end are padded to the larger order (plant.padded)
        out = [lp.solve(x0[a, : n[a]], J, lo[:, a], hi[:, a], None if x_end is None else x_end[a, : n[a]]) for a, lp in enumerate(self.lps)]
        if any(o is None for o in out):
            return None
        states = np.array([pad_columns(o[1], x0.shape[1]) for o in out])
        return np.array([o[0] for o in out]), states, np.max([o[2] for o in out], axis=0)

    def plan(self, points: np.ndarray, x0: np.ndarray, start: np.ndarray | None = None) -> Plan:
        """Grow then compress from ``start`` (boundaries J of a schedule, e.g. an online controller's), or from the
        optimistic schedule."""
        import time

        t0 = time.perf_counter()
        J = optimistic_schedule(points, x0, self.cfg, self.span) if start is None else np.asarray(start, dtype=np.int64)
        rounds = {"grow": 0, "compress": 0, "final": 0}
        while True:
            rounds["grow"] += 1
            out = self._solve(points, x0, J)
            if out is None:  # the elastic LP always has a solution (holding still is one): a solver failure
                raise RuntimeError("offline planner: HiGHS did not solve the elastic LP")
            u, x, slack = out
            bad = np.nonzero(slack > self.slack_tol)[0]
            if len(bad) == 0:
                break
            if rounds["grow"] >= self.params.max_rounds:
                raise RuntimeError(f"offline planner: no feasible schedule after {rounds['grow']} rounds (offline.max_rounds)")
            J = split(J, bad)
        plan = Plan(J, u, x, rounds, {"grow": time.perf_counter() - t0}, len(J) - 1)
        if self.params.compress:
            t0 = time.perf_counter()
            self._compress(points, plan)
            t1 = time.perf_counter()
            rounds["final"] += 1  # the spliced plan, solved again as a whole (a second check of every splice)
            out = self._solve(points, x0, plan.J)
            if out is None or out[2].max() > self.slack_tol:
                raise RuntimeError("offline planner: the compressed schedule does not solve as a whole")
            plan.u, plan.x = out[0], out[1]
            plan.seconds.update(compress=t1 - t0, final=time.perf_counter() - t1)
        return plan

    def _compress(self, points, plan: Plan) -> None:
        """Merge neighbouring intervals (an empty one into its neighbour: removing it) while feasible.

        Merges are tested on a window of ``window`` intervals either side of
        them: the LP from the plan's state at the window's start must reach
        the plan's state at its end exactly (or the terminal set, at the end
        of the run). The dynamics are time invariant, so the rest of the plan,
        shifted earlier, stays feasible: the splice is feasible as a whole.
        Each pass goes left to right, trying all the merges among the next
        ``window`` intervals at once and halving them until feasible; passes
        repeat until one merges nothing (or ``max_rounds`` LP solves).
        """
        M, span, w = self.cfg.timing.M, self.span, self.params.window
        merged = True
        while merged:
            merged, k = False, 0
            while k < len(plan.J) - 2:
                batch = []  # non-overlapping merges among the next w intervals
                c = k
                while c < min(k + w, len(plan.J) - 2):
                    if mergeable(points, plan.J, c, M, span):
                        batch.append(c)
                        c += 2
                    else:
                        c += 1
                while batch:  # as many of them as stay feasible, halving
                    if plan.rounds["compress"] >= self.params.max_rounds:
                        return
                    if self._splice(points, plan, batch, w):
                        merged = True
                        break
                    batch = batch[: len(batch) // 2]
                k = c if batch else k + 1

    def _splice(self, points, plan: Plan, batch: list[int], w: int) -> bool:
        """Merge intervals k, k + 1 for every k of ``batch`` if a window LP around them is feasible."""
        K = len(plan.J) - 1
        a, b = max(0, batch[0] - w), min(K, batch[-1] + w + 2)
        Jw = np.delete(plan.J[a : b + 1], np.asarray(batch) + 1 - a)
        plan.rounds["compress"] += 1
        out = self._solve(points, plan.x[:, a], Jw, None if b == K else plan.x[:, b])
        if out is None or out[2].max() > self.slack_tol:
            return False
        plan.J = np.delete(plan.J, np.asarray(batch) + 1)
        plan.u = np.concatenate([plan.u[:, :a], out[0], plan.u[:, b:]], axis=1)
        plan.x = np.concatenate([plan.x[:, :a], out[1], plan.x[:, b + 1 :]], axis=1)
        return True


def mergeable(points, J, k, M, span) -> bool:
    """Whether intervals k and k + 1 could be one: at most M points that fit one stroke box."""
    if J[k + 2] - J[k] > M:
        return False
    seg = points[J[k] : J[k + 2]]
    return len(seg) == 0 or bool(np.all(np.ptp(seg, axis=0) <= span))


def split(J: np.ndarray, bad: np.ndarray) -> np.ndarray:
    """Split each interval in ``bad`` in two halves; one with a single point gets an empty interval on each side.

    (Neighbouring boxes share the instant between them: an empty interval is
    the only way to give the slow stage time between two that do not overlap.)
    """
    lone = J[bad + 1] - J[bad] == 1
    at = np.r_[bad[~lone] + 1, bad[lone], bad[lone] + 1]
    new = np.r_[(J[bad[~lone]] + J[bad[~lone] + 1]) // 2, J[bad[lone]], J[bad[lone] + 1]]
    order = np.argsort(at, kind="stable")
    return np.insert(J, at[order], new[order])


@register
class OfflinePlanner(Controller):
    kind = "offline"
    Params = Params
    enforces_constraints = True

    @classmethod
    def horizons(cls, cfg, params):
        start = () if not params.warm_start else warm_start_spec(cfg, params.warm_start)
        return tuple(sorted({0, *(REGISTRY[start.kind].horizons(cfg, start.params) if start else ())}))  # 0: the terminal set

    def __init__(self, name, params, cfg, resources):
        super().__init__(name, params, cfg, resources)
        self.planner = Planner(cfg, [resources.admissible_set(0, a) for a in range(2)], params)
        self.start = warm_start_spec(cfg, params.warm_start) if params.warm_start else None

    def reset(self, problem: Problem) -> None:
        key = (np.asarray(problem.points, dtype=float).tobytes(), np.asarray(problem.x0, dtype=float).tobytes())
        if getattr(self, "_planned_for", None) != key:  # the same problem again (another machining rule): same plan
            points = np.ascontiguousarray(problem.points, dtype=float)
            self.result = self.planner.plan(points, problem.x0, self.warm_schedule(problem))
            self._planned_for = key

    def warm_schedule(self, problem: Problem) -> np.ndarray | None:
        """The schedule the warm-start controller machines in planned mode on the nominal plant (None: no warm start,
        or it did not finish): a feasible assignment the planner only has to compress."""
        if self.start is None:
            return None
        import dataclasses

        from ..simulate import simulate
        from . import make

        sim = dataclasses.replace(self.cfg.simulation, machining="planned", mismatch=type(self.cfg.simulation.mismatch)(),
                                  noise=type(self.cfg.simulation.noise)())  # fmt: skip
        cfg = dataclasses.replace(self.cfg, simulation=sim)
        ctrl = make(self.params.warm_start, self.start.kind, self.start.params, cfg, self.resources)
        run = simulate(ctrl, problem.points, problem.reference, cfg)
        if len(run.machined["j"]) < len(problem.points):
            return None
        return np.r_[run.steps["j"], len(problem.points)]

    def step(self, obs: Observation) -> Decision:
        p = self.result
        K = p.u.shape[1]
        k = min(obs.k, K - 1)
        status = STATUS_OPTIMAL if obs.k < K else STATUS_HOLDING
        until = p.J[min(obs.k + 1, K)]
        planned = np.array([obs.j, max(obs.j, until)])
        ends = p.y[:, [min(obs.k, K), min(obs.k + 1, K)]]
        return Decision(command=p.u[:, k].copy(), status=status, predicted=ends, planned=planned)


def warm_start_spec(cfg, name: str):
    """The configured controller ``name`` that starts the offline search: it must plan (predict its intervals)."""
    from .planning import PlanningController

    spec = cfg.controllers.get(name)
    if spec is None or not issubclass(REGISTRY[spec.kind], PlanningController):
        planners = sorted(n for n, c in cfg.controllers.items() if issubclass(REGISTRY[c.kind], PlanningController))
        from ..errors import InputError

        raise InputError(f"config key 'warm_start' of an offline controller: {name!r} is not a configured planning controller (one of: {', '.join(planners)})")
    return spec
