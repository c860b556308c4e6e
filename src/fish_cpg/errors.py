"""The one exception family of fish_cpg: catch :class:`CpgError` for any of them.

A gait command that does not parse or validate is a
:class:`fish_msgs_py.errors.GaitCommandError` (the contract's error, shared with every
sender); these are the errors of the kinematic model and its robot.
"""


class CpgError(ValueError):
    """Base of every error raised by fish_cpg.

    Attributes:
        field: the offending field or parameter (``None`` when none applies).
    """

    def __init__(self, message, field=None):
        super().__init__(message)
        self.field = field


class RobotSetupError(CpgError):
    """Link lengths, head length, joint names or a blend time the generator cannot use."""


class OscillatorError(CpgError):
    """A time step or sample time the oscillator cannot integrate (negative, non-finite)."""


class ChainFitError(CpgError):
    """Bad input to the chain fit (link lengths, array shapes)."""


class KinematicsError(CpgError):
    """A kinematics request that cannot be met (the message says what to change)."""
