"""The two-time-scale simulation, shared by every controller (Sec. IV-A.2, V).

The controller runs at T_s. Between its updates the slow stage is simulated
exactly (zero-order hold, matrix exponential of the continuous-time model) on
the machining grid T_f = T_s/M; its outputs are also evaluated exactly at the
T_p = T_s/N instants, which need not lie on the T_f grid. At each T_f tick
the next point is machined if and only if it lies within delta of the true
slow-stage position on both axes; at most one point per tick. The fast stage
(first-order lag) is commanded towards the next point, its command limited to
the stroke, and its position |y_f| <= delta is checked. The run ends when
every point is machined, or at ``simulation.time_limit_s`` (incomplete).
"""

from __future__ import annotations

import time
from array import array
from dataclasses import dataclass

import numba
import numpy as np

from .config import Config
from .controllers.base import Controller, Observation, Problem
from .plant import axis_models, discretize, fast_model, pad_columns, padded, perturbed, rest_state, slow_model, state_noise


@dataclass
class RunResult:
    """The tables of a run (the run directory is written from these)."""

    steps: dict[str, np.ndarray]  # one row per T_s step
    machined: dict[str, np.ndarray]  # one row per machined point: j, t
    samples: dict[str, np.ndarray]  # slow-stage outputs at the T_p instants
    machining: str = "greedy"  # the machining rule applied (greedy, planned, or both)


OUTPUTS = ("pos", "vel", "acc")
EXTRA_COLUMNS = (
    "vel_max_tf", "acc_max_tf", "vel_max_tp", "acc_max_tp",
    *(f"excess_{q}_{grid}" for grid in ("tf", "tp") for q in OUTPUTS),
    "fast_max", "tool_error", "stroke_max", "path_x", "path_y", "violations", "clipped",
)  # fmt: skip


def excess(z: np.ndarray, lo: np.ndarray, hi: np.ndarray, grid: str):
    """(column, largest excess over the limits) per output, physical units; <= 0 means within."""
    worst = np.maximum(z - hi, lo - z).reshape(-1, 3).max(axis=0)
    return [(f"excess_{q}_{grid}", float(worst[i])) for i, q in enumerate(OUTPUTS)]


def initial_state(reference: np.ndarray, cfg: Config | None = None) -> np.ndarray:
    """At rest at the first reference point (c-hat_1 = c_1), both axes; shape (2, n) (:func:`dualstage.plant.padded`).

    Without ``cfg``, the default second-order servo's state on both axes.
    """
    models = axis_models(cfg) if cfg is not None else (None, None)
    return padded([rest_state(reference[0, a], models[a]) for a in range(2)])


def _responses(model, steps: int) -> tuple[np.ndarray, np.ndarray]:
    """Phi[m], Gam[m] with x(m) = Phi[m] x(0) + Gam[m] v, m = 0..steps, for a command v held."""
    n = model.n
    Phi, Gam = np.empty((steps + 1, n, n)), np.empty((steps + 1, n))
    Phi[0], Gam[0] = np.eye(n), 0.0
    for m in range(steps):
        Phi[m + 1] = model.A @ Phi[m]
        Gam[m + 1] = model.A @ Gam[m] + model.B[:, 0]
    return Phi, Gam


class TickModel:
    """Exact response of both axes over a T_s step, at every T_f tick and at every T_p instant.

    ``plants``: the continuous-time slow stage of each axis (default: the
    configured models). Axes of different order share padded state arrays
    (:func:`dualstage.plant.padded`): a lower-order axis's maps are zero there.
    """

    def __init__(self, cfg: Config, plants=None):
        plants = plants if plants is not None else [slow_model(m) for m in axis_models(cfg)]
        n = max(p.nstates for p in plants)
        tf, tp = [], []
        for sys in plants:
            f = discretize(sys, cfg.timing.Tf)
            tf.append(_padded_responses(f, cfg.timing.M, n))
            tp.append(_padded_responses(discretize(sys, cfg.timing.Tp), cfg.timing.N, n))
        self.Phi, self.Gam = (np.array(x) for x in zip(*tf))  # (2, M + 1, n, n), (2, M + 1, n)
        self.Phi_p, self.Gam_p = (np.array(x) for x in zip(*tp))
        self.C = np.array([pad_columns(np.asarray(p.C, dtype=float), n) for p in plants])  # (2, 3, n)
        self.D = np.array([np.asarray(p.D, dtype=float)[:, 0] for p in plants])  # (2, 3)

    def ticks(self, X: np.ndarray, v: np.ndarray) -> np.ndarray:
        """States at ticks 0..M of both axes: shape (M + 1, 2, n)."""
        return np.einsum("amij,aj->mai", self.Phi, X) + np.swapaxes(self.Gam, 0, 1) * v[None, :, None]

    def instants(self, X: np.ndarray, v: np.ndarray) -> np.ndarray:
        """States at the T_p instants 0..N of the step: shape (N + 1, 2, n)."""
        return np.einsum("amij,aj->mai", self.Phi_p, X) + np.swapaxes(self.Gam_p, 0, 1) * v[None, :, None]

    def outputs(self, states: np.ndarray, v: np.ndarray) -> np.ndarray:
        """z = (y, dy/dt, d2y/dt2) with command v: shape (..., 2, 3)."""
        return np.einsum("...ai,api->...ap", states, self.C) + v[:, None] * self.D


