#!/bin/sh
# Set up .venv with the pinned stack (requirements.lock) and this package, if not done already.
# Needs only Python 3.11 (python3.11, or python3 if that is 3.11). Sourced by reproduce.sh and test.sh.
set -eu
cd "$(dirname "$0")/.."
if [ ! -x .venv/bin/python ]; then
    PY=${PYTHON:-}
    if [ -z "$PY" ]; then
        if command -v python3.11 >/dev/null 2>&1; then PY=python3.11; else PY=python3; fi
    fi
    "$PY" -c 'import sys; sys.exit(sys.version_info[:2] != (3, 11))' || {
        echo "dualstage needs Python 3.11 (found $("$PY" --version 2>&1)); set PYTHON=/path/to/python3.11" >&2
        exit 2
    }
    "$PY" -m venv .venv
fi
want=$(cat requirements.lock pyproject.toml | sha256sum | cut -d' ' -f1)
if [ "$(cat .venv/.installed 2>/dev/null || true)" != "$want" ]; then
    .venv/bin/python -m pip install --quiet --disable-pip-version-check -c requirements.lock -e ".[workflow,test]"
    echo "$want" > .venv/.installed
fi
