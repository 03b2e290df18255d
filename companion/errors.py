"""Typed errors of the project. Each message is one line that names what was wrong and what
was expected, so that a CLI can print ``str(error)`` and exit 2 without a traceback."""


class ShipLandingError(Exception):
    """Base class of every error the project raises on purpose."""


class ConfigError(ShipLandingError, ValueError):
    """A parameter, profile or gain file (or a CLI option) is malformed or out of range."""


class GainFileError(ConfigError):
    """A gain file does not load, or its certificate does not hold when re-checked."""


class LinkError(ShipLandingError, RuntimeError):
    """A MAVLink link could not be opened, or a peer did not answer before its deadline."""
