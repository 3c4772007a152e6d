#!/bin/sh
# Set up (once) and run the test suite. Extra arguments go to pytest.
set -eu
cd "$(dirname "$0")/.."
sh scripts/setup.sh
status=0
PATH="$PWD/.venv/bin:$PATH" .venv/bin/python -m pytest "$@" || status=$?
# pytest exits 5 when it collects no tests: that is a failure, not a pass
[ "$status" -eq 5 ] && echo "no tests were collected" >&2
exit "$status"
