"""The link layer's exception hierarchy: one base, subclasses that carry their data.

Everything `link` raises on purpose is a `LinkError`. Callers (the GCS CLI) map
`ConfigError` and `ConnectionStringError` to exit status 2 with `str(err)` as the
one-line reason; command and startup failures carry the MAVLink data that
explains them (the command id, the MAV_RESULT, the number of attempts).
"""

from __future__ import annotations

from pathlib import Path


class LinkError(Exception):
    """Base of every error raised by `link`."""


class ConfigError(LinkError):
    """A fleet file that cannot be used: names the file, the field and what is wrong."""

    def __init__(self, path: Path | str, field: str, reason: str) -> None:
        self.path = Path(path)
        """The fleet file (or the file it points to) that is wrong."""
        self.field = field
        """Dotted location of the offending field, e.g. `vehicles[0].speed_mps`."""
        self.reason = reason
        """What is wrong with it, one line."""
        where = f"{self.path}: {field}: " if field else f"{self.path}: "
        super().__init__(where + reason)


class ConnectionStringError(LinkError):
    """A connection string that is not one of the pymavlink forms we support."""

    def __init__(self, connection: str, reason: str) -> None:
        self.connection = connection
        self.reason = reason
        super().__init__(f"bad connection string {connection!r}: {reason}")


class TransportError(LinkError):
    """An endpoint could not be opened or used (bind failed, serial port missing...)."""


class CommandError(LinkError):
    """A MAVLink command did not succeed. Subclasses say how."""

    def __init__(self, system_id: int, command: int, attempts: int, detail: str) -> None:
        self.system_id = system_id
        """Target vehicle's MAVLink system id."""
        self.command = command
        """The MAV_CMD number."""
        self.attempts = attempts
        """How many times the command was sent (1 = no retry)."""
        super().__init__(
            f"vehicle {system_id}: command {command}: {detail} after {attempts} send(s)"
        )


class CommandRejected(CommandError):
    """The vehicle answered with a final non-ACCEPTED MAV_RESULT."""

    def __init__(self, system_id: int, command: int, attempts: int, result: int) -> None:
        self.result = result
        """The MAV_RESULT from the COMMAND_ACK."""
        super().__init__(system_id, command, attempts, f"rejected with MAV_RESULT {result}")


class CommandDenied(CommandRejected):
    """MAV_RESULT_DENIED: supported, but the parameters are invalid."""


class CommandFailed(CommandRejected):
    """MAV_RESULT_FAILED: valid, but could not be executed now (e.g. wrong mode)."""


class CommandUnsupported(CommandRejected):
    """MAV_RESULT_UNSUPPORTED: the autopilot does not implement the command."""


class CommandTimeout(CommandError):
    """No final COMMAND_ACK within the deadline, after all retries."""

    def __init__(self, system_id: int, command: int, attempts: int, deadline_s: float) -> None:
        self.deadline_s = deadline_s
        """The overall host-time deadline that expired, seconds."""
        super().__init__(
            system_id, command, attempts, f"no final COMMAND_ACK within {deadline_s:g} s"
        )


class ParamError(LinkError):
    """A parameter read or set that did not complete."""

    def __init__(self, system_id: int, name: str, reason: str) -> None:
        self.system_id = system_id
        self.name = name
        self.reason = reason
        super().__init__(f"vehicle {system_id}: parameter {name}: {reason}")


class StartupError(LinkError):
    """The autopilot strategy could not bring a vehicle into guided flight."""

    def __init__(self, system_id: int, step: str, reason: str) -> None:
        self.system_id = system_id
        """Vehicle's MAVLink system id."""
        self.step = step
        """The startup step that failed (e.g. `arm`, `climb`, `guided`)."""
        self.reason = reason
        super().__init__(f"vehicle {system_id}: startup step {step!r} failed: {reason}")


class MissionError(LinkError):
    """A mission-protocol transfer (upload or download of items) that did not complete."""

    def __init__(self, system_id: int, mission_type: int, reason: str) -> None:
        self.system_id = system_id
        self.mission_type = mission_type
        """MAV_MISSION_TYPE (0 mission, 1 fence, 2 rally)."""
        self.reason = reason
        kind = {0: "mission", 1: "fence", 2: "rally"}.get(mission_type, f"type {mission_type}")
        super().__init__(f"vehicle {system_id}: {kind} transfer: {reason}")


class MissionRejected(MissionError):
    """The vehicle ended the transfer with a MISSION_ACK other than ACCEPTED."""

    def __init__(self, system_id: int, mission_type: int, result: int, name: str) -> None:
        self.result = result
        """The MAV_MISSION_RESULT."""
        super().__init__(system_id, mission_type, f"rejected with {name} ({result})")


class MissionTimeout(MissionError):
    """No answer from the vehicle after every retry."""


class MissionMismatch(MissionError):
    """What the vehicle holds after an upload differs from what was sent."""


class AutopilotMismatch(LinkError):
    """A vehicle's heartbeat names another autopilot family than its fleet entry.

    Fatal (exit 2): the strategy would speak the wrong dialect of commands and modes.
    """

    def __init__(self, system_id: int, field: str, expected: str, seen: int) -> None:
        self.system_id = system_id
        self.field = field
        """The fleet-file field, e.g. `vehicles[0].autopilot`."""
        self.expected = expected
        self.seen = seen
        """HEARTBEAT.autopilot (MAV_AUTOPILOT) as received."""
        names = {3: "ArduPilot", 12: "PX4"}
        what = names.get(seen, "another autopilot")
        super().__init__(
            f"vehicle {system_id}: {field}: {expected}, but its heartbeat says autopilot "
            f"{seen} ({what})"
        )
