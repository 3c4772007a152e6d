"""Benchmark: one mutant's test command two ways (scripts/mutation.py): A against B.

    nice -n 10 .venv/bin/python benchmarks/bench_mutation.py simulate --mutants 8 --seed 3
    nice -n 10 .venv/bin/python benchmarks/bench_mutation.py controllers/freqsplit --compare server

For a seeded sample of the module's mutants (cosmic-ray's, after scripts/mutation.py's operator
filter; a session database of its own), applies each mutant to the source in place (so: only in a
worktree of your own), runs the test command both ways, back to back, the order alternating from one
mutant to the next and numba's cache of the module cleared before each run (as for a freshly written
mutant), restores the source, and prints both verdicts (they must agree), both times, their medians
and ratio, and the 1-minute load average. ``--compare selection`` (default): A is
``--test MODULE --full`` (every test of the command), B ``--test MODULE`` (only the tests that execute
the mutated lines). ``--compare server``: both ``--test MODULE``, A starting pytest in processes of its
own, B forked by the fork server (scripts/mutation_server.py, started once before the first mutant).
"""

from __future__ import annotations

import argparse
import contextlib
import os
import random
import statistics
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "scripts"))
import mutation  # noqa: E402


def timed(module: str, full: bool, env: dict) -> tuple[bool, float]:
    for cached in (ROOT / "src" / "dualstage" / "__pycache__").glob(f"{Path(module).name}.*.nb[ic]"):
        cached.unlink()
    command = [sys.executable, ROOT / "scripts" / "mutation.py", "--test", module, *(["--full"] if full else [])]
    t0 = time.perf_counter()
    status = subprocess.run(command, cwd=ROOT, capture_output=True, env=env).returncode
    return status != 0, time.perf_counter() - t0


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("module", choices=sorted(mutation.MODULES))
    ap.add_argument("--mutants", type=int, default=8)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--compare", choices=("selection", "server"), default="selection")
    args = ap.parse_args()
    from cosmic_ray.work_db import WorkDB, use_db

    mutation.OUT.mkdir(parents=True, exist_ok=True)
    mutation.line_map(args.module)
    cfg, db = mutation.config(args.module), mutation.OUT / f"bench.{mutation.stem(args.module)}.sqlite"
    db.unlink(missing_ok=True)
    for tool, *rest in (("cosmic-ray", "init", cfg, db), ("cr-filter-operators", db, cfg), ("cr-filter-pragma", db)):
        subprocess.run([mutation.BIN / tool, *rest], check=True, cwd=ROOT, capture_output=True)
    with use_db(str(db), WorkDB.Mode.open) as work_db:
        done = {item.job_id for item, _ in work_db.completed_work_items}
        items = sorted((w for w in work_db.work_items if w.job_id not in done), key=lambda w: mutation.place(w.mutations[0]))
    source = ROOT / "src" / "dualstage" / f"{args.module}.py"
    original = source.read_text()
    env = {**os.environ, "PYTHONPATH": str(ROOT / "src")}
    names = ("full", "selected") if args.compare == "selection" else ("process", "server")
    times = {name: [] for name in names}
    agree = 0
    picked = random.Random(args.seed).sample(items, min(args.mutants, len(items)))
    print(f"load {os.getloadavg()[0]:.1f}")
    with contextlib.ExitStack() as stack:
        served = stack.enter_context(mutation.server(args.module, env)) if args.compare == "server" else env
        ways = {"full": (True, env), "selected": (False, env), "process": (False, env), "server": (False, served)}
        stack.callback(source.write_text, original)
        for k, item in enumerate(picked):
            m = item.mutations[0]
            subprocess.run([mutation.BIN / "cosmic-ray", "apply", source, m.operator_name, str(m.occurrence)], check=True, cwd=ROOT)
            line = next(n for n, (a, b) in enumerate(zip(original.splitlines(), source.read_text().splitlines()), 1) if a != b)
            verdict = {}
            for name in names if k % 2 == 0 else names[::-1]:
                verdict[name], dt = timed(args.module, *ways[name])
                times[name].append(dt)
            source.write_text(original)
            agree += verdict[names[0]] == verdict[names[1]]
            print(
                f"line {line} {m.operator_name}: "
                + ", ".join(f"{n} {'killed' if verdict[n] else 'survived'} {times[n][-1]:.1f} s" for n in names),
                flush=True,
            )
    a, b = (statistics.median(times[n]) for n in names)
    print(
        f"{agree}/{len(picked)} verdicts agree; median {names[0]} {a:.1f} s, {names[1]} {b:.1f} s, ratio {a / b:.2f}; "
        f"load {os.getloadavg()[0]:.1f}"
    )
    return 0 if agree == len(picked) else 1


if __name__ == "__main__":
    sys.exit(main())
