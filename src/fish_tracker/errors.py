"""The one exception family of fish_tracker."""


class TrackerError(ValueError):
    """A bad image, calibration or setting (the message says which and what to do)."""
