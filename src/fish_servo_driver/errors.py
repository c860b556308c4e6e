"""The one exception family of fish_servo_driver."""


class ServoError(Exception):
    """Base of every error raised by fish_servo_driver."""


class ProtocolError(ServoError):
    """Bytes that do not decode: a truncated, garbled or implausible reply."""


class CalibrationError(ServoError, ValueError):
    """A calibration that cannot drive the robot (names the joint, field and value)."""


class TransportError(ServoError):
    """The serial link failed: the port is missing, busy, closed or timed out."""
