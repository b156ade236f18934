"""Shared fixtures for every test tier."""

from __future__ import annotations

import os
import socket
from pathlib import Path

import pytest
from hypothesis import HealthCheck, settings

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


def _free_tcp_port_block(span: int) -> int:
    """A base port such that base..base+span-1 were all free on 127.0.0.1 just now."""
    for _ in range(200):
        with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as probe:
            probe.bind(("127.0.0.1", 0))
            base = probe.getsockname()[1]
        if base + span >= 65535:
            continue
        ok = True
        for port in range(base, base + span):
            with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
                s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
                try:
                    s.bind(("127.0.0.1", port))
                except OSError:
                    ok = False
                    break
        if ok:
            return base
    raise RuntimeError("no free block of loopback ports")


@pytest.fixture
def free_port_block():
    """Call with a span (e.g. 10 * vehicles) to get a base port with that many free ports."""
    return _free_tcp_port_block
