"""Errors a user can cause and fix: each carries a sentence that names the problem."""

import sys
from collections.abc import Callable


class FlightsimError(Exception):
    """Base of every error the command line reports as a sentence, not a traceback."""


class ConfigError(FlightsimError):
    """A parameter or world file is missing, malformed, or holds a value out of range."""


class ModelError(FlightsimError):
    """The JSBSim model could not be found or loaded."""


def run_command(prog: str, command: Callable[[], int]) -> int:
    """Run a command-line program's work: a FlightsimError becomes one line on stderr and
    exit status 2, Ctrl-C exit status 130; never a traceback."""
    try:
        return command()
    except FlightsimError as exc:
        print(f"{prog}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"{prog}: interrupted", file=sys.stderr)
        return 130
