"""Shared fixtures: the default configuration and small, seeded inputs."""

from __future__ import annotations

from pathlib import Path

import pytest

from dualstage.config import load_config

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="session")
def cfg():
    """The paper's configuration (config/config.yaml)."""
    return load_config()
