"""The controller's exceptions; raised only when building configuration, never inside a tick."""

from __future__ import annotations

from swarmcore.errors import ConfigError


class ControlConfigError(ConfigError):
    """A controller configuration value (mode parameters, limits, gains, fence) that is unusable."""

    def __init__(self, what: str, reason: str) -> None:
        super().__init__(f"{what}: {reason}")
        self.what = what
        self.reason = reason
