"""The package's exception hierarchy; every error we raise on purpose is a SelfStabError."""


class SelfStabError(Exception):
    """Base class of every error raised on purpose by selfstab_ros."""


class InvalidInputError(SelfStabError, ValueError):
    """A state, state change or action given to the core is malformed.

    Raised for NaN or infinite values, a wrong dimension, a non-numeric value or an unknown
    action; the message names the offending value.
    """


class ConfigError(SelfStabError, ValueError):
    """A configuration value is invalid (the one name for the idea in every package).

    A region, metric, strategy, node parameter or layout, or a recorder, replay or what-if
    option.
    """


class ModelFormatError(SelfStabError, ValueError):
    """A SafetyModel file is missing, corrupt, truncated or of an unsupported version."""
