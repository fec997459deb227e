"""Typed errors of the sysid tool (subclasses of the package's InputError / ConfigError).

Library code raises these; ``python -m legged_badminton.sysid`` turns each into one line on stderr and exit 2.
"""

from legged_badminton.errors import ConfigError, InputError


class RecordingError(InputError):
    """A recording or command file is missing, unreadable, or a field is malformed (names file and field)."""


class OutputPathError(ConfigError):
    """An output path cannot be used: it is a directory where a file is expected (or the reverse), a directory
    that is not empty and not one of this tool's own outputs, or a place that cannot be written."""


class CaseSetError(InputError):
    """A concealed-case directory is incomplete (``benchmark``): no cases, or a case without its answer."""


__all__ = ["RecordingError", "OutputPathError", "CaseSetError", "ConfigError", "InputError"]
