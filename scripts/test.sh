#!/bin/sh
# Set up (once) and run the test suite. Extra arguments go to pytest.
# In parallel, one pytest-xdist worker per core (TEST_WORKERS=N for N, TEST_WORKERS=0 for none); tests of a
# module that share an expensive module fixture (an xdist_group mark) stay on one worker (--dist loadgroup).
# The 15 slowest tests are listed at the end: where the suite's time goes, in every CI log.
set -eu
cd "$(dirname "$0")/.."
sh scripts/setup.sh
status=0
PATH="$PWD/.venv/bin:$PATH" .venv/bin/python -m pytest -n "${TEST_WORKERS:-auto}" --dist loadgroup --durations=15 "$@" || status=$?
# pytest exits 5 when it collects no tests: that is a failure, not a pass
[ "$status" -eq 5 ] && echo "no tests were collected" >&2
exit "$status"
