"""State-space realisation of a configured slow-stage model, and the checks it must pass.

A slow-stage axis is any stable SISO closed loop from the position command u
to the position y (eq. 8; the paper's method needs nothing more, eqs. 12-14):
x' = A x + B u, y = C x + D u. The constraints (10) are on y, dy/dt and
d2y/dt2, so the model must have relative degree >= 2 (D = 0 and CB = 0); then
the derivative outputs are exact: dy/dt = CA x, d2y/dt2 = CA^2 x + CAB u.

numpy only, on purpose: this runs while the configuration is loaded, so a bad
model is reported in a fraction of a second, before python-control (about
1 s to import) is touched; :mod:`dualstage.plant` turns the result into
``control.StateSpace`` objects.
"""

from __future__ import annotations

from typing import Any, Mapping, NamedTuple

import numpy as np

from .errors import ConfigError

# the keys of each model form (plant.slow.model); "model" and "normalize" are allowed in all
FORMS: dict[str, tuple[str, ...]] = {
    "second_order": ("natural_frequency_hz", "damping"),
    "transfer_function": ("num", "den"),
    "zeros_poles_gain": ("zeros", "poles", "gain"),
    "state_space": ("A", "B", "C", "D"),
}
DEFAULT_FORM = "second_order"
# Our choices. A DC gain within 1e-6 of 1 is 1: typed coefficients carry about 7 significant
# figures. A Krylov direction (minimality) or a Markov parameter (relative degree) smaller than
# 1e-9 of its scale is zero: far above double rounding, far below any physical effect.
DC_GAIN_TOL = 1e-6
RANK_TOL = 1e-9


class Realisation(NamedTuple):
    """Position model x' = A x + B u, y = C x + D u (C is 1 x n), and what was done to get it."""

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    notes: tuple[str, ...] = ()


def second_order(natural_frequency_hz: float, damping: float) -> Realisation:
    """w_n^2 / (s^2 + 2 zeta w_n s + w_n^2) with state (y, dy/dt): stable and of unit DC gain by construction."""
    wn = 2.0 * np.pi * natural_frequency_hz
    A = np.array([[0.0, 1.0], [-(wn**2), -2.0 * damping * wn]])
    return Realisation(A, np.array([[0.0], [wn**2]]), np.array([[1.0, 0.0]]), np.zeros((1, 1)))


def realise(spec: Mapping[str, Any], key: str) -> Realisation:
    """Minimal, checked realisation of a configured model (``plant.slow`` or ``plant.slow_y``).

    Raises
    ------
    ConfigError
        One line naming ``key`` (or its sub-key): keys of another form, a
        malformed coefficient or matrix, an unstable model, relative degree
        below 2, a DC gain other than 1 (unless ``normalize: true``).
    """
    form = str(spec.get("model", DEFAULT_FORM))
    _check_keys(spec, form, key)
    if form == "second_order":
        return second_order(float(spec["natural_frequency_hz"]), float(spec["damping"]))
    if form == "transfer_function":
        A, B, C, D = _from_transfer_function(spec["num"], spec["den"], key)
    elif form == "zeros_poles_gain":
        A, B, C, D = _from_zeros_poles_gain(spec, key)
    else:
        A, B, C, D = _from_state_space(spec, key)
    return _checked(A, B, C, D, bool(spec.get("normalize", False)), key)


def _check_keys(spec: Mapping[str, Any], form: str, key: str) -> None:
    own = FORMS[form]
    for k in spec:
        if k not in own and k not in ("model", "normalize"):
            raise ConfigError(
                f"config key '{key}.{k}': not a key of model {form} (its keys: {', '.join(own)}); "
                f"set {key}.model to the form you mean ({', '.join(FORMS)})"
            )
    for k in own:
        if k not in spec:
            raise ConfigError(f"config key '{key}.{k}': required for model {form}")


def _vector(values: Any, key: str) -> np.ndarray:
    v = np.asarray(values, dtype=float).reshape(-1)
    if not np.all(np.isfinite(v)):
        raise ConfigError(f"config key '{key}': must be finite numbers (got {list(values)!r})")
    return v


