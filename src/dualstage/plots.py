"""The paper's figures, drawn from the tables the pipeline writes (never from a live run).

Figure numbers follow the paper: Fig. 1 pattern and reference in 2-D, Fig. 2
target sequences, Figs. 4-5 the reference sequences of each axis in their
tube.
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from .config import Config  # noqa: E402
from .io import atomic_file  # noqa: E402
from .palette import PATTERN, REFERENCE, colour  # noqa: E402

DPI = 150
AXES = ("x", "y")


def save(fig: plt.Figure, path: Path) -> Path:
    """Lay out, write as PNG (atomically) and close."""
    fig.tight_layout()
    with atomic_file(path) as tmp:
        fig.savefig(tmp, dpi=DPI, format="png")
    plt.close(fig)
    return path


def _range_box(ax: plt.Axes, cfg: Config) -> None:
    lo, hi = cfg.limits.position
    ax.add_patch(plt.Rectangle((lo, lo), hi - lo, hi - lo, fill=False, ls="--", lw=0.8, color="0.5", label="slow-stage range"))


def fig1_pattern(points: np.ndarray, ref: np.ndarray, cfg: Config, path: Path) -> Path:
    """Fig. 1: the target pattern (7) (solid) and the desired reference (19) (dotted)."""
    fig, ax = plt.subplots(figsize=(6, 6))
    # the pattern's thousands of segments underneath, light; the reference on top, dark and thicker
    ax.plot(points[:, 0], points[:, 1], "-", lw=0.3, color=PATTERN, alpha=0.6, zorder=1, label="target pattern $c_j$ (7)")
    ax.plot(ref[:, 0], ref[:, 1], "-", lw=1.3, color=REFERENCE, zorder=3, label=r"reference $\hat c_j$ (19)")
    _range_box(ax, cfg)
    ax.set_aspect("equal")
    ax.set_xlabel("$x$ [m]")
    ax.set_ylabel("$y$ [m]")
    ax.set_title(f"Fig. 1: pattern ({len(points)} points) and minimal-motion reference")
    ax.legend(loc="upper right", fontsize=8)
    return save(fig, path)


def fig2_targets(points: np.ndarray, path: Path) -> Path:
    """Fig. 2: the target sequences c_j^x (top) and c_j^y (bottom)."""
    fig, axs = plt.subplots(2, 1, figsize=(8, 5), sharex=True)
    j = np.arange(1, len(points) + 1)
    for i, ax in enumerate(axs):
        ax.plot(j, points[:, i], lw=0.5, color="C0")
        ax.set_ylabel(f"$c^{AXES[i]}_j$ [m]")
    axs[-1].set_xlabel("point index $j$")
    axs[0].set_title("Fig. 2: target sequences")
    return save(fig, path)


def fig_reference_axis(points: np.ndarray, ref: np.ndarray, axis: int, cfg: Config, figure: int, path: Path) -> Path:
    """Figs. 4-5: the reference sequence of one axis inside its tube |c-hat_j - c_j| <= delta - eps."""
    half = cfg.stroke.half_width
    j = np.arange(1, len(points) + 1)
    c = points[:, axis]
    fig, ax = plt.subplots(figsize=(8, 3.6))
    ax.fill_between(j, c - half, c + half, color="C0", alpha=0.3, lw=0, label=r"tube $c_j \pm (\delta-\varepsilon)$")
    ax.plot(j, c, ".", ms=1.0, color="C0", label="targets $c_j$")
    ax.plot(j, ref[:, axis], "-", lw=1.4, color="C3", label=r"reference $\hat c_j$")
    ax.set_xlabel("point index $j$")
    ax.set_ylabel(rf"$\hat c^{AXES[axis]}_j$ [m]")
    ax.set_title(f"Fig. {figure}: desired reference sequence, {AXES[axis]}-axis")
    ax.legend(loc="best", fontsize=8)
    ax.set_xlim(j[0], j[-1])
    return save(fig, path)


REFERENCE_FIGURES = ("fig1_pattern", "fig2_targets", "fig4_reference_x", "fig5_reference_y")
RUN_FIGURES = ("fig6_response", "fig7_stroke_x", "fig8_stroke_y", "fig9_velocity_acceleration", "fig10_machined")


def reference_figures(points: np.ndarray, ref: np.ndarray, cfg: Config, out_dir: Path, name: str) -> list[Path]:
    """Write Figs. 1, 2, 4 and 5 of the pattern ``name`` into ``out_dir`` as ``fig*_{name}.png``."""
    fig1, fig2, fig4, fig5 = (Path(out_dir) / f"{stem}_{name}.png" for stem in REFERENCE_FIGURES)
    return [
        fig1_pattern(points, ref, cfg, fig1),
        fig2_targets(points, fig2),
        fig_reference_axis(points, ref, 0, cfg, 4, fig4),
        fig_reference_axis(points, ref, 1, cfg, 5, fig5),
    ]


def set_slices(aset, cfg: Config, path: Path) -> Path:
    """Two slices of P-tilde (eq. 5), at x-bar = 0, with the constraint boundaries at the first instant.

    Left: at rest, initial position offset y - rho against rho. Right: at
    rho = mid-range, offset against initial velocity (for a model of order
    >= 3, with zero initial acceleration, the other states least). Y dashed,
    the bounds imposed at the T_p instants (Y shrunk by the inter-sample
    margin) dotted.
    """
    from .sets import initial_output_map, slice_polygon

    dim, n = aset.dim, aset.n
    mid = float(np.mean(aset.rho_range))
    e_rho = np.eye(dim)[-1]
    pad = lambda x: np.concatenate([x, np.zeros(dim - n)])  # noqa: E731  (a state as a point of theta-space)
    A, B = aset.model.A, aset.model.B
    rest = pad(np.linalg.solve(np.eye(n) - A, B[:, 0]))  # at rest at y = 1 (unit DC gain)
    # the states with the given (y, dy/dt) and, from order 3, d2y/dt2 = 0 (least norm): (y, dy/dt) for the servo
    rows = aset.model.C[: min(n, 3)]
    e_pos, e_vel = (pad(np.linalg.pinv(rows) @ np.eye(len(rows))[i]) for i in (0, 1))
    panels = [
        ("at rest: offset $y - \\rho$ [mm]", "$\\rho$ [m]", np.zeros(dim), np.column_stack([rest, rest + e_rho]), (1e3, 1.0)),
        ("offset $y - \\rho$ [mm]", "initial velocity $\\dot y$ [m/s]", mid * (rest + e_rho), np.column_stack([e_pos, e_vel]), (1e3, 1.0)),
    ]
    G = initial_output_map(aset)
    fig, axs = plt.subplots(1, 2, figsize=(11, 5.6))
    for ax, (xlabel, ylabel, base, axes, scale) in zip(axs, panels):
        poly = slice_polygon(aset, base, axes)
        closed = np.vstack([poly, poly[:1]]) * scale
        ax.fill(*closed.T, color="C0", alpha=0.35, lw=1.2, ec="C0", label=r"$\tilde P$ slice ($\bar x = 0$)")
        span = np.ptp(poly, axis=0)
        lo, hi = poly.min(axis=0) - 0.25 * span, poly.max(axis=0) + 0.25 * span
        u, w = np.meshgrid(np.linspace(lo[0], hi[0], 300), np.linspace(lo[1], hi[1], 300))
        pts = base[:, None, None] + axes[:, :1, None] * u[None] + axes[:, 1:, None] * w[None]
        z0 = np.tensordot(G, pts, axes=(1, 0))  # (p, 300, 300)
        for i, name in enumerate(("position", "velocity", "acceleration")):
            colour = f"C{i + 1}"
            for bounds, style in (((aset.z_lo, aset.z_hi), "--"), ((aset.z_lo_tight, aset.z_hi_tight), ":")):
                ax.contour(u * scale[0], w * scale[1], z0[i], levels=sorted({bounds[0][i], bounds[1][i]}), colors=colour, linestyles=style, linewidths=1.0)
            ax.plot([], [], "--", color=colour, label=f"{name} limit at $t_0$ (dotted: tightened)")
        if "rho" in ylabel:
            for r in aset.rho_range:
                ax.axhline(r, color="k", lw=0.8, ls="-.")
            ax.plot([], [], "-.", color="k", label="$V'$ bounds on $\\rho$")
        ax.set_xlim(lo[0] * scale[0], hi[0] * scale[0])
        ax.set_ylim(lo[1] * scale[1], hi[1] * scale[1])
        ax.set_xlabel(xlabel)
        ax.set_ylabel(ylabel)
        ax.legend(fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.16), ncol=2)
    fig.suptitle(f"Constraint-admissible set $\\tilde P$: nbar = {aset.nbar}, N = {aset.N}, kstar = {aset.kstar}, {aset.rows_after} rows")
    return save(fig, path)


# -- the closed loop, from a run directory (Figs. 6-10) -------------------------------------


def stroke_envelope(run) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per T_s step with machining: the bounds max c - delta <= y_s <= min c + delta of its points.

    Returns (t_k, lower (steps, 2), upper (steps, 2)), NaN where nothing was machined.
    """
    steps, machined, delta = run.steps, run.machined, run.info["delta"]
    Ts = run.info["Ts"]
    k = np.floor(machined["t"].to_numpy() / Ts - 1e-9).astype(int)  # the step a machining tick belongs to
    lower = np.full((len(steps), 2), np.nan)
    upper = np.full((len(steps), 2), np.nan)
    c = run.pattern[machined["j"].to_numpy()]
    for a in range(2):
        hi = np.full(len(steps), -np.inf)
        lo = np.full(len(steps), np.inf)
        np.maximum.at(hi, k, c[:, a])
        np.minimum.at(lo, k, c[:, a])
        has = np.isfinite(hi)
        lower[has, a] = hi[has] - delta
        upper[has, a] = lo[has] + delta
    return steps["t"].to_numpy(), lower, upper


