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

1. *grow*: start from a schedule (a warm-start controller's in planned
   machining, or an optimistic one: each point at the least time its travel
   and the point rate allow, intervals cut at M points or when the points
   would not fit one stroke box); while some interval needs slack, split
   every such interval in two (one empty interval before it if it has one
   point) and solve again (a warm start's schedule window by window, between
   its run's exact states);
2. *compress*: remove empty intervals and merge neighbours (at most M points,
   fitting one box) while the LP stays feasible, testing candidates in
   batches and halving a batch that fails.

*A schedule of ticks* (:meth:`Planner.plan_ticks`) is the finer assignment
greedy machining makes: point j at one T_f tick g_j, within delta of the slow
stage there, not over a whole interval. Started from a warm-start
controller's greedy run (its commands, and each point moved to the first tick
at or after the run's where it is in reach at that tick and the one before,
so that the fast stage is not clipped), it is compressed by the same program
with the interval boxes replaced by exact boxes at the ticks: the position at
tick m of interval k is linear in x(t_k) and u_k, so |y - c_j| <= delta -
tolerances.verify there is a pair of rows (no chord margin). Each test takes a
window of 2 ``window`` + 1 intervals, scales its ticks by (L - 1) / L and asks
whether its commands can still go from the plan's state at the window's start
to exactly its state at the window's end; last, the tail is trimmed by
fractions of an interval (the run's end is not on the T_s grid) and, if a
point of it is out of reach at the tick before its own (where the fast stage's
command is computed: it would be clipped), re-planned with the last point as
few ticks later as it takes. The plan is the fastest over every
warm-start controller and start (``starts``): never slower than their runs,
since compression only removes time.

Complexity: the LP has about K (2 + nN) variables and K N (4 p + 4) rows
(p = 3 outputs, n = 2 states), banded; HiGHS solves it. From a warm start
every LP is a window of constant size (about 2 ``window`` + 1 intervals): one
a grown window (and one a split), one a tested merge or removal, linear in the
pattern per pass, capped at ``max_rounds`` solves a start; the final checks
are exact re-simulations; a warm start costs one closed-loop run. Without
one, growing and the final check are whole-pattern LPs (superlinear).
benchmarks/bench_offline.py measures 1e3 to 1e5 points (docs/yardstick.md).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .base import REGISTRY, STATUS_OPTIMAL, Controller, Decision, Observation, Problem, register

STATUS_HOLDING = "holding"  # after the plan: its last command, held
MACHINING = ("planned", "greedy")  # the warm-start runs: a schedule of T_s intervals, or of ticks


@dataclass(frozen=True)
class Params:
    max_rounds: int = 5000  # give up growing (or compressing) the schedule after this many LP rounds
    compress: bool = True  # phase 2 (remove and merge intervals while feasible)
    window: int = 8  # a merge is tested on a window of this many T_s intervals either side
    warm_start: tuple = ()  # configured planning controllers whose runs start the search (none: the optimistic schedule)
    starts: tuple = ("planned", "greedy")  # which of their runs: planned (a schedule of T_s intervals), greedy (of ticks)

    def __post_init__(self):
        for key in ("warm_start", "starts"):  # a name or a list of names (YAML)
            value = getattr(self, key)
            object.__setattr__(self, key, (value,) if isinstance(value, str) and value else () if value == "" else tuple(value) if isinstance(value, (list, tuple)) else value)
        if not (isinstance(self.max_rounds, int) and self.max_rounds >= 1):
            raise ValueError(f"max_rounds: must be an integer >= 1 (got {self.max_rounds!r})")
        if not (isinstance(self.window, int) and self.window >= 0):
            raise ValueError(f"window: must be an integer >= 0 (got {self.window!r})")
        if not isinstance(self.compress, bool):
            raise ValueError(f"compress: must be true or false (got {self.compress!r})")
        if not (isinstance(self.warm_start, tuple) and all(isinstance(n, str) and n for n in self.warm_start)):
            raise ValueError(f"warm_start: must be names of configured controllers, or empty (got {self.warm_start!r})")
        if not (isinstance(self.starts, tuple) and self.starts and set(self.starts) <= set(MACHINING)):
            raise ValueError(f"starts: must be a non-empty list of {', '.join(MACHINING)} (got {self.starts!r})")


@dataclass(eq=False)  # arrays: a plan is equal only to itself
class Plan:
    """A feasible schedule and its commands: interval k machines points J[k]..J[k+1]-1, point j at tick ticks[j]."""

    J: np.ndarray  # shape (K + 1,)
    u: np.ndarray  # commands, shape (2, K)
    x: np.ndarray  # states at the interval boundaries t_0..t_K, shape (2, K + 1, n)
    ticks: np.ndarray  # the T_f tick of every point counted from t_0, shape (J,): interval k holds ticks kM+1..(k+1)M
    rounds: dict  # LP solves (both axes) of each phase
    seconds: dict = None  # wall time of each phase
    grown: int = 0  # intervals after growing, before compressing
    start: str = ""  # what the search started from

    @property
    def y(self) -> np.ndarray:
        """Positions at the interval boundaries, shape (2, K + 1)."""
        return self.x[:, :, 0]


def interval_ticks(J: np.ndarray, M: int) -> np.ndarray:
    """The ticks of a schedule of intervals machined as the simulator's planned mode does by default: 1, 2, ... in each."""
    counts = np.diff(J)
    k = np.repeat(np.arange(len(counts)), counts)
    return k * M + np.arange(J[-1] - J[0]) - np.repeat(J[:-1] - J[0], counts) + 1


def tick_intervals(ticks: np.ndarray, K: int, M: int) -> np.ndarray:
    """The boundaries J of the intervals that hold the points' ticks (interval k: ticks kM+1..(k+1)M)."""
    return np.searchsorted(ticks, np.arange(K + 1) * M, side="right")


class AxisLP:
    """The LP of one axis for any schedule of K intervals, in HiGHS (highspy), one model per K kept and re-solved.

    Variables: the commands u_0..u_(K-1), the states x(0..KN) at the T_p
    instants, one slack per interval. Everything that depends on the schedule,
    the start and the end -- the boxes, x(0), x(KN) or the terminal set --
    is a bound (an empty interval's box is unbounded), so the matrix depends on
    K alone: a model is built once per K and re-solved with new bounds from
    the last basis (HiGHS' hot start), which is what makes the many small
    window LPs of compression cheap (a schedule of ticks adds its rows for one
    solve). The argmin is not unique, so the answer depends on the basis it
    starts from: every plan starts from fresh models (:meth:`Planner.fresh`),
    so that a plan depends on its input alone, not on the plans made before it.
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
        # Y as the online controllers accept it (a QP answer is applied if it meets the shrunk Y to verify): a window
        # of a plan that starts from their state, at a speed limit, must be feasible; the shrink keeps the true Y
        tol = cfg.tolerances.verify
        self.z_lo, self.z_hi = lo - tol, hi + tol
        self.T_H, self.T_h = terminal.H, terminal.h - tol
        self.lp_tol = cfg.tolerances.solver
        self.models: dict[int, tuple] = {}
        from ..plant import discretize
        from ..sets import axis_stage
        from ..simulate import _responses

        Phi, Gam = _responses(discretize(axis_stage(cfg, axis), cfg.timing.Tf), cfg.timing.M)
        self.P_tick, self.G_tick = np.einsum("i,mij->mj", self.C[0], Phi), Gam @ self.C[0] + self.D[0]  # y(t_k + m T_f) = P_tick[m] x(t_k) + G_tick[m] u_k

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

    def solve(self, x0: np.ndarray, J: np.ndarray, box_lo: np.ndarray, box_hi: np.ndarray, x_end: np.ndarray | None = None, at=None):
        """(commands u (K,), states at the boundaries (K + 1, n), slack per interval (K,)) or None on failure.

        The run ends in the terminal set, or, given ``x_end``, exactly in that state (a window of a plan).
        ``at`` = (k, m, lo, hi): hard boxes lo <= y(t_k + m T_f) <= hi at single ticks (of a schedule of
        ticks; then pass boxes of +-inf), exact: the position at a tick is linear in x(t_k) and u_k.
        """
        import highspy

        if at is not None:
            h = self._model(len(J) - 1)[0]
            k, m, lo, hi = at
            n, K = self.n, len(J) - 1
            idx = np.c_[K + (k * self.N * n)[:, None] + np.arange(n), k].astype(np.int32)
            val = np.c_[self.P_tick[m], self.G_tick[m]]
            first = h.getNumRow()
            h.addRows(len(k), lo, hi, idx.size, np.arange(0, idx.size, n + 1, dtype=np.int32), idx.ravel(), val.ravel())
            try:
                return self.solve(x0, J, box_lo, box_hi, x_end)
            finally:
                h.deleteRows(len(k), np.arange(first, first + len(k), dtype=np.int32))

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
        t = np.maximum(t, np.cumsum(np.where(steps > 0, steps / v_hi, steps / v_lo)))  # both >= 0: v_lo < 0 < v_hi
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
        from ..sets import chord_bound

        self.half = cfg.stroke.delta - cfg.tolerances.stroke_box_margin - chord_bound(cfg, 1)  # boxes at every T_p instant
        self.span = 2 * self.half - cfg.stroke.eps  # a box keeps eps of room, as the reference does (eq. 20)
        self.slack_tol = cfg.tolerances.accept
        self.tick_half = cfg.stroke.delta - cfg.tolerances.verify  # exact at the tick: only the LP's vertex needs room

    def fresh(self) -> None:
        """Forget the kept HiGHS models and their bases: a plan's hot starts then come from its own solves only, so
        it depends on its input alone, not on the plans made before it (the LP's argmin is not unique)."""
        for lp in self.lps:
            lp.models.clear()

    def _solve(self, points, x0, J, x_end=None, at=None):
        """Both axes' LPs for schedule J from states x0 (2, n): (u, x, slack per interval, worst axis).

        ``at`` = (k, m, targets (count, 2)): a schedule of ticks instead, hard boxes of half width
        ``tick_half`` around each target at tick m of interval k and the tick before (so the fast stage,
        commanded from the position one tick earlier, is never clipped); J then only gives K.
        """
        from ..plant import pad_columns

        if at is None:
            lo, hi = stroke_boxes(points, J, self.half)
        else:
            lo = hi = np.full((len(J) - 1, 2), np.nan)  # unused: no interval boxes (J empty intervals)
            J = np.zeros_like(J)
            k, m, c = at
            k2, m2, c2 = np.r_[k, k], np.r_[m, m - 1], np.r_[c, c]  # tick m - 1 >= 0 of the same interval (0: its start)
        n = [lp.n for lp in self.lps]  # an axis's own state: x0 and x_end are padded to the larger order (plant.padded)
        out = []
        for a, lp in enumerate(self.lps):
            rows = None if at is None else (k2, m2, c2[:, a] - self.tick_half, c2[:, a] + self.tick_half)
            out.append(lp.solve(x0[a, : n[a]], J, lo[:, a], hi[:, a], None if x_end is None else x_end[a, : n[a]], rows))
            if out[-1] is None:
                return None
        states = np.array([pad_columns(o[1], x0.shape[1]) for o in out])
        return np.array([o[0] for o in out]), states, np.max([o[2] for o in out], axis=0)

    def plan(self, points: np.ndarray, x0: np.ndarray, start: np.ndarray | None = None, u: np.ndarray | None = None) -> Plan:
        """Grow then compress from ``start`` (boundaries J of a schedule, e.g. an online controller's), or from the
        optimistic schedule.

        Given the commands ``u`` (2, K) that machine ``start`` (a planned run's), the schedule is grown by windows
        of 2 ``window`` + 1 intervals, each from the run's exact state at its start to exactly its state at its
        end (the last one, with ``window`` empty intervals more, to the terminal set), and the compressed plan is
        checked by exact re-simulation (:meth:`check_ticks`): linear in the pattern. Otherwise each is one LP over
        the whole pattern, which the simplex solves in superlinear time (docs/yardstick.md)."""
        import time

        t0 = time.perf_counter()
        self.fresh()
        rounds = {"grow": 0, "compress": 0, "final": 0}
        windows = start is not None and u is not None
        if windows:
            J, u, x = self._grow_windows(points, x0, np.asarray(start, dtype=np.int64), np.asarray(u, dtype=float), rounds)
        else:
            J = optimistic_schedule(points, x0, self.cfg, self.span) if start is None else np.asarray(start, dtype=np.int64)
            J, (u, x, _) = self._grow(points, x0, J, None, rounds)
        M = self.cfg.timing.M
        plan = Plan(J, u, x, interval_ticks(J, M), rounds, {"grow": time.perf_counter() - t0}, len(J) - 1, "optimistic" if start is None else "planned")
        if self.params.compress:
            t0 = time.perf_counter()
            self._compress(points, plan)
            t1 = time.perf_counter()
            rounds["final"] += 1  # a second check of every splice: the spliced plan re-simulated, or solved as a whole
            plan.ticks = interval_ticks(plan.J, M)
            if windows:
                self.check_ticks(points, plan)
            else:
                out = self._solve(points, x0, plan.J)
                if out is None or out[2].max() > self.slack_tol:
                    raise RuntimeError("offline planner: the compressed schedule does not solve as a whole")
                plan.u, plan.x = out[0], out[1]
            plan.seconds.update(compress=t1 - t0, final=time.perf_counter() - t1)
        return plan

    def _grow(self, points, x0, J, x_end, rounds):
        """(J, the LP's answer): split every interval that needs slack and solve again, until none does (at most
        ``max_rounds`` solves of this J: a cap a window, not a pattern)."""
        for tries in range(1, self.params.max_rounds + 1):
            rounds["grow"] += 1
            out = self._solve(points, x0, J, x_end)
            if out is None:  # the elastic LP always has a solution (holding still is one): a solver failure
                raise RuntimeError("offline planner: HiGHS did not solve the elastic LP")
            bad = np.nonzero(out[2] > self.slack_tol)[0]
            if len(bad) == 0:
                return J, out
            J = split(J, bad)
        raise RuntimeError(f"offline planner: no feasible schedule after {tries} rounds (offline.max_rounds)")

    def _grow_windows(self, points, x0, J, u, rounds):
        """(J, u, x) grown window by window between the exact states of the run that machines J with u."""
        w = self.params.window
        xr = self.boundary_states(x0, u)
        K, L = len(J) - 1, 2 * w + 1
        Js, us, xs = [J[:1]], [], [xr[:, :1]]
        for a in range(0, K, L):
            b = min(K, a + L)
            Jw = J[a : b + 1] if b < K else np.r_[J[a : b + 1], np.full(w, J[-1])]  # empty intervals to the terminal set
            Jw, (uw, xw, _) = self._grow(points, xr[:, a], Jw, None if b == K else xr[:, b], rounds)
            Js.append(Jw[1:]), us.append(uw), xs.append(xw[:, 1:])
        return np.concatenate(Js), np.concatenate(us, axis=1), np.concatenate(xs, axis=1)

    def plan_ticks(self, points: np.ndarray, x0: np.ndarray, u: np.ndarray, ticks: np.ndarray) -> Plan:
        """Compress a schedule of ticks: commands ``u`` (2, K) that machine point j at tick ``ticks[j]``
        (within delta there), e.g. an online controller's greedy run.

        Each test removes one T_s interval from a window of ``window`` intervals either side of
        interval c: the window's ticks are scaled by (L - 1) / L (rounded up, kept increasing), and an
        LP over the window's commands with boxes at exactly those ticks must go from the plan's state
        at the window's start to exactly its state at the window's end (the terminal set at the end of
        the run); the rest of the plan is shifted one interval earlier. A success is tried again at the
        same c, a failure moves on; passes repeat until one removes nothing (or ``max_rounds``). The
        result is re-simulated exactly (the T_f model of the commands), every point within delta at
        its tick (:meth:`check_ticks`).
        """
        import time

        t0 = time.perf_counter()
        self.fresh()
        M, w = self.cfg.timing.M, self.params.window
        ticks = np.asarray(ticks, dtype=np.int64)
        K = u.shape[1]
        x = self.boundary_states(x0, u)
        ticks = self.unclipped(points, self.positions(x, u), ticks)
        t_setup = time.perf_counter()
        plan = Plan(tick_intervals(ticks, K, M), np.asarray(u, dtype=float), x, ticks,
                    {"grow": 0, "compress": 0, "final": 0}, {"grow": t_setup - t0}, K, "greedy")  # fmt: skip
        removed = True
        while removed and self.params.compress:
            removed, c = False, 0
            while c < plan.u.shape[1]:
                if plan.rounds["compress"] >= self.params.max_rounds:
                    removed = False
                    break
                if self._remove(points, plan, c, w):
                    removed = True
                else:
                    c += 1
        self._trim_tail(points, plan, 2 * w + 1)
        t1 = time.perf_counter()
        plan.rounds["final"] += 1
        self.check_ticks(points, plan)
        plan.seconds.update(compress=t1 - t_setup, final=time.perf_counter() - t1)
        return plan

    def positions(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        """Slow-stage positions at every tick 0..KM of commands u (2, K) from boundary states x, shape (KM + 1, 2)."""
        from ..simulate import TickModel

        tick, M = TickModel(self.cfg), self.cfg.timing.M
        P = [tick.ticks(x[:, k], u[:, k])[:M, :, 0] for k in range(u.shape[1])]
        return np.concatenate([*P, x[None, :, -1, 0]])

    def unclipped(self, points: np.ndarray, P: np.ndarray, ticks: np.ndarray) -> np.ndarray:
        """Ticks, each no earlier than given, at which every point is within ``tick_half`` of the slow stage at its
        tick and the tick before (greedy machining takes a point on the tick it comes in reach, where the fast
        stage, commanded from the tick before, may be clipped): later by as few ticks as that takes, in order;
        but the last point keeps its given tick if shifting it would delay it (the plan is never slower than the
        run), with the points before it whose shifts would collide with it: :meth:`_trim_tail` re-plans them
        unclipped. The given ticks if the commands end first."""
        out = np.empty_like(ticks)
        prev, h = 0, self.tick_half
        for j, t in enumerate(ticks.tolist()):
            t = max(t, prev + 1)
            while t < len(P) and not np.all(np.abs(P[t - 1 : t + 1] - points[j]) <= h):
                t += 1
            if t >= len(P):
                return ticks
            out[j] = prev = t
        j = len(out) - 1
        if out[j] > ticks[j]:  # shifting the last point would delay the run: it keeps the run's tick, and so does
            out[j] = ticks[j]  # every point before it whose shift would now collide
            while j > 0 and out[j - 1] >= out[j]:
                j -= 1
                out[j] = ticks[j]
        return out

    def boundary_states(self, x0: np.ndarray, u: np.ndarray) -> np.ndarray:
        """The states at t_0..t_K under commands u (2, K), exact (the nominal T_f model), shape (2, K + 1, n)."""
        from ..simulate import TickModel

        tick = TickModel(self.cfg)
        X = [np.asarray(x0, dtype=float)]
        for k in range(u.shape[1]):
            X.append(tick.ticks(X[-1], u[:, k])[-1])
        return np.stack(X, axis=1)

    def check_ticks(self, points: np.ndarray, plan: Plan) -> None:
        """Re-simulate the plan's commands exactly: every point within delta at its tick and the tick before (where
        the fast stage's command is computed: never clipped), the states as planned."""
        from ..simulate import TickModel

        tick, M = TickModel(self.cfg), self.cfg.timing.M
        X = plan.x[:, 0]
        for k in range(plan.u.shape[1]):
            states = tick.ticks(X, plan.u[:, k])
            sel = slice(plan.J[k], plan.J[k + 1])
            for before, where in ((0, "its tick"), (1, "the tick before its own (the fast stage would be clipped)")):
                gap = np.abs(points[sel] - states[plan.ticks[sel] - k * M - before, :, 0])
                if gap.size and gap.max() > self.cfg.stroke.delta:
                    raise RuntimeError(f"offline planner: point {plan.J[k] + int(np.argmax(gap.max(axis=1)))} is {gap.max():.6g} m from the slow stage at {where}")
            X = states[-1]
            if not np.allclose(X, plan.x[:, k + 1], rtol=0.0, atol=self.cfg.tolerances.verify):
                raise RuntimeError(f"offline planner: the state at t_{k + 1} is not the planned one")

    def _trim_tail(self, points, plan: Plan, L: int) -> None:
        """Move the last point d ticks earlier, the last L intervals' ticks scaled to match, while the LP over them
        (boxes at every point's tick and the tick before) stays feasible: the run's end is not tied to the T_s
        grid, so it can gain less than an interval. With ``compress``, d = M/2, halved on failure down to 1 tick,
        within ``max_rounds``. Then, if a point of the tail is still out of reach at the tick before its own (the
        last point may keep the greedy run's tick, :meth:`unclipped`, where the fast stage is clipped), d = 0,
        -1, -2, -4, ... -M until feasible: the tail re-planned unclipped, the last point as few ticks later as that
        takes (whatever the cap: at most floor(log2 M) + 3 solves). The LP has ``window`` more intervals after them in
        which to reach the terminal set (a greedy run ends on its last point, mid-motion): they lengthen the
        plan, not its machining time."""
        M, w = self.cfg.timing.M, self.params.window
        a = max(0, plan.u.shape[1] - L)
        i0, extra = plan.J[a], w
        if len(plan.ticks) <= i0:
            return
        if self.params.compress:
            d = M // 2
            while d >= 1 and plan.rounds["compress"] < self.params.max_rounds:
                if self._shift_tail(points, plan, a, d, extra):
                    extra = 0  # the window now ends in the terminal set
                else:
                    d //= 2
        if not self._clipped(points, plan, a):
            return
        for d in (0, *(-(2**i) for i in range(int(np.log2(M)) + 1)), -M):
            if self._shift_tail(points, plan, a, d, extra):
                return

    def _shift_tail(self, points, plan: Plan, a: int, d: int, extra: int) -> bool:
        """The tail from interval a re-planned with its last point d ticks earlier (later if d < 0), its ticks
        scaled to match (one a tick at most), if the LP is feasible; ``extra`` more intervals to the terminal set."""
        M, K = self.cfg.timing.M, plan.u.shape[1]
        i0 = plan.J[a]
        rel = plan.ticks[i0:] - a * M
        new = -((-rel * (rel[-1] - d)) // rel[-1])  # ceil: the last point d ticks earlier
        idx = np.arange(len(new))
        new = np.maximum.accumulate(new - idx) + idx
        if d > 0 and new[-1] >= rel[-1]:
            return False
        k = (new - 1) // M
        plan.rounds["compress"] += 1
        out = self._solve(points, plan.x[:, a], np.zeros(K - a + extra + 1, dtype=np.int64), None, (k, new - k * M, points[i0:]))
        if out is None:
            return False
        plan.u = np.concatenate([plan.u[:, :a], out[0]], axis=1)
        plan.x = np.concatenate([plan.x[:, :a], out[1]], axis=1)
        plan.ticks = np.r_[plan.ticks[:i0], new + a * M]
        plan.J = tick_intervals(plan.ticks, plan.u.shape[1], M)
        return True

    def _clipped(self, points, plan: Plan, a: int) -> bool:
        """Whether a point machined from interval a on is out of reach (beyond delta) at its tick or the one before,
        where the simulator's fast-stage command is computed (it would be clipped)."""
        i0, M = plan.J[a], self.cfg.timing.M
        P = self.positions(plan.x[:, a:], plan.u[:, a:])
        t = plan.ticks[i0:] - a * M
        return bool(np.any(np.abs(P[np.r_[t - 1, t]] - np.r_[points[i0:], points[i0:]]) > self.cfg.stroke.delta))

    def _remove(self, points, plan: Plan, c: int, w: int) -> bool:
        """Remove one interval from the window around interval c if its LP is feasible (:meth:`plan_ticks`)."""
        M, K = self.cfg.timing.M, plan.u.shape[1]
        a, b = max(0, c - w), min(K, c + w + 1)
        L = b - a
        if L < 2:
            return False
        i0, i1 = plan.J[a], plan.J[b]
        rel = plan.ticks[i0:i1] - a * M
        new = -((-rel * (L - 1)) // L)  # ceil
        idx = np.arange(len(new))
        new = np.maximum.accumulate(new - idx) + idx  # one point a tick at most, in order
        if len(new) and new[-1] > (L - 1) * M:
            return False
        k = (new - 1) // M
        plan.rounds["compress"] += 1
        out = self._solve(points, plan.x[:, a], np.zeros(L, dtype=np.int64), None if b == K else plan.x[:, b], (k, new - k * M, points[i0:i1]))
        if out is None:
            return False
        plan.u = np.concatenate([plan.u[:, :a], out[0], plan.u[:, b:]], axis=1)
        plan.x = np.concatenate([plan.x[:, :a], out[1], plan.x[:, b + 1 :]], axis=1)
        plan.ticks = np.r_[plan.ticks[:i0], new + a * M, plan.ticks[i1:] - M]
        plan.J = tick_intervals(plan.ticks, K - 1, M)
        return True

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
        starts = [warm_start_spec(cfg, name) for name in params.warm_start]
        return tuple(sorted({0, *(h for spec in starts for h in REGISTRY[spec.kind].horizons(cfg, spec.params))}))  # 0: the terminal set

    def __init__(self, name, params, cfg, resources):
        super().__init__(name, params, cfg, resources)
        self.planner = Planner(cfg, [resources.admissible_set(0, a) for a in range(2)], params)
        self.starts = {n: warm_start_spec(cfg, n) for n in params.warm_start}

    def reset(self, problem: Problem) -> None:
        key = (np.asarray(problem.points, dtype=float).tobytes(), np.asarray(problem.x0, dtype=float).tobytes())
        if getattr(self, "_planned_for", None) != key:  # the same problem again (another machining rule): same plan
            self.result = self.plan(problem)
            self._planned_for = key

    def plan(self, problem: Problem) -> Plan:
        """The fastest plan over the starts: each warm-start controller's run in each ``starts`` mode, compressed
        (a schedule of intervals from a planned run, of ticks from a greedy one); without warm start, grown from
        the optimistic schedule."""
        import time

        points = np.ascontiguousarray(problem.points, dtype=float)
        plans, self.skipped = [], []
        for name in self.starts:
            for mode in self.params.starts:
                t0 = time.perf_counter()
                run = self.warm_run(problem, name, mode)
                warm_s = time.perf_counter() - t0
                if len(run.machined["j"]) < len(points):  # it did not finish (e.g. cut at simulation.time_limit_s): no start
                    self.skipped.append(f"{name} {mode}: {len(run.machined['j'])} of {len(points)} points in {self.cfg.simulation.time_limit_s:g} s")
                    continue
                u = np.array([run.steps["vx"], run.steps["vy"]])
                if mode == "planned":
                    plan = self.planner.plan(points, problem.x0, np.r_[run.steps["j"], len(points)], u)
                else:
                    plan = self.planner.plan_ticks(points, problem.x0, u, np.rint(run.machined["t"] / self.cfg.timing.Tf).astype(np.int64))
                plan.start = f"{name} {mode}"
                plan.seconds["warm"] = warm_s
                plans.append(plan)
        if not plans:  # the optimistic schedule's whole-pattern LPs: far slower on long patterns (docs/yardstick.md)
            plans.append(self.planner.plan(points, problem.x0))
        self.candidates = plans  # every start's plan (benchmarks/bench_offline.py reports them, and the skipped starts)
        return min(plans, key=lambda p: p.ticks[-1])

    def warm_run(self, problem: Problem, name: str, mode: str):
        """A run of the warm-start controller ``name`` on the nominal plant, machining by ``mode``."""
        import dataclasses

        from ..simulate import simulate
        from . import make

        sim = dataclasses.replace(self.cfg.simulation, machining=mode, mismatch=type(self.cfg.simulation.mismatch)(),
                                  noise=type(self.cfg.simulation.noise)())  # fmt: skip
        cfg = dataclasses.replace(self.cfg, simulation=sim)
        spec = self.starts[name]
        return simulate(make(name, spec.kind, spec.params, cfg, self.resources), problem.points, problem.reference, cfg)

    def step(self, obs: Observation) -> Decision:
        p = self.result
        K = p.u.shape[1]
        k = min(obs.k, K - 1)
        status = STATUS_OPTIMAL if obs.k < K else STATUS_HOLDING
        until = max(obs.j, p.J[min(obs.k + 1, K)])
        ticks = p.ticks[obs.j : until] - obs.k * self.cfg.timing.M
        ends = p.y[:, [min(obs.k, K), min(obs.k + 1, K)]]
        return Decision(command=p.u[:, k].copy(), status=status, predicted=ends, planned=np.array([obs.j, until]), ticks=ticks)


def warm_start_spec(cfg, name: str):
    """The configured controller ``name`` that starts the offline search: it must plan (predict its intervals)."""
    from .planning import PlanningController

    spec = cfg.controllers.get(name)
    if spec is None or not issubclass(REGISTRY[spec.kind], PlanningController):
        planners = sorted(n for n, c in cfg.controllers.items() if issubclass(REGISTRY[c.kind], PlanningController))
        from ..errors import InputError

        raise InputError(f"config key 'warm_start' of an offline controller: {name!r} is not a configured planning controller (one of: {', '.join(planners)})")
    return spec
