"""Mutation testing of the modules that carry the paper's equations (slow: minutes per module; not in CI).

Usage (from the project root, after ``sh scripts/setup.sh``; installs cosmic-ray from
requirements-mutation.lock if missing). Run it with ``nice -n 19``: one mutant at a time.

    .venv/bin/python scripts/mutation.py                 # every module below, every mutant
    .venv/bin/python scripts/mutation.py reference metrics
    .venv/bin/python scripts/mutation.py --sample 40 --seed 1 sets   # a seeded uniform sample of 40 mutants
    .venv/bin/python scripts/mutation.py --report governor   # the scores so far of a stopped session, no run
    .venv/bin/python scripts/mutation.py --retest sets       # a session's survivors again (after new tests), then the rest
    .venv/bin/python scripts/mutation.py --shard 1/2 governor   # half of the mutants; the other copy runs --shard 2/2
    .venv/bin/python scripts/mutation.py --report --merge ../copy2/results/mutation/governor.sqlite governor

``--sample K --seed S`` runs the first K of a seeded permutation of the module's
mutants (after the operator filter; ordered by place and operator first, so the
same source and seed give the same permutation): a uniform sample of K, which
a later call with a larger K and the same seed extends (a smaller K shrinks
it). The others are marked skipped in the session database. Its score is a
sample's: reported with K and a 95 % Wilson interval, never as a full run.
``--shard I/N --seed S`` runs the I-th of N consecutive parts of that
permutation: N copies of the project (each with its own ``.venv``), one per
core, run a module together, and ``--report --merge DB`` in one of them takes
the others' verdicts (only from the same mutants of the same source).

Each mutant's test command is ``scripts/mutation.py --test MODULE``: the
module's test files without their slow tests first (``-x``: most mutants fail
in seconds), then, only if all of that passed, the slow tests of the module's
own test files. Of each part it runs only the tests that execute the mutated
lines on the unmutated source: a map from each line of the module to those
tests is made once per source and test files (``coverage run`` with a
context per test and per fixture, ``scripts/mutation_coverage.py``; a
module- or session-scoped fixture's lines count for every test that uses it)
and kept in ``results/mutation/{module}.lines.json``. A function's header (a
``def``, its defaults and decorators) selects the tests that run the
function's first line run; a module constant, the tests that run the lines
that read it (both for inert values only, and the whole part for a constant
another module, a test file or a ``global`` names: :func:`reached_lines`);
another line run at import or collection (a class body) selects the whole
part; a line of a numba-compiled function (which coverage cannot see)
selects the tests that run its callers; a mutant no test executes survives
without a run. ``--test MODULE --full`` runs the whole
command (benchmarks/bench_mutation.py compares the two). The admissible sets the tests build are kept in a pytest cache
of the mutation runs (``results/mutation/pytest_cache``, keyed by the source of
the modules that compute them, as ``tests/conftest.py`` does), so a mutant of
``simulate`` does not rebuild them; a mutant of ``sets`` changes that source
and builds them afresh.

The test commands of a run are forked by a server (``scripts/mutation_server.py``, started by the
run and stopped after it): it imports the tests' third-party modules once, and each command's pytest
imports only the project, from the mutated source on disk. On freqsplit, 8 mutants at load 1.1
(``benchmarks/bench_mutation.py --compare server``), it took a median 2.1 s per mutant against 4.6 s
for a pytest process of its own (ratio 2.2), with the same 8 verdicts. ``--test`` alone (without the
run's server) starts pytest in a process of its own.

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

Each run and report writes the session's verdicts to
``scripts/mutation_verdicts/{module}.json`` (committed, with the sha256 of the
module's source: a session database stays on its machine), and a new session of
the same source adopts them, so a module's mutants can be run over several
sessions and machines; a session of another source adopts nothing.

Writes ``results/mutation/{module}.sqlite`` (resumable sessions),
``results/mutation/{module}.survivors.txt`` and ``results/mutation/summary.md``.
"""

from __future__ import annotations

import argparse
import ast
import collections
import contextlib
import difflib
import hashlib
import json
import math
import os
import random
import re
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
OUT = ROOT / "results" / "mutation"
BIN = Path(sys.executable).parent

