"""Benchmark: the offline planner's run time for 1e3, 1e4 and 1e5 points.

    nice python benchmarks/bench_offline.py [--points 1000 10000 100000] [--repeats 3] [--max-rounds 5000]
                                            [--warm-start ecg_track mpc] [--starts planned greedy]

Paper-like patterns (the default pattern's family, seed and band) whose path
length grows with the number of points (the default density: 1.6 m per 4000
points). For each size and each start (a warm-start controller's run in one
machining mode): wall time of each phase (the warm-start run; growing the
schedule, for a planned start; compressing; the final check: the whole-pattern
LP of a schedule of intervals, the exact re-simulation of one of ticks), LP
solves, intervals K (the start's, compressed) and the plan's machining time
against the start's and the tightest bound; then the whole planner's wall time
(every start, the fastest plan kept). The median of ``--repeats`` runs for the
smallest size, one run for the others.

The simulated time limit (``simulation.time_limit_s``, which also cuts the
warm-start runs) is scaled with the pattern as its path length is: a warm-start
run cut short is no start, and with none left the planner grows the optimistic
schedule by whole-pattern LPs (that is what kept the first 1e5 runs from
finishing: 120 s machines about 3e4 points). Skipped starts are printed.
"""

from __future__ import annotations

import argparse
import dataclasses
import statistics
import time

from dualstage.config import load_config
from dualstage.controllers import Resources, make
from dualstage.controllers.base import Problem
from dualstage.controllers.offline import Params
from dualstage.metrics import lower_bound
from dualstage.patterns import make_pattern
from dualstage.reference import minimal_motion_reference
from dualstage.simulate import initial_state

PHASES = ("warm", "grow", "compress", "final")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--points", type=int, nargs="+", default=[1000, 10000, 100000])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--max-rounds", type=int, default=None, help="override offline.max_rounds")
    ap.add_argument("--warm-start", nargs="+", default=None, help="override offline.warm_start")
    ap.add_argument("--starts", nargs="+", default=None, help="override offline.starts")
    args = ap.parse_args()
    cfg = load_config()
    base = cfg.patterns["paper_like"].params
    res = Resources(cfg)
    given = {"max_rounds": args.max_rounds, "warm_start": args.warm_start, "starts": args.starts}
    params = Params(**{**cfg.controllers["offline"].params.__dict__, **{k: v for k, v in given.items() if v is not None}})
    print(f"warm start: {', '.join(params.warm_start) or 'none'}; starts: {', '.join(params.starts)}; max_rounds {params.max_rounds}")
    print("| points | start | warm-start run [s] | grow [s] | compress [s] | final check [s] | LP solves (grow/compress) | intervals K (start's) | plan [s] | start's K T_s [s] | tightest bound [s] | plan / bound | planner total [s] |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|---|")
    for i, n in enumerate(args.points):
        p = {**base, "n_points": n, "path_length": base["path_length"] * n / base["n_points"]}
        pts = make_pattern("bench", "paper_like", p, cfg.reference_range)
        ref = minimal_motion_reference(pts, cfg.stroke.delta - cfg.stroke.eps)
        problem = Problem(points=pts, reference=ref, x0=initial_state(ref, cfg))
        sim = dataclasses.replace(cfg.simulation, time_limit_s=cfg.simulation.time_limit_s * max(1.0, n / base["n_points"]))
        ctrl = make("offline", "offline", params, dataclasses.replace(cfg, simulation=sim), res)
        runs, totals = [], []
        for _ in range(args.repeats if i == 0 else 1):
            t0 = time.perf_counter()
            best = ctrl.plan(problem)
            totals.append(time.perf_counter() - t0)
            runs.append((best, ctrl.candidates))
            for skipped in ctrl.skipped:
                print(f"| {n} | {skipped} (cut short: no start) |", flush=True)
        best, candidates = runs[0]
        b = lower_bound(pts, problem.x0[:, 0], cfg.stroke.delta, cfg.limits.velocity, cfg.limits.acceleration, cfg.timing.Tf)["lower_bound_tightest_s"]
        Tf, Ts = cfg.timing.Tf, cfg.timing.Ts
        for c, plan in enumerate(candidates):
            med = {k: statistics.median(r[1][c].seconds.get(k, 0.0) for r in runs) for k in PHASES}
            r = plan.rounds
            t = plan.ticks[-1] * Tf
            mark = " (kept)" if plan is best else ""
            print(
                f"| {n} | {plan.start}{mark} | {med['warm']:.2f} | {med['grow']:.2f} | {med['compress']:.2f} | {med['final']:.2f} | {r['grow']}/{r['compress']} "
                f"| {plan.u.shape[1]} ({plan.grown}) | {t:.3f} | {plan.grown * Ts:.2f} | {b:.2f} | {t / b:.2f} | {statistics.median(totals):.1f} |",
                flush=True,
            )


if __name__ == "__main__":
    main()
