"""Errors a user can cause and fix: each carries a sentence that names the problem."""


class UserError(Exception):
    """Base of every error the command line reports as a sentence, not a traceback."""


class ConfigError(UserError):
    """A parameter or world file is missing, malformed, or holds a value out of range."""
