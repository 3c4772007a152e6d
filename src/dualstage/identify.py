"""A slow-stage model identified from a measured command/position record.

The record (CSV, columns t, command, position; uniformly sampled, starting at
rest; a step, a staircase or a chirp) is fitted by a continuous-time closed
loop of order K with M zeros, written as a cascade of sections

    G(s) = g * prod_i (1 + a_i s + b_i s^2) / (s^2 / w_i^2 + 2 zeta_i s / w_i + 1)   (K // 2 pairs)
             * 1 / (s / p + 1)                                                      (K odd)

(the numerator factors cover M zeros; M <= K - 2 keeps the relative degree
>= 2 that the acceleration output needs). w_i, zeta_i, p > 0 are fitted as
logarithms, so every candidate is stable and the search is unconstrained; the
gain g and an output offset enter linearly and are solved exactly for each
candidate (variable projection), so g is fitted, not assumed.

Why this method: it is output-error least squares, the estimate that is
consistent under measurement noise (equation-error fits of ARX or
state-variable-filter type are biased by it), with the maintained
``scipy.optimize.least_squares`` (trust-region reflective) as the solver and
``scipy.signal.cont2discrete`` for the exact first-order-hold discretisation
(the command linearly interpolated between samples, as python-control's
``forced_response`` assumes). python-control's simulation is not used inside
the fit only because it steps in a Python loop, and the fit simulates the
record some thousand times; the tests check the fit against python-control.
Output-error costs have local minima, so the poles are grown in stages: the
best second-order fit over a grid of starts, then one more section at a time
from a grid of frequencies and dampings for it (each grid screened by its
cost, the best few refined), the zeros last.

The last ``holdout`` fraction of the record is not fitted: the normalised RMS
error there (RMS of fitted - measured over the range of the measured
position in the whole record) is the reported fit.
"""

from __future__ import annotations

import csv
from dataclasses import dataclass
from functools import cache
from pathlib import Path

import numpy as np

from .errors import InputError
from .realization import companion

COLUMNS = ("t", "command", "position")
MAX_ORDER = 8  # our choice: beyond this one record rarely determines the poles
HOLDOUT = 0.25  # our choice: a quarter of the record validates the fit
SAMPLES_PER_PARAMETER = 20  # our choice: at least this many fitted samples per fitted parameter
MIN_SAMPLES = 100
UNIFORM_TOL = 1e-3  # relative spread of the sample steps accepted as uniform sampling
NOISE_MAX = 0.1  # noise std above this fraction of the position range: too noisy (our choice)
NRMSE_MAX = 0.1  # a held-out NRMSE above this means the order does not explain the record
STILL = 1e-9  # a column whose range is below this fraction of its magnitude does not change
GRID = 24  # start frequencies, log-spaced between the record's lowest frequency and Nyquist
DAMPINGS_FIRST = (0.3, 0.7, 1.5)  # start dampings of the first section
DAMPINGS_MORE = (0.05, 0.3, 1.0)  # ... of each further one (a structural mode is lightly damped)
DAMPING_RANGE = (1e-3, 1e2)  # dampings searched (beyond 1e2 a pair is a real pole and a far one)
REFINE = 4  # the best starts of each stage refined by least squares


@dataclass(frozen=True)
class Record:
    """A measured response: sample times [s], position command [m], measured position [m]."""

    path: str
    t: np.ndarray
    command: np.ndarray
    position: np.ndarray

    @property
    def dt(self) -> float:
        return float((self.t[-1] - self.t[0]) / (self.t.size - 1))


@dataclass(frozen=True)
class Fit:
    """The identified model (SI: rad/s) and how well it explains the record."""

    order: int
    poles: np.ndarray  # complex, conjugate pairs adjacent
    zeros: np.ndarray
    dc_gain: float
    offset: float
    fitted: np.ndarray  # the model's position along the record
    n_fit: int  # samples fitted; the rest is held out
    nrmse_fit: float
    nrmse_holdout: float
    noise: float  # estimated std of the position noise [m]

    @property
    def gain(self) -> float:
        """k of k prod(s - z) / prod(s - p), the model with its fitted DC gain."""
        return float(self.dc_gain * np.prod(-self.poles).real / np.prod(-self.zeros).real)


