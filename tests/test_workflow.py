"""The Snakemake workflow on a tiny configuration, in a scratch copy of the project."""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from dualstage.config import load_config

pytestmark = [pytest.mark.slow, pytest.mark.xdist_group("workflow")]  # a tiny pipeline end to end, once: one xdist worker

ROOT = Path(__file__).resolve().parents[1]
SNAKEMAKE = str(Path(sys.executable).with_name("snakemake"))

TINY = {
    "patterns": {"paper_like": {"n_points": 300, "path_length": 0.3}, "pcb": {"n_components": 8}},
    "select": {"patterns": ["paper_like", "pcb"]},
}
EXAMPLES = ("baselines/next_point.py", "my.yaml", "baselines/hold.smk", "baselines/hold_run.py", "my-rule.yaml")
CONFIGS = ("tiny.yaml", "my.yaml", "my-rule.yaml")


def readme_example(name):
    """The code block that follows `<!-- example: NAME -->` in README.md or a page of docs/, verbatim."""
    marker = f"<!-- example: {name} -->"
    text = next(t for t in (p.read_text() for p in [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]) if marker in t)
    after = text.split(marker, 1)[1]
    block = after.split("```", 2)[1]
    return block.split("\n", 1)[1]  # drop the language tag


def snakemake(cwd, *args):
    return subprocess.run([SNAKEMAKE, *args], cwd=cwd, capture_output=True, text=True)


@pytest.fixture(scope="module")
def project(tmp_path_factory):
    d = tmp_path_factory.mktemp("project")
    shutil.copy(ROOT / "Snakefile", d)
    shutil.copytree(ROOT / "workflow", d / "workflow")  # links resolved: the copy stands alone
    shutil.copytree(ROOT / "config", d / "config")
    (d / "tiny.yaml").write_text(yaml.safe_dump(TINY))
    for name in EXAMPLES:  # README "Add a baseline", both ways, exactly as written there
        (d / name).parent.mkdir(parents=True, exist_ok=True)
        (d / name).write_text(readme_example(name))
    r = snakemake(d, "-j2", "--configfile", *CONFIGS)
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
    figures = [f"{f}_paper_like" for f in ("fig1_pattern", "fig2_targets", "fig4_reference_x", "fig5_reference_y")]
    figures += [f"{f}_paper_like_ecg" for f in ("fig6_response", "fig7_stroke_x", "fig8_stroke_y", "fig9_velocity_acceleration", "fig10_machined")]
    figures += ["set_slices"]
    for fig in figures:
        png = project / "results" / "figures" / f"{fig}.png"
        assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    table = (project / "results" / "tables" / "reference.csv").read_text().splitlines()
    assert len(table) == 1 + 2 * len(TINY["patterns"])
    import pandas as pd

    comparison = pd.read_csv(project / "results" / "tables" / "comparison.csv")
    controllers = set(yaml.safe_load((ROOT / "config" / "config.yaml").read_text())["controllers"]) | {"next_point", "hold"}
    assert set(comparison.controller) == controllers
    assert len(comparison) == len(controllers) * len(TINY["patterns"])
    ecg = comparison[comparison.controller == "ecg"]
    assert ecg.complete.all() and (ecg.velocity_excess_tf == 0).all() and (ecg.acceleration_excess_tf == 0).all()
    assert (project / "results" / "recordings" / "compare.rrd").exists()


def test_readme_baselines_appear_in_the_comparison(project):
    """Both ways of adding a baseline produce run directories the comparison reads."""
    for pattern in TINY["patterns"]:
        for name in ("next_point", "hold"):
            assert (project / "results" / "runs" / pattern / name / "run.json").exists()


def test_nothing_to_redo(project):
    r = snakemake(project, "-n", "--configfile", *CONFIGS)
    assert r.returncode == 0 and "Nothing to be done" in r.stdout + r.stderr


def test_a_change_reruns_only_what_depends_on_it(project):
    r = snakemake(project, "-n", "--configfile", *CONFIGS, "--config", "stroke={delta: 0.02}")
    out = r.stdout + r.stderr
    assert r.returncode == 0
    assert "rule reference:" in out and "rule pattern:" not in out and "rule admissible_set:" not in out
    r = snakemake(project, "-n", "--configfile", *CONFIGS, "--config", "governor={nbar: 5}")
    out = r.stdout + r.stderr
    assert "rule admissible_set:" in out and "rule reference:" not in out


def test_bad_value_fails_at_parse_time_naming_the_key(project):
    r = snakemake(project, "-n", "--configfile", "tiny.yaml", "--config", "governor={nbar: 0}")
    assert r.returncode != 0
    assert "config key 'governor.nbar': must be >= 1" in r.stdout + r.stderr


