"""scripts/mutation.py's shards and merge: N shards are disjoint and cover every mutant, and a merge takes
another shard's verdicts only from the same mutants of the same source (the scores in the README rest on it)."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

pytest.importorskip("cosmic_ray", reason="cosmic-ray is installed by scripts/mutation.py (requirements-mutation.lock)")

pytestmark = pytest.mark.slow  # cosmic-ray sessions and subprocesses: the mutation tooling, not the quick loop

from cosmic_ray.work_db import WorkDB, use_db  # noqa: E402
from cosmic_ray import work_item  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "scripts"))
import mutation  # noqa: E402

MODULE = "controllers/base"  # the smallest module: about 30 mutants after the operator filter


def init(out: Path, name: str) -> Path:
    """A new session database of MODULE in ``out`` (with its own random job ids, as every init)."""
    cfg = out / "base.toml"
    if not cfg.exists():
        saved, mutation.OUT = mutation.OUT, out
        try:
            mutation.config(MODULE)
        finally:
            mutation.OUT = saved
        (out / f"{mutation.stem(MODULE)}.toml").rename(cfg)
    db = out / f"{name}.sqlite"
    subprocess.run([mutation.BIN / "cosmic-ray", "init", cfg, db], check=True, cwd=ROOT, capture_output=True)
    subprocess.run([mutation.BIN / "cr-filter-operators", db, cfg], check=True, cwd=ROOT, capture_output=True)
    return db


@pytest.fixture(scope="module")
def templates(tmp_path_factory):
    """Two sessions of MODULE, made once (an init takes seconds): the same mutants under other job ids."""
    out = tmp_path_factory.mktemp("mutation")
    return init(out, "one"), init(out, "two")


@pytest.fixture
def session(templates, tmp_path):
    """A function that copies a template session (0 or 1) to a fresh database."""

    def make(name: str, template: int = 0) -> Path:
        db = tmp_path / f"{name}.sqlite"
        shutil.copyfile(templates[template], db)
        return db

    return make


def pending(db: Path) -> dict[tuple, str]:
    with use_db(str(db), WorkDB.Mode.open) as work_db:
        return {mutation.place(w.mutations[0]): w.job_id for w in work_db.pending_work_items}


def kill_pending(db: Path, line: str | None = None) -> int:
    """Record every pending mutant of ``db`` killed, with a diff that removes its source line (or ``line``)."""
    source = (ROOT / "src" / "dualstage" / f"{MODULE}.py").read_text().splitlines()
    with use_db(str(db), WorkDB.Mode.open) as work_db:
        items = list(work_db.pending_work_items)
        for w in items:
            removed = line if line is not None else source[w.mutations[0].start_pos[0] - 1].strip()
            diff = f"--- a\n+++ b\n-{removed}\n+mutated"
            work_db.set_result(w.job_id, work_item.WorkResult(worker_outcome=work_item.WorkerOutcome.NORMAL, test_outcome=work_item.TestOutcome.KILLED, output="", diff=diff))
    return len(items)


def test_shards_are_disjoint_and_cover_every_mutant(session):
    every = set(pending(session("whole")))
    parts = []
    for i in (1, 2, 3):
        db = session(f"shard{i}")
        mutation.sample(db, seed=4, shard=(i, 3))
        parts.append(set(pending(db)))
    assert len(every) > 20
    assert set().union(*parts) == every
    assert sum(map(len, parts)) == len(every)  # disjoint
    assert max(map(len, parts)) - min(map(len, parts)) <= 1


def test_a_merge_takes_the_other_shards_verdicts(session):
    first, second = session("first"), session("second", 1)
    mutation.sample(first, seed=0, shard=(1, 2))
    mutation.sample(second, seed=0, shard=(2, 2))
    assert kill_pending(first) > 0 and kill_pending(second) > 0
    taken = mutation.merge(first, MODULE, [second])
    assert pending(first) == {}
    with use_db(str(first), WorkDB.Mode.open) as work_db:
        killed = sum(r.test_outcome == work_item.TestOutcome.KILLED for _, r in work_db.completed_work_items)
    assert killed == len(pending(session("whole"))) and taken >= killed // 2


def test_a_merge_refuses_verdicts_of_another_source(session):
    first, second = session("first"), session("second", 1)
    mutation.sample(first, seed=0, shard=(1, 2))
    mutation.sample(second, seed=0, shard=(2, 2))
    kill_pending(second, line="x = 1  # a line base.py does not have there")
    with pytest.raises(SystemExit, match="differs from the one it mutated"):
        mutation.merge(first, MODULE, [second])
    assert len(pending(first)) > 0  # nothing merged


def test_a_merge_refuses_a_session_with_other_mutants(session):
    """A session of another source or operator set: here one mutant fewer."""
    import sqlite3

    first, other = session("first"), session("other", 1)
    with sqlite3.connect(other) as con:
        job = con.execute("SELECT job_id FROM mutation_specs LIMIT 1").fetchone()[0]
        con.execute("DELETE FROM work_results WHERE job_id = ?", (job,))
        con.execute("DELETE FROM mutation_specs WHERE job_id = ?", (job,))
        con.execute("DELETE FROM work_items WHERE job_id = ?", (job,))
    with pytest.raises(SystemExit, match="not the same mutants"):
        mutation.merge(first, MODULE, [other])


def test_a_retest_runs_the_survivors_before_the_mutants_not_run_yet(session):
    """forget_survivors: the survivors pending, every mutant not run yet held back; a second call (a stopped
    survivors' pass) holds nothing more; release_held makes the held ones pending again, and the verdicts stay."""
    db = session("retest")
    every = pending(db)
    with use_db(str(db), WorkDB.Mode.open) as work_db:  # three run (the first a survivor), the rest not yet
        for n, job in enumerate(list(every.values())[:3]):
            outcome = work_item.TestOutcome.SURVIVED if n == 0 else work_item.TestOutcome.KILLED
            work_db.set_result(job, work_item.WorkResult(worker_outcome=work_item.WorkerOutcome.NORMAL, test_outcome=outcome, output="", diff=""))
    survivor = list(every.values())[0]
    assert mutation.forget_survivors(db) == 1
    assert list(pending(db).values()) == [survivor]
    assert mutation.forget_survivors(db) == 0 and list(pending(db).values()) == [survivor]
    assert mutation.release_held(db) == len(every) - 3
    assert set(pending(db).values()) == set(every.values()) - set(list(every.values())[1:3])
    assert mutation.release_held(db) == 0


@pytest.fixture
def verdicts(tmp_path, monkeypatch):
    """scripts/mutation_verdicts in tmp_path (the committed verdicts are the project's)."""
    monkeypatch.setattr(mutation, "VERDICTS", tmp_path / "verdicts")
    return tmp_path / "verdicts"


def outcomes(db: Path) -> dict[tuple, str]:
    with use_db(str(db), WorkDB.Mode.open) as work_db:
        return {mutation.place(w.mutations[0]): r.test_outcome.value for w, r in work_db.completed_work_items if r.worker_outcome.value != "skipped"}


def test_verdicts_are_exported_and_a_new_session_adopts_them(session, verdicts):
    """A session's verdicts, written to the committed file, fill a new session (other job ids) of the same source,
    also where its shard skipped them: killed and survived as they were, and what was never run still to run."""
    first = session("first")
    mutation.stamp(first).write_text(mutation.source_sha(MODULE))
    mutation.sample(first, seed=0, shard=(1, 2))
    kill_pending(first)
    with use_db(str(first), WorkDB.Mode.open) as work_db:  # one survivor among them
        item, result = next((w, r) for w, r in work_db.completed_work_items if r.worker_outcome.value != "skipped")
        work_db.set_result(item.job_id, work_item.WorkResult(worker_outcome=result.worker_outcome, test_outcome=work_item.TestOutcome.SURVIVED, output="", diff=result.diff))
    before = outcomes(first)
    assert mutation.export(first, MODULE) == len(before) > 0 and (verdicts / "controllers.base.json").exists()
    second = session("second", 1)
    mutation.sample(second, seed=0, shard=(2, 2))  # the other shard: the first's mutants skipped, not in its sample
    assert mutation.adopt(second, MODULE) == len(before)
    assert outcomes(second) == before and list(before.values()).count("survived") == 1
    assert len(pending(second)) == len(pending(session("whole"))) - len(before)  # shard 2: still to run


def test_verdicts_of_another_source_are_neither_exported_nor_adopted(session, verdicts):
    first = session("first")
    mutation.sample(first, seed=0, shard=(1, 2))
    kill_pending(first)
    mutation.stamp(first).write_text("0" * 64)  # made from another source of the module
    assert mutation.export(first, MODULE) == 0 and not verdicts.exists()
    mutation.stamp(first).write_text(mutation.source_sha(MODULE))
    assert mutation.export(first, MODULE) > 0
    path = verdicts / "controllers.base.json"
    record = json.loads(path.read_text())
    path.write_text(json.dumps({**record, "source_sha256": "0" * 64}))
    assert mutation.adopt(session("second", 1), MODULE) == 0


def made_up(text: str) -> str:
    """Names of a made-up module, spelt with $ here: reached_lines looks a constant's name up in the test files."""
    return text.replace("$", "_Q7")


SOURCE = made_up('''import numba

LIMIT$ = 3
SHARED$ = LIMIT$ + 1
CALLED$ = len("abc")


def scale$(x, k=LIMIT$):
    """A docstring, never recorded as run."""
    global COUNT$
    y = x * k
    return y


def nested$(k=2):
    def inner():
        return k

    return inner


@numba.njit
def kernel$(x):
    return x + SHARED$


def caller$(x):
    return kernel$(x)


ROBUST_SAMPLES = 5
''')


def test_a_session_of_another_source_is_not_run(session, monkeypatch):
    """run() refuses a session database made from another source (its mutants' places are in that source), before
    the line map or anything else runs; a session without a stamp likewise."""
    db = session("stale")
    monkeypatch.setattr(mutation, "OUT", db.parent)
    monkeypatch.setattr(mutation, "line_map", lambda module: pytest.fail("the line map ran"))
    stale = db.parent / f"{mutation.stem(MODULE)}.sqlite"
    db.rename(stale)
    with pytest.raises(SystemExit, match="made from another source of controllers/base: move it away"):
        mutation.run(MODULE)
    mutation.stamp(stale).write_text("0" * 64)
    with pytest.raises(SystemExit, match="made from another source"):
        mutation.run(MODULE)
    mutation.stamp(stale).write_text(mutation.source_sha(MODULE))  # its own source: it goes on to the line map

    class Reached(Exception):
        pass

    monkeypatch.setattr(mutation, "line_map", lambda module: (_ for _ in ()).throw(Reached()))
    with pytest.raises(Reached):
        mutation.run(MODULE)


def test_a_sample_after_a_stopped_retest_counts_the_held_mutants_in_its_permutation(session):
    """sample() draws its permutation over every mutant the operator filter kept, the held ones (a stopped
    --retest's) included: the same sample with and without mutants held, and no verdict lost."""
    plain, held = session("plain"), session("held")
    for db in (plain, held):
        mutation.sample(db, seed=3, size=12)
        with use_db(str(db), WorkDB.Mode.open) as work_db:  # the first three of the sample run, the first a survivor
            for n, job in enumerate(sorted(pending(db).values())[:3]):
                outcome = work_item.TestOutcome.SURVIVED if n == 0 else work_item.TestOutcome.KILLED
                work_db.set_result(job, work_item.WorkResult(worker_outcome=work_item.WorkerOutcome.NORMAL, test_outcome=outcome, output="", diff=""))
    assert mutation.forget_survivors(held) == 1  # the other pending ones held
    mutation.sample(plain, seed=3, size=12)
    mutation.sample(held, seed=3, size=12)
    mutation.release_held(held)
    mutation.forget_survivors(plain), mutation.release_held(plain)
    assert pending(held) == pending(plain) and len(pending(plain)) == 12 - 2
    assert outcomes(held) == outcomes(plain) and sorted(outcomes(plain).values()) == ["killed", "killed"]


def test_an_equivalent_entry_whose_source_holds_the_separator_parses(tmp_path, monkeypatch):
    """scripts/mutation_equivalent.txt's fields are separated by " | ", which a source line can hold (a type union):
    such an entry still names its whole line, its mutated line and its reason."""
    (tmp_path / "scripts").mkdir()
    (tmp_path / "scripts" / "mutation_equivalent.txt").write_text(
        "# a comment\n"
        "sets | core/NumberReplacer | def f(nbar: int | None = None, axis: int = 0): => def f(nbar: int | None = None, axis: int = -1): | why | and more\n"
        "sets | core/ReplaceOrWithAnd | x = a or b | plain\n"
    )
    monkeypatch.setattr(mutation, "ROOT", tmp_path)
    table = mutation.equivalent()
    whole = ("sets", "core/NumberReplacer", "def f(nbar: int | None = None, axis: int = 0):", "def f(nbar: int | None = None, axis: int = -1):")
    assert table[whole] == "why | and more"
    assert table[("sets", "core/ReplaceOrWithAnd", "x = a or b")] == "plain"


def test_a_header_or_a_constant_reaches_only_what_uses_it():
    """select's lines for a mutant run at import. A function's header (defaults, decorators, docstring): the
    first line after it that coverage records as run (not a docstring, not a ``global``; a nested ``def`` line,
    not the nested body). A module constant: the lines that read it, through another constant and a compiled
    kernel to the kernel's caller. The whole part (None) for a constant a test file names (sets' tests read
    ROBUST_SAMPLES) and for one whose value is a call (it could act at import)."""
    line = {text: i + 1 for i, text in enumerate(SOURCE.splitlines())}

    def reached(text):
        return mutation.reached_lines(SOURCE, {line[made_up(text)]}, "sets")

    body, caller, inner = line["    y = x * k"], line[made_up("    return kernel$(x)")], line["    def inner():"]
    assert reached("def scale$(x, k=LIMIT$):") == {body}
    assert reached('    """A docstring, never recorded as run."""') == {body}
    assert reached("def nested$(k=2):") == {inner}
    assert reached("LIMIT$ = 3") == {body, caller}
    assert reached("@numba.njit") == {caller}
    assert reached("ROBUST_SAMPLES = 5") is None
    assert reached("CALLED$ = len(\"abc\")") is None
    assert reached("    return y") == {line["    return y"]}


def test_a_failing_test_stops_the_run_before_a_session_is_made(tmp_path, monkeypatch):
    """The baseline: a test that fails on the unmutated source would count every mutant killed. Making the line map
    runs every test (under coverage) and stops there, before cosmic-ray's session exists."""
    failing = tmp_path / "test_fails.py"
    failing.write_text("def test_fails():\n    assert False\n")
    monkeypatch.setattr(mutation, "OUT", tmp_path / "out")
    mutation.OUT.mkdir()
    monkeypatch.setitem(mutation.MODULES, MODULE, ([str(failing)], []))
    with pytest.raises(SystemExit, match="fast tests of controllers/base fail under coverage"):
        mutation.run(MODULE)
    assert not list(mutation.OUT.glob("*.sqlite"))
