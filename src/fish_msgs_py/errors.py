"""The one exception family of fish_msgs_py."""


class FishMsgsError(ValueError):
    """Base of every error raised by fish_msgs_py (a bad gait, a malformed message)."""


class GaitCommandError(FishMsgsError):
    """A gait command or gait that does not parse or does not validate.

    Attributes:
        field: the offending field (``None`` when the text as a whole is bad).
    """

    def __init__(self, message, field=None):
        super().__init__(message)
        self.field = field


class ParameterFileError(FishMsgsError):
    """A ROS parameter file that cannot be read: it names the file and what is wrong."""