def _padded_responses(model, steps: int, n: int) -> tuple[np.ndarray, np.ndarray]:
    """:func:`_responses` of one axis, in a state padded with zeros to dimension n."""
    Phi, Gam = _responses(model, steps)
    k = model.n
    P, G = np.zeros((steps + 1, n, n)), np.zeros((steps + 1, n))
    P[:, :k, :k], G[:, :k] = Phi, Gam
    return P, G


GREEDY = -1  # ``planned`` count of :func:`machine` that asks for greedy machining


def machine(pos, points, j, delta, yf, lag, planned, at=None):
    """Machine points over one step's ticks 1..M; update the fast stage; return what happened.

    pos: slow-stage positions at ticks 0..M, shape (M + 1, 2). yf: fast-stage
    positions (2,), updated in place. lag = exp(-T_f / tau). planned: GREEDY
    (machine the next point whenever it is within delta on both axes), or the
    number of points the controller planned for this interval (machine exactly
    those, wherever the slow stage is; one not within delta is a stroke
    violation), at the ticks ``at`` (increasing, in 1..M; default: one per
    tick from tick 1).
    Returns (j, ticks of the machined points, their c_j - y_s per axis (count, 2), signed,
    max |y_f|, max tool error |y_s + y_f - c_j|, stroke violations, machining ticks whose
    fast-stage command was clipped to the stroke).
    """
    M = pos.shape[0] - 1
    if at is None:
        at = np.arange(1, M + 1)
    elif planned != GREEDY and not (len(at) == planned and np.all(np.diff(at) > 0) and (len(at) == 0 or (at[0] >= 1 and at[-1] <= M))):
        raise ValueError(f"planned ticks: {planned} increasing ticks in 1..{M} expected (got {list(at)})")
    return _machine(pos, points, j, delta, yf, lag, planned, np.asarray(at, dtype=np.int64))


@numba.njit(cache=True)
def _machine(pos, points, j, delta, yf, lag, planned, at):  # pragma: no cover - compiled; see machine
    M = pos.shape[0] - 1
    total = points.shape[0]
    ticks = np.empty(M, dtype=np.int64)
    strokes = np.empty((M, 2))
    count = 0
    max_fast = 0.0
    max_error = 0.0
    violations = 0
    clipped_ticks = 0
    for m in range(1, M + 1):
        target = points[min(j, total - 1)]
        clipped = False
        for a in range(2):  # command held over the tick, towards the next point, within the stroke
            want = target[a] - pos[m - 1, a]
            u = min(max(want, -delta), delta)
            clipped = clipped or u != want
            yf[a] = lag * yf[a] + (1.0 - lag) * u
            max_fast = max(max_fast, abs(yf[a]))
        if j < total:
            ex = points[j, 0] - pos[m, 0]
            ey = points[j, 1] - pos[m, 1]
            within = abs(ex) <= delta and abs(ey) <= delta
            if (planned == GREEDY and within) or (count < planned and m == at[count]):
                violations += not within
                clipped_ticks += clipped
                err = max(abs(pos[m, 0] + yf[0] - points[j, 0]), abs(pos[m, 1] + yf[1] - points[j, 1]))
                max_error = max(max_error, err)
                strokes[count, 0], strokes[count, 1] = ex, ey
                ticks[count] = m
                count += 1
                j += 1
    # copies: a view would keep the (M, 2) buffer alive
    return j, ticks[:count].copy(), strokes[:count].copy(), max_fast, max_error, violations, clipped_ticks


