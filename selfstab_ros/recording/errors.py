"""Errors of the recording package: every one is a SelfStabError."""
from selfstab_ros.core.errors import SelfStabError


class RecordingError(SelfStabError):
    """Base class of errors raised while recording, reading or replaying MCAP files."""


class SchemaNotFoundError(RecordingError, LookupError):
    """No ``.msg`` definition (or type hash) was found for a message type."""


class CorruptRecordingError(RecordingError, ValueError):
    """A file is not MCAP, or is damaged beyond the complete chunks that can be recovered."""


class ConfigurationError(RecordingError, ValueError):
    """A recorder, replay or what-if option is invalid; the message names the value."""