def nrmse(estimate: np.ndarray, measured: np.ndarray, scale: float | None = None) -> float:
    """RMS of estimate - measured over ``scale`` (default: the range of ``measured``)."""
    scale = float(np.ptp(measured)) if scale is None else scale
    return float(np.sqrt(np.mean((np.asarray(estimate) - measured) ** 2)) / scale)


def read_record(path: str | Path) -> Record:
    """Read and check a record; InputError naming the file and column on any problem."""
    path = str(path)
    try:
        with open(path, newline="") as f:
            rows = list(csv.reader(f))
    except FileNotFoundError:
        raise InputError(f"{path}: no such file") from None
    except (OSError, UnicodeDecodeError) as err:
        raise InputError(f"{path}: cannot read ({err})") from None
    if not rows:
        raise InputError(f"{path}: empty; need a header with columns {', '.join(COLUMNS)}")
    header = [h.strip() for h in rows[0]]
    missing = [c for c in COLUMNS if c not in header]
    if missing:
        raise InputError(f"{path}: no column '{missing[0]}' (need {', '.join(COLUMNS)}; got {', '.join(header)})")
    data = {}
    for c in COLUMNS:
        j = header.index(c)
        values = []
        for i, row in enumerate(rows[1:], start=2):
            try:
                values.append(float(row[j]))
            except (IndexError, ValueError):
                raise InputError(f"{path}: line {i}, column '{c}': not a number ({row[j] if j < len(row) else ''!r})") from None
        data[c] = np.array(values)
        if not np.all(np.isfinite(data[c])):
            raise InputError(f"{path}: column '{c}': must be finite numbers")
    return Record(path, data["t"], data["command"], data["position"])


def n_parameters(order: int, zeros: int) -> int:
    return order + zeros + 2  # poles, zeros, gain, offset


def check(record: Record, order: int, zeros: int, holdout: float = HOLDOUT) -> None:
    """Everything that can be checked before fitting; InputError naming the file, field or option."""
    if not 2 <= order <= MAX_ORDER:
        raise InputError(f"--order: must be 2..{MAX_ORDER} (relative degree >= 2 needs 2 poles; got {order})")
    if not 0 <= zeros <= order - 2:
        raise InputError(f"--zeros: must be 0..{order - 2} = order - 2, so the relative degree is >= 2 (got {zeros})")
    if not 0.0 < holdout < 1.0:
        raise InputError(f"--holdout: must be in (0, 1) (got {holdout})")
    path, t = record.path, record.t
    need = max(MIN_SAMPLES, int(np.ceil(SAMPLES_PER_PARAMETER * n_parameters(order, zeros) / (1.0 - holdout))))
    if t.size < need:
        raise InputError(
            f"{path}: column 't': {t.size} samples, too short for order {order} with {zeros} zeros (need at least {need})"
        )
    steps = np.diff(t)
    if not np.all(steps > 0):
        raise InputError(f"{path}: column 't': must be strictly increasing (line {int(np.argmin(steps > 0)) + 3})")
    if np.ptp(steps) > UNIFORM_TOL * np.mean(steps):
        raise InputError(
            f"{path}: column 't': not uniformly sampled (steps {steps.min():.6g} to {steps.max():.6g} s, more than "
            f"{UNIFORM_TOL:.1%} apart); resample the record to a uniform grid"
        )
    n_fit = int(round((1.0 - holdout) * t.size))
    u, y = record.command, record.position
    if _still(u[:n_fit]):
        which = "constant" if _still(u) else "constant before the held-out part"
        raise InputError(
            f"{path}: column 'command': {which} ({u[0]:.6g}), not a response to identify from: "
            "record a step, a staircase or a chirp of the command"
        )
    if _still(y):
        raise InputError(f"{path}: column 'position': does not move ({y[0]:.6g}) although the command does")
    span, noise = float(np.ptp(y)), noise_std(y)
    if noise > NOISE_MAX * span:
        raise InputError(
            f"{path}: column 'position': too noisy to fit (noise std ~{noise:.3g} from second differences, "
            f"{noise / span:.1%} of its range {span:.3g}; at most {NOISE_MAX:.0%}); average repeated records or "
            "record a larger step"
        )