# module -> (the tests that pin it, fastest first, run without their slow tests; the files whose slow
# tests also run when all of those passed). -x: the first failure kills the mutant.
MODULES = {
    "reference": (["tests/test_reference.py"], ["tests/test_reference.py"]),
    "metrics": (["tests/test_metrics.py"], ["tests/test_metrics.py"]),
    "governor": (["tests/test_governor.py", "tests/test_golden.py", "tests/test_planning.py"], ["tests/test_governor.py"]),
    "sets": (["tests/test_golden.py", "tests/test_sets.py"], ["tests/test_sets.py"]),
    "simulate": (["tests/test_simulate.py", "tests/test_golden.py"], ["tests/test_simulate.py"]),
    "controllers/ecg": (
        ["tests/test_ecg.py", "tests/test_golden.py", "tests/test_controllers.py", "tests/test_planning.py", "tests/test_governor.py"],
        ["tests/test_ecg.py", "tests/test_planning.py"],
    ),
    "controllers/mpc": (
        ["tests/test_mpc.py", "tests/test_ecg_track.py", "tests/test_controllers.py"],
        ["tests/test_mpc.py", "tests/test_ecg_track.py", "tests/test_planning.py"],
    ),
    "controllers/ecg_track": (
        ["tests/test_ecg_track.py", "tests/test_planning.py", "tests/test_controllers.py", "tests/test_simulate.py"],
        ["tests/test_ecg_track.py", "tests/test_planning.py"],
    ),
    "controllers/planning": (
        ["tests/test_planning.py", "tests/test_ecg.py", "tests/test_ecg_track.py", "tests/test_mpc.py", "tests/test_controllers.py", "tests/test_governor.py", "tests/test_golden.py", "tests/test_simulate.py"],
        ["tests/test_planning.py", "tests/test_ecg_track.py", "tests/test_mpc.py"],
    ),
    "controllers/freqsplit": (["tests/test_freqsplit.py", "tests/test_controllers.py"], ["tests/test_freqsplit.py"]),
    "controllers/base": (["tests/test_controllers.py", "tests/test_bad_input.py"], []),
    "controllers/offline": (["tests/test_offline.py", "tests/test_controllers.py"], ["tests/test_offline.py"]),
}
# the slow tests of test_planning.py are parametrised by controller: those of the other planning controllers cannot
# see a mutant of ecg.py, ecg_track.py or mpc.py (mpc imports neither; ecg_track builds on ecg and takes mpc's
# tracking terms), so the slow part runs only those that can (-k matches the file's name too)
SLOW_KEYWORDS = {"controllers/ecg": "not mpc", "controllers/mpc": "mpc or ecg_track", "controllers/ecg_track": "ecg_track"}
SET_MODULES = {"sets"}  # a mutant of these changes the sets' cache key: nothing cached is reused
KEEP_BINARY = {("Add", "Sub"), ("Sub", "Add"), ("Mul", "Div"), ("Div", "Mul"), ("Pow", "Mul"), ("FloorDiv", "Div"), ("Mod", "FloorDiv")}
KEEP_COMPARISON = {
    ("Lt", "LtE"), ("LtE", "Lt"), ("Gt", "GtE"), ("GtE", "Gt"), ("Lt", "Gt"), ("Gt", "Lt"), ("LtE", "GtE"),
    ("GtE", "LtE"), ("Eq", "NotEq"), ("NotEq", "Eq"), ("Is", "IsNot"), ("IsNot", "Is"), ("In", "NotIn"), ("NotIn", "In"),
}  # fmt: skip
DROP = ("core/VariableInserter", "core/VariableReplacer", "core/RemoveDecorator")  # name swaps, and @njit removal (equivalent)
TIMEOUT_S = 600  # several times the slowest test command (slow tests included) on a loaded machine; a mutant that hangs is killed
NOT_SAMPLED = "mutation.py: not in the sample"  # the output of a work item --sample skipped
ADOPTED = "mutation.py: the verdict of an earlier session"  # the output of a verdict taken from VERDICTS
HELD = "mutation.py: held back while the survivors run again"  # a pending item --retest runs after them
VERDICTS = ROOT / "scripts" / "mutation_verdicts"  # each module's verdicts so far, committed (export, adopt)
SERVER = "MUTATION_SERVER"  # the socket of the fork server run() starts (scripts/mutation_server.py), for --test
SERVER_START_S = 900  # one run of the module's fast tests (to learn what they import), on a loaded machine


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
    path = OUT / f"{module.replace('/', '.')}.toml"
    exclude = ",\n    ".join(json.dumps(e) for e in excluded_operators())
    path.write_text(
        "[cosmic-ray]\n"
        f'module-path = "src/dualstage/{module}.py"\n'
        f"timeout = {TIMEOUT_S}\n"
        "excluded-modules = []\n"
        f'test-command = "{BIN / "python"} {Path(__file__).resolve()} --test {module}"\n'
        '[cosmic-ray.distributor]\nname = "local"\n'
        f"[cosmic-ray.filters.operators-filter]\nexclude-operators = [\n    {exclude}\n]\n"
    )
    return path


def pytest_options(module: str) -> list[str]:
    cache = ["-p", "no:cacheprovider"] if module in SET_MODULES else ["-o", f"cache_dir={OUT / 'pytest_cache'}"]
    return ["-q", "--no-header", "-p", "no:randomly", *cache]


def pytest(args: list[str]) -> int:
    """pytest's exit code for ``args``: forked by the server run() started, else in a process of its own."""
    path = os.environ.get(SERVER)
    if not path:
        return subprocess.run([BIN / "python", "-m", "pytest", *args], cwd=ROOT).returncode
    output = Path(f"{path}.{os.getpid()}.out")
    with socket.socket(socket.AF_UNIX, socket.SOCK_STREAM) as conn:
        conn.connect(path)
        conn.sendall((json.dumps({"args": args, "cwd": str(ROOT), "output": str(output)}) + "\n").encode())
        reply = conn.makefile().readline()
    if not reply:  # the server died: its child may not have made the output file
        raise SystemExit(f"mutation.py: the fork server at {path} stopped without an answer")
    sys.stdout.write(output.read_text(errors="replace"))
    output.unlink()
    return int(reply)


