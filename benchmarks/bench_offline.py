"""Benchmark: the offline planner's run time for 1e3, 1e4 and 1e5 points.

    nice python benchmarks/bench_offline.py [--points 1000 10000 100000] [--repeats 3] [--max-rounds 5000]

Paper-like patterns (the default pattern's family, seed and band) whose path
length grows with the number of points (the default density: 1.6 m per 4000
points). For each size: wall time of each phase (growing the schedule, the
compressing splices, the final whole-pattern LP), LP solves, intervals K and
the plan's machining time K T_s against the stops bound; the median of
``--repeats`` runs for the smallest size, one run for the others.
"""

from __future__ import annotations

import argparse
import statistics
import time

from dualstage.config import load_config
from dualstage.controllers import Resources
from dualstage.controllers.offline import Params, Planner
from dualstage.metrics import lower_bound
from dualstage.patterns import make_pattern
from dualstage.reference import minimal_motion_reference
from dualstage.simulate import initial_state


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--points", type=int, nargs="+", default=[1000, 10000, 100000])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--max-rounds", type=int, default=None, help="override offline.max_rounds")
    args = ap.parse_args()
    cfg = load_config()
    base = cfg.patterns["paper_like"].params
    terminal = Resources(cfg).admissible_set(0)
    spec = cfg.controllers["offline"].params
    params = Params(**{**spec.__dict__, **({"max_rounds": args.max_rounds} if args.max_rounds else {})})
    print("| points | grow [s] | compress [s] | final LP [s] | total [s] | LP solves (grow/compress) | intervals K | plan [s] | stops bound [s] | plan / bound |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for i, n in enumerate(args.points):
        p = {**base, "n_points": n, "path_length": base["path_length"] * n / base["n_points"]}
        pts = make_pattern("bench", "paper_like", p, cfg.reference_range)
        x0 = initial_state(minimal_motion_reference(pts, cfg.stroke.delta - cfg.stroke.eps))
        plans = [Planner(cfg, terminal, params).plan(pts, x0) for _ in range(args.repeats if i == 0 else 1)]
        med = {k: statistics.median(p.seconds[k] for p in plans) for k in ("grow", "compress", "final")}
        plan = plans[0]
        K = plan.u.shape[1]
        b = lower_bound(pts, x0[:, 0], cfg.stroke.delta, cfg.limits.velocity, cfg.limits.acceleration, cfg.timing.Tf)["lower_bound_stops_s"]
        r = plan.rounds
        print(
            f"| {n} | {med['grow']:.2f} | {med['compress']:.2f} | {med['final']:.2f} | {sum(med.values()):.2f} | {r['grow']}/{r['compress']} "
            f"| {K} (grown {plan.grown}) | {K * cfg.timing.Ts:.2f} | {b:.2f} | {K * cfg.timing.Ts / b:.2f} |",
            flush=True,
        )


if __name__ == "__main__":
    main()
