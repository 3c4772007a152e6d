"""The CLI as a user runs it: exit status, what is written, and one-line errors."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

from dualstage.cli import main
from dualstage.patterns import read_csv, write_csv


def run(*args):
    return subprocess.run([sys.executable, "-m", "dualstage", *args], capture_output=True, text=True)


def in_process(capsys, *args):
    """``dualstage ARGS`` by its entry point in this process (an argparse error's exit included): (status, stderr).
    The bad-input tests run here, not in a process of their own (a third of a second each); ``run`` keeps the
    tests of what needs a process: the console entry, the imports an error does not make, output and signals."""
    capsys.readouterr()
    try:
        status = main(list(args))
    except SystemExit as exit:
        status = exit.code
    return status, capsys.readouterr().err


SUBCOMMANDS = ["pattern", "reference", "reference-table", "figures", "sets", "set-figure", "run", "run-figures", "compare", "study", "identify", "sweep-point", "sweep-plan", "sweep-table"]
HEAVY = ("control", "cvxpy", "numba", "matplotlib", "scipy.signal", "daqp", "rerun")


@pytest.mark.slow
def test_help_for_every_subcommand():
    """Each subcommand's --help: a description paragraph, an example that names the command, the exit codes."""
    from dualstage.cli import build_parser

    sub = next(a for a in build_parser()._actions if isinstance(a, __import__("argparse")._SubParsersAction))
    assert sorted(sub.choices) == sorted(SUBCOMMANDS)
    for name in SUBCOMMANDS:
        r = run(name, "--help")
        assert r.returncode == 0 and "usage: dualstage " + name in r.stdout
        body = r.stdout.split("\n\n")
        assert len(body[1].split()) >= 5, f"{name}: no description"
        example = r.stdout.split("example:\n", 1)[1].splitlines()[0].strip()
        assert example.startswith(f"dualstage {name} "), f"{name}: no example"
        assert "exit status: 0 done; 2 bad input" in r.stdout


def test_version():
    from dualstage import __version__

    r = run("--version")
    assert r.returncode == 0 and r.stdout.strip() == f"dualstage {__version__}"


@pytest.mark.parametrize(
    "args, suggestion",
    [
        (["rnu"], "did you mean run?"),
        (["run", "--pattern", "p.csv", "--controller", "ecgg", "--out", "o"], "did you mean ecg?"),
        (["run", "--pattern", "p.csv", "--controller", "ecg", "--out", "o", "--set", "stroke.delt=0.02"], "did you mean delta?"),
        (["pattern", "--family", "spirl", "--out", "o.csv"], "did you mean spiral?"),
        (["pattern", "--family", "spiral", "--param", "turn=3", "--out", "o.csv"], "did you mean turns?"),
        (["pattern", "--name", "paperlike", "--out", "o.csv"], "did you mean paper_like?"),
    ],
    ids=["subcommand", "controller", "config-key", "family", "family-parameter", "pattern-name"],
)
def test_did_you_mean(tmp_path, monkeypatch, capsys, args, suggestion):
    monkeypatch.chdir(tmp_path)
    status, err = in_process(capsys, *args)
    assert status == 2 and suggestion in err and len(err.strip().splitlines()) <= 3
    assert not list(tmp_path.iterdir())


@pytest.mark.parametrize(
    "args",
    [
        ["run", "--pattern", "nope.csv", "--controller", "ecg", "--out", "o"],
        ["run", "--pattern", "p.csv", "--controller", "ecg", "--out", "o", "--set", "timing.M=0"],
        ["study", "--pattern", "nope.csv", "--out-dir", "o"],
        ["sets", "--nbar", "-1", "--out", "o.npz"],
        ["figures", "--pattern", "nope.csv", "--reference", "r.csv", "--out-dir", "o"],
    ],
    ids=["run-missing-pattern", "run-bad-config", "study-missing-pattern", "sets-bad-nbar", "figures-missing-pattern"],
)
def test_bad_input_fails_before_the_heavy_imports(tmp_path, args):
    """A config or input error is reported before python-control, cvxpy, numba or matplotlib are imported
    (they cost seconds; benchmarks/bench_cli_errors.py measures the wall time)."""
    (tmp_path / "p.csv").write_text("x,y\n0.1,0.1\n")
    code = (
        "import sys; from dualstage.cli import main; rc = main(sys.argv[1:]); "
        f"print(sorted(m for m in {HEAVY!r} if m in sys.modules)); sys.exit(rc)"
    )
    r = subprocess.run([sys.executable, "-c", code, *args], capture_output=True, text=True, cwd=tmp_path)
    assert r.returncode == 2, r.stderr
    assert r.stdout.strip() == "[]", f"imported before the error: {r.stdout}"


def test_pattern_and_reference(tmp_path, cfg):
    pat, ref = tmp_path / "p.csv", tmp_path / "r.csv"
    assert main(["pattern", "--family", "spiral", "--seed", "5", "--param", "n_points=300", "--out", str(pat)]) == 0
    points = read_csv(pat)
    assert points.shape == (300, 2)
    for method in ["taut", "lp"]:
        assert main(["reference", "--pattern", str(pat), "--out", str(ref), "--method", method]) == 0
        c_hat = read_csv(ref)
        assert c_hat.shape == points.shape
        assert np.abs(c_hat - points).max() <= cfg.stroke.half_width + 1e-12


def test_named_pattern_with_override(tmp_path):
    out = tmp_path / "p.csv"
    assert main(["pattern", "--name", "paper_like", "--set", "patterns.paper_like.n_points=100", "--out", str(out)]) == 0
    assert len(read_csv(out)) == 100


@pytest.mark.parametrize(
    "content",
    ["x,y\n0.1,0.1\n0.1,oops\n", "x,y\n0.1,0.1\n0.3,0.1\n", "", "q\n1\n"],
    ids=["not-a-number", "out-of-range", "empty", "no-columns"],
)
def test_bad_pattern_exits_2_and_writes_nothing(tmp_path, capsys, content):
    bad = tmp_path / "bad.csv"
    bad.write_text(content)
    out = tmp_path / "ref.csv"
    status, err = in_process(capsys, "reference", "--pattern", str(bad), "--out", str(out))
    assert status == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1 and str(bad) in lines[0]
    assert not out.exists() and list(tmp_path.iterdir()) == [bad]


def test_bad_config_value_exits_2(tmp_path, capsys):
    status, err = in_process(capsys, "pattern", "--name", "pcb", "--set", "stroke.delta=-1", "--out", str(tmp_path / "p.csv"))
    assert status == 2 and "'stroke.delta'" in err and not (tmp_path / "p.csv").exists()


def test_reference_table(tmp_path):
    pat = tmp_path / "p.csv"
    write_csv(pat, np.column_stack([np.linspace(0.05, 0.2, 200), np.full(200, 0.1)]))
    out = tmp_path / "t.csv"
    assert main(["reference-table", "--pattern", str(pat), "--out", str(out)]) == 0
    import pandas as pd

    t = pd.read_csv(out)
    assert list(t.axis) == ["x", "y"]
    assert (t.travel_rel_diff < 1e-7).all()


@pytest.fixture(scope="module")
def set_file(tmp_path_factory, cfg, resources):
    """The default nbar = 40 set as an artifact (`dualstage sets` writes the same file): the runs below that are not
    about the set load it with --set-file instead of computing it in process, seconds each (test_run_writes_a_run_directory
    computes it)."""
    from dualstage import sets

    path = tmp_path_factory.mktemp("set") / "nbar40.npz"
    sets.save(resources.admissible_set(cfg.governor.nbar), path)
    return str(path)


@pytest.mark.slow
def test_run_writes_a_run_directory(tmp_path, small_pattern):
    pat = tmp_path / "p.csv"
    write_csv(pat, small_pattern[:120])
    out = tmp_path / "runs" / "p" / "ecg"
    r = run("run", "--pattern", str(pat), "--controller", "ecg", "--out", str(out), "--no-recording")
    assert r.returncode == 0, r.stderr
    assert {"run.json", "steps.parquet", "machined.parquet", "pattern.csv"} <= {p.name for p in out.iterdir()}
    assert "machined 120/120 points" in r.stdout
    assert "machining:" not in r.stderr  # no progress bar: stderr is not a terminal


@pytest.mark.slow
def test_progress_bar_on_request(tmp_path, small_pattern):
    """--progress draws the bar (points machined) on stderr even when it is not a terminal; stdout keeps the summary."""
    pat = tmp_path / "p.csv"
    write_csv(pat, small_pattern[:120])
    args = ("--controller", "freqsplit", "--set", "simulation.time_limit_s=2", "--allow-incomplete", "--no-recording")
    r = run("run", "--pattern", str(pat), *args, "--out", str(tmp_path / "r"), "--progress")
    assert r.returncode == 0, r.stderr
    assert "machining:" in r.stderr and "pt" in r.stderr and "machining:" not in r.stdout
    quiet = run("run", "--pattern", str(pat), *args, "--out", str(tmp_path / "q"), "--no-progress")
    assert quiet.returncode == 0 and "machining:" not in quiet.stderr


@pytest.mark.parametrize(
    "args, match",
    [
        (["--controller", "nope"], "--controller: unknown controller 'nope'"),
        (["--controller", "ecg", "--set", "governor.nbar=0"], "'governor.nbar'"),
    ],
)
def test_run_bad_input(tmp_path, capsys, small_pattern, args, match):
    pat = tmp_path / "p.csv"
    write_csv(pat, small_pattern[:50])
    out = tmp_path / "out"
    status, err = in_process(capsys, "run", "--pattern", str(pat), "--out", str(out), *args)
    assert status == 2 and match in err and len(err.strip().splitlines()) == 1
    assert not out.exists()


def test_run_unwritable_output(tmp_path, capsys, small_pattern):
    """An output folder that cannot be created (its parent is a file) fails before any work."""
    pat = tmp_path / "p.csv"
    write_csv(pat, small_pattern[:50])
    blocker = tmp_path / "blocker"
    blocker.write_text("a file, not a folder")
    status, err = in_process(capsys, "run", "--pattern", str(pat), "--controller", "ecg", "--out", str(blocker / "sub" / "out"))
    assert status == 2 and "cannot create output folder" in err
    assert len(err.strip().splitlines()) == 1


@pytest.mark.slow
@pytest.mark.parametrize("sig", ["SIGTERM", "SIGKILL"])
def test_interrupted_run_leaves_no_run_directory(tmp_path, sig):
    """A long run stopped midway leaves nothing that looks like a finished run directory."""
    import signal
    import time as _time

    pat = tmp_path / "long.csv"
    assert main(["pattern", "--family", "paper_like", "--param", "n_points=50000", "--param", "path_length=20.0", "--out", str(pat)]) == 0
    out = tmp_path / "runs" / "long" / "ecg"
    proc = subprocess.Popen(
        [sys.executable, "-m", "dualstage", "run", "--pattern", str(pat), "--controller", "ecg", "--out", str(out),
         "--set", "simulation.time_limit_s=3000"],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE,
    )  # fmt: skip
    _time.sleep(4.0)  # past start-up, inside the simulation (about 6 s of work for 50000 points)
    assert proc.poll() is None, "the run finished before it could be interrupted"
    proc.send_signal(getattr(signal, sig))
    proc.wait(timeout=30)
    assert proc.returncode != 0
    assert not out.exists()
    leftovers = list((tmp_path / "runs").rglob("*")) if (tmp_path / "runs").exists() else []
    assert not any(p.name == "run.json" for p in leftovers)


@pytest.mark.slow
def test_incomplete_run_says_so_and_fails_unless_allowed(tmp_path, small_pattern, set_file):
    """Points left at the time limit: INCOMPLETE on the summary line, exit 3; --allow-incomplete exits 0.
    The run directory is written either way (the comparison still gets its row)."""
    pat = tmp_path / "p.csv"
    write_csv(pat, small_pattern[:120])
    short = ("--set", "simulation.time_limit_s=0.5", "--set-file", set_file)
    out = tmp_path / "stuck"
    r = run("run", "--pattern", str(pat), "--controller", "ecg", "--out", str(out), "--no-recording", *short)
    assert r.returncode == 3, r.stderr
    assert "INCOMPLETE: stuck after point" in r.stdout and "of 120" in r.stdout and "machined" not in r.stdout
    assert "INCOMPLETE" in r.stderr and "--allow-incomplete" in r.stderr
    assert (out / "run.json").exists()
    allowed = run("run", "--pattern", str(pat), "--controller", "ecg", "--out", str(tmp_path / "ok"), "--no-recording",
                  "--allow-incomplete", *short)  # fmt: skip
    assert allowed.returncode == 0 and "INCOMPLETE" in allowed.stdout


@pytest.mark.slow
def test_quiet_and_verbose(tmp_path, set_file):
    """--quiet: nothing but errors; default: the result on stdout and 'done in' on stderr; --verbose: details."""
    out = str(tmp_path / "p.csv")
    args = ["pattern", "--family", "spiral", "--param", "n_points=100", "--out", out]
    quiet, normal, verbose = run(*args, "--quiet"), run(*args), run(*args, "--verbose")
    assert quiet.returncode == normal.returncode == verbose.returncode == 0
    assert quiet.stdout == "" and quiet.stderr == ""
    assert "100 points (spiral)" in normal.stdout and "dualstage pattern: done in" in normal.stderr
    r = run("run", "--pattern", out, "--controller", "ecg", "--out", str(tmp_path / "r"), "--no-recording", "-v", "--set-file", set_file)
    assert "machining 100 points" in r.stderr and "controller parameters:" in r.stderr  # DEBUG only with -v


@pytest.mark.slow
def test_study_shows_labelled_progress(tmp_path, small_pattern):
    pat = tmp_path / "p.csv"
    write_csv(pat, small_pattern[:100])
    one = ["--set", "study.natural_frequency=[0.1]", "--set", "study.damping=[0.0]", "--set", "study.noise_position=[0.0]"]
    r = run("study", "--pattern", str(pat), "--out-dir", str(tmp_path / "t"), *one)
    assert r.returncode == 0, r.stderr
    lines = [ln for ln in r.stderr.splitlines() if ln.startswith("dualstage study: study ")]
    assert [ln.split(":")[1].split()[1] for ln in lines] == ["1/2", "2/2"]
    assert "omega_n +10%" in lines[0] and "nominal set" in lines[0] and "robust set" in lines[1]
