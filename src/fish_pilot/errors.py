"""The pilot's errors."""


class PilotError(ValueError):
    """A request (goal, path, command, setting) the pilot refuses; the message says why."""
