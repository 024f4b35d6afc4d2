"""The package's exception hierarchy; every error we raise on purpose is a SelfStabError."""


class SelfStabError(Exception):
    """Base class of every error raised on purpose by selfstab_ros."""


class InvalidInputError(SelfStabError, ValueError):
    """A state, state change or action given to the core is malformed.

    Raised for NaN or infinite values, a wrong dimension, a non-numeric value or an unknown
    action; the message names the offending value.
    """


class ConfigError(SelfStabError, ValueError):
    """A configuration value (region, metric, strategy, parameter) is invalid."""


class ModelFormatError(SelfStabError, ValueError):
    """A SafetyModel file is missing, corrupt, truncated or of an unsupported version."""