@contextlib.contextmanager
def server(module: str, env: dict) -> dict:
    """Run the fork server of ``module``'s tests; yields ``env`` with its socket, for the test commands."""
    options, files = parts(module)["fast"]
    path = Path(tempfile.gettempdir()) / f"dualstage-mutation-{os.getpid()}.sock"  # short: a socket path has ~100 bytes
    process = subprocess.Popen([BIN / "python", ROOT / "scripts" / "mutation_server.py", path, *pytest_options(module), *options, *files], cwd=ROOT, env=env)
    try:
        deadline = time.monotonic() + SERVER_START_S
        while not path.exists():
            if process.poll() is not None or time.monotonic() > deadline:
                raise SystemExit(f"mutation.py: the fork server did not start (exit {process.poll()})")
            time.sleep(0.1)
        yield {**env, SERVER: str(path)}
    finally:
        process.terminate()
        process.wait()


def parts(module: str) -> dict[str, tuple[list[str], list[str]]]:
    """The test command's two parts (options, files): the module's test files without their slow tests, then the slow tests of its own."""
    fast, slow = MODULES[module]
    keywords = ["-k", SLOW_KEYWORDS[module]] if module in SLOW_KEYWORDS else []
    return {"fast": (["-m", "not slow"], fast), "slow": (["-m", "slow", *keywords], slow)}


def test(module: str, full: bool = False) -> int:
    """The test command of one mutant: 0 if the module's tests pass (the mutant survives), else non-zero.

    The fast part with -x, then, only if it passed, the slow part. Unless ``full``, each part runs only the
    tests that execute the mutated lines on the unmutated source (:func:`select`); a mutant no test reaches
    survives without a run.
    """
    chosen = None if full else select(module)
    if chosen is not None and not any(ids is None or ids for ids in chosen.values()):
        print(f"mutation.py: no test of {module} executes the mutated lines: survives without a run", flush=True)
        return 0
    for part, (options, files) in parts(module).items():
        ids = files if chosen is None or chosen[part] is None else chosen[part]
        if not ids:
            continue
        status = pytest([*pytest_options(module), "-x", *options, *ids])
        if status == 4 and ids is not files:  # a test id pytest cannot find (renamed?): the whole part instead
            status = pytest([*pytest_options(module), "-x", *options, *files])
        status = 0 if status == 5 else status  # no test in that part (a file without slow tests): nothing to run
        if status != 0:
            return status
    return 0


def source_path(module: str) -> Path:
    """The module's file in this tree (the one a run mutates)."""
    return ROOT / "src" / "dualstage" / f"{module}.py"


def stem(module: str) -> str:
    return module.replace("/", ".")


def tests_hash(module: str) -> str:
    """What the line map depends on besides the module's source: the test files, conftest, the plugin, pytest's settings."""
    fast, slow = MODULES[module]
    files = sorted({*fast, *slow, "tests/conftest.py", "scripts/mutation_coverage.py", "pyproject.toml"})
    return hashlib.sha256(b"".join((ROOT / f).read_bytes() for f in files)).hexdigest()


def line_map(module: str) -> dict:
    """Which tests of each part execute each line of the unmutated module (coverage, per-test contexts), cached.

    Written to ``results/mutation/{module}.lines.json`` with the source and test files it was made from, and
    made again when either changed. A line run at import or collection (a ``def``, a default, a class
    body: every test depends on it) is listed as imported.
    """
    from coverage import CoverageData

    path, source = OUT / f"{stem(module)}.lines.json", source_path(module).read_text()
    if path.exists():
        old = json.loads(path.read_text())
        if old["source"] == source and old["tests"] == tests_hash(module):
            return old
    print(f"mutation.py: mapping the lines of {module} to the tests that run them (coverage, once) ...", flush=True)
    made = {"source": source, "tests": tests_hash(module), "parts": {}}
    ran_file = OUT / f"{stem(module)}.tests.json"
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(ROOT / "src"), str(ROOT / "scripts")]), "MUTATION_COVERAGE_TESTS": str(ran_file)}
    for part, (options, files) in parts(module).items():
        made["parts"][part] = {"order": [], "lines": {}, "imported": []}
        if not files:
            continue
        data_file = OUT / f"{stem(module)}.{part}.coverage"
        data_file.unlink(missing_ok=True)
        include = source_path(module)
        command = [BIN / "python", "-m", "coverage", "run", f"--data-file={data_file}", f"--include={include}", "-m", "pytest"]
        status = subprocess.run([*command, *pytest_options(module), "-p", "mutation_coverage", *options, *files], cwd=ROOT, env=env).returncode
        if status not in (0, 5):
            raise SystemExit(f"mutation.py: the {part} tests of {module} fail under coverage (exit {status}); fix them first")
        ran = json.loads(ran_file.read_text())["tests"]
        order = list(ran)  # the order they ran in (a module's fixtures are set up once)
        index = {t: i for i, t in enumerate(order)}
        users = collections.defaultdict(set)  # fixture -> the tests that use it (it ran in the first one's setup only)
        for t, fixtures in ran.items():
            for name in fixtures:
                users[name].add(index[t])
        data = CoverageData(basename=str(data_file))
        data.read()
        measured = [f for f in data.measured_files() if Path(f).resolve() == include.resolve()]
        lines, imported = {}, []
        for lineno, contexts in (data.contexts_by_lineno(measured[0]) if measured else {}).items():
            chosen = set()
            for context in contexts:
                if context.startswith("test:"):
                    chosen.add(index[context[len("test:") :]])
                elif context.startswith("fixture:"):
                    chosen |= users[context[len("fixture:") :]]
                else:
                    imported.append(lineno)
            lines[str(lineno)] = sorted(chosen)
        made["parts"][part] = {"order": order, "lines": lines, "imported": sorted(imported)}
        data_file.unlink()
    path.write_text(json.dumps(made))
    return made


