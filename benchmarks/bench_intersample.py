"""Benchmark: the inter-sample treatment (config `sets`) against machining time, set size and step time.

    python benchmarks/bench_intersample.py [--points 1 2 4] [--hull 2 3] [--patterns pcb ...] [--controllers ecg ecg_track]

For the paper's sampling (`intersample: paper`, Y at the T_p instants only),
for `tightened` and for `hull` with each number of constrained points per T_p interval:
the margins, the set's rows and build time, and per shipped pattern the
machining time of each controller and the largest excess over the limits on
the T_f grid. One run per case (the runs are deterministic).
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


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--points", nargs="*", type=int, default=[1, 2, 4])
    ap.add_argument("--hull", nargs="*", type=int, default=[2, 3])
    ap.add_argument("--patterns", nargs="*", default=None, help="default: every shipped pattern")
    ap.add_argument("--controllers", nargs="*", default=["ecg", "ecg_track"])
    args = ap.parse_args()
    base = load_config()
    cases = [("paper", 1)] + [("tightened", q) for q in args.points] + [("hull", q) for q in args.hull]
    problems = {}
    for name, spec in base.patterns.items():
        if args.patterns and name not in args.patterns:
            continue
        points = make_pattern(spec.name, spec.family, spec.params, base.reference_range)
        problems[name] = (points, minimal_motion_reference(points, base.stroke.half_width))
    totals = {}
    print("| Y imposed | points per T_p | velocity margin [% of v_max] | set rows | set build [s] | controller | " + " | ".join(problems) + " | largest excess on T_f |")
    print("|---|---:|---:|---:|---:|---|" + "---:|" * len(problems) + "---|")
    for mode, q in cases:
        cfg = load_config(overrides={"sets.intersample": mode, "sets.intersample_points": q})
        t0 = time.perf_counter()
        aset = sets.admissible_set(cfg)
        build = time.perf_counter() - t0
        margin = 0.0 if mode == "paper" else sets.intersample_margins(cfg)[1][1] / cfg.limits.velocity[1] * 100
        resources = Resources(cfg)
        resources._sets[(0, aset.nbar)] = aset  # both axes share the model: one set (Resources.admissible_set)
        for cname in args.controllers:
            cells, worst = [], -np.inf
            for pname, (points, reference) in problems.items():
                m = experiment.run(cfg, points, cname, reference=reference, resources=resources).metrics
                done, t = m["complete"], m["machining_time_s"]
                totals[mode, q, cname, pname] = t
                worst = max(worst, *m["max_excess_tf"].values())
                cells.append(f"{t:.3f}" + ("" if done else " (incomplete)"))
            excess = "none" if worst <= 0 else f"{worst:.3g}"
            print(f"| {mode} | {q} | {margin:.2f} | {aset.rows_after} | {build:.2f} | {cname} | " + " | ".join(cells) + f" | {excess} |", flush=True)
    print("\nmachining time / the paper's sampling:\n")
    print("| points per T_p | controller | " + " | ".join(problems) + " | max |")
    print("|---:|---|" + "---:|" * (len(problems) + 1))
    for mode, q in cases[1:]:
        for cname in args.controllers:
            ratios = [totals[mode, q, cname, p] / totals["paper", 1, cname, p] for p in problems]
            print(f"| {q} | {cname} | " + " | ".join(f"{r:.4f}" for r in ratios) + f" | {max(ratios):.4f} |")


if __name__ == "__main__":
    main()
