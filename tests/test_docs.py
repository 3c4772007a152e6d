"""What a newcomer reads: the configuration table, the licence, the README's commands and links."""

from __future__ import annotations

import subprocess
import sys
import tomllib
from pathlib import Path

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