def _from_transfer_function(num: Any, den: Any, key: str) -> tuple[np.ndarray, ...]:
    """Checked num(s)/den(s), coefficients in descending powers of s, in controllable canonical form."""
    b = np.trim_zeros(_vector(num, f"{key}.num"), "f")
    a = np.trim_zeros(_vector(den, f"{key}.den"), "f")
    if b.size == 0:
        raise ConfigError(f"config key '{key}.num': all zero (the position would not follow the command)")
    if a.size < 2:
        raise ConfigError(f"config key '{key}.den': must have degree >= 1 (got {list(den)!r})")
    if b.size > a.size:
        raise ConfigError(f"config key '{key}.num': degree {b.size - 1} > degree {a.size - 1} of den (improper)")
    A, B, C, D = companion(b, a)
    return (*balanced(A, B, C), D)  # its coordinates mean nothing: scale them well


def companion(num: np.ndarray, den: np.ndarray) -> tuple[np.ndarray, ...]:
    """Controllable canonical form (A, B, C, D) of a proper num(s)/den(s), descending powers, den[0] != 0."""
    a = np.asarray(den, dtype=float)
    b = np.concatenate([np.zeros(a.size - len(num)), num]) / a[0]
    a = a / a[0]
    n = a.size - 1
    A = np.zeros((n, n))
    A[0] = -a[1:]
    A[1:, :-1] = np.eye(n - 1)
    B = np.zeros((n, 1))
    B[0, 0] = 1.0
    C = (b[1:] - b[0] * a[1:]).reshape(1, n)
    return A, B, C, np.array([[b[0]]])


def _roots(values: Any, key: str) -> np.ndarray:
    """Real roots as numbers, complex pairs as [re, im] with im > 0 (the conjugate is implied)."""
    roots: list[complex] = []
    for i, v in enumerate(values):
        if isinstance(v, (list, tuple)):
            re, im = _vector(v, f"{key}.{i}")
            if not im > 0:
                raise ConfigError(f"config key '{key}.{i}': a complex pair is [re, im] with im > 0 (got {list(v)!r})")
            roots += [complex(re, im), complex(re, -im)]
        else:
            roots.append(complex(_vector([v], f"{key}.{i}")[0]))
    return np.array(roots)


def _from_zeros_poles_gain(spec: Mapping[str, Any], key: str) -> tuple[np.ndarray, ...]:
    zeros = _roots(spec["zeros"], f"{key}.zeros")
    poles = _roots(spec["poles"], f"{key}.poles")
    gain = float(_vector([spec["gain"]], f"{key}.gain")[0])
    if gain == 0.0:
        raise ConfigError(f"config key '{key}.gain': must be nonzero (got 0)")
    if zeros.size > poles.size:
        raise ConfigError(f"config key '{key}.zeros': {zeros.size} zeros > {poles.size} poles (improper)")
    return _from_transfer_function(gain * np.poly(zeros).real, np.poly(poles).real, key)


def _from_state_space(spec: Mapping[str, Any], key: str) -> tuple[np.ndarray, ...]:
    def array(name: str) -> np.ndarray:
        try:
            m = np.array(spec[name], dtype=float)
        except (TypeError, ValueError):
            raise ConfigError(f"config key '{key}.{name}': must be a matrix (a list of equal-length rows)") from None
        if not np.all(np.isfinite(m)):
            raise ConfigError(f"config key '{key}.{name}': must be finite numbers")
        return m

    def shaped(name: str, rows: int, cols: int) -> np.ndarray:  # B, C as flat lists too, D as a number
        m = array(name)
        if m.ndim <= 1 and m.size == rows * cols:
            m = m.reshape(rows, cols)
        if m.shape != (rows, cols):
            raise ConfigError(f"config key '{key}.{name}': must be {rows}x{cols} (got shape {list(m.shape)})")
        return m

    A = array("A")
    if A.ndim != 2 or A.shape[0] != A.shape[1] or A.size == 0:
        raise ConfigError(f"config key '{key}.A': must be a nonempty square matrix n x n (got shape {list(A.shape)})")
    n = A.shape[0]
    return A, shaped("B", n, 1), shaped("C", 1, n), shaped("D", 1, 1)


