"""Bad input, end to end: `dualstage run` names the file or key and the allowed range on one line,
exits with status 2 and leaves no run directory behind."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from dualstage import sets
from dualstage.cli import main
from dualstage.config import load_config
from dualstage.patterns import write_csv

LIME = Path(__file__).resolve().parents[1] / "data" / "excellon" / "limesdr-usb-1v4-roundholes.drl"
RESONANT = Path(__file__).resolve().parents[1] / "config" / "examples" / "resonant_stage.yaml"
GOOD = "x,y\n0.10,0.10\n0.11,0.10\n0.12,0.11\n"


def case(tmp_path, name):
    """Build the inputs of one bad case; returns (extra CLI args, expected message fragment)."""
    csv = tmp_path / "p.csv"
    csv.write_text(GOOD)
    files = {
        "csv-missing-column": ("x,z\n0.1,0.1\n", "p.csv: line 1: missing column 'y' (found header 'x,z'; the header must name columns x and y"),
        "csv-semicolons": ("X;Y\n0.1;0.1\n", "p.csv: line 1: missing column 'x' (found header 'X;Y'; the header must name columns x and y, separated by commas)"),
        "csv-not-a-number": ("x,y\n0.1,0.1\n0.1,abc\n", "p.csv: line 3: column y is not a number ('abc'; must be a number of metres)"),
        "csv-nan": ("x,y\nnan,0.1\n", "p.csv: line 2: column x is nan (must be a finite number of metres)"),
        "csv-inf": ("x,y\n0.1,-inf\n", "p.csv: line 2: column y is -inf (must be a finite number of metres)"),
        "csv-empty": ("", "p.csv: empty file (expected a header with columns x,y"),
        "csv-out-of-range": ("x,y\n0.1,0.1\n0.3,0.1\n", "p.csv: line 3: point 1 (x=0.3, y=0.1) is outside the reachable range [0.001, 0.249] m"),
    }
    if name in files:
        content, match = files[name]
        csv.write_text(content)
        return ["--pattern", str(csv)], match
    drills = {
        "drill-malformed": ("hello world\n", "b.drl: line 1: unknown or malformed command 'hello world'"),
        "drill-no-end-code": ("M48\nMETRIC\nT1C0.5\n%\nT1\nX1.0Y1.0\n", "b.drl: line 6: the file ends after 'X1.0Y1.0' without the end-of-program code M30"),
        "drill-cut-mid-number": ("M48\nMETRIC\nT1C0.5\n%\nT1\nX1.0Y1.0\nX2.0Y-0", "b.drl: line 7: coordinate 'X2.0Y-0' is cut mid-number"),
        "drill-unknown-command": ("M48\nMETRIC\nT1C0.5\n%\nT1\nX1.0Y1.0\nQ7\nM30\n", "b.drl: line 7: unknown or malformed command 'Q7'"),
        "drill-unknown-units": ("M48\nT1C0.5\n%\nT1\nX1.0Y1.0\nM30\n", "b.drl: unknown units (the header must say METRIC or INCH"),
        "drill-empty": ("", "b.drl: empty file (expected an Excellon drill file)"),
        "drill-no-holes": ("M48\nMETRIC,TZ\n%\nM30\n", "b.drl: no holes"),
    }
    if name in drills:
        content, match = drills[name]
        (tmp_path / "b.drl").write_text(content)
        return ["--pattern", str(tmp_path / "b.drl")], match
    other = {
        "board-larger-than-range": (["--pattern", str(LIME), "--set", "limits.position=[0.0, 0.08]"], "more than the reachable range 78.0 mm"),
        "delta-not-above-eps": (["--set", "stroke.eps=0.03"], "config key 'stroke.eps': must be < stroke.delta = 0.025 (got 0.03)"),
        "v-max-not-positive": (["--set", "limits.velocity=[-0.1, 0.0]"], "config key 'limits.velocity': must satisfy lower < 0 < upper"),
        "M-below-1": (["--set", "timing.M=0"], "config key 'timing.M': must be >= 1 (got 0)"),
        "Ts-not-positive": (["--set", "timing.Ts=0"], "config key 'timing.Ts': must be > 0 (got 0)"),
        "nbar-below-1": (["--set", "governor.nbar=0"], "config key 'governor.nbar': must be >= 1 (got 0)"),
        "unknown-controller": (["--controller", "pid"], "--controller: unknown controller 'pid' (configured: ecg, mpc"),
        "unknown-config-key": (["--set", "stroke.delt=0.02"], "config key 'stroke': unknown key ('delt' was unexpected; did you mean delta?)"),
        "velocity-noise-on-a-resonant-model": (
            ["--config", str(RESONANT), "--set", "simulation.noise.velocity=0.0001"],
            "config key 'simulation.noise.velocity': must be 0 with a slow-stage model other than second_order",
        ),
        "missing-pattern-file": (["--pattern", str(tmp_path / "nope.csv")], "nope.csv: no such pattern file"),
        "unknown-pattern-type": (["--pattern", str(tmp_path / "board.gbr")], "board.gbr: unknown pattern file type '.gbr'"),
    }
    if name == "unknown-pattern-type":
        (tmp_path / "board.gbr").write_text("G04*")
    if name in other:
        args, match = other[name]
        return (["--pattern", str(csv)] if "--pattern" not in args else []) + args, match
    if name == "stale-set-artifact":
        stale = load_config(overrides={"limits.acceleration": [-5.0, 5.0]})
        sets.save(sets.admissible_set(stale, nbar=2), tmp_path / "s.npz")
        return ["--pattern", str(csv), "--set", "governor.nbar=2", "--set-file", str(tmp_path / "s.npz")], "s.npz: built from other parameters (limits differ); rebuild it"
    if name == "set-of-the-other-axis-model":  # an artifact of a model neither axis has
        other = load_config(str(RESONANT), overrides={"governor.nbar": 2})
        sets.save(sets.admissible_set(other, nbar=2, axis=1), tmp_path / "s.npz")
        return ["--pattern", str(csv), "--set", "governor.nbar=2", "--set-file", str(tmp_path / "s.npz")], "s.npz: built from other parameters (plant.slow differ); rebuild it"
    if name == "not-a-set-artifact":
        (tmp_path / "s.npz").write_text("not numpy")
        return ["--pattern", str(csv), "--set-file", str(tmp_path / "s.npz")], "s.npz: not a set artifact"
    if name == "unwritable-output":
        (tmp_path / "blocker").write_text("a file, not a folder")
        return ["--pattern", str(csv), "--out", str(tmp_path / "blocker" / "run")], "cannot create output folder"
    if name == "config-not-yaml":
        (tmp_path / "c.yaml").write_text("timing: [unclosed\n")
        return ["--pattern", str(csv), "--config", str(tmp_path / "c.yaml")], "c.yaml: line 2 not valid YAML"
    raise KeyError(name)


CASES = [
    "csv-missing-column", "csv-not-a-number", "csv-nan", "csv-inf", "csv-empty", "csv-out-of-range",
    "drill-malformed", "drill-unknown-units", "drill-empty", "drill-no-holes", "board-larger-than-range",
    "delta-not-above-eps", "v-max-not-positive", "M-below-1", "Ts-not-positive", "nbar-below-1",
    "unknown-controller", "unknown-config-key", "missing-pattern-file", "unknown-pattern-type",
    "stale-set-artifact", "not-a-set-artifact", "unwritable-output", "config-not-yaml",
    "velocity-noise-on-a-resonant-model", "set-of-the-other-axis-model",
]  # fmt: skip


@pytest.mark.parametrize("name", CASES)
def test_bad_input(tmp_path, capsys, name):
    args, match = case(tmp_path, name)
    out = tmp_path / "runs" / "p" / "ecg"
    if "--out" not in args:
        args += ["--out", str(out)]
    if "--controller" not in args:
        args += ["--controller", "ecg"]
    status = main(["run", "--no-recording", *args])
    err = capsys.readouterr().err.strip()
    assert status == 2
    assert len(err.splitlines()) == 1, err
    assert match in err
    assert not out.exists() and not (tmp_path / "runs").exists()


def test_at_least_fifteen_distinct_cases():
    assert len(set(CASES)) >= 15


@pytest.mark.slow
def test_good_input_runs(tmp_path, capsys):
    """The same command with good input succeeds (so the cases above fail for their own reason)."""
    csv = tmp_path / "p.csv"
    write_csv(csv, np.array([[0.10, 0.10], [0.11, 0.10], [0.12, 0.11]]))
    assert main(["run", "--no-recording", "--pattern", str(csv), "--controller", "ecg", "--out", str(tmp_path / "r")]) == 0
    assert (tmp_path / "r" / "run.json").exists()
