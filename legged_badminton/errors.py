"""Typed exceptions. Library code raises these; CLIs turn them into one-line messages and exit code 2."""


class LeggedBadmintonError(Exception):
    """Base class of every error this package raises on purpose."""


class ConfigError(LeggedBadmintonError, ValueError):
    """A configuration value is invalid. The message names the field, what was expected and what was got."""


class InputError(LeggedBadmintonError, ValueError):
    """User-supplied data (a file, an array, a frame) is malformed."""


class RegistryError(LeggedBadmintonError, KeyError):
    """A task name is not registered (or registered twice)."""

    def __str__(self) -> str:  # KeyError quotes its message; keep it readable
        return str(self.args[0]) if self.args else ""