def _checked(A: np.ndarray, B: np.ndarray, C: np.ndarray, D: np.ndarray, normalize: bool, key: str) -> Realisation:
    poles = np.linalg.eigvals(A)
    bad = poles[poles.real >= 0]
    if bad.size:
        shown = ", ".join(f"{p:.4g}" for p in bad)
        raise ConfigError(
            f"config key '{key}': unstable, pole(s) {shown} [rad/s] with real part >= 0; "
            "the slow stage must be a stable closed loop (eq. 8)"
        )
    notes = []
    n = A.shape[0]
    A, B, C = _minimal(A, B, C)
    if A.shape[0] < n:
        notes.append(
            f"{key}: realisation of order {n} is not minimal (a pole-zero cancellation or an uncontrollable or "
            f"unobservable state); reduced to order {A.shape[0]}"
        )
    if A.shape[0] == 0:
        raise ConfigError(f"config key '{key}': the model is a constant gain (no dynamics left after reduction)")
    degree = _relative_degree(A, B, C, D)
    if degree < 2:
        raise ConfigError(
            f"config key '{key}': relative degree {degree} < 2, so the acceleration d2y/dt2 is not an output of the "
            "model (it would need the derivative of the command) and limits.acceleration (eq. 10c) cannot be "
            "enforced; use a model with at least 2 more poles than zeros"
        )
    gain = float((D - C @ np.linalg.solve(A, B))[0, 0])
    if abs(gain - 1.0) > DC_GAIN_TOL:
        if not normalize or gain == 0.0:
            raise ConfigError(
                f"config key '{key}': DC gain {gain:.7g}, must be 1 (the position settles at a constant command, "
                f"Sec. III); set {key}.normalize: true to scale it to 1"
            )
        C, D = C / gain, D / gain
        notes.append(f"{key}: DC gain {gain:.7g} scaled to 1 (normalize: true)")
    return Realisation(A, B, C, D, tuple(notes))


def _reachable(A: np.ndarray, B: np.ndarray) -> np.ndarray:
    """Orthonormal basis of the reachable subspace of (A, B): Arnoldi, twice-orthogonalised."""
    V = np.zeros((A.shape[0], 0))
    w = B[:, 0]
    while V.shape[1] < A.shape[0]:
        scale = np.linalg.norm(w)
        for _ in range(2):
            w = w - V @ (V.T @ w)
        if scale == 0.0 or np.linalg.norm(w) <= RANK_TOL * scale:
            break
        V = np.column_stack([V, w / np.linalg.norm(w)])
        w = A @ V[:, -1]
    return V


def _minimal(A: np.ndarray, B: np.ndarray, C: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The controllable and observable part (the same transfer function); unchanged if already minimal.

    Decided on the balanced model: a companion form's coefficients span many decades (w^n), which
    would make its Krylov directions look dependent.
    """
    n = A.shape[0]
    Ab, Bb, Cb = balanced(A, B, C)
    V = _reachable(Ab, Bb)
    if V.shape[1] < n:
        Ab, Bb, Cb = V.T @ Ab @ V, V.T @ Bb, Cb @ V
    W = _reachable(Ab.T, Cb.T)
    if W.shape[1] < Ab.shape[0]:
        Ab, Bb, Cb = W.T @ Ab @ W, W.T @ Bb, Cb @ W
    return (A, B, C) if Ab.shape[0] == n else (Ab, Bb, Cb)


def balanced(A: np.ndarray, B: np.ndarray, C: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The same model with the state scaled (powers of 2, exact) so that A's rows and columns are balanced."""
    from scipy.linalg import matrix_balance  # already loaded with the configuration's patterns

    Ab, (scale, _) = matrix_balance(A, permute=False, separate=True)
    return Ab, B / scale[:, None], C * scale[None, :]


def _relative_degree(A: np.ndarray, B: np.ndarray, C: np.ndarray, D: np.ndarray) -> int:
    """0 if D != 0, 1 if CB != 0 (against its scale), else >= 2 (returned as 2)."""
    if D[0, 0] != 0.0:  # typed or exactly 0 (a strictly proper transfer function); reduction keeps it
        return 0
    if abs((C @ B)[0, 0]) > RANK_TOL * np.linalg.norm(C) * np.linalg.norm(B):
        return 1
    return 2


def derivative_outputs(r: Realisation) -> tuple[np.ndarray, np.ndarray]:
    """C and D of z = (y, dy/dt, d2y/dt2) for a position model of relative degree >= 2."""
    A, B, C = r.A, r.B, r.C
    Cz = np.vstack([C, C @ A, C @ A @ A])
    cab = (C @ A @ B)[0, 0]
    if abs(cab) <= RANK_TOL * np.linalg.norm(C @ A) * np.linalg.norm(B):  # relative degree >= 3: rounding, not feedthrough
        cab = 0.0
    Dz = np.array([[0.0], [0.0], [cab]])
    return Cz, Dz


def rest_state(r: Realisation, position: float) -> np.ndarray:
    """Steady state of the model for the constant command u = position: x = -A^-1 B u (unit DC gain)."""
    return -np.linalg.solve(r.A, r.B[:, 0]) * position