def fig6_response_2d(run, path: Path) -> Path:
    """Fig. 6: the slow stage's path (y_s^x, y_s^y) against the pattern (7)."""
    fig, ax = plt.subplots(figsize=(6, 6))
    ax.plot(run.pattern[:, 0], run.pattern[:, 1], ".", ms=1.0, color=PATTERN, label="pattern $c_j$ (7)")
    ax.plot(run.samples["yx"], run.samples["yy"], "-", lw=1.2, color=colour(run.info["controller"]), label="slow stage $(y_s^x, y_s^y)$")
    ax.set_aspect("equal")
    ax.set_xlabel("$x$ [m]")
    ax.set_ylabel("$y$ [m]")
    m = run.metrics
    ax.set_title(f"Fig. 6: {run.info['controller']}: {m['n_machined']} points in {m['machining_time_s']:.2f} s")
    ax.legend(loc="upper right", fontsize=8)
    return save(fig, path)


def fig_stroke_axis(run, axis: int, figure: int, path: Path, zoom_s: float = 2.0) -> Path:
    """Figs. 7-8: y_s^i(t) against the stroke envelope of the points machined in each step.

    In every T_s step with machining, each point c_j machined in it needs
    c_j - delta <= y_s <= c_j + delta, i.e. c_max - delta <= y_s <= c_min + delta.
    Top: the whole run; bottom: the first ``zoom_s`` seconds after the middle.
    """
    t, lower, upper = stroke_envelope(run)
    Ts = run.info["Ts"]
    name = AXES[axis]
    fig, axs = plt.subplots(2, 1, figsize=(9, 6))
    mid = t[len(t) // 2]
    for ax, window in ((axs[0], (t[0], t[-1] + Ts)), (axs[1], (mid, mid + zoom_s))):
        ax.hlines(upper[:, axis], t, t + Ts, color="C3", lw=1.0, label=rf"$c^{name}_{{\min}}(t) + \delta$")
        ax.hlines(lower[:, axis], t, t + Ts, color="C2", lw=1.0, label=rf"$c^{name}_{{\max}}(t) - \delta$")
        ax.plot(run.samples["t"], run.samples[f"y{name}"], "-", lw=1.0, color="C0", label=rf"$y^{name}_s(t)$")
        ax.set_xlim(*window)
        inside = (run.samples["t"] >= window[0]) & (run.samples["t"] <= window[1])
        y = run.samples[f"y{name}"][inside]
        ax.set_ylim(y.min() - 0.03, y.max() + 0.03)
        ax.set_ylabel(f"{name} [m]")
    axs[1].set_xlabel("time [s]")
    axs[0].legend(loc="upper right", fontsize=8, ncol=3)
    axs[0].set_title(f"Fig. {figure}: slow-stage {name} position within the stroke of the points machined in each $T_s$")
    axs[1].set_title(f"zoom: {zoom_s:g} s", fontsize=9)
    return save(fig, path)


def fig9_velocity_acceleration(run, path: Path) -> Path:
    """Fig. 9: velocities (top) and accelerations (bottom) of both axes against the limits (dashed)."""
    s, limits, m = run.samples, run.info["limits"], run.metrics
    fig, axs = plt.subplots(2, 1, figsize=(9, 5.5), sharex=True)
    for ax, col, name, unit, key in ((axs[0], "yd", "velocity", "m/s", "velocity"), (axs[1], "ydd", "acceleration", "m/s$^2$", "acceleration")):
        ax.plot(s["t"], s[f"{col}x"], "-", lw=0.8, color="C0", label="$x$")
        ax.plot(s["t"], s[f"{col}y"], ":", lw=1.0, color="C1", label="$y$")
        for bound in limits[key]:
            ax.axhline(bound, ls="--", color="k", lw=0.8)
        ax.set_ylabel(f"{name} [{unit}]")
        ax.legend(loc="upper right", fontsize=8)
    axs[1].set_xlabel("time [s]")
    axs[0].set_title(
        f"Fig. 9: at the $T_p$ instants; largest on the $T_f$ grid |v| = {m['max_velocity_tf']:.4g} m/s, "
        f"|a| = {m['max_acceleration_tf']:.4g} m/s$^2$"
    )
    return save(fig, path)


def fig10_machined(run, path: Path) -> Path:
    """Fig. 10: j(t), and the points machined in each sampling period (never more than M)."""
    t, Ts, M = run.machined["t"].to_numpy(), run.info["Ts"], run.info["M"]
    fig, axs = plt.subplots(2, 1, figsize=(9, 5.5), sharex=True)
    axs[0].step(np.r_[0.0, t], np.arange(len(t) + 1), where="post", color="C0")
    axs[0].set_ylabel("points machined $j(t)$")
    per_step = np.bincount(np.floor(t / Ts - 1e-9).astype(int), minlength=len(run.steps))
    axs[1].bar(run.steps["t"], per_step, width=Ts, align="edge", color="C0")
    top = max(int(per_step.max(initial=0)), 1)
    if M <= 1.3 * top:
        axs[1].axhline(M, ls="--", color="k", lw=0.8, label=f"M = {M}, the most per $T_s$")
        axs[1].legend(fontsize=8)
    else:  # scaled to the bars, not to M (they would be squashed into a few per cent of the panel)
        axs[1].text(0.99, 0.95, f"at most {top} per $T_s$; the limit M = {M} is off the scale", transform=axs[1].transAxes,
                    ha="right", va="top", fontsize=8)  # fmt: skip
    axs[1].set_ylim(0, 1.25 * max(top, M if M <= 1.3 * top else top))
    axs[1].set_ylabel("points per $T_s$")
    axs[1].set_xlabel("time [s]")
    axs[0].set_title(f"Fig. 10: {len(t)} of {run.info['n_points']} points machined")
    return save(fig, path)


def run_figures(run, out_dir: Path) -> list[Path]:
    """Figs. 6-10 of a run directory, as ``fig*_{pattern}_{controller}.png`` in ``out_dir``."""
    tag = f"{run.info['pattern_name']}_{run.info['controller']}"
    fig6, fig7, fig8, fig9, fig10 = (Path(out_dir) / f"{stem}_{tag}.png" for stem in RUN_FIGURES)
    return [
        fig6_response_2d(run, fig6),
        fig_stroke_axis(run, 0, 7, fig7),
        fig_stroke_axis(run, 1, 8, fig8),
        fig9_velocity_acceleration(run, fig9),
        fig10_machined(run, fig10),
    ]
