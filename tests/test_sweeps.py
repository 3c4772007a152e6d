"""Sweeps: expansion, validation of every point, seeded samples, shared sets, the table; the workflow end to end."""

from __future__ import annotations

import os
import re
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pandas as pd
import pytest
import yaml

from dualstage import sweeps
from dualstage.config import load_config
from dualstage.errors import ConfigError

ROOT = Path(__file__).resolve().parents[1]


def with_sweep(**spec):
    return load_config({"sweeps": {"s": {"patterns": ["paper_like"], "controllers": ["ecg"], **spec}}})


def test_grid_is_the_cartesian_product_in_order():
    cfg = with_sweep(grid={"stroke.delta": [0.02, 0.03], "governor.nbar": [10, 20, 40]})
    e = sweeps.expand(cfg, "s")
    assert [dict(p.values) for p in e.points] == [
        {"stroke.delta": d, "governor.nbar": n} for d in (0.02, 0.03) for n in (10, 20, 40)
    ]
    assert [p.cfg.stroke.delta for p in e.points] == [0.02] * 3 + [0.03] * 3
    assert [p.cfg.governor.nbar for p in e.points] == [10, 20, 40] * 2
    assert len({p.id for p in e.points}) == 6 and len(e.runs) == 6
    assert e.sweep.keys == ("stroke.delta", "governor.nbar")


def test_point_names_do_not_depend_on_the_other_points():
    small = sweeps.expand(with_sweep(grid={"stroke.delta": [0.02, 0.03]}), "s")
    large = sweeps.expand(with_sweep(grid={"stroke.delta": [0.015, 0.02, 0.03]}), "s")
    assert {p.id for p in small.points} < {p.id for p in large.points}


def test_sets_are_shared_by_signature():
    delta = sweeps.expand(load_config({"sweeps": {"d": {"patterns": ["paper_like", "pcb"], "controllers": ["ecg", "mpc"],
                                                         "grid": {"stroke.delta": [0.01, 0.02, 0.03, 0.04]}}}}), "d")  # fmt: skip
    assert len(delta.runs) == 16
    assert sorted(delta.sets().values()) == [0, 40]  # ECG's nbar = 40 and the MPC's terminal set
    nbar = sweeps.expand(with_sweep(grid={"governor.nbar": [5, 10, 20]}), "s")
    assert sorted(nbar.sets().values()) == [5, 10, 20]
    servo = sweeps.expand(with_sweep(grid={"plant.slow.natural_frequency_hz": [2.0, 4.0]}), "s")
    assert len(servo.sets()) == 2 and len(servo.patterns()) == 1  # the set depends on the plant; the pattern does not
    margin = sweeps.expand(with_sweep(grid={"sets.steady_state_margin": [0.001, 0.002]}), "s")
    assert len(margin.patterns()) == 2  # patterns keep clear of the stage's range by the margin


def test_a_bad_point_fails_the_sweep_naming_sweep_key_and_value():
    cfg = with_sweep(grid={"stroke.delta": [0.02, 0.0004]})
    with pytest.raises(ConfigError) as err:
        sweeps.expand(cfg, "s")
    message = str(err.value)
    assert "\n" not in message
    assert message.startswith("sweep 's', point stroke.delta=0.0004: config key 'stroke.eps'")


def test_a_mistyped_key_or_value_is_named():
    with pytest.raises(ConfigError, match=r"sweep 's', point stroke.delt=0.02: config key 'stroke': unknown key .*delta"):
        sweeps.expand(with_sweep(grid={"stroke.delt": [0.02]}), "s")
    with pytest.raises(ConfigError, match=r"point governor.nbar=0: config key 'governor.nbar': must be >= 1"):
        sweeps.expand(with_sweep(grid={"governor.nbar": [10, 0]}), "s")


@pytest.mark.parametrize(
    ("spec", "problem"),
    [
        ({"grid": {"stroke.delta": [0.02]}, "samples": {"n": 2, "seed": 0, "ranges": {"stroke.delta": [0.01, 0.02]}}}, "either grid or samples"),
        ({}, "either grid or samples"),
        ({"grid": {"sweeps.x": [1]}}, "cannot sweep 'sweeps.x'"),
        ({"samples": {"n": 2, "seed": 0, "ranges": {"stroke.delta": [0.03, 0.02]}}}, "lower < upper"),
        ({"grid": {"stroke.delta": [0.02, 0.02]}}, "config key 'sweeps.s.grid.stroke.delta'"),
    ],
)
def test_malformed_sweeps_are_refused(spec, problem):
    with pytest.raises(ConfigError, match=re.escape(problem)):
        with_sweep(**spec)