def _tree(root):
    """Every file under ``root`` (outside .snakemake/) with its size and modification time."""
    return {p.relative_to(root): (p.stat().st_size, p.stat().st_mtime_ns) for p in root.rglob("*")
            if p.is_file() and ".snakemake" not in p.parts}  # fmt: skip


def test_a_dry_run_writes_nothing(project):
    before = _tree(project)
    for args in (["-n", "--config", "stroke={delta: 0.02}"], ["--list-rules"], ["--lint"]):
        snakemake(project, *args, "--configfile", *CONFIGS)
    assert _tree(project) == before


def test_the_commands_in_file_headers_work(project):
    """Every `snakemake ... --config ...` shown in the Snakefile's and the configuration's header parses (dry run)."""
    import shlex

    shown = []
    for name in ("Snakefile", "config/config.yaml"):
        for line in (ROOT / name).read_text().splitlines():
            if line.startswith("#") and "snakemake" in line and "--config" in line:
                command = line.split("`")[1] if "`" in line else line.lstrip("# ").split("  ")[0]
                shown.append(shlex.split(command))
    assert len(shown) >= 2
    for argv in shown:
        assert argv[0] == "snakemake"
        r = snakemake(project, *argv[1:], "-n", "--configfile", *CONFIGS)
        assert r.returncode == 0, f"{' '.join(argv)}: {r.stderr[-1500:]}"


def test_lint_is_clean_but_for_conda(project):
    """`snakemake --lint`: nothing but the advice to use conda environments (the pinned venv is used instead,
    docs/workflow.md says why)."""
    r = snakemake(project, "--lint", "--configfile", *CONFIGS)
    lints = {line.strip() for line in r.stdout.splitlines() + r.stderr.splitlines() if line.strip().startswith("* ")}
    assert lints == {"* Specify a conda environment or container for each rule.:"}, lints


def test_every_rule_explains_itself(project):
    r = snakemake(project, "--list-rules", "--configfile", *CONFIGS)
    rules = [line for line in r.stdout.splitlines() if line.strip()]
    assert len(rules) >= 12  # the built-in rules and the README's user rule
    assert all(line.endswith(")") and " (" in line for line in rules), rules


def test_a_user_rule_reruns_when_its_config_changes(project):
    r = snakemake(project, "-n", "--configfile", *CONFIGS, "--config", "stroke={delta: 0.02}")
    assert "rule hold_baseline:" in r.stdout + r.stderr


def test_the_report_holds_every_figure_and_table(project, tmp_path):
    """`snakemake --report`: every figure and table of results/, with its caption; rendered by headless Chromium."""
    import zipfile

    report = tmp_path / "report.zip"
    r = snakemake(project, "--report", str(report), "--configfile", *CONFIGS)
    assert r.returncode == 0, r.stderr[-2000:]
    names = {Path(n).name for n in zipfile.ZipFile(report).namelist()}
    results = project / "results"
    expected = {p.name for p in (results / "figures").glob("*.png")} | {p.name for p in (results / "tables").iterdir()}
    assert len(expected) >= 15 and expected <= names, expected - names
    zipfile.ZipFile(report).extractall(tmp_path)
    html = next(tmp_path.rglob("report.html"))
    assert "Fig. 10 of the paper" in html.read_text()  # captions are in
    chromium = shutil.which("chromium") or shutil.which("chromium-browser")
    if chromium is None:
        pytest.skip("chromium is not installed (.ci/run installs it)")
    dom = subprocess.run(
        [chromium, "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
         "--disable-background-networking", "--disable-component-update", "--disable-sync",
         f"--user-data-dir={tmp_path / 'profile'}", "--virtual-time-budget=10000", "--dump-dom", html.as_uri()],
        capture_output=True, text=True, timeout=120,
    ).stdout  # fmt: skip
    import re

    shown = re.sub(r"<script.*?</script>", "", dom, flags=re.S)  # what the page rendered, not its data
    for category in ("Paper figures", "Tables", "Comparison", "Model mismatch", "Admissible set"):
        assert category in shown, f"the rendered report has no {category!r} section"


def test_set_artifacts_are_per_axis_only_when_the_axes_differ():
    """One shared file per horizon for the default (unchanged pipeline); one per axis for the resonant example."""
    from dualstage import workflow

    assert workflow.set_files(load_config(), "ecg") == ["results/sets/nbar40.npz"]
    resonant = load_config("config/examples/resonant_stage.yaml")
    assert workflow.set_files(resonant, "ecg") == ["results/sets/nbar40_x.npz", "results/sets/nbar40_y.npz"]
    assert workflow.set_files(resonant, "mpc") == ["results/sets/nbar0_x.npz", "results/sets/nbar0_y.npz"]
