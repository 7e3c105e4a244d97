"""The project's exception hierarchy: one root, specific subclasses that carry data."""

from __future__ import annotations

from pydantic import ValidationError


class SwarmError(Exception):
    """Root of every exception this project raises on purpose."""


class ConfigError(SwarmError):
    """Bad user input: a configuration value, a CLI argument, a file that does not parse."""


class LinkSpecError(ConfigError):
    """A MAVLink connection string that cannot be used."""

    def __init__(self, spec: str, reason: str) -> None:
        super().__init__(f"bad link {spec!r}: {reason}")
        self.spec = spec
        self.reason = reason


class PlanError(SwarmError):
    """A mission area or plan that cannot be planned or loaded; `feature` says where."""

    def __init__(self, reason: str, feature: str | None = None) -> None:
        where = f" (at {feature})" if feature else ""
        super().__init__(f"{reason}{where}")
        self.reason = reason
        self.feature = feature


class LinkError(SwarmError):
    """A MAVLink link failed: could not open, or was lost."""


class CommandError(SwarmError):
    """A MAVLink command did not succeed."""

    def __init__(self, command: int, message: str) -> None:
        super().__init__(message)
        self.command = command


class CommandRejected(CommandError):
    """The vehicle answered the command with a MAV_RESULT other than ACCEPTED."""

    def __init__(self, command: int, result: int, result_name: str = "") -> None:
        name = result_name or str(result)
        super().__init__(command, f"command {command} rejected: {name}")
        self.result = result


class CommandUnsupported(CommandRejected):
    """The vehicle answered MAV_RESULT_UNSUPPORTED."""


class CommandTimeout(CommandError):
    """No COMMAND_ACK arrived after every try."""

    def __init__(self, command: int, tries: int) -> None:
        super().__init__(command, f"command {command}: no COMMAND_ACK after {tries} tries")
        self.tries = tries


def one_line(exc: ValidationError) -> str:
    """A pydantic validation error as one line: `where: what; where: what`."""
    parts = []
    for error in exc.errors():
        where = ".".join(str(p) for p in error["loc"]) or "value"
        parts.append(f"{where}: {error['msg']}")
    return "; ".join(parts)