def test_unknown_controller_is_refused_with_a_suggestion():
    with pytest.raises(ConfigError, match=r"config key 'sweeps.s.controllers': unknown name 'ecgg'.*did you mean ecg\?"):
        load_config({"sweeps": {"s": {"patterns": ["paper_like"], "controllers": ["ecgg"], "grid": {"stroke.delta": [0.02]}}}})


def sampled(method, seed, n=8):
    ranges = {"stroke.delta": [0.01, 0.04], "governor.nbar": [5, 80]}
    return sweeps.expand(with_sweep(samples={"n": n, "seed": seed, "method": method, "ranges": ranges}), "s")


@pytest.mark.parametrize("method", sweeps.METHODS)
def test_samples_are_reproducible_by_seed(method):
    a, b, c = sampled(method, 1), sampled(method, 1), sampled(method, 2)
    assert [dict(p.values) for p in a.points] == [dict(p.values) for p in b.points]
    assert [dict(p.values) for p in a.points] != [dict(p.values) for p in c.points]
    for p in a.points:
        assert 0.01 <= p.values["stroke.delta"] < 0.04
        assert isinstance(p.values["governor.nbar"], int) and 5 <= p.values["governor.nbar"] <= 80  # nbar is an integer key
        assert p.cfg.governor.nbar == p.values["governor.nbar"]


def test_latin_hypercube_has_one_point_in_each_stratum():
    n = 8
    deltas = np.array([p.values["stroke.delta"] for p in sampled("lhs", 3, n).points])
    strata = np.floor((deltas - 0.01) / 0.03 * n).astype(int)
    assert sorted(strata) == list(range(n))


def test_point_configuration_round_trips(tmp_path):
    e = sweeps.expand(with_sweep(grid={"stroke.delta": [1.5e-2], "sets.steady_state_margin": [2.5e-3]}), "s")
    from dualstage.cli import main

    out = tmp_path / "point.yaml"
    assert main(["sweep-point", "--point", sweeps.point_json(e.points[0].values), "--out", str(out), "-q"]) == 0
    written = load_config(out)
    assert written.stroke.delta == 0.015 and written.sets.steady_state_margin == 2.5e-3
    assert "sweeps" not in yaml.safe_load(out.read_text()) or not yaml.safe_load(out.read_text())["sweeps"]


def test_row_has_exactly_the_issue_columns():
    e = sweeps.expand(with_sweep(grid={"stroke.delta": [0.02]}), "s")
    spec = e.runs[0]
    metrics = {
        "machining_time_s": 3.0, "complete": True, "n_machined": 10, "lower_bound_s": 2.0, "lower_bound_stops_s": 2.5,
        "lower_bound_tightest_s": 2.5, "time_over_bound": 1.5, "time_over_stops_bound": 1.2, "time_over_tightest_bound": 1.2, "machining": "greedy", "stroke_violations": 0,
        "max_excess_tf": {"pos": -1.0, "vel": 2e-3, "acc": -0.5}, "max_stroke_m": 0.02, "path_length_m": {"x": 1.0, "y": 1.0},
        "controller_time_median_s": 1e-4, "controller_time_p99_s": 2e-3, "fallbacks": 1,
    }  # fmt: skip
    info = {"pattern_name": "paper_like", "controller": "ecg", "n_points": 10, "metrics": metrics, "config": spec.point.cfg.to_dict(), "Ts": 0.0356, "M": 500}
    run = SimpleNamespace(info=info, metrics=metrics)
    sig = spec.sets[0].signature
    r = sweeps.row(run, spec, e.sweep.keys, {sig: {"rows": 123, "seconds": 4.5}})
    assert list(r) == ["stroke.delta", *sweeps.COLUMNS]
    assert r["stroke.delta"] == 0.02 and r["n_points"] == 10 and r["set_rows"] == 123 and r["set_s"] == 4.5
    assert r["velocity_excess_tf"] == 2e-3 and r["acceleration_excess_tf"] == 0.0  # no excess is 0, not negative
    assert r["controller_median_ms"] == pytest.approx(0.1) and r["controller_p99_ms"] == pytest.approx(2.0)
    assert r["run_dir"] == f"results/sweeps/s/runs/{spec.point.id}/paper_like/ecg"


# -- the workflow, end to end ----------------------------------------------------------------

SNAKEMAKE = str(Path(sys.executable).with_name("snakemake"))
TINY = {
    "patterns": {"paper_like": {"n_points": 60, "path_length": 0.1}},
    "sweeps": {"tiny": {"patterns": ["paper_like"], "controllers": ["ecg"], "grid": {"stroke.delta": [0.02, 0.03], "governor.nbar": [5, 10]}}},
}
TARGET = "results/sweeps/tiny/table.csv"


