"""fish_bringup's errors: one base to catch, and how the ``fish`` command reports one."""

import sys


class BringupError(Exception):
    """Base of the errors of fish_bringup (bags, replay, the gait and pilot clients, the
    Foxglove bridge)."""


class BridgeError(BringupError, RuntimeError):
    """The Foxglove bridge cannot serve, or a client sent what it cannot take; the base of
    the bridge's errors."""


def fail(message, code=2):
    """Print ``fish: message`` on stderr; return the exit code (2: bad input)."""
    print(f'fish: {message}', file=sys.stderr)
    return code
