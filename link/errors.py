"""The link layer's exception hierarchy: one base, subclasses that carry their data."""

from __future__ import annotations


class LinkError(Exception):
    """Base of every error raised by `link`."""
