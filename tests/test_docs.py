"""What a newcomer reads: the configuration table, the licence, the README's commands and links."""

from __future__ import annotations

import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def test_config_table_is_current_and_complete():
    r = subprocess.run([sys.executable, str(ROOT / "scripts" / "config_table.py"), "--check"], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    import yaml

    def keys(node, prefix=""):
        for k, v in node.items():
            yield prefix + k
            if isinstance(v, dict):
                yield from keys(v, prefix + k + ".")

    table = (ROOT / "config" / "README.md").read_text()
    for key in keys(yaml.safe_load((ROOT / "config" / "config.yaml").read_text())):
        parts = key.split(".")  # a key written inline ({a: 1, b: 2}) is a row of its parent
        assert any(f"| `{'.'.join(parts[:n])}` |" in table for n in range(len(parts), 0, -1)), key


def test_licence_matches_pyproject():
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    assert project["license"] == "MIT" and project["license-files"] == ["LICENSE"]
    assert (ROOT / "LICENSE").read_text().startswith("MIT License")


def test_readme_links_exist_and_stay_in_the_repository():
    import re

    text = (ROOT / "README.md").read_text()
    links = re.findall(r"\]\(([^)#]+)\)", text)
    assert len(links) >= 10
    for link in links:
        assert not link.startswith(("/", "..", "http")), link  # nothing outside the clone
        assert (ROOT / link).exists(), link


def test_readme_commands_are_installed():
    """Each command of the README's shell blocks is a script of the clone or a tool the set-up installs."""
    import re

    text = (ROOT / "README.md").read_text()
    blocks = re.findall(r"```sh\n(.*?)```", text, flags=re.S)
    commands = [line.split("#")[0].split() for block in blocks for line in block.splitlines() if line.strip()]
    assert len(commands) >= 4
    bin_dir = Path(sys.executable).parent
    for words in commands:
        if words[0] in ("sh", "."):
            assert (ROOT / words[1]).exists() or words[1] == ".venv/bin/activate", words
        else:
            assert (bin_dir / words[0]).exists(), f"{words[0]} is not in the environment"


@pytest.mark.slow
def test_the_site_builds_strictly(tmp_path):
    """`mkdocs build --strict`: every page of docs/ in the site, no broken link."""
    import os
    import shutil

    mkdocs = shutil.which("mkdocs", path=str(Path(sys.executable).parent))
    assert mkdocs, "mkdocs is not installed (the docs extra)"
    r = subprocess.run([mkdocs, "build", "--strict", "--site-dir", str(tmp_path / "site")], cwd=ROOT,
                       capture_output=True, text=True, env={**os.environ, "NO_MKDOCS_2_WARNING": "1"})  # fmt: skip
    assert r.returncode == 0, r.stderr[-2000:]
    for page in (ROOT / "docs").glob("*.md"):
        built = tmp_path / "site" / ("index.html" if page.stem == "index" else f"{page.stem}/index.html")
        assert built.exists(), page.name
