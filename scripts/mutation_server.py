"""A fork server of scripts/mutation.py: the test commands' third-party imports once, a fork per command.

    python scripts/mutation_server.py SOCKET PYTEST_ARGS...   (mutation.py starts and stops it)

Most of one mutant's test command is pytest's start, not its tests: importing numpy, scipy,
python-control (which imports matplotlib), cvxpy, numba and pytest took about 4 of 6 s on this
project at low load. This server learns which modules the tests import (a forked child runs pytest
once with the given arguments, the unmutated tests, and reports ``sys.modules``: the modules imported
at collection and those imported lazily, such as the solvers'), imports those of them that come with
Python or the environment (not ``dualstage``, not the tests), then serves requests on a Unix socket,
one at a time: each is forked into a child that imports ``dualstage`` from the source on
disk (the mutant) and runs ``pytest.main``. The parent never imports the project, so no mutant sees
another's code, and each child starts from the same state.

Request: one JSON line ``{"args": [...], "cwd": DIR, "output": FILE}``; the child's stdout and stderr
go to FILE; the reply is the exit code as a line. A client that disconnects (a timeout killed it) gets
its child's process group killed.
"""

from __future__ import annotations

import contextlib
import importlib
import json
import os
import select
import signal
import socket
import sys
from pathlib import Path

POLL_S = 0.2  # how often a running child is checked for its end and its client for a disconnect


def own(module) -> bool:
    """Not a module of the Python installation or of the environment (the project's, a test's), or one without
    a file to judge by (such as ``__main__``): the child imports it."""
    path = getattr(module, "__file__", None)
    if path is None:
        return True
    path = Path(path).resolve()
    return not any(path.is_relative_to(Path(prefix).resolve()) for prefix in {sys.prefix, sys.base_prefix, sys.exec_prefix})


def plugins() -> set[str]:
    """The top-level packages of pytest's plugins: pytest rewrites their asserts when it starts, so the child imports them."""
    from importlib.metadata import entry_points, packages_distributions

    dists = {ep.dist.name for ep in entry_points(group="pytest11")}
    return {top for top, names in packages_distributions().items() if dists & set(names)}


def imported_by(args: list[str]) -> list[str]:
    """The third-party modules that pytest with ``args`` imports (run in a forked child)."""
    read, write = os.pipe()
    pid = os.fork()
    if pid == 0:
        os.close(read)
        null = os.open(os.devnull, os.O_WRONLY)
        os.dup2(null, 1), os.dup2(null, 2)
        import pytest

        pytest.main(args)
        names = sorted(n for n, m in list(sys.modules.items()) if m is not None and not own(m))
        os.write(write, json.dumps(names).encode())
        os._exit(0)
    os.close(write)
    with os.fdopen(read) as pipe:
        names = json.loads(pipe.read() or "[]")
    os.waitpid(pid, 0)
    return names


def child(request: dict) -> None:
    """Run one test command in this (forked) process and exit with pytest's code."""
    os.setsid()  # its own process group: a disconnect kills it with whatever it started
    out = os.open(request["output"], os.O_WRONLY | os.O_CREAT | os.O_TRUNC)
    os.dup2(out, 1), os.dup2(out, 2)
    os.chdir(request["cwd"])
    import pytest

    status = 1
    try:
        status = int(pytest.main(request["args"]))
    finally:
        sys.stdout.flush(), sys.stderr.flush()
        os._exit(status)


def serve(listener: socket.socket) -> None:
    while True:
        conn, _ = listener.accept()
        with conn:
            request = json.loads(conn.makefile().readline())
            pid = os.fork()
            if pid == 0:
                listener.close()
                child(request)
            while True:
                done, status = os.waitpid(pid, os.WNOHANG)
                if done:
                    conn.sendall(f"{os.waitstatus_to_exitcode(status)}\n".encode())
                    break
                if select.select([conn], [], [], POLL_S)[0] and not conn.recv(1):  # the client is gone
                    os.killpg(pid, signal.SIGKILL)
                    os.waitpid(pid, 0)
                    break


def main(argv: list[str]) -> int:
    path, skip = Path(argv[0]), plugins()
    for name in (n for n in imported_by(argv[1:]) if n.split(".")[0] not in skip):
        with contextlib.suppress(Exception):  # a private module that imports only through its parent, which has it
            importlib.import_module(name)
    path.unlink(missing_ok=True)
    listener = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
    listener.bind(str(path) + ".new")
    listener.listen(1)
    os.replace(str(path) + ".new", path)  # the socket appears only when it serves: the client waits for it
    signal.signal(signal.SIGTERM, lambda *_: sys.exit(0))
    try:
        serve(listener)
    finally:
        path.unlink(missing_ok=True)
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
