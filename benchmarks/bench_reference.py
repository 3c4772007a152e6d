"""Benchmark: minimal-motion reference (eq. 20), LP (cvxpy + Clarabel) against the taut string.

    python benchmarks/bench_reference.py [--repeats 5] [--sizes 1000 10000 100000]

Targets are the x-axis of the default paper-like pattern, resized to n points
at the same density along its path; half width delta - eps from the default
configuration.
Prints median wall time of each method, their ratio and the two objectives.
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np

from dualstage.config import load_config
from dualstage.patterns import make_pattern
from dualstage.reference import minimal_motion_axis, total_variation


def median_time(fn, repeats):
    times, out = [], None
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times), out


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--sizes", type=int, nargs="+", default=[1000, 10000, 100000])
    args = ap.parse_args()
    cfg = load_config()
    w = cfg.stroke.half_width
    spec = cfg.patterns["paper_like"]
    minimal_motion_axis(np.zeros(3), w, "taut")  # compile once, outside the timings
    print("| points | LP median [s] | taut string median [s] | LP / taut | travel LP [m] | travel taut [m] |")
    print("|---:|---:|---:|---:|---:|---:|")
    for n in args.sizes:
        params = {**spec.params, "n_points": n, "path_length": spec.params["path_length"] * n / spec.params["n_points"]}
        c = make_pattern("paper_like", "paper_like", params, cfg.reference_range)[:, 0]
        t_lp, ref_lp = median_time(lambda: minimal_motion_axis(c, w, "lp"), args.repeats)
        t_ts, ref_ts = median_time(lambda: minimal_motion_axis(c, w, "taut"), max(args.repeats, 20))
        print(
            f"| {n:,} | {t_lp:.4g} | {t_ts:.3g} | {t_lp / t_ts:,.0f} | "
            f"{total_variation(ref_lp):.9g} | {total_variation(ref_ts):.9g} |"
        )


if __name__ == "__main__":
    main()
