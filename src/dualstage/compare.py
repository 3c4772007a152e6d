"""The comparison of runs: one row per pattern x controller, from the run directories alone."""

from __future__ import annotations

from pathlib import Path

import pandas as pd

from . import io

COLUMNS = {
    "pattern": "pattern",
    "controller": "controller",
    "machining_time_s": "machining time [s]",
    "lower_bound_s": "lower bound [s]",
    "lower_bound_stops_s": "stops bound [s]",
    "lower_bound_tightest_s": "tightest bound [s]",
    "offline_s": "offline plan [s]",
    "time_over_bound": "time / bound",
    "time_over_stops_bound": "time / stops bound",
    "time_over_tightest_bound": "time / tightest bound",
    "time_over_offline": "time / offline",
    "machining": "machining",
    "stroke_violations": "stroke violations",
    "complete": "complete",
    "n_machined": "machined",
    "velocity_excess_tf": "max velocity excess on T_f [m/s]",
    "acceleration_excess_tf": "max acceleration excess on T_f [m/s^2]",
    "max_stroke_m": "max stroke use [m]",
    "path_x_m": "path x [m]",
    "path_y_m": "path y [m]",
    "controller_median_ms": "controller median [ms]",
    "controller_p99_ms": "controller p99 [ms]",
    "fallbacks": "fallbacks",
    "note": "note",
}


def row(run) -> dict:
    """The comparison row of one run (a :class:`dualstage.rundir.Run`)."""
    m, info = run.metrics, run.info
    return {
        "pattern": info["pattern_name"],
        "controller": info["controller"],
        "machining_time_s": m["machining_time_s"],
        "lower_bound_s": m["lower_bound_s"],
        "lower_bound_stops_s": m["lower_bound_stops_s"],
        "lower_bound_tightest_s": m["lower_bound_tightest_s"],
        "offline_s": float("nan"),  # filled in by :func:`table` from the pattern's offline run
        "time_over_bound": m["time_over_bound"],
        "time_over_stops_bound": m["time_over_stops_bound"],
        "time_over_tightest_bound": m["time_over_tightest_bound"],
        "time_over_offline": float("nan"),
        "machining": m["machining"],
        "stroke_violations": m["stroke_violations"],
        "complete": m["complete"],
        "n_machined": f"{m['n_machined']}/{info['n_points']}",
        "velocity_excess_tf": max(m["max_excess_tf"]["vel"], 0.0),
        "acceleration_excess_tf": max(m["max_excess_tf"]["acc"], 0.0),
        "max_stroke_m": m["max_stroke_m"],
        "path_x_m": m["path_length_m"]["x"],
        "path_y_m": m["path_length_m"]["y"],
        "controller_median_ms": m["controller_time_median_s"] * 1e3,
        "controller_p99_ms": m["controller_time_p99_s"] * 1e3,
        "fallbacks": m["fallbacks"],
        "note": note(info),
    }


def note(info) -> str:
    """What a reader needs to know about a row: a tuned setting (where it stopped is in the time column)."""
    parts = []
    tuning = info.get("tuning")
    if tuning:
        found = "fastest completing" if tuning["completes"] else "none completes; slowest tried"
        parts.append(f"{tuning['parameter']} {tuning['value']:.4g} ({found}, {len(tuning['history'])} runs)")
    elif "rate" in info.get("params", {}):
        parts.append(f"rate {info['params']['rate'] or 1 / (info['Ts'] / info['M']):.4g}")
    return "; ".join(parts)


def table(runs) -> pd.DataFrame:
    """All rows, sorted by pattern then controller, with each row's time over its pattern's offline plan."""
    df = pd.DataFrame([row(r) for r in runs], columns=list(COLUMNS))
    offline = {r.info["pattern_name"]: r.metrics["machining_time_s"] for r in runs if r.info.get("controller_kind") == "offline" and r.metrics["complete"]}
    df["offline_s"] = df.pattern.map(offline).astype(float)
    df["time_over_offline"] = (df.machining_time_s / df.offline_s).where(df.complete)
    return df.sort_values(["pattern", "controller"], ignore_index=True)