def jobs(output: str) -> dict[str, int]:
    """The job counts of Snakemake's summary table."""
    stats = output.split("Job stats:", 1)[1]
    return {m[1]: int(m[2]) for m in re.finditer(r"^(\w+)\s+(\d+)$", stats, re.M) if m[1] != "total"}


def finished(runs: Path) -> int:
    """Run directories in place (not the temporary ``.name.*.part`` folder of one being written)."""
    return sum(not f.parent.name.startswith(".") for f in runs.glob("*/*/*/run.json"))


def snakemake(cwd, *args, configfile="tiny.yaml", **kw):
    return subprocess.run([SNAKEMAKE, *args, "--configfile", configfile], cwd=cwd, capture_output=True, text=True, **kw)


@pytest.fixture(scope="module")
def project(tmp_path_factory):
    d = tmp_path_factory.mktemp("sweep")
    shutil.copy(ROOT / "Snakefile", d)
    shutil.copytree(ROOT / "workflow", d / "workflow")
    shutil.copytree(ROOT / "config", d / "config")
    (d / "tiny.yaml").write_text(yaml.safe_dump(TINY, sort_keys=False))  # the swept keys in their order
    return d


def hear_ctrl_c():
    """SIGINT as a terminal gives it: a test run in the background (``cmd &``, as CI may be) inherits it ignored."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)


@pytest.mark.slow
def test_sweep_end_to_end_and_restart(project):
    dry = snakemake(project, "-n", TARGET)
    assert dry.returncode == 0, dry.stderr[-2000:]
    assert jobs(dry.stdout) == {"sweep_point": 4, "sweep_artifact_config": 3, "sweep_pattern": 1, "sweep_set": 2, "sweep_run": 4,
                                "sweep_table": 1}  # fmt: skip
    # interrupted after the first run Snakemake has recorded as finished, as by Ctrl-C (a run directory in
    # place but not yet recorded is Snakemake's to rerun: it cannot know the job ended)
    log = project / "interrupted.log"
    with open(log, "w") as out:
        proc = subprocess.Popen([SNAKEMAKE, "-j1", TARGET, "--configfile", "tiny.yaml"], cwd=project, stdout=out,
                                stderr=subprocess.STDOUT, start_new_session=True, preexec_fn=hear_ctrl_c,
                                env={**os.environ, "PYTHONUNBUFFERED": "1"})  # its log as it happens, not at exit  # fmt: skip
    runs = project / "results" / "sweeps" / "tiny" / "runs"
    deadline = time.monotonic() + 240
    while "(Rule: sweep_run)" not in log.read_text() and time.monotonic() < deadline and proc.poll() is None:
        time.sleep(0.2)
    os.killpg(proc.pid, signal.SIGINT)
    proc.wait(timeout=600)  # it stops the running job first (a busy machine: slow)
    done = finished(runs)
    assert 1 <= done < 4
    assert not list(runs.rglob("*.part"))  # the run being written when interrupted left nothing behind
    # Snakemake marks the job it stopped as incomplete and asks for --rerun-incomplete before going on
    again = snakemake(project, "-n", "--rerun-incomplete", TARGET)
    assert again.returncode == 0, again.stderr[-2000:]
    assert jobs(again.stdout).get("sweep_run") == 4 - done  # only what is missing
    points = project / "results" / "sweeps" / "tiny" / "points"
    assert jobs(again.stdout).get("sweep_point", 0) == 4 - len(list(points.glob("*.yaml")))  # only those not yet written
    full = snakemake(project, "-j2", "--rerun-incomplete", TARGET)
    assert full.returncode == 0, full.stderr[-3000:]

    import pandas as pd

    table = pd.read_csv(project / TARGET)
    assert list(table.columns) == ["stroke.delta", "governor.nbar", *sweeps.COLUMNS]
    assert len(table) == 4 and table.complete.all()
    assert sorted(zip(table["stroke.delta"], table["governor.nbar"])) == [(0.02, 5), (0.02, 10), (0.03, 5), (0.03, 10)]
    assert (table.velocity_excess_tf == 0).all() and (table.acceleration_excess_tf == 0).all()
    assert (table.machining_time_s >= table.lower_bound_s).all()
    assert table.groupby("governor.nbar").set_rows.nunique().eq(1).all()  # one set per nbar, shared over delta
    parquet = pd.read_parquet(project / "results/sweeps/tiny/table.parquet")
    assert list(parquet.columns) == list(table.columns) and np.allclose(parquet.machining_time_s, table.machining_time_s)
    assert (project / "results/sweeps/tiny/figure.png").read_bytes()[:4] == b"\x89PNG"
    assert (project / "results/sweeps/tiny/recording.rrd").stat().st_size > 0
    nothing = snakemake(project, "-n", TARGET)
    assert "Nothing to be done" in nothing.stdout + nothing.stderr
    # a value added in front of a grid: only its runs (the shared set and pattern are not rebuilt, though
    # another point now comes first)
    grown = {**TINY, "sweeps": {"tiny": {**TINY["sweeps"]["tiny"], "grid": {"stroke.delta": [0.015, 0.02, 0.03], "governor.nbar": [5, 10]}}}}
    (project / "grown.yaml").write_text(yaml.safe_dump(grown, sort_keys=False))
    more = snakemake(project, "-n", TARGET, configfile="grown.yaml")
    assert more.returncode == 0, more.stderr[-2000:]
    assert jobs(more.stdout) == {"sweep_point": 2, "sweep_run": 2, "sweep_table": 1}


def test_the_documented_sweep_is_valid_and_the_size_it_says():
    text = (ROOT / "docs" / "sweeps.md").read_text()
    block = text.split("<!-- example: my-sweep.yaml (tests/test_sweeps.py checks it) -->", 1)[1].split("```", 2)[1].split("\n", 1)[1]
    e = sweeps.expand(load_config(yaml.safe_load(block)), "my_sweep")
    assert (len(e.points), len(e.runs)) == (12, 48)
    assert len(e.sets()) == 4  # ECG's three horizons and the MPC's terminal set, shared over delta


def test_finished_keeps_only_the_runs_in_place(tmp_path, monkeypatch):
    e = sweeps.expand(with_sweep(grid={"stroke.delta": [0.02, 0.03]}), "s")
    monkeypatch.chdir(tmp_path)
    done = e.runs[1].path
    done.mkdir(parents=True)
    (done / "run.json").write_text("{}")
    (tmp_path / e.runs[0].path.parent / f".{e.runs[0].path.name}.x.part").mkdir(parents=True)  # being written
    part = sweeps.finished(e)
    assert part.runs == (e.runs[1],) and part.points == (e.points[1],)


@pytest.mark.parametrize("path", sorted((ROOT / "config" / "sweeps").glob("*.yaml")), ids=lambda p: p.stem)
def test_every_shipped_sweep_point_admits_its_steady_states(path):
    """Each point of a shipped sweep passes the set's first check, V' inside the Y imposed at the T_p instants
    (sets.bounds_at_instants): with the hull, the horizon sweep's N = 1 points need the wider margin its grid sets."""
    from dualstage import sets

    cfg = load_config(path)
    for name in cfg.sweeps:
        for point in sweeps.expand(cfg, name).points:
            lo, hi = sets.bounds_at_instants(point.cfg)
            assert lo[0] < point.cfg.reference_range[0] and point.cfg.reference_range[1] < hi[0], point.values


