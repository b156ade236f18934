"""The mock's exception hierarchy: one base, subclasses that carry their data."""

from __future__ import annotations


class MockError(Exception):
    """Base of every error raised by `sitl_mock`."""
