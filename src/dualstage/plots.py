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

DPI = 150
AXES = ("x", "y")


def _save(fig: plt.Figure, path: Path) -> Path:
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
    ax.plot(points[:, 0], points[:, 1], "-", lw=0.4, color="C0", label="target pattern $c_j$ (7)")
    ax.plot(ref[:, 0], ref[:, 1], ":", lw=1.5, color="C3", label=r"reference $\hat c_j$ (19)")
    _range_box(ax, cfg)
    ax.set_aspect("equal")
    ax.set_xlabel("$x$ [m]")
    ax.set_ylabel("$y$ [m]")
    ax.set_title(f"Fig. 1: pattern ({len(points)} points) and minimal-motion reference")
    ax.legend(loc="upper right", fontsize=8)
    return _save(fig, path)


def fig2_targets(points: np.ndarray, path: Path) -> Path:
    """Fig. 2: the target sequences c_j^x (top) and c_j^y (bottom)."""
    fig, axs = plt.subplots(2, 1, figsize=(8, 5), sharex=True)
    j = np.arange(1, len(points) + 1)
    for i, ax in enumerate(axs):
        ax.plot(j, points[:, i], lw=0.5, color="C0")
        ax.set_ylabel(f"$c^{AXES[i]}_j$ [m]")
    axs[-1].set_xlabel("point index $j$")
    axs[0].set_title("Fig. 2: target sequences")
    return _save(fig, path)


def fig_reference_axis(points: np.ndarray, ref: np.ndarray, axis: int, cfg: Config, figure: int, path: Path) -> Path:
    """Figs. 4-5: the reference sequence of one axis inside its tube |c-hat_j - c_j| <= delta - eps."""
    half = cfg.stroke.delta - cfg.stroke.eps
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
    return _save(fig, path)


def reference_figures(points: np.ndarray, ref: np.ndarray, cfg: Config, out_dir: Path) -> list[Path]:
    """Write Figs. 1, 2, 4 and 5 into ``out_dir``; returns their paths."""
    out_dir = Path(out_dir)
    return [
        fig1_pattern(points, ref, cfg, out_dir / "fig1_pattern.png"),
        fig2_targets(points, out_dir / "fig2_targets.png"),
        fig_reference_axis(points, ref, 0, cfg, 4, out_dir / "fig4_reference_x.png"),
        fig_reference_axis(points, ref, 1, cfg, 5, out_dir / "fig5_reference_y.png"),
    ]