def test_a_point_whose_set_cannot_be_built_stops_the_expansion():
    """With the hull at N = 1 (T_p = T_s) the position's chord margin a T_p^2 / 8 = 1.6 mm exceeds the default
    1 mm steady-state margin: the sweep fails when it is expanded, naming the point and the key, not at its set's build."""
    cfg = with_sweep(grid={"timing.N": [5, 1]})
    with pytest.raises(ConfigError, match=r"sweep 's', point timing\.N=1: config key 'sets\.steady_state_margin': must exceed"):
        sweeps.expand(cfg, "s")
    sweeps.expand(with_sweep(grid={"timing.N": [5, 1], "sets.steady_state_margin": [0.002]}), "s")  # the remedy it names


def test_figure_draws_no_axis_for_a_key_with_one_value(tmp_path):
    """A key the grid holds at one value is named in the title, not drawn as a degenerate column of panels."""
    import matplotlib.image

    def rows(grid):
        sweep = sweeps.expand(with_sweep(grid=grid), "s").sweep
        values = sweeps.point_values(sweep, {})
        df = pd.DataFrame([{**v, "pattern": "paper_like", "controller": "ecg", "n_machined": 4, "n_points": 4, "complete": True,
                            "machining_time_s": 30.0 + i, "lower_bound_s": 10.0, "controller_median_ms": 0.2,
                            "controller_p99_ms": 0.5, "set_s": 1.0} for i, v in enumerate(values)])  # fmt: skip
        return matplotlib.image.imread(sweeps.figure(df, sweep, tmp_path / f"{len(grid)}.png")).shape[1]

    one = rows({"stroke.delta": [0.02, 0.03]})
    assert rows({"stroke.delta": [0.02, 0.03], "governor.nbar": [40]}) == one
    assert rows({"stroke.delta": [0.02, 0.03], "governor.nbar": [20, 40]}) == 2 * one
