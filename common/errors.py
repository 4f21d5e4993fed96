"""The exception tree: every error ActiveVital raises on purpose derives from :class:`ActiveVitalError`.

Messages say what was wrong and what was expected, so that a user can act on them without a traceback.
"""

from __future__ import annotations


class ActiveVitalError(Exception):
    """Root of every error raised on purpose by ActiveVital."""


class ConfigError(ActiveVitalError):
    """A settings file, scenario file or command-line value is invalid."""


class DecodeError(ActiveVitalError):
    """A payload on the bus or in a recording could not be decoded into a message."""


class SchemaMismatchError(DecodeError):
    """A payload carries a schema name or version other than the one expected."""


class RecordingError(ActiveVitalError):
    """An MCAP recording cannot be written or read."""


class BusError(ActiveVitalError):
    """The Zenoh session cannot be opened or a query failed."""


class DriverError(ActiveVitalError):
    """A hardware or file driver cannot deliver data (device missing, SDK not installed, bad file)."""
