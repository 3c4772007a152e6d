"""The Snakemake workflow on a tiny configuration, in a scratch copy of the project."""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

ROOT = Path(__file__).resolve().parents[1]
SNAKEMAKE = str(Path(sys.executable).with_name("snakemake"))

TINY = {
    "patterns": {
        "paper_like": {"n_points": 300, "path_length": 0.3},
        "pcb": {"n_components": 8},
        "spiral": {"n_points": 200},
        "raster": {"rows": 3, "columns": 40},
    }
}


def snakemake(cwd, *args):
    return subprocess.run([SNAKEMAKE, *args], cwd=cwd, capture_output=True, text=True)


@pytest.fixture(scope="module")
def project(tmp_path_factory):
    d = tmp_path_factory.mktemp("project")
    shutil.copy(ROOT / "Snakefile", d)
    shutil.copytree(ROOT / "workflow", d / "workflow")  # links resolved: the copy stands alone
    shutil.copytree(ROOT / "config", d / "config")
    (d / "tiny.yaml").write_text(yaml.safe_dump(TINY))
    r = snakemake(d, "-j2", "--configfile", "tiny.yaml")
    assert r.returncode == 0, r.stderr[-3000:]
    return d


def test_outputs(project):
    for name in TINY["patterns"]:
        assert (project / "results" / "patterns" / f"{name}.csv").exists()
        assert (project / "results" / "references" / f"{name}.csv").exists()
        assert (project / "results" / "logs" / "pattern" / f"{name}.log").exists()
    assert (project / "results" / "sets" / "nbar40.npz").exists()
    for name in TINY["patterns"]:
        assert (project / "results" / "runs" / name / "ecg" / "run.json").exists()
    figures = ["fig1_pattern", "fig2_targets", "fig4_reference_x", "fig5_reference_y", "set_slices"]
    figures += ["fig6_response", "fig7_stroke_x", "fig8_stroke_y", "fig9_velocity_acceleration", "fig10_machined"]
    for fig in figures:
        png = project / "results" / "figures" / f"{fig}.png"
        assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    table = (project / "results" / "tables" / "reference.csv").read_text().splitlines()
    assert len(table) == 1 + 2 * len(TINY["patterns"])
    comparison = (project / "results" / "tables" / "comparison.csv").read_text().splitlines()
    assert len(comparison) == 1 + len(TINY["patterns"])


def test_nothing_to_redo(project):
    r = snakemake(project, "-n", "--configfile", "tiny.yaml")
    assert r.returncode == 0 and "Nothing to be done" in r.stdout + r.stderr


def test_a_change_reruns_only_what_depends_on_it(project):
    r = snakemake(project, "-n", "--configfile", "tiny.yaml", "--config", "stroke={delta: 0.02}")
    out = r.stdout + r.stderr
    assert r.returncode == 0
    assert "rule reference:" in out and "rule pattern:" not in out and "rule admissible_set:" not in out
    r = snakemake(project, "-n", "--configfile", "tiny.yaml", "--config", "governor={nbar: 5}")
    out = r.stdout + r.stderr
    assert "rule admissible_set:" in out and "rule reference:" not in out


def test_bad_value_fails_at_parse_time_naming_the_key(project):
    r = snakemake(project, "-n", "--configfile", "tiny.yaml", "--config", "governor={nbar: 0}")
    assert r.returncode != 0
    assert "config key 'governor.nbar': must be >= 1" in r.stdout + r.stderr
