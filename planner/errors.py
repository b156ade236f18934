"""The planner's exception hierarchy: one base, subclasses that carry their data."""

from __future__ import annotations


class PlannerError(Exception):
    """Base of every error raised by `planner`."""


class ScenarioError(PlannerError):
    """A scenario file is unusable. Carries the file, the entry and the field to fix."""

    def __init__(self, path: str, entry: str, field: str, reason: str) -> None:
        self.path = path
        self.entry = entry
        self.field = field
        self.reason = reason
        where = ", ".join(part for part in (entry, field) if part)
        super().__init__(f"{path}: {where}: {reason}" if where else f"{path}: {reason}")


class MatrixError(PlannerError):
    """A matrix handed to the assignment or reward code has the wrong shape, dtype or NaNs."""