def _still(v: np.ndarray) -> bool:
    """Whether a column does not change (its range is below STILL of its magnitude)."""
    return bool(np.ptp(v) <= STILL * max(float(np.max(np.abs(v))), np.finfo(float).tiny))


def noise_std(y: np.ndarray) -> float:
    """Noise std of a finely sampled signal: the second differences' robust spread over sqrt(6)."""
    d2 = np.diff(y, 2)
    return float(1.4826 * np.median(np.abs(d2 - np.median(d2))) / np.sqrt(6.0))


# -- the model in time units of one sample ---------------------------------------------------


def _sections(theta: np.ndarray, order: int, zeros: int):
    """(numerator coefficients in ascending powers, denominator ditto) per section, all with value 1 at s = 0."""
    pairs, odd = divmod(order, 2)
    den = []
    for i in range(pairs):
        w, z = np.exp(theta[2 * i]), np.exp(theta[2 * i + 1])
        den.append([1.0, 2.0 * z / w, 1.0 / w**2])
    if odd:
        den.append([1.0, 1.0 / np.exp(theta[2 * pairs])])
    c = theta[order:]
    num = [[1.0, c[2 * i], c[2 * i + 1]] for i in range(zeros // 2)]
    if zeros % 2:
        num.append([1.0, c[-1]])
    num += [[1.0]] * (len(den) - len(num))
    return list(zip(num, den))


def _state_space(theta: np.ndarray, order: int, zeros: int):
    """The cascade of sections as one state-space model (unit DC gain)."""
    A = np.zeros((order, order))
    B = np.zeros((order, 1))
    C = np.zeros((1, order))
    D = np.ones((1, 1))
    k = 0
    for num, den in _sections(theta, order, zeros):  # ascending powers: reversed for companion
        Ai, _, Ci, Di = companion(np.array(num[::-1]), np.array(den[::-1]))
        m = Ai.shape[0]
        Di = Di[0, 0]
        # series: the section's input is the cascade's output so far, C x + D u
        A[k : k + m, :k] = np.outer(np.eye(m)[0], C[0, :k])
        A[k : k + m, k : k + m] = Ai
        B[k, 0] = D[0, 0]
        C = np.concatenate([Di * C[:, :k], Ci, np.zeros((1, order - k - m))], axis=1)
        D = D * Di
        k += m
    return A, B, C, D


def _simulate(theta: np.ndarray, order: int, zeros: int, u: np.ndarray) -> np.ndarray:
    """Response from rest to the command deviation u (linearly interpolated between samples)."""
    from scipy.signal import cont2discrete

    Ad, Bd, Cd, Dd, _ = cont2discrete(_state_space(theta, order, zeros), 1.0, method="foh")
    vector = np.ascontiguousarray
    return _runner()(vector(Ad), vector(Bd[:, 0]), vector(Cd[0]), float(Dd[0, 0]), u)


def _run_py(Ad, Bd, Cd, Dd, u):  # pragma: no cover - compiled
    x = np.zeros(Ad.shape[0])
    y = np.empty(u.size)
    for k in range(u.size):
        y[k] = Cd @ x + Dd * u[k]
        x = Ad @ x + Bd * u[k]
    return y


@cache
def _runner():
    """The discrete-time simulation loop, compiled (the fit runs it some thousand times)."""
    import numba

    return numba.njit(cache=True)(_run_py)


def _projection(s: np.ndarray, y: np.ndarray) -> tuple[float, float]:
    """Gain and offset minimising |g s + c - y| (the linear parameters)."""
    X = np.column_stack([s, np.ones_like(s)])
    (g, c), *_ = np.linalg.lstsq(X, y, rcond=None)
    return float(g), float(c)


def fit(record: Record, order: int, zeros: int = 0, holdout: float = HOLDOUT) -> Fit:
    """Fit the model of ``order`` poles and ``zeros`` zeros; call :func:`check` first.

    Raises
    ------
    InputError
        If the best fit leaves a held-out NRMSE above ``NRMSE_MAX``.
    """
    from scipy.optimize import least_squares
    from threadpoolctl import threadpool_limits

    u = record.command - record.command[0]
    y = record.position
    n_fit = int(round((1.0 - holdout) * y.size))
    scale = float(np.ptp(y))
    uf, yf = u[:n_fit], y[:n_fit]
    # poles between a tenth of the record's lowest frequency and Nyquist [rad per sample]: outside,
    # the record cannot tell them; dampings within DAMPING_RANGE
    w_lo, w_hi = np.log(np.pi / (10 * n_fit)), np.log(np.pi)

    def bounds(k, m):
        lo = [w_lo, np.log(DAMPING_RANGE[0])] * (k // 2) + [w_lo] * (k % 2) + [-np.inf] * m
        hi = [w_hi, np.log(DAMPING_RANGE[1])] * (k // 2) + [w_hi] * (k % 2) + [np.inf] * m
        return lo, hi

    def residual(theta, k, m):
        s = _simulate(theta, k, m, uf)
        g, c = _projection(s, yf)
        return (g * s + c - yf) / scale

    def cost(theta, k, m):
        return float(np.sum(residual(theta, k, m) ** 2))

    def best(starts, k, m):
        screened = sorted(starts, key=lambda th: cost(th, k, m))[:REFINE]
        results = [least_squares(residual, th, args=(k, m), bounds=bounds(k, m), x_scale="jac") for th in screened]
        return min(results, key=lambda r: r.cost).x

    # the simulated matrices are tiny: BLAS threads only cost (a hundredfold on a busy machine)
    with threadpool_limits(limits=1):
        theta = _search(best, n_fit, order, zeros)
    s = _simulate(theta, order, zeros, u)
    g, c = _projection(s[:n_fit], yf)
    fitted = g * s + c
    dt = record.dt
    poles, zs = _roots(theta, order, zeros)
    result = Fit(
        order=order,
        poles=poles / dt,
        zeros=zs / dt,
        dc_gain=g,
        offset=c,
        fitted=fitted,
        n_fit=n_fit,
        nrmse_fit=nrmse(fitted[:n_fit], yf, scale),
        nrmse_holdout=nrmse(fitted[n_fit:], y[n_fit:], scale),
        noise=noise_std(y),
    )
    if result.nrmse_holdout > NRMSE_MAX:
        raise InputError(
            f"{record.path}: an order-{order} model with {zeros} zeros does not explain column 'position' (held-out "
            f"NRMSE {result.nrmse_holdout:.1%} > {NRMSE_MAX:.0%}); try another --order or --zeros, or check that "
            "the record starts at rest"
        )
    return result


def _search(best, n_fit: int, order: int, zeros: int) -> np.ndarray:
    """Grow the poles a section at a time from grids of starts, then fit the zeros."""
    freqs = np.log(np.geomspace(np.pi / n_fit, 0.9 * np.pi, GRID))  # rad per sample
    theta = best([np.array([w, np.log(z)]) for w in freqs for z in DAMPINGS_FIRST], 2, 0)
    k = 2
    while k + 2 <= order:
        starts = [np.concatenate([theta[:k], [w, np.log(z)]]) for w in freqs for z in DAMPINGS_MORE]
        theta, k = best(starts, k + 2, 0), k + 2
    if k < order:  # a real pole
        theta = best([np.concatenate([theta, [w]]) for w in freqs], order, 0)
    if zeros:
        theta = best([np.concatenate([theta, np.zeros(zeros)])], order, zeros)
    return theta


def _roots(theta: np.ndarray, order: int, zeros: int) -> tuple[np.ndarray, np.ndarray]:
    """Poles and zeros [rad per sample] of the sections, conjugates adjacent."""
    poles, zs = [], []
    for num, den in _sections(theta, order, zeros):
        poles += list(np.roots(den[::-1]))
        if len(num) > 1:
            zs += list(np.roots(num[::-1]))
    return _paired(np.array(poles, dtype=complex)), _paired(np.array(zs, dtype=complex))


def _paired(r: np.ndarray) -> np.ndarray:
    """Real roots real, complex ones as exact conjugate pairs (upper first)."""
    out = []
    for v in sorted(r, key=lambda v: (abs(v), -v.imag)):
        if abs(v.imag) <= 1e-12 * abs(v):
            out.append(complex(v.real, 0.0))
        elif v.imag > 0:
            out += [v, v.conjugate()]
    return np.array(out, dtype=complex)


# -- what identify writes -----------------------------------------------------------------------


def _roots_yaml(r: np.ndarray) -> tuple[str, list[str]]:
    """Real roots as numbers, each conjugate pair once as [re, im]; the pairs' Hz and damping in a comment."""
    items, notes = [], []
    for v in r:
        if v.imag == 0.0:
            items.append(repr(float(v.real)))
        elif v.imag > 0:
            items.append(f"[{float(v.real)!r}, {float(v.imag)!r}]")
            notes.append(f"{abs(v) / (2 * np.pi):.4g} Hz zeta {-v.real / abs(v):.3g}")
    return "[" + ", ".join(items) + "]", notes


def snippet(result: Fit, source: str, axis: str = "x") -> str:
    """A configuration file (YAML) with the fitted model under plant.slow (x) or plant.slow_y (y)."""
    from .realization import DC_GAIN_TOL

    key = "slow" if axis == "x" else "slow_y"
    poles, pole_notes = _roots_yaml(result.poles)
    zeros, zero_notes = _roots_yaml(result.zeros)
    normalize = abs(result.dc_gain - 1.0) > DC_GAIN_TOL
    lines = [
        f"# fitted by `dualstage identify` from {source}: order {result.order}, {result.zeros.size} zeros;",
        f"# normalised RMS error {result.nrmse_holdout:.3%} on the held-out part, {result.nrmse_fit:.3%} on the fitted",
        f"# part (noise std ~{result.noise:.3g} m). Use it with `dualstage ... --config THIS_FILE`.",
        "plant:",
        f"  {key}:",
        "    model: zeros_poles_gain",
        f"    poles: {poles}   # [rad/s]" + (f"; pairs: {', '.join(pole_notes)}" if pole_notes else ""),
        f"    zeros: {zeros}   # [rad/s]" + (f"; pairs: {', '.join(zero_notes)}" if zero_notes else ""),
        f"    gain: {result.gain!r}   # DC gain {result.dc_gain:.7g}",
    ]
    if normalize:
        lines.append(f"    normalize: true   # the fitted DC gain {result.dc_gain:.7g} is scaled to 1 (eq. 8 needs 1)")
    return "\n".join(lines) + "\n"


def figure(record: Record, result: Fit, path: str | Path) -> None:
    """Measured against fitted position along the record, the held-out part shaded, and the residual."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    t = record.t - record.t[0]
    fig, (top, bottom) = plt.subplots(2, 1, figsize=(8, 5.5), sharex=True, height_ratios=[3, 1])
    top.plot(t, record.command, color="0.6", lw=1, label="command")
    top.plot(t, record.position, ".", ms=2, color="tab:blue", label="measured position")
    top.plot(t, result.fitted, color="tab:red", lw=1.2, label=f"fitted, order {result.order}")
    bottom.plot(t, result.fitted - record.position, color="tab:red", lw=0.8)
    for ax in (top, bottom):
        ax.axvspan(t[result.n_fit], t[-1], color="0.92", zorder=0, label="held out" if ax is top else None)
    top.set_ylabel("position [m]")
    bottom.set_ylabel("fitted - measured [m]")
    bottom.set_xlabel("time [s]")
    top.legend(loc="best", fontsize=8)
    top.set_title(
        f"{Path(record.path).name}: NRMSE {result.nrmse_fit:.2%} fitted, {result.nrmse_holdout:.2%} held out", fontsize=10
    )
    fig.tight_layout()
    fig.savefig(path, dpi=120, format="png")
    plt.close(fig)
