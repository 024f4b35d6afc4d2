"""Errors of the recording package: every one is a SelfStabError.

An invalid recorder, replay or what-if option is the package-wide ``ConfigError``
(``selfstab_ros.core.errors``), like every other invalid configuration value.
"""
from selfstab_ros.core.errors import SelfStabError


class RecordingError(SelfStabError):
    """Base class of errors raised while recording, reading or replaying MCAP files."""


class SchemaNotFoundError(RecordingError, LookupError):
    """No ``.msg`` definition (or type hash) was found for a message type."""


class CorruptRecordingError(RecordingError, ValueError):
    """A file is not MCAP, or is damaged beyond the complete chunks that can be recovered."""
