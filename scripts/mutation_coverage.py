"""pytest plugin of scripts/mutation.py's coverage run: which test executes each line of the module.

Loaded with ``-p mutation_coverage`` under ``coverage run`` on the unmutated source. It names coverage's
dynamic context after what runs: ``test:NODEID`` during a test's setup, call and teardown, and
``fixture:NAME`` while a fixture is set up (a module- or session-scoped fixture is set up once, in the
first test that needs it, but every test that uses it sees what it computed: mutation.py gives its
lines to all of them). Collection and imports keep the empty context. At the end it writes the tests
that ran, in order, with the fixtures each uses, to the JSON file named by ``MUTATION_COVERAGE_TESTS``.
"""

from __future__ import annotations

import json
import os

import coverage
import pytest

_stack = [""]
_tests: dict[str, list[str]] = {}


def _enter(context: str) -> None:
    _stack.append(context)
    coverage.Coverage.current().switch_context(context)


def _leave() -> None:
    _stack.pop()
    coverage.Coverage.current().switch_context(_stack[-1])


@pytest.hookimpl(hookwrapper=True)
def pytest_fixture_setup(fixturedef, request):
    _enter(f"fixture:{fixturedef.argname}")
    try:
        yield
    finally:
        _leave()


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_protocol(item, nextitem):
    _tests[item.nodeid] = sorted(item.fixturenames)
    _enter(f"test:{item.nodeid}")
    try:
        yield
    finally:
        _leave()


def pytest_sessionfinish(session, exitstatus):
    with open(os.environ["MUTATION_COVERAGE_TESTS"], "w") as f:
        json.dump({"exitstatus": int(exitstatus), "tests": _tests}, f)
