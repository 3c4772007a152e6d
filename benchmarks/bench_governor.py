"""Benchmark: controller time per step (both axes) and the whole run: ECG fast and reference QP paths, and the MPC.

    python benchmarks/bench_governor.py [--pattern results/patterns/paper_like.csv] [--repeats 3]

Runs the closed loop on the pattern (default: the configured default
pattern, generated if no file is given) with each QP path; reports the
median and p99 of the controller's wall time per T_s step, their ratio to
T_s, and the median wall time of the whole run (simulation included). The
reference path is run once (it is slow). The MPC baseline uses the same
DAQP treatment as the ECG's fast path.
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np

from dualstage.config import load_config
from dualstage.controllers import Resources, make
from dualstage.controllers.ecg import Params
from dualstage.patterns import make_pattern, read_csv
from dualstage.reference import minimal_motion_reference
from dualstage.simulate import simulate


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--pattern", help="pattern CSV (default: generate the configured default pattern)")
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args()
    cfg = load_config()
    if args.pattern:
        points = read_csv(args.pattern)
    else:
        spec = cfg.patterns[cfg.default_pattern]
        points = make_pattern(spec.name, spec.family, spec.params, cfg.reference_range)
    reference = minimal_motion_reference(points, cfg.stroke.delta - cfg.stroke.eps)
    resources = Resources(cfg)
    resources.admissible_set(cfg.governor.nbar)
    resources.admissible_set(0)
    Ts = cfg.timing.Ts
    print(f"pattern: {len(points)} points; T_s = {Ts * 1e3:.1f} ms\n")
    print("| controller | steps | controller median [ms] | p99 [ms] | max [ms] | T_s / median | T_s / p99 | run wall time [s] | machining time [s] |")
    print("|---|---:|---:|---:|---:|---:|---:|---:|---:|")
    cases = (("ecg (fast)", "ecg", Params(qp="fast"), args.repeats), ("ecg (reference)", "ecg", Params(qp="reference"), 1))
    cases += (("mpc", "mpc", cfg.controllers["mpc"].params, args.repeats),)
    for label, kind, params, repeats in cases:
        walls, solves = [], []
        for _ in range(repeats):
            ctrl = make(label, kind, params, cfg, resources)
            t0 = time.perf_counter()
            run = simulate(ctrl, points, reference, cfg)
            walls.append(time.perf_counter() - t0)
            solves.append(run.steps["solve_s"])
        s = np.concatenate(solves)
        med, p99 = np.median(s), np.percentile(s, 99)
        print(
            f"| {label} | {len(run.steps['k'])} | {med * 1e3:.3f} | {p99 * 1e3:.3f} | {s.max() * 1e3:.2f} | "
            f"{Ts / med:,.0f} | {Ts / p99:,.0f} | {statistics.median(walls):.2f} | {run.machined['t'][-1]:.3f} |"
        )


if __name__ == "__main__":
    main()