def changed_lines(before: str, after: str) -> set[int]:
    """The lines of ``before`` (1-based) that ``after`` changes."""
    out = set()
    for tag, i1, i2, _, _ in difflib.SequenceMatcher(None, before.splitlines(), after.splitlines(), autojunk=False).get_opcodes():
        if tag != "equal":
            out.update(range(i1 + 1, i2 + 1) if i2 > i1 else [i1])
    return out


def first_statement(f: ast.FunctionDef | ast.AsyncFunctionDef) -> ast.stmt:
    """A function's first statement after its docstring."""
    doc = isinstance(f.body[0], ast.Expr) and isinstance(f.body[0].value, ast.Constant) and isinstance(f.body[0].value.value, str)
    return f.body[1] if doc and len(f.body) > 1 else f.body[0]


INERT = (ast.Constant, ast.Name, ast.Attribute, ast.UnaryOp, ast.BinOp, ast.BoolOp, ast.Compare, ast.Tuple, ast.List,
         ast.Set, ast.Dict, ast.expr_context, ast.operator, ast.unaryop, ast.boolop, ast.cmpop)  # fmt: skip


def inert(node: ast.AST) -> bool:
    """Whether an expression only makes a value at import: literals, names and attributes read, and operators on
    them (no call, which could act there). Its one way to act is an error, which fails every test that imports it."""
    return all(isinstance(n, INERT) for n in ast.walk(node))


def reached_lines(source: str, changed: set[int], module: str) -> set[int] | None:
    """The lines whose execution runs the changed lines: their whole statements (a multi-line one, a compound
    statement's header with its decorators), and for a line in a numba-compiled function, which coverage
    cannot see, the statements that call that function. None if such a function is called from another module.

    Two kinds of line run at import have a narrower reach when their values are inert (:func:`inert`; a call
    could act at import: those keep the whole part, None). A function's header (its decorators,
    defaults and docstring) acts only when the function is called: its first line that coverage records as
    run stands for it (None if it has none). A module constant (a top-level assignment to plain names) acts
    only where the module reads it: the lines that read it stand for it; None if another module of the
    package, a test file or a ``global`` statement names it.
    """
    from coverage.parser import PythonParser

    tree = ast.parse(source)
    parser = PythonParser(text=source)
    parser.parse_source()
    executable = parser.statements  # the first line of every statement coverage can record as run
    functions = [f for f in ast.walk(tree) if isinstance(f, (ast.FunctionDef, ast.AsyncFunctionDef))]
    rebound = {name for node in ast.walk(tree) if isinstance(node, ast.Global) for name in node.names}
    constants = {}  # line -> the names a top-level assignment of an inert value on it binds (None: another value)
    for node in tree.body:
        targets = node.targets if isinstance(node, ast.Assign) else [node.target] if isinstance(node, ast.AnnAssign) else []
        if targets and all(isinstance(t, ast.Name) for t in targets):
            names = [t.id for t in targets] if inert(node.value) and not rebound & {t.id for t in targets} else None
            constants.update(dict.fromkeys(range(node.lineno, node.end_lineno + 1), names))
    tests = [p.read_text() for p in sorted((ROOT / "tests").glob("*.py"))]  # a test file may import another's helpers
    spans = []
    for node in ast.walk(tree):
        if isinstance(node, ast.stmt):
            start = min([node.lineno] + [d.lineno for d in getattr(node, "decorator_list", [])])
            body = getattr(node, "body", None)
            spans.append((start, max(node.lineno, body[0].lineno - 1) if isinstance(body, list) and body else node.end_lineno))
    compiled = [
        f for f in ast.walk(tree)
        if isinstance(f, ast.FunctionDef) and any("jit" in ast.unparse(d) for d in f.decorator_list)
    ]  # fmt: skip
    others = [p.read_text() for p in (ROOT / "src" / "dualstage").rglob("*.py") if p.resolve() != source_path(module).resolve()]
    out, todo, seen = set(), [(line, False) for line in sorted(changed)], set()
    while todo:
        line, own = todo.pop()  # own: the line's own statement, even if it is a header (a function's first line run)
        if (line, own) in seen:
            continue
        seen.add((line, own))
        kernel = next((f for f in compiled if f.body[0].lineno <= line <= f.end_lineno), None)
        if kernel is not None:
            if any(re.search(rf"\b{kernel.name}\b", text) for text in others):
                return None
            todo += [(n.lineno, False) for n in ast.walk(tree) if getattr(n, "id", getattr(n, "attr", None)) == kernel.name and not kernel.lineno <= n.lineno <= kernel.end_lineno]
            continue
        header = None if own else next((f for f in functions if min([f.lineno] + [d.lineno for d in f.decorator_list]) <= line < first_statement(f).lineno), None)
        if header is not None:
            run = [n for n in executable if first_statement(header).lineno <= n <= header.end_lineno]
            if not run or not all(inert(d) for d in [*header.args.defaults, *header.args.kw_defaults] if d is not None):
                return None
            todo.append((min(run), True))
            continue
        if not own and line in constants:
            names = constants[line]
            if names is None or any(re.search(rf"\b{name}\b", text) for name in names for text in others + tests):
                return None
            todo += [(n.lineno, False) for n in ast.walk(tree) if isinstance(n, ast.Name) and n.id in names and isinstance(n.ctx, ast.Load)]
            continue
        inside = [(b - a, a, b) for a, b in spans if a <= line <= b]
        _, a, b = min(inside, default=(0, line, line))
        out.update(range(a, b + 1))
    return out


