"""Benchmark: computing the constraint-admissible set P-tilde for several horizons.

    python benchmarks/bench_sets.py [--repeats 3] [--nbar 10 20 40 80] [--plain]

For each nbar: median wall time of `dualstage.sets.admissible_set` (in
process, after one warm-up), row counts before and after redundancy removal,
kstar. With --plain, also the textbook redundancy removal (one LP per row
over all the other rows, HiGHS via scipy) at nbar = 40, for comparison.
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np
import scipy.optimize

from dualstage import sets
from dualstage.config import load_config


def plain_redundancy(H, h):
    """Row i is redundant if max a_i x over the other rows (row i relaxed by 1) is <= h_i."""
    keep = np.ones(len(h), dtype=bool)
    for i in range(len(h)):
        hi = h.copy()
        hi[i] += 1.0
        rows = keep.copy()
        rows[i] = True
        res = scipy.optimize.linprog(-H[i], A_ub=H[rows], b_ub=hi[rows], bounds=(None, None), method="highs")
        if res.status == 0 and -res.fun <= h[i] + sets.REDUNDANCY_TOL:
            keep[i] = False
    return H[keep], h[keep]


def unreduced_rows(cfg):
    model = sets.prediction_model(cfg)
    lo, hi = sets.bounds_at_instants(cfg)
    N, nbar = cfg.timing.N, cfg.governor.nbar
    dim = model.n + nbar + 1
    maps, (_, left_limits) = sets.offset_maps(cfg), sets.constraint_points(cfg)
    Phi = sets.register_constraint_outputs(model, maps, N, nbar, left_limits)
    count = len(Phi)
    Phi = Phi.reshape(-1, dim)
    H_xi, h_xi, _ = sets._tail_set(model, maps, lo, hi, cfg.reference_range, cfg.sets.max_steps)
    T = sets.tail_map(model, N, nbar)
    H = np.vstack([Phi, -Phi, H_xi @ T])
    h = np.concatenate([np.tile(hi, count), -np.tile(lo, count), h_xi])
    return sets.normalise(H, h)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--nbar", type=int, nargs="+", default=[10, 20, 40, 80])
    ap.add_argument("--plain", action="store_true", help="also time one-LP-per-row redundancy removal at nbar = 40")
    args = ap.parse_args()
    sets.admissible_set(load_config(overrides={"governor.nbar": 2}))  # warm-up: imports, first solver
    print("| nbar | variables | kstar | rows before | rows after | median time [s] | of which redundancy removal [s] |")
    print("|---:|---:|---:|---:|---:|---:|---:|")
    results = []
    for nbar in args.nbar:
        cfg = load_config(overrides={"governor.nbar": nbar})
        runs = [sets.admissible_set(cfg) for _ in range(args.repeats)]
        total = statistics.median(r.timings["total_s"] for r in runs)
        red = statistics.median(r.timings["redundancy_s"] for r in runs)
        a = runs[0]
        results.append((nbar, total))
        print(f"| {nbar} | {a.dim} | {a.kstar} | {a.rows_before} | {a.rows_after} | {total:.3f} | {red:.3f} |")
    if len(results) > 1:
        x, y = np.log([r[0] for r in results]), np.log([r[1] for r in results])
        print(f"\ngrowth: time ~ nbar^{np.polyfit(x, y, 1)[0]:.2f} over nbar = {args.nbar}")
    if args.plain:
        cfg = load_config(overrides={"governor.nbar": 40})
        H, h = unreduced_rows(cfg)
        t0 = time.perf_counter()
        Hp, hp = plain_redundancy(H, h)
        t_plain = time.perf_counter() - t0
        t0 = time.perf_counter()
        Hf, hf = sets.remove_redundant(H, h)
        t_fast = time.perf_counter() - t0
        print(f"\nnbar = 40, {len(h)} rows: one LP per row {t_plain:.2f} s -> {len(hp)} rows; "
              f"ray shooting + dual warm-started LPs {t_fast:.2f} s -> {len(hf)} rows; ratio {t_plain / t_fast:.1f}")


if __name__ == "__main__":
    main()
