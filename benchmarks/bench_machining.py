"""Benchmark: machining time of every configured constraint-enforcing controller on every shipped pattern.

    python benchmarks/bench_machining.py [--controllers ecg ecg_track mpc] [--patterns paper_like pcb]

One closed-loop run per pattern x controller (deterministic: one run is the
measurement); prints a markdown table of machining times [s], whether every
point was machined, the largest excess over the limits on the T_f grid, and
each controller's ratio to the MPC baseline and to the paper's ECG.
Controllers with a pre-run search (``bisect``) are left out: the workflow's
comparison runs them.
"""

from __future__ import annotations

import argparse

from dualstage import experiment
from dualstage.config import load_config
from dualstage.controllers import Resources
from dualstage.patterns import make_pattern
from dualstage.reference import minimal_motion_reference


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--controllers", nargs="*", help="configured controller names (default: all without a pre-run search)")
    ap.add_argument("--patterns", nargs="*", help="configured pattern names (default: all)")
    args = ap.parse_args()
    cfg = load_config()
    names = args.controllers or [n for n, s in cfg.controllers.items() if not getattr(s.params, "bisect", False)]
    patterns = args.patterns or list(cfg.patterns)
    resources = Resources(cfg)
    times = {}
    print("| pattern | " + " | ".join(names) + " |")
    print("|---|" + "---:|" * len(names))
    for pname in patterns:
        spec = cfg.patterns[pname]
        points = make_pattern(spec.name, spec.family, spec.params, cfg.reference_range)
        reference = minimal_motion_reference(points, cfg.stroke.half_width)
        cells = []
        for name in names:
            m = experiment.run(cfg, points, name, reference=reference, resources=resources).metrics
            done, worst, t = m["complete"], max(m["max_excess_tf"].values()), m["machining_time_s"]
            times[pname, name] = t if done else float("nan")
            cells.append(f"{t:.3f}" + ("" if done else " (incomplete)") + ("" if worst <= 0 else f" (excess {worst:.3g})"))
        print(f"| {pname} | " + " | ".join(cells) + " |", flush=True)
    for base in ("mpc", "ecg"):
        if base in names:
            print(f"\nratio to {base}:\n\n| pattern | " + " | ".join(names) + " |\n|---|" + "---:|" * len(names))
            for pname in patterns:
                print(f"| {pname} | " + " | ".join(f"{times[pname, n] / times[pname, base]:.3f}" for n in names) + " |")


if __name__ == "__main__":
    main()
