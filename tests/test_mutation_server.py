"""The mutation runs' fork server (scripts/mutation_server.py): each command sees the source on disk, a
failing test fails the command, and a client that goes away takes its child with it."""

from __future__ import annotations

import json
import os
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "scripts"))
import mutation  # noqa: E402

pytestmark = pytest.mark.slow  # a fork server and pytest runs in subprocesses: the mutation tooling, not the quick loop
START_S = 120  # the server's one pytest run of a two-line test, on a loaded machine


@pytest.fixture
def served(tmp_path, monkeypatch):
    """A server for a tiny project in tmp_path: ``stage.py`` (the code under test) and its test."""
    (tmp_path / "stage.py").write_text("GAIN = 1\n")
    (tmp_path / "test_stage.py").write_text("import stage\n\n\ndef test_gain():\n    assert stage.GAIN == 1\n")
    path = tmp_path / "s.sock"
    env = {**os.environ, "PYTHONPATH": str(tmp_path)}
    args = ["-q", "-p", "no:cacheprovider", "-p", "no:randomly", str(tmp_path / "test_stage.py")]
    server = subprocess.Popen([sys.executable, ROOT / "scripts" / "mutation_server.py", path, *args], cwd=tmp_path, env=env)
    deadline = time.monotonic() + START_S
    while not path.exists():
        assert server.poll() is None and time.monotonic() < deadline, "the server did not start"
        time.sleep(0.05)
    monkeypatch.setenv(mutation.SERVER, str(path))
    yield args, tmp_path
    server.terminate()
    server.wait()
    assert not path.exists()  # it removes its socket


def test_each_command_runs_the_source_on_disk(served, capfd):
    args, project = served
    assert mutation.pytest(args) == 0
    (project / "stage.py").write_text("GAIN = 20\n")  # a mutant (another size: a pyc is stale by size or mtime second)
    assert mutation.pytest(args) == 1
    assert "assert 20 == 1" in capfd.readouterr().out  # the child's output reaches the client
    (project / "stage.py").write_text("GAIN = 1\n")
    assert mutation.pytest(args) == 0
    assert not list(project.glob("s.sock.*.out"))  # the output files are removed


def test_a_client_that_goes_away_takes_its_child_with_it(served):
    args, project = served
    marker = project / "finished"
    (project / "test_stage.py").write_text(f"import time\n\n\ndef test_slow():\n    time.sleep(2)\n    open({str(marker)!r}, 'w').close()\n")
    with socket.socket(socket.AF_UNIX, socket.SOCK_STREAM) as conn:  # what a killed (timed-out) client leaves
        conn.connect(os.environ[mutation.SERVER])
        conn.sendall((json.dumps({"args": args, "cwd": str(project), "output": str(project / "out")}) + "\n").encode())
        time.sleep(0.5)
    time.sleep(3)
    assert not marker.exists()
    (project / "test_stage.py").write_text("import stage\n\n\ndef test_gain():\n    assert stage.GAIN == 1\n")
    assert mutation.pytest(args) == 0  # and it serves the next one
