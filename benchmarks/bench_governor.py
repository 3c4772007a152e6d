"""Benchmark: controller time per step (both axes), with the QP's share, for the ECG (both QP paths), the tracking ECG and the MPC.

    python benchmarks/bench_governor.py [--pattern results/patterns/paper_like.csv] [--repeats 3] [--no-reference]
                                        [--set sets.intersample_points=3 ...]

Runs the closed loop on the pattern (default: the configured default
pattern, generated if no file is given). Per T_s step it measures the
controller's wall time (as the simulator logs it) and, inside it, the time
spent in the QP solver's calls (DAQP's update and solve, both axes; for the
reference path, the cvxpy solve); the rest is the step's own work (index
prediction, bounds, verification, bookkeeping). Reports, over all steps of
``--repeats`` runs, the median and p99 of the step, of its QP part and of the
rest, the median of each step's non-QP share, the median and p99 of each
step's CPU time (without the preemptions a loaded machine adds to the wall
time's p99), the median wall time of the
whole run (simulation included), the tracking ECG's median step over the
ECG's, and the load average before and after (the timings are only as good
as the machine is quiet). The reference path is run once (it is slow).
"""

from __future__ import annotations

import argparse
import os
import statistics
import time

import numpy as np
import yaml

from dualstage import experiment
from dualstage.config import load_config
from dualstage.controllers import Resources, make
from dualstage.controllers.ecg import Params
from dualstage.patterns import make_pattern, read_csv
from dualstage.reference import minimal_motion_reference


class Timed:
    """Wraps a solver object: adds the wall time of its ``methods`` to ``clock[0]``."""

    def __init__(self, inner, clock, methods):
        self._inner, self._clock = inner, clock
        for name in methods:
            setattr(self, name, self._timed(getattr(inner, name)))

    def _timed(self, fn):
        def call(*args, **kwargs):
            t0 = time.perf_counter()
            try:
                return fn(*args, **kwargs)
            finally:
                self._clock[0] += time.perf_counter() - t0

        return call

    def __getattr__(self, name):
        return getattr(self._inner, name)


def instrument(ctrl):
    """Time the QP calls of a controller; returns the lists that receive each step's QP time and CPU time.

    The CPU time (the thread's, time.thread_time) leaves out the time the step
    was preempted, which on a shared machine is what its wall-time p99 measures.
    """
    clock, per_step, cpu = [0.0], [], []
    for qp in ctrl.qps:
        qp.qp = Timed(qp.qp, clock, ("update", "solve"))
    if getattr(ctrl, "reference_qps", None):
        ctrl.reference_qps = [Timed(q, clock, ("solve",)) for q in ctrl.reference_qps]
    step = ctrl.step

    def timed_step(obs):
        clock[0] = 0.0
        t0 = time.thread_time()
        out = step(obs)
        cpu.append(time.thread_time() - t0)
        per_step.append(clock[0])
        return out

    ctrl.step = timed_step
    return per_step, cpu


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--pattern", help="pattern CSV (default: generate the configured default pattern)")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--no-reference", action="store_true", help="skip the reference (cvxpy) path, which takes minutes")
    ap.add_argument("--set", nargs="*", default=[], metavar="KEY=VALUE", help="configuration overrides (YAML values)")
    args = ap.parse_args()
    cfg = load_config(overrides={k: yaml.safe_load(v) for k, v in (item.split("=", 1) for item in args.set)})
    if args.pattern:
        points = read_csv(args.pattern)
    else:
        spec = cfg.patterns[cfg.default_pattern]
        points = make_pattern(spec.name, spec.family, spec.params, cfg.reference_range)
    reference = minimal_motion_reference(points, cfg.stroke.half_width)
    resources = Resources(cfg)
    resources.admissible_set(cfg.governor.nbar)
    resources.admissible_set(0)
    Ts = cfg.timing.Ts
    load = os.getloadavg()
    print(f"pattern: {len(points)} points; T_s = {Ts * 1e3:.1f} ms; {args.repeats} runs each (reference path: 1)\n")
    print(
        "| controller | steps | median [ms] | p99 [ms] | p99 / median | QP median [ms] | QP p99 [ms] | rest median [ms] "
        "| rest p99 [ms] | QP share of median step | non-QP share (median of steps) | T_s / p99 | CPU median [ms] | CPU p99 [ms] "
        "| CPU p99 / median | run wall time [s] | machining time [s] |"
    )
    print("|---|" + "---:|" * 16)
    ecg = cfg.controllers["ecg"]
    cases = [("ecg (fast)", "ecg", ecg.params, args.repeats)] + ([] if args.no_reference else [("ecg (reference)", "ecg", Params(qp="reference"), 1)])
    cases += [(name, cfg.controllers[name].kind, cfg.controllers[name].params, args.repeats) for name in ("ecg_track", "mpc")]
    medians = {}
    for label, kind, params, repeats in cases:
        walls, steps, qps, cpus = [], [], [], []
        for _ in range(repeats):
            ctrl = make(label, kind, params, cfg, resources)
            per_step, cpu = instrument(ctrl)
            run = experiment.run(cfg, points, ctrl, reference=reference, resources=resources)
            walls.append(run.metrics["wall_time_s"])  # the simulation's wall time
            steps.append(run.steps["solve_s"])
            qps.append(per_step)
            cpus.append(cpu)
        s, q, c = np.concatenate(steps), np.concatenate(qps), np.concatenate(cpus)
        med, p99 = np.median(s), np.percentile(s, 99)
        medians[label] = med
        ms = lambda v: f"{v * 1e3:.3f}"  # noqa: E731
        print(
            f"| {label} | {len(run.steps['k'])} | {ms(med)} | {ms(p99)} | {p99 / med:.2f} | {ms(np.median(q))} | {ms(np.percentile(q, 99))} | "
            f"{ms(np.median(s - q))} | {ms(np.percentile(s - q, 99))} | {np.median(q) / med:.0%} | {np.median(1 - q / s):.0%} | "
            f"{Ts / p99:,.0f} | {ms(np.median(c))} | {ms(np.percentile(c, 99))} | {np.percentile(c, 99) / np.median(c):.2f} | "
            f"{statistics.median(walls):.2f} | {run.metrics['machining_time_s']:.3f} |",
            flush=True,
        )
    print(f"\ntracking ECG median / paper ECG median: {medians['ecg_track'] / medians['ecg (fast)']:.2f}")
    print("load average (1, 5, 15 min): before " + ", ".join(f"{v:.2f}" for v in load) + "; after " + ", ".join(f"{v:.2f}" for v in os.getloadavg()))


if __name__ == "__main__":
    main()
