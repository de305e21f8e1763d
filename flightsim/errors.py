"""Errors a user can cause and fix: each carries a sentence that names the problem."""


class FlightsimError(Exception):
    """Base of every error the command line reports as a sentence, not a traceback."""


class ConfigError(FlightsimError):
    """A parameter or world file is missing, malformed, or holds a value out of range."""


class ModelError(FlightsimError):
    """The JSBSim model could not be found or loaded."""
