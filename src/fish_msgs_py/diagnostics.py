"""The suite's /diagnostics: one status message built the same way by every node, and how
long a refusal shows (this module imports no ROS package until a message is built).

A refused input (a gait command, a joint-target message, a pilot request) is answered with
its reason at once and then stays at level WARN for :data:`REFUSAL_WARN_S`, so that a
monitor polling /diagnostics (``ros2 topic echo``, rqt's or Foxglove's diagnostics panel,
all at the nodes' 1 Hz) sees it, and then returns to OK by itself once the inputs are good.
"""

import time

#: Seconds (wall) a refusal keeps a node's status at WARN after it.
REFUSAL_WARN_S = 10.0


class Refusals:
    """Counts refused inputs and tells whether the last one is recent enough to WARN.

    Args:
        clock: a function giving the time now in s (default: the monotonic clock).
        warn_s: how long a refusal keeps the status at WARN.
    """

    def __init__(self, clock=time.monotonic, warn_s=REFUSAL_WARN_S):
        self.count = 0
        self.last = ''
        self._clock = clock
        self._warn_s = warn_s
        self._at = None

    def note(self, reason):
        """Count a refusal with its reason."""
        self.count += 1
        self.last = str(reason)
        self._at = self._clock()

    def recent(self):
        """The last refusal's reason while it is younger than ``warn_s``, else ''."""
        if self._at is None or self._clock() - self._at >= self._warn_s:
            return ''
        return self.last


#: The levels of a status (``diagnostic_msgs/DiagnosticStatus``'s OK, WARN, ERROR).
OK, WARN, ERROR = b'\x00', b'\x01', b'\x02'


def diagnostic_status(name, hardware_id, level, message, values):
    """One DiagnosticStatus; ``values`` a mapping, each value shown with str()."""
    from diagnostic_msgs.msg import DiagnosticStatus, KeyValue

    status = DiagnosticStatus(name=name, hardware_id=hardware_id, level=level, message=message)
    status.values = [KeyValue(key=str(k), value=str(v)) for k, v in values.items()]
    return status


def diagnostic_array(name, hardware_id, level, message, values, stamp, more=()):
    """A DiagnosticArray of one status, then the statuses of ``more`` (each made by
    :func:`diagnostic_status`); the message types are imported here: :class:`Refusals`
    serves the pure cores too."""
    from diagnostic_msgs.msg import DiagnosticArray

    msg = DiagnosticArray(
        status=[diagnostic_status(name, hardware_id, level, message, values), *more]
    )
    msg.header.stamp = stamp
    return msg