def simulate(controller: Controller, points: np.ndarray, reference: np.ndarray, cfg: Config, progress: bool = False) -> RunResult:
    """Run ``controller`` on a pattern until every point is machined or the time limit.

    Parameters
    ----------
    controller
        Any registered controller, not yet reset.
    points, reference
        The pattern c_j and its minimal-motion reference c-hat_j, shape (J, 2).
    progress
        Show a progress bar (points machined).
    """
    Ts, Tf, M, N = cfg.timing.Ts, cfg.timing.Tf, cfg.timing.M, cfg.timing.N
    delta = cfg.stroke.delta
    total = len(points)
    mismatch, noise = cfg.simulation.mismatch, cfg.simulation.noise
    models = axis_models(cfg)
    tick = TickModel(cfg, [slow_model(perturbed(m, mismatch.natural_frequency, mismatch.damping)) for m in models])
    noise_std = padded([state_noise(m, noise.position, noise.velocity, "simulation.noise.velocity") for m in models])
    noise_rng = np.random.default_rng(noise.seed)
    lag = float(np.exp(-Tf / cfg.plant.fast.time_constant_s))
    assert fast_model(cfg.plant.fast).nstates == 1  # the lag above is this model's exact discretisation
    points = np.ascontiguousarray(points, dtype=float)
    X = initial_state(reference, cfg)
    problem = Problem(points=points, reference=reference, x0=X.copy())
    controller.reset(problem)
    max_steps = int(np.floor(cfg.simulation.time_limit_s / Ts)) + 1

    # columns grow as typed arrays (8 bytes a value), so memory follows the outputs
    cols = {name: array("d") for name in ("k", "t", "vx", "vy", "yx", "yy", "j", "solve_s")}
    statuses: list[str] = []
    extra = {name: array("d") for name in EXTRA_COLUMNS}
    machined_j, machined_t, machined_e = array("q"), array("d"), []
    samples = []
    yf = np.zeros(2)
    j = 0
    z_lo, z_hi = cfg.limits.z_lo, cfg.limits.z_hi
    planned_mode = cfg.simulation.machining == "planned"
    used = set()
    bar = _progress(total, progress)
    for k in range(max_steps):
        t = k * Ts
        measured = X + noise_rng.normal(size=X.shape) * noise_std if noise_std.any() else X.copy()
        obs = Observation(k=k, t=t, x=measured, j=j)
        t0 = time.perf_counter()
        decision = controller.step(obs)
        solve_s = time.perf_counter() - t0
        v = np.asarray(decision.command, dtype=float)
        states = tick.ticks(X, v)
        z = tick.outputs(states, v)  # (M + 1, 2, 3): tick M is the left limit at t_k+1
        zp = tick.outputs(tick.instants(X, v), v)  # (N + 1, 2, 3)
        pos = np.ascontiguousarray(states[:, :, 0])
        j_before = j
        plans = planned_mode and decision.planned is not None
        planned = min(max(int(decision.planned[1]) - j, 0), M) if plans else GREEDY
        used.add("planned" if plans else "greedy")
        at = decision.ticks if plans else None
        j, ticks, strokes, fast_max, tool_error, violations, clipped = machine(pos, points, j, delta, yf, lag, planned, at)
        machined_j.extend(range(j_before, j))
        machined_t.extend(((k * M + ticks) * Tf).tolist())
        machined_e.append(strokes)
        for name, value in (("k", k), ("t", t), ("vx", v[0]), ("vy", v[1]), ("yx", X[0, 0]), ("yy", X[1, 0]), ("j", j_before), ("solve_s", solve_s)):
            cols[name].append(value)
        statuses.append(decision.status)
        for name, value in (
            ("vel_max_tf", np.abs(z[..., 1]).max()),
            ("acc_max_tf", np.abs(z[..., 2]).max()),
            ("vel_max_tp", np.abs(zp[..., 1]).max()),
            ("acc_max_tp", np.abs(zp[..., 2]).max()),
            *excess(z, z_lo, z_hi, "tf"),
            *excess(zp, z_lo, z_hi, "tp"),
            ("fast_max", fast_max),
            ("tool_error", tool_error),
            ("stroke_max", np.abs(strokes).max() if len(strokes) else 0.0),
            ("path_x", np.abs(np.diff(pos[:, 0])).sum()),
            ("path_y", np.abs(np.diff(pos[:, 1])).sum()),
            ("violations", violations),
            ("clipped", clipped),
        ):
            extra[name].append(value)
        samples.append(np.concatenate([(t + np.arange(N) * cfg.timing.Tp)[:, None], zp[:N].reshape(N, 6)], axis=1))
        X = states[M]
        if bar is not None:
            bar.update(j - j_before)
        if j == total:
            break
    if bar is not None:
        bar.close()
    steps = {name: np.frombuffer(values, dtype=float).copy() for name, values in cols.items()}
    for name in ("k", "j"):
        steps[name] = steps[name].astype(np.int64)
    steps["status"] = np.asarray(statuses, dtype=object)
    steps.update({name: np.frombuffer(values, dtype=float).copy() for name, values in extra.items()})
    sample_arr = np.vstack(samples)
    strokes_all = np.vstack(machined_e)  # one (count, 2) array a step, and a run has at least one step
    sample_cols = ["t"] + [f"{q}{a}" for a in "xy" for q in ("y", "yd", "ydd")]
    return RunResult(
        steps=steps,
        machined={
            "j": np.frombuffer(machined_j, dtype=np.int64).copy(),
            "t": np.frombuffer(machined_t, dtype=float).copy(),
            "ex": strokes_all[:, 0],
            "ey": strokes_all[:, 1],
        },
        samples={name: sample_arr[:, i] for i, name in enumerate(sample_cols)},
        machining="+".join(sorted(used)),
    )


def _progress(total: int, enabled: bool):
    if not enabled:
        return None
    from tqdm import tqdm

    return tqdm(total=total, unit="pt", desc="machining", leave=False)