def select(module: str) -> dict[str, list[str] | None] | None:
    """The tests of each part that execute the mutated lines on the unmutated source (None: the whole part).

    None for the whole command: no line map, a map of other tests, the unmutated source (the baseline), or
    a line run at import (every test depends on it) or of a compiled function called from elsewhere.
    """
    path = OUT / f"{stem(module)}.lines.json"
    if not path.exists():
        return None
    made = json.loads(path.read_text())
    if made["tests"] != tests_hash(module):
        print(f"mutation.py: {path.name} is of other test files: the whole command", flush=True)
        return None
    changed = changed_lines(made["source"], source_path(module).read_text())
    lines = reached_lines(made["source"], changed, module) if changed else None
    if lines is None:
        return None
    out = {}
    for part, m in made["parts"].items():
        chosen = set().union(*(m["lines"].get(str(line), []) for line in lines))
        out[part] = None if lines & set(m["imported"]) else [m["order"][i] for i in sorted(chosen)]
    return out


def sample(db: Path, seed: int, size: int | None = None, shard: tuple[int, int] | None = None) -> None:
    """Keep a part of a seeded permutation of the session's mutants; mark the rest skipped.

    ``size``: its first ``size``. A permutation's prefix is a uniform sample, and a larger ``size`` with
    the same seed extends it (a smaller one shrinks it: the results outside it are dropped), so a
    session can grow with the time at hand. ``shard`` (i, n): its i-th of n consecutive parts, disjoint
    and together every mutant, so that n copies of the project run one module side by side (``merge``
    joins them).
    """
    import sqlite3

    from cosmic_ray.work_db import WorkDB, use_db
    from cosmic_ray.work_item import WorkerOutcome, WorkResult

    with use_db(str(db), WorkDB.Mode.open) as work_db:
        results = {item.job_id: result for item, result in work_db.completed_work_items}
        filtered = {j for j, r in results.items() if r.worker_outcome == WorkerOutcome.SKIPPED and not (r.output or "").startswith((NOT_SAMPLED, HELD))}
        # a stable order (the job ids are random): place, then operator
        items = sorted((w for w in work_db.work_items if w.job_id not in filtered), key=lambda w: place(w.mutations[0]))
        order = random.Random(seed).sample(range(len(items)), len(items))
        if shard is None:
            part, how = order[:size], f"--sample {size} --seed {seed}"
        else:
            (i, n), m = shard, len(items)
            part, how = order[(i - 1) * m // n : i * m // n], f"--shard {i}/{n} --seed {seed}"
        keep = {items[i].job_id for i in part}
        out = [w.job_id for w in items if w.job_id not in keep]
        work_db.set_multiple_results(out, WorkResult(worker_outcome=WorkerOutcome.SKIPPED, output=f"{NOT_SAMPLED} ({how})"))
    back = [j for j in keep if j in results and (results[j].output or "").startswith(NOT_SAMPLED)]
    with sqlite3.connect(db) as con:  # in the sample again: pending, so that the next exec runs them
        con.executemany("DELETE FROM work_results WHERE job_id = ?", [(j,) for j in back])


def merge(db: Path, module: str, others: list[Path]) -> int:
    """Take into this session the verdicts of other sessions of the module (its other shards); returns how many.

    They must hold the same mutants (places and operators) of the same source: every verdict's diff
    must remove the line this tree's file has there, or nothing is merged.
    """
    from cosmic_ray.work_db import WorkDB, use_db

    lines = source_path(module).read_text().splitlines()
    taken = {}
    with use_db(str(db), WorkDB.Mode.open) as work_db:
        mine = {place(w.mutations[0]): w.job_id for w in work_db.work_items}
        for other in others:
            with use_db(str(other), WorkDB.Mode.open) as theirs:
                if {place(w.mutations[0]) for w in theirs.work_items} != set(mine):
                    raise SystemExit(f"mutation.py: --merge {other}: not the same mutants as {db} (another source or operators)")
                for item, result in theirs.completed_work_items:
                    if result.worker_outcome.value == "skipped" and (result.output or "").startswith((NOT_SAMPLED, HELD)):
                        continue
                    mutation = item.mutations[0]
                    if result.diff and original_line(result.diff) != lines[mutation.start_pos[0] - 1].strip():
                        raise SystemExit(f"mutation.py: --merge {other}: line {mutation.start_pos[0]} of {module}.py differs from the one it mutated")
                    taken[mine[place(mutation)]] = result
        for job_id, result in taken.items():
            work_db.set_result(job_id, result)
    return len(taken)


def place(mutation) -> tuple:
    return tuple(mutation.start_pos), tuple(mutation.end_pos), mutation.operator_name, mutation.occurrence


def wilson(k: int, n: int, z: float = 1.96) -> tuple[float, float]:
    """The 95 % Wilson score interval of a proportion k / n."""
    if n == 0:
        return float("nan"), float("nan")
    p, d = k / n, 1 + z * z / n
    centre, half = (p + z * z / (2 * n)) / d, z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / d
    return max(0.0, centre - half), min(1.0, centre + half)


def equivalent() -> dict[tuple[str, str, str], str]:
    """(module, operator, the original source line[, the mutated line]) -> reason, from scripts/mutation_equivalent.txt.

    A source field ``ORIGINAL => MUTATED`` names one mutant of the line (where the same operator makes
    several there, e.g. numbers, and only one is equivalent); a plain one, every mutant of that operator there.
    """
    table = {}
    path = ROOT / "scripts" / "mutation_equivalent.txt"
    for line in path.read_text().splitlines() if path.exists() else []:
        if line.strip() and not line.startswith("#"):
            module, operator, rest = (part.strip() for part in line.split(" | ", 2))
            # a source line may hold " | " itself (a type union): every split of the rest is a candidate source; a
            # candidate that is not a real line (a source cut short, or one with the reason's start) matches nothing
            parts = rest.split(" | ")
            for i in range(1, len(parts)):
                source, reason = " | ".join(parts[:i]), " | ".join(parts[i:])
                table[(module, operator, *(part.strip() for part in source.split(" => ", 1)))] = reason.strip()
    return table


def original_line(diff: str) -> str:
    """The source line a mutant changed (the diff's removed line), stripped."""
    return next((d[1:].strip() for d in diff.splitlines() if d.startswith("-") and not d.startswith("---")), "")


def mutated_line(diff: str) -> str:
    """The line the mutant put in its place (the diff's added line), stripped."""
    return next((d[1:].strip() for d in diff.splitlines() if d.startswith("+") and not d.startswith("+++")), "")


def forget_survivors(db: Path) -> int:
    """Drop the results of the session's surviving mutants, so that the next exec runs them again, and hold back
    the mutants not run yet (a stopped session's) until :func:`release_held`: the survivors run first, so the new
    tests' kills are confirmed before the rest of the session goes on. After a survivors' pass that was stopped,
    nothing new is held: its survivors not yet run again are pending, and those it ran again and that survived
    once more are run again too."""
    import sqlite3

    with sqlite3.connect(db) as con:
        if not con.execute("SELECT count(*) FROM work_results WHERE output = ?", (HELD,)).fetchone()[0]:
            con.execute(
                "INSERT INTO work_results (job_id, worker_outcome, output) SELECT job_id, 'SKIPPED', ? FROM work_items "
                "WHERE job_id NOT IN (SELECT job_id FROM work_results)",
                (HELD,),
            )
        return con.execute("DELETE FROM work_results WHERE test_outcome = 'SURVIVED'").rowcount


def release_held(db: Path) -> int:
    """Make the mutants :func:`forget_survivors` held back pending again."""
    import sqlite3

    with sqlite3.connect(db) as con:
        return con.execute("DELETE FROM work_results WHERE output = ?", (HELD,)).rowcount


def verdicts_file(module: str) -> Path:
    return VERDICTS / f"{stem(module)}.json"


def source_sha(module: str) -> str:
    return hashlib.sha256(source_path(module).read_bytes()).hexdigest()


def stamp(db: Path) -> Path:
    """The file beside a session database with the sha256 of the source it was made from."""
    return db.with_suffix(".source")


def export(db: Path, module: str) -> int:
    """Write the session's verdicts to ``scripts/mutation_verdicts/{module}.json`` (committed: a session database
    is not, and a new machine starts without it); returns how many. With the module's source, so that only
    a session of the same source adopts them (:func:`adopt`), and the test files' hash they were reached with."""
    from cosmic_ray.work_db import WorkDB, use_db

    if not stamp(db).exists() or stamp(db).read_text() != source_sha(module):
        print(f"mutation.py: {db.name} was made from another source of {module} (or before sessions were stamped): verdicts not exported", flush=True)
        return 0
    rows = []
    with use_db(str(db), WorkDB.Mode.open) as work_db:
        for item, result in work_db.completed_work_items:
            if result.worker_outcome.value == "skipped" or (result.test_outcome is None and result.worker_outcome.value != "abnormal"):
                continue  # not run (filtered, sampled out), or no verdict: run it again next time
            m = item.mutations[0]
            outcome = "incompetent" if result.worker_outcome.value == "abnormal" else result.test_outcome.value
            rows.append([*place(m), outcome, original_line(result.diff or ""), mutated_line(result.diff or "")])
    rows.sort()
    record = {"module": module, "source_sha256": source_sha(module), "tests_sha256": tests_hash(module),
              "columns": ["start", "end", "operator", "occurrence", "outcome", "line", "mutated"]}  # fmt: skip
    VERDICTS.mkdir(exist_ok=True)
    rows_text = ",\n".join(json.dumps(r, ensure_ascii=False) for r in rows)  # one mutant a line: a readable diff
    verdicts_file(module).write_text(f'{json.dumps(record, ensure_ascii=False)[:-1]}, "verdicts": [\n{rows_text}\n]}}\n')
    return len(rows)


def adopt(db: Path, module: str) -> int:
    """Take the committed verdicts of ``module`` (:func:`export`) for the mutants of this session that have none (or
    only a sample's skip), if they are of this very source; returns how many. A test file changed since can only
    have added kills (tests are appended, not weakened): survivors stay survivors until ``--retest``."""
    from cosmic_ray.work_db import WorkDB, use_db
    from cosmic_ray.work_item import TestOutcome, WorkerOutcome, WorkResult

    path = verdicts_file(module)
    if not path.exists():
        return 0
    record = json.loads(path.read_text())
    if record["source_sha256"] != source_sha(module):
        print(f"mutation.py: {path.name}: verdicts of another source of {module}, not adopted", flush=True)
        return 0
    known = {(tuple(start), tuple(end), op, occ): (outcome, line, mutated) for start, end, op, occ, outcome, line, mutated in record["verdicts"]}
    taken = 0
    with use_db(str(db), WorkDB.Mode.open) as work_db:
        results = {item.job_id: result for item, result in work_db.completed_work_items}
        for w in work_db.work_items:
            r = results.get(w.job_id)
            if (r is not None and not (r.output or "").startswith(NOT_SAMPLED)) or place(w.mutations[0]) not in known:
                continue
            outcome, line, mutated = known[place(w.mutations[0])]
            worker = WorkerOutcome.ABNORMAL if outcome == "incompetent" else WorkerOutcome.NORMAL
            test_outcome = TestOutcome.INCOMPETENT if outcome == "incompetent" else TestOutcome(outcome)
            diff = f"--- a\n+++ b\n-{line}\n+{mutated}"
            work_db.set_result(w.job_id, WorkResult(worker_outcome=worker, test_outcome=test_outcome, output=f"{ADOPTED} ({path.name})", diff=diff))
            taken += 1
    return taken


def run(
    module: str, execute: bool = True, size: int | None = None, seed: int = 0, retest: bool = False, shard: tuple[int, int] | None = None, others: list[Path] = ()
) -> dict:
    cfg = config(module)
    db = OUT / f"{module.replace('/', '.')}.sqlite"
    if not db.exists() and not execute:
        raise SystemExit(f"mutation.py: {db}: no session to report on (run the module first)")
    if execute and db.exists() and (not stamp(db).exists() or stamp(db).read_text() != source_sha(module)):
        # its mutants are places in another source: run here, they would mutate other code
        raise SystemExit(f"mutation.py: {db} was made from another source of {module}: move it away (and its .source) to start a new session")
    if execute:
        # also the baseline, before a new session: on the unmutated source every test must pass (a failing one
        # would count every mutant killed); making the map runs them all and stops if one fails
        line_map(module)
    if not db.exists():  # execute is true here (checked above)
        subprocess.run([BIN / "cosmic-ray", "init", cfg, db], check=True, cwd=ROOT)
        subprocess.run([BIN / "cr-filter-operators", db, cfg], check=True, cwd=ROOT)
        subprocess.run([BIN / "cr-filter-pragma", db], check=True, cwd=ROOT)
        stamp(db).write_text(source_sha(module))
    if execute and not retest:
        release_held(db)  # a stopped --retest's: pending again
    if (size is not None or shard is not None) and execute:
        sample(db, seed, size, shard)
    if execute:
        print(f"{module}: {adopt(db, module)} verdicts adopted from {verdicts_file(module).relative_to(ROOT)}", flush=True)
    if others:
        print(f"{module}: {merge(db, module, others)} verdicts merged", flush=True)
    if retest:
        print(f"{module}: {forget_survivors(db)} survivors to run again", flush=True)
    # this tree's src first, so that a copy of the project (one per parallel session) tests its own mutants
    env = {**os.environ, "PYTHONPATH": str(ROOT / "src")}
    if execute:
        with server(module, env) as served:
            subprocess.run([BIN / "cosmic-ray", "exec", cfg, db], check=True, cwd=ROOT, env=served)
            if release_held(db):
                print(f"{module}: the survivors run again; the mutants not run yet follow", flush=True)
                subprocess.run([BIN / "cosmic-ray", "exec", cfg, db], check=True, cwd=ROOT, env=served)
    export(db, module)
    dump = subprocess.run([BIN / "cosmic-ray", "dump", db], capture_output=True, text=True, check=True, cwd=ROOT).stdout
    eq = equivalent()
    counts = {"mutants": 0, "killed": 0, "survived": 0, "equivalent": 0, "incompetent": 0, "not_run": 0, "not_sampled": 0}
    survivors = []
    for line in dump.splitlines():
        item, result = json.loads(line)
        if result is None:
            counts["not_run"] += 1  # a stopped session: the score is of the mutants run so far
            continue
        if result.get("worker_outcome") == "skipped":
            counts["not_sampled"] += (result.get("output") or "").startswith(NOT_SAMPLED)
            counts["not_run"] += (result.get("output") or "").startswith(HELD)
            continue
        mutation = item["mutations"][0]
        key = (module, mutation["operator_name"], original_line(result.get("diff") or ""))
        counts["mutants"] += 1
        if result["worker_outcome"] == "abnormal" or result["test_outcome"] == "incompetent":
            counts["incompetent"] += 1  # the mutant does not import or run at all: killed, counted apart
        elif result["test_outcome"] == "killed":
            counts["killed"] += 1
        elif key in eq or (*key, mutated_line(result.get("diff") or "")) in eq:
            counts["equivalent"] += 1
        else:
            counts["survived"] += 1
            survivors.append(f"{module} | {key[1]} | {key[2]} | (line {mutation['start_pos'][0]})\n{result.get('diff', '')}")
    (OUT / f"{module.replace('/', '.')}.survivors.txt").write_text("\n".join(survivors))
    judged = counts["killed"] + counts["incompetent"] + counts["survived"]
    counts["score"] = (counts["killed"] + counts["incompetent"]) / judged if judged else float("nan")
    counts["interval"] = wilson(counts["killed"] + counts["incompetent"], judged)
    counts["total"] = counts["mutants"] + counts["not_run"] + counts["not_sampled"]
    return counts


def main(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(description="Mutation testing of the modules that carry the paper's equations.")
    parser.add_argument("modules", nargs="*", metavar="MODULE", help=f"default: all ({', '.join(MODULES)})")
    parser.add_argument("--report", action="store_true", help="print the scores of the sessions so far, run nothing")
    parser.add_argument("--sample", type=int, metavar="K", help="run the first K of a seeded permutation of the mutants (a uniform sample; the rest skipped)")
    parser.add_argument("--retest", action="store_true", help="run the surviving mutants of the sessions again (new tests) first, then the mutants not run yet")
    parser.add_argument("--shard", metavar="I/N", help="run the I-th of N disjoint parts of a seeded permutation of the mutants (N copies of the project side by side)")
    parser.add_argument("--merge", type=Path, action="append", default=[], metavar="DB", help="take the verdicts of another session of the module (a shard's .sqlite); with --report")
    parser.add_argument("--seed", type=int, default=0, help="the sample's or shard's seed (default 0)")
    parser.add_argument("--test", metavar="MODULE", help=argparse.SUPPRESS)  # one mutant's test command (cosmic-ray calls it)
    parser.add_argument("--full", action="store_true", help=argparse.SUPPRESS)  # with --test: every test, no selection (to check it)
    args = parser.parse_args(argv)
    if args.test:
        return test(args.test, args.full)
    if args.sample is not None and args.sample < 1:
        parser.error(f"--sample: must be >= 1 (got {args.sample})")
    shard = None
    if args.shard is not None:
        i, _, n = args.shard.partition("/")
        if not (i.isdigit() and n.isdigit() and 1 <= int(i) <= int(n)):
            parser.error(f"--shard: must be I/N with 1 <= I <= N (got {args.shard!r})")
        shard = (int(i), int(n))
    if shard and args.sample is not None:
        parser.error("--shard and --sample: one or the other")
    if args.merge and len(args.modules) != 1:
        parser.error("--merge: name the one module its sessions are of")
    missing = [db for db in args.merge if not db.is_file()]
    if missing:
        parser.error(f"--merge: {missing[0]}: no such session database")
    unknown = sorted(set(args.modules) - set(MODULES))
    if unknown:
        parser.error(f"unknown module {unknown[0]!r} (known: {', '.join(MODULES)})")
    if not (BIN / "cosmic-ray").exists() or subprocess.run([BIN / "python", "-c", "import coverage"], capture_output=True).returncode:
        lock = "requirements.lock" if sys.version_info[:2] == (3, 11) else "requirements-py%d.%d.lock" % sys.version_info[:2]
        pip = [BIN / "python", "-m", "pip", "install", "-q", "-c", ROOT / lock, "-r", ROOT / "requirements-mutation.lock"]
        subprocess.run(pip, check=True)
    OUT.mkdir(parents=True, exist_ok=True)
    rows = [
        "| module | mutants | run | not run yet | killed | no-run | survived | equivalent | score | 95 % interval |",
        "|---|---:|---:|---:|---:|---:|---:|---:|---:|---|",
    ]
    for module in args.modules or list(MODULES):
        c = run(module, not args.report, args.sample, args.seed, args.retest, shard, args.merge)
        lo, hi = c["interval"]
        what = f"{c['mutants']} (sample)" if c["not_sampled"] else str(c["mutants"])
        rows.append(
            f"| {module} | {c['total']} | {what} | {c['not_run']} | {c['killed']} | {c['incompetent']} | {c['survived']} | {c['equivalent']} "
            f"| {c['score']:.1%} | {lo:.1%} – {hi:.1%} |"
        )
        print(rows[-1], flush=True)
    summary = OUT / "summary.md"
    summary.write_text("\n".join(rows) + "\n")
    print("\n".join(rows))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
