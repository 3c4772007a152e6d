"""Mutation testing of the modules that carry the paper's equations (slow: minutes per module; not in CI).

Usage (from the project root, after ``sh scripts/setup.sh``; installs cosmic-ray from the lock if missing):

    .venv/bin/python scripts/mutation.py                 # every module below
    .venv/bin/python scripts/mutation.py reference metrics
    .venv/bin/python scripts/mutation.py --report governor   # the scores so far of a stopped session, no run

Why cosmic-ray (not mutmut): it mutates the real source files one mutant at a
time and runs an ordinary test command, so numba-compiled functions (the index
predictor, the stroke boxes, the machining rule, the taut string) are mutated
and tested like the rest; mutmut 3 rewrites functions into trampolines and
leaves decorated (here: ``@numba.njit``) functions alone. Its session database
lets an interrupted run resume where it stopped.

The operators are a curated set, one plausible slip per place (+ <-> -,
* <-> /, < <-> <=, == <-> !=, and/or, not, unary minus, numbers, loops,
break/continue, True/False), not cosmic-ray's full cross product of
operators. Mutants judged equivalent (same behaviour) are listed with a reason
in ``scripts/mutation_equivalent.txt`` (by module, operator and the source line
they change, so the list survives edits elsewhere) and left out of the score.

Writes ``results/mutation/{module}.sqlite`` (resumable sessions),
``results/mutation/{module}.survivors.txt`` and ``results/mutation/summary.md``.
"""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
OUT = ROOT / "results" / "mutation"
BIN = Path(sys.executable).parent

# module -> the tests that pin it (run with -x: the first failure kills the mutant)
MODULES = {
    "reference": ["tests/test_reference.py"],
    "metrics": ["tests/test_metrics.py"],
    "governor": ["tests/test_governor.py", "tests/test_golden.py", "tests/test_planning.py"],  # its unit tests first: most mutants fail one
    "sets": ["tests/test_golden.py", "tests/test_sets.py"],
    "simulate": ["tests/test_golden.py", "tests/test_simulate.py"],
    "controllers/ecg": ["tests/test_golden.py", "tests/test_controllers.py"],
    "controllers/mpc": ["tests/test_mpc.py", "tests/test_controllers.py"],
    "controllers/freqsplit": ["tests/test_freqsplit.py", "tests/test_controllers.py"],
    "controllers/base": ["tests/test_controllers.py"],
}
KEEP_BINARY = {("Add", "Sub"), ("Sub", "Add"), ("Mul", "Div"), ("Div", "Mul"), ("Pow", "Mul"), ("FloorDiv", "Div"), ("Mod", "FloorDiv")}
KEEP_COMPARISON = {
    ("Lt", "LtE"), ("LtE", "Lt"), ("Gt", "GtE"), ("GtE", "Gt"), ("Lt", "Gt"), ("Gt", "Lt"), ("LtE", "GtE"),
    ("GtE", "LtE"), ("Eq", "NotEq"), ("NotEq", "Eq"), ("Is", "IsNot"), ("IsNot", "Is"), ("In", "NotIn"), ("NotIn", "In"),
}  # fmt: skip
DROP = ("core/VariableInserter", "core/VariableReplacer", "core/RemoveDecorator")  # name swaps, and @njit removal (equivalent)
TIMEOUT_S = 120  # several times the slowest test command on a loaded machine; a mutant that hangs is killed


def excluded_operators() -> list[str]:
    names = subprocess.run([BIN / "cosmic-ray", "operators"], capture_output=True, text=True, check=True).stdout.split()
    out = []
    for name in names:
        m = re.fullmatch(r"core/Replace(Binary|Comparison)Operator_(\w+?)_(\w+)", name)
        keep = KEEP_BINARY if m and m[1] == "Binary" else KEEP_COMPARISON
        if (m and (m[2], m[3]) not in keep) or name in DROP:
            out.append(re.escape(name) + "$")
    return out


def config(module: str) -> Path:
    tests = " ".join(MODULES[module])
    path = OUT / f"{module.replace('/', '.')}.toml"
    exclude = ",\n    ".join(json.dumps(e) for e in excluded_operators())
    path.write_text(
        "[cosmic-ray]\n"
        f'module-path = "src/dualstage/{module}.py"\n'
        f"timeout = {TIMEOUT_S}\n"
        "excluded-modules = []\n"
        f'test-command = "{BIN / "python"} -m pytest -x -q -p no:cacheprovider {tests}"\n'
        '[cosmic-ray.distributor]\nname = "local"\n'
        f"[cosmic-ray.filters.operators-filter]\nexclude-operators = [\n    {exclude}\n]\n"
    )
    return path


