#!/bin/sh
# Set up a virtual environment with the pinned stack and this package, if not done already.
# Python 3.11, 3.12 or 3.13: the first of python3.11, python3.12, python3.13, python3 found (or PYTHON=...).
# The pins: requirements.lock for 3.11, requirements-py3.12.lock / requirements-py3.13.lock for the others.
# The environment is .venv (or VENV=...). Sourced by reproduce.sh and test.sh.
set -eu
cd "$(dirname "$0")/.."
VENV=${VENV:-.venv}
if [ ! -x "$VENV/bin/python" ]; then
    PY=${PYTHON:-}
    if [ -z "$PY" ]; then
        for candidate in python3.11 python3.12 python3.13 python3; do
            if command -v "$candidate" >/dev/null 2>&1; then PY=$candidate; break; fi
        done
    fi
    "$PY" -c 'import sys; sys.exit(not (3, 11) <= sys.version_info[:2] <= (3, 13))' || {
        echo "dualstage needs Python 3.11, 3.12 or 3.13 (found $("$PY" --version 2>&1)); set PYTHON=/path/to/python3.1x" >&2
        exit 2
    }
    "$PY" -m venv "$VENV"
fi
version=$("$VENV/bin/python" -c 'import sys; print("%d.%d" % sys.version_info[:2])')
lock=requirements.lock
[ "$version" = 3.11 ] || lock=requirements-py$version.lock
want=$(cat "$lock" pyproject.toml | sha256sum | cut -d' ' -f1)
if [ "$(cat "$VENV/.installed" 2>/dev/null || true)" != "$want" ]; then
    echo "setting up $VENV (Python $version, pins from $lock) ..." >&2
    "$VENV/bin/python" -m pip install --quiet --disable-pip-version-check -c "$lock" -e ".[workflow,test,docs]"
    echo "$want" > "$VENV/.installed"
fi
