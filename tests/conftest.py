"""Shared fixtures for every test tier."""

from __future__ import annotations

import os
from pathlib import Path

import pytest
from hypothesis import HealthCheck, settings

from sitl_mock.ports import free_base_port

ROOT = Path(__file__).resolve().parent.parent
"""The repository root."""

settings.register_profile(
    "ci", deadline=None, suppress_health_check=[HealthCheck.too_slow], derandomize=True
)
settings.register_profile("dev", deadline=None, suppress_health_check=[HealthCheck.too_slow])
settings.load_profile("ci" if os.environ.get("CI") else "dev")


@pytest.fixture(scope="session")
def repo_root() -> Path:
    """The repository root, for tests that read configs/ or the sources."""
    return ROOT


@pytest.fixture(scope="session")
def scenarios_dir() -> Path:
    """configs/scenarios/, where the paper's scenario files live."""
    return ROOT / "configs" / "scenarios"


@pytest.fixture
def free_port_block():
    """Call with a span (e.g. 10 * vehicles) to get a base port with that many free ports."""
    return free_base_port
