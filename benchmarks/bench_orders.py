"""Benchmark: the admissible set by slow-stage plant order (2, 4, 6), all else as config/config.yaml.

    nice python benchmarks/bench_orders.py [--repeats 3] [--nbar 40]

Orders: 2, the default 4 Hz, zeta 0.8 servo; 4, that servo in series with a
25 Hz, zeta 0.05 structural mode (the x axis of config/examples/resonant_stage.yaml);
6, the same with a second mode at 15 Hz, zeta 0.1. For each: the inter-sample
bound used (local vertices or the admitted states, sets.intersample_margins)
and its acceleration margin, kstar, rows before and after redundancy removal,
and the median wall time of `dualstage.sets.admissible_set` over the repeats
(in process, after one warm-up; the margin and unshrunk-set caches are cleared before each run,
so every time includes the margins).
"""

from __future__ import annotations

import argparse
import statistics

import numpy as np

from dualstage import sets
from dualstage.config import load_config

SERVO = (4.0, 0.8)
MODES = {4: [(25.0, 0.05)], 6: [(25.0, 0.05), (15.0, 0.1)]}


def pair(f_hz: float, zeta: float) -> list[float]:
    w = 2 * np.pi * f_hz
    return [-zeta * w, w * np.sqrt(1 - zeta**2)]


def plant(order: int) -> dict:
    """plant.slow of the given order: the servo, times unit-DC-gain lightly damped modes."""
    if order == 2:
        return {"model": "second_order", "natural_frequency_hz": SERVO[0], "damping": SERVO[1]}
    factors = [SERVO, *MODES[order]]
    return {
        "model": "zeros_poles_gain",
        "zeros": [],
        "poles": [pair(*f) for f in factors],
        "gain": float(np.prod([(2 * np.pi * f) ** 2 for f, _ in factors])),
    }


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--nbar", type=int, default=40)
    ap.add_argument("--orders", type=int, nargs="+", default=[2, 4, 6])
    args = ap.parse_args()
    sets.admissible_set(load_config(overrides={"governor.nbar": 2}))  # warm-up: imports, first solver
    print(f"nbar = {args.nbar}, median of {args.repeats} runs\n")
    print("| order | bound | acc. margin [m/s^2] | variables | kstar | rows before | rows after | median time [s] | of which margins [s] | redundancy removal [s] |")
    print("|---:|---|---:|---:|---:|---:|---:|---:|---:|---:|")
    for order in args.orders:
        cfg = load_config({"plant": {"slow": plant(order)}}, overrides={"governor.nbar": args.nbar})
        runs = []
        for _ in range(args.repeats):
            sets._MARGINS.clear()
            sets._UNSHRUNK.clear()
            runs.append(sets.admissible_set(cfg))
        med = {k: statistics.median(r.timings[k] for r in runs) for k in ("total_s", "margins_s", "redundancy_s")}
        a = runs[0]
        try:
            sets.admissible_vertices(cfg, cfg.timing.Tp / sets.constraint_points(cfg)[0])
            local = sets.local_margins(cfg)
            bound = "local" if np.all(cfg.limits.z_lo + local[0] < cfg.limits.z_hi - local[1]) else "admitted"
        except sets.UnboundedPolytope:
            bound = "admitted"
        margin = a.z_hi[2] - a.z_hi_tight[2]
        print(
            f"| {order} | {bound} | {margin:.3f} | {a.dim} | {a.kstar} | {a.rows_before} | {a.rows_after} "
            f"| {med['total_s']:.2f} | {med['margins_s']:.2f} | {med['redundancy_s']:.2f} |"
        )


if __name__ == "__main__":
    main()
