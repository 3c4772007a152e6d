"""Benchmark: the inter-sample treatment (config `sets`) against machining time, set size and step time.

    python benchmarks/bench_intersample.py [--points 2 4] [--hull 2 4 8] [--patterns pcb ...] [--controllers ecg ecg_track]

For the paper's sampling (`intersample: paper`, Y at the T_p instants only),
for `tightened` and for `hull` with each number of constrained points per T_p interval:
the margins, the set's rows and build time, and per shipped pattern the
machining time of each controller and the largest excess over the limits on
the T_f grid. One run per case (the runs are deterministic).

The enforcing yardstick (`paper, enforcing`): the paper's sampling with Y
shrunk until it keeps the limits on the T_f grid, the velocity (and the
acceleration) bound divided by 1 + the largest overshoot the paper's
sampling itself shows between its instants in the first case, and Y shrunk
by the verification's tolerance as the hull's is (sets.tolerance_margins).
Every case's excess is measured against the configured limits, not the
shrunk ones; machining times are reported against both the paper's sampling
and the yardstick.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from dualstage import experiment, sets
from dualstage.config import load_config
from dualstage.controllers import Resources
from dualstage.patterns import make_pattern
from dualstage.reference import minimal_motion_reference

YARDSTICK = "paper, enforcing"


def excess_tf(run, base) -> float:
    """The largest excess over the configured limits (``base``) on the T_f grid, physical units (<= 0: none).

    The runs keep |v| and |a| on the T_f grid, not their sign: they are compared with the tighter of each
    quantity's two limits, exact for symmetric limits (the shipped ones) and never understated otherwise."""
    lim = base.limits
    vel, acc = run.steps["vel_max_tf"].max(), run.steps["acc_max_tf"].max()  # |.| on the T_f grid
    pos = run.metrics["max_excess_tf"]["pos"]  # position limits are never shrunk
    return float(max(pos, vel - lim.tighter("velocity"), acc - lim.tighter("acceleration")))


def overshoot(runs, base) -> tuple[float, float]:
    """The largest relative excess of |velocity| and |acceleration| on the T_f grid over their limits (>= 0), of
    the tighter of each quantity's two limits (as :func:`excess_tf`)."""
    lim = base.limits
    v = max(r.steps["vel_max_tf"].max() for r in runs) / lim.tighter("velocity") - 1
    a = max(r.steps["acc_max_tf"].max() for r in runs) / lim.tighter("acceleration") - 1
    return max(v, 0.0), max(a, 0.0)


def yardstick_overrides(base, over: tuple[float, float]) -> dict:
    """The paper's sampling with v and a limits divided by 1 + its own overshoot, less the verification's tolerance."""
    tol = sets.tolerance_margins(load_config(overrides={"sets.intersample": "paper"}))
    out = {"sets.intersample": "paper"}
    for key, o, m in (("velocity", over[0], tol[1]), ("acceleration", over[1], tol[2])):
        lo, hi = getattr(base.limits, key)
        out[f"limits.{key}"] = [lo / (1 + o) + m, hi / (1 + o) - m]
    return out


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--points", nargs="*", type=int, default=[])
    ap.add_argument("--hull", nargs="*", type=int, default=[2, 4, 8])
    ap.add_argument("--patterns", nargs="*", default=None, help="default: every shipped pattern")
    ap.add_argument("--controllers", nargs="*", default=["ecg", "ecg_track"])
    args = ap.parse_args()
    base = load_config()
    cases = [("paper", 1), (YARDSTICK, 1)] + [("tightened", q) for q in args.points] + [("hull", q) for q in args.hull]
    problems = {}
    for name, spec in base.patterns.items():
        if args.patterns and name not in args.patterns:
            continue
        points = make_pattern(spec.name, spec.family, spec.params, base.reference_range)
        problems[name] = (points, minimal_motion_reference(points, base.stroke.half_width))
    totals, paper_runs = {}, []
    print("| Y imposed | points per T_p | velocity margin [% of v_max] | set rows | set build [s] | controller | " + " | ".join(problems) + " | largest excess on T_f |")
    print("|---|---:|---:|---:|---:|---|" + "---:|" * len(problems) + "---|")
    for mode, q in cases:
        if mode == YARDSTICK:
            over = overshoot(paper_runs, base)
            cfg = load_config(overrides=yardstick_overrides(base, over))
            margin = (1 - 1 / (1 + over[0])) * 100 + sets.tolerance_margins(cfg)[1] / base.limits.velocity[1] * 100
        else:
            cfg = load_config(overrides={"sets.intersample": mode, "sets.intersample_points": q})
            margin = 0.0 if mode == "paper" else sets.intersample_margins(cfg)[1][1] / cfg.limits.velocity[1] * 100
        t0 = time.perf_counter()
        aset = sets.admissible_set(cfg)
        build = time.perf_counter() - t0
        resources = Resources(cfg)
        resources._sets[(0, aset.nbar)] = aset  # both axes share the model: one set (Resources.admissible_set)
        for cname in args.controllers:
            cells, worst = [], -np.inf
            for pname, (points, reference) in problems.items():
                run = experiment.run(cfg, points, cname, reference=reference, resources=resources, recording=False)
                m = run.metrics
                done, t = m["complete"], m["machining_time_s"]
                totals[mode, q, cname, pname] = t
                worst = max(worst, excess_tf(run, base))
                if mode == "paper":
                    paper_runs.append(run)
                cells.append(f"{t:.4f}" + ("" if done else " (incomplete)"))
            excess = "none" if worst <= 0 else f"{worst:.3g}"
            print(f"| {mode} | {q} | {margin:.3f} | {aset.rows_after} | {build:.2f} | {cname} | " + " | ".join(cells) + f" | {excess} |", flush=True)
    for against, label in ((("paper", 1), "the paper's sampling"), ((YARDSTICK, 1), "the enforcing yardstick")):
        print(f"\nmachining time / {label}:\n")
        print("| Y imposed | points per T_p | controller | " + " | ".join(problems) + " | max |")
        print("|---|---:|---|" + "---:|" * (len(problems) + 1))
        for mode, q in cases:
            if (mode, q) == against:
                continue
            for cname in args.controllers:
                ratios = [totals[mode, q, cname, p] / totals[(*against, cname, p)] for p in problems]
                print(f"| {mode} | {q} | {cname} | " + " | ".join(f"{r:.4f}" for r in ratios) + f" | {max(ratios):.4f} |")


if __name__ == "__main__":
    main()
