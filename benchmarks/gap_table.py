"""Benchmark: every controller's optimality gap on every shipped pattern (docs/yardstick.md).

    nice python benchmarks/gap_table.py [--patterns ...] [--out results/gaps]

Runs the ECG, the tracking ECG, the MPC and the offline plan in both machining modes (greedy,
planned) on each configured pattern, and writes gaps.csv, gaps.md (time over
the offline plan in planned mode and over the tightest bound, the best online run
against the offline plan) and gaps.png.
"""

from __future__ import annotations

import argparse
import dataclasses
import time
from pathlib import Path

import numpy as np
import pandas as pd

from dualstage import experiment
from dualstage.config import load_config
from dualstage.controllers import Resources, make
from dualstage.patterns import make_pattern
from dualstage.reference import minimal_motion_reference

CONTROLLERS = ("ecg", "ecg_track", "mpc", "offline")
MODES = ("greedy", "planned")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    cfg = load_config()
    ap.add_argument("--patterns", nargs="+", default=list(cfg.patterns))
    ap.add_argument("--out", default="results/gaps")
    ap.add_argument("--from-csv", nargs="+", metavar="CSV", help="only combine the gaps.csv of earlier runs (no simulation)")
    args = ap.parse_args()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    if args.from_csv:
        return report(pd.concat([pd.read_csv(f) for f in args.from_csv], ignore_index=True), out)
    res = Resources(cfg)
    rows = []
    for pat in args.patterns:
        spec = cfg.patterns[pat]
        pts = make_pattern(pat, spec.family, spec.params, cfg.reference_range)
        ref = minimal_motion_reference(pts, cfg.stroke.half_width)
        for name in CONTROLLERS:
            c_spec = cfg.controllers[name]
            ctrl = None
            for mode in MODES:
                c = dataclasses.replace(cfg, simulation=dataclasses.replace(cfg.simulation, machining=mode))
                if ctrl is None or name != "offline":  # the offline plan does not depend on the mode: planned once
                    ctrl = make(name, c_spec.kind, c_spec.params, c, res)
                t0 = time.perf_counter()
                m = experiment.run(c, pts, ctrl, reference=ref, resources=res).metrics
                rows.append({
                    "pattern": pat, "points": len(pts), "controller": name, "machining": mode,
                    "time_s": m["machining_time_s"] if m["complete"] else float("nan"), "complete": m["complete"],
                    "stroke_violations": m["stroke_violations"], "clip_ticks": m["clip_engaged_ticks"],
                    "max_excess_tf": max(m["max_excess_tf"].values()),
                    "bound_s": m["lower_bound_s"], "stops_bound_s": m["lower_bound_stops_s"],
                    "chain_bound_s": m["lower_bound_chain_s"], "tightest_bound_s": m["lower_bound_tightest_s"],
                    "start": getattr(ctrl, "result", None).start if name == "offline" else "",
                    "wall_s": time.perf_counter() - t0,
                })  # fmt: skip
                print(rows[-1], flush=True)
    report(pd.DataFrame(rows), out)


def report(df: pd.DataFrame, out: Path) -> None:
    """Gaps over the offline plan and the tightest bound; gaps.csv, gaps.md, gaps.png."""
    offline = df[(df.controller == "offline") & (df.machining == "planned")].set_index("pattern").time_s
    df["over_offline"] = df.time_s / df.pattern.map(offline)
    df["over_stops_bound"] = df.time_s / df.stops_bound_s
    df["over_tightest_bound"] = df.time_s / df.tightest_bound_s
    df.to_csv(out / "gaps.csv", index=False)
    (out / "gaps.md").write_text(markdown(df) + "\n")
    print(markdown(df))
    figure(df, out / "gaps.png")


def markdown(df: pd.DataFrame) -> str:
    """One row per pattern: bounds, offline plan, best online run, each controller's time / offline (time / tightest bound)."""
    head = ["pattern", "points", "bound [s]", "stops bound [s]", "chain bound [s]", "offline [s] (start)", "offline / tightest bound",
            "best online [s]", "offline / best online"]  # fmt: skip
    runs = [(c, m) for c in CONTROLLERS if c != "offline" for m in MODES]
    head += [f"{c} {m}: time [s], / offline, / tightest bound" for c, m in runs] + ["stroke violations, clip ticks (planned)"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for pat, g in df.groupby("pattern", sort=False):
        online = g[(g.controller != "offline") & g.complete]
        best = online.loc[online.time_s.idxmin()]
        g = g.set_index(["controller", "machining"])
        off = g.loc[("offline", "planned")]
        cells = [pat, str(int(off.points)), f"{off.bound_s:.2f}", f"{off.stops_bound_s:.2f}", f"{off.chain_bound_s:.2f}",
                 f"{off.time_s:.3f} ({off.start})", f"{off.over_tightest_bound:.2f}",
                 f"{best.time_s:.3f} ({best.controller} {best.machining})", f"{off.time_s / best.time_s:.3f}"]  # fmt: skip
        for c, m in runs:
            r = g.loc[(c, m)]
            cells.append(f"{r.time_s:.2f}, {r.over_offline:.2f}, {r.over_tightest_bound:.2f}" if r.complete else "incomplete")
        cells.append(", ".join(f"{c} {int(g.loc[(c, 'planned')].stroke_violations)}, {int(g.loc[(c, 'planned')].clip_ticks)}" for c in CONTROLLERS))
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def figure(df: pd.DataFrame, path: Path) -> None:
    from dualstage.plots import plt, save

    pats = list(dict.fromkeys(df.pattern))
    runs = [(c, m) for c in CONTROLLERS for m in MODES if not (c == "offline" and m == "greedy")]
    fig, axes = plt.subplots(1, 2, figsize=(13, 4.8), sharey=False)
    width = 0.8 / len(runs)
    x = np.arange(len(pats))
    for ax, col, title in ((axes[0], "over_offline", "machining time / offline plan"), (axes[1], "over_tightest_bound", "machining time / tightest bound")):
        for i, (c, m) in enumerate(runs):
            sel = df[(df.controller == c) & (df.machining == m)].set_index("pattern").reindex(pats)
            ax.bar(x + (i - (len(runs) - 1) / 2) * width, sel[col], width, label=f"{c} ({m})", color=f"C{i}")
        ax.axhline(1.0, color="k", lw=0.8)
        ax.set_xticks(x, pats, rotation=20)
        ax.set_title(title)
        ax.grid(axis="y", alpha=0.3)
    axes[1].axhline(1.5, color="k", lw=0.8, ls=":")
    axes[0].axhline(1.3, color="k", lw=0.8, ls=":")
    axes[0].legend(fontsize=8)
    fig.suptitle("Optimality gaps per pattern (dotted: the issue's goals, 1.3 x offline and 1.5 x bound)")
    save(fig, path)


if __name__ == "__main__":
    main()