# What a reader compares, in the Markdown table (the CSV keeps every column, in SI units):
# column -> (header with its unit, scale from the CSV's SI value, format)
SHOWN = {
    "pattern": ("pattern", None, "{}"),
    "controller": ("controller", None, "{}"),
    "machining_time_s": ("machining time [s]", 1.0, "{:.2f}"),
    "lower_bound_s": ("lower bound [s]", 1.0, "{:.2f}"),
    "time_over_bound": ("time / bound", 1.0, "{:.2f}"),
    "complete": ("complete", None, "{}"),
    "velocity_excess_tf": ("max velocity excess [mm/s]", 1e3, "{:.3g}"),
    "acceleration_excess_tf": ("max acceleration excess [mm/s²]", 1e3, "{:.3g}"),
    "controller_median_ms": ("step time, median [ms]", 1.0, "{:.3g}"),
    "note": ("note", None, "{}"),
}


def markdown(df: pd.DataFrame) -> str:
    """The columns a reader compares (:data:`SHOWN`) as GitHub Markdown, units in the headers.

    An incomplete run has no machining time and no ratio: its time cell says where it stopped.
    """
    lines = ["| " + " | ".join(head for head, _, _ in SHOWN.values()) + " |", "|" + "---|" * len(SHOWN)]
    for _, r in df.iterrows():
        cells = {}
        for key, (_, scale, fmt) in SHOWN.items():
            value = r[key]
            cells[key] = fmt.format(value * scale if scale is not None else value)
        done, total = str(r["n_machined"]).split("/")
        if r["complete"]:
            cells["complete"] = "yes"
        else:
            cells["complete"] = f"no ({done}/{total})"
            cells["machining_time_s"] = f"stuck after point {done} of {total}"
            cells["time_over_bound"] = "—"
        lines.append("| " + " | ".join(cells.values()) + " |")
    return "\n".join(lines)


def write_table(df: pd.DataFrame, out_dir: Path) -> list[Path]:
    return io.write_table(df, out_dir, "comparison", markdown(df))


def figure(runs, path: Path) -> Path:
    """j(t) of every controller on one plot, and their slow-stage paths over the pattern (one pattern)."""
    import numpy as np

    from .palette import PATTERN, colour
    from .plots import plt, save

    fig, (ax_j, ax_xy) = plt.subplots(1, 2, figsize=(13, 5.5), gridspec_kw={"width_ratios": [3, 2]})
    pattern = runs[0].pattern
    ax_xy.plot(pattern[:, 0], pattern[:, 1], ".", ms=0.8, color=PATTERN, label="pattern")
    for run in sorted(runs, key=lambda r: r.info["controller"]):
        t = run.machined["t"].to_numpy()
        m = run.metrics
        label = f"{run.info['controller']}: {m['n_machined']}/{run.info['n_points']}" + (f" in {m['machining_time_s']:.1f} s" if m["complete"] else " (stuck)")
        ax_j.step(np.r_[0.0, t], np.arange(len(t) + 1), where="post", color=colour(run.info["controller"]), label=label)
        ax_xy.plot(run.samples["yx"], run.samples["yy"], "-", lw=0.9, color=colour(run.info["controller"]), label=run.info["controller"])
    ax_j.axhline(len(pattern), color="k", lw=0.6, ls=":")
    ax_j.set_xlabel("time [s]")
    ax_j.set_ylabel("points machined j(t)")
    ax_j.legend(fontsize=8, loc="lower right")
    ax_xy.set_aspect("equal")
    ax_xy.set_xlabel("x [m]")
    ax_xy.set_ylabel("y [m]")
    ax_xy.legend(fontsize=7, loc="upper right")
    fig.suptitle(f"Comparison on pattern {runs[0].info['pattern_name']}")
    return save(fig, path)