def equivalent() -> dict[tuple[str, str, str], str]:
    """(module, operator, the original source line, stripped) -> reason, from scripts/mutation_equivalent.txt."""
    table = {}
    path = ROOT / "scripts" / "mutation_equivalent.txt"
    for line in path.read_text().splitlines() if path.exists() else []:
        if line.strip() and not line.startswith("#"):
            module, operator, source, reason = (part.strip() for part in line.split(" | ", 3))
            table[(module, operator, source)] = reason
    return table


def original_line(diff: str) -> str:
    """The source line a mutant changed (the diff's removed line), stripped."""
    return next((d[1:].strip() for d in diff.splitlines() if d.startswith("-") and not d.startswith("---")), "")


def run(module: str, execute: bool = True) -> dict:
    cfg = config(module)
    db = OUT / f"{module.replace('/', '.')}.sqlite"
    if not db.exists() and not execute:
        raise SystemExit(f"mutation.py: {db}: no session to report on (run the module first)")
    if not db.exists():
        subprocess.run([BIN / "cosmic-ray", "init", cfg, db], check=True, cwd=ROOT)
        subprocess.run([BIN / "cr-filter-operators", db, cfg], check=True, cwd=ROOT)
        subprocess.run([BIN / "cr-filter-pragma", db], check=True, cwd=ROOT)
    # this tree's src first, so that a copy of the project (one per parallel session) tests its own mutants
    env = {**os.environ, "PYTHONPATH": str(ROOT / "src")}
    if execute:
        subprocess.run([BIN / "cosmic-ray", "exec", cfg, db], check=True, cwd=ROOT, env=env)
    dump = subprocess.run([BIN / "cosmic-ray", "dump", db], capture_output=True, text=True, check=True, cwd=ROOT).stdout
    eq = equivalent()
    counts = {"mutants": 0, "killed": 0, "survived": 0, "equivalent": 0, "incompetent": 0, "not_run": 0}
    survivors = []
    for line in dump.splitlines():
        item, result = json.loads(line)
        if result is None:
            counts["not_run"] += 1  # a stopped session: the score is of the mutants run so far
            continue
        if result.get("worker_outcome") == "skipped":
            continue
        mutation = item["mutations"][0]
        key = (module, mutation["operator_name"], original_line(result.get("diff") or ""))
        counts["mutants"] += 1
        if result["worker_outcome"] == "abnormal" or result["test_outcome"] == "incompetent":
            counts["incompetent"] += 1  # the mutant does not import or run at all: killed, counted apart
        elif result["test_outcome"] == "killed":
            counts["killed"] += 1
        elif key in eq:
            counts["equivalent"] += 1
        else:
            counts["survived"] += 1
            survivors.append(f"{module} | {key[1]} | {key[2]} | (line {mutation['start_pos'][0]})\n{result.get('diff', '')}")
    (OUT / f"{module.replace('/', '.')}.survivors.txt").write_text("\n".join(survivors))
    judged = counts["killed"] + counts["incompetent"] + counts["survived"]
    counts["score"] = (counts["killed"] + counts["incompetent"]) / judged if judged else float("nan")
    return counts


def main(argv: list[str]) -> int:
    if not (BIN / "cosmic-ray").exists():
        subprocess.run([BIN / "python", "-m", "pip", "install", "-q", "-c", ROOT / "requirements.lock", "cosmic-ray"], check=True)
    OUT.mkdir(parents=True, exist_ok=True)
    execute = "--report" not in argv
    modules = [a for a in argv if a != "--report"] or list(MODULES)
    unknown = sorted(set(modules) - set(MODULES))
    if unknown:
        print(f"mutation.py: unknown module {unknown[0]!r} (known: {', '.join(MODULES)})", file=sys.stderr)
        return 2
    rows = ["| module | mutants run | not run yet | killed | no-run | survived | equivalent | score |", "|---|---:|---:|---:|---:|---:|---:|---:|"]
    for module in modules:
        c = run(module, execute)
        rows.append(
            f"| {module} | {c['mutants']} | {c['not_run']} | {c['killed']} | {c['incompetent']} | {c['survived']} | {c['equivalent']} | {c['score']:.0%} |"
        )
        print(rows[-1], flush=True)
    (OUT / "summary.md").write_text("\n".join(rows) + "\n")
    print("\n".join(rows))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
