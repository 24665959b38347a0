"""Package exceptions.  Messages name the parameter, file or topic at fault."""


class AntennaEsError(Exception):
    """Base class of every error antenna_es raises on bad input."""


class ConfigError(AntennaEsError, ValueError):
    """A parameter, scenario or config file value is not allowed."""
