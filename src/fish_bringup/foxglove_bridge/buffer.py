"""The bounded outgoing buffer of one client: drops data, never queues without bound.

Data frames (the protocol's Message Data, opcode 1) are dropped oldest first once the buffer
holds more than ``max_bytes`` or ``max_frames``, and counted per subscription; control
frames (JSON: advertise, status, parameter values ...) are never dropped, and a client that
lets ``max_control`` of them pile up is a dead client (:class:`ClientTooSlow`).
"""

from collections import deque

from fish_bringup.errors import BridgeError

#: Default bytes buffered per client: four 640 x 480 rgb8 camera frames.
DEFAULT_MAX_BYTES = 4 * 640 * 480 * 3 + 4096
#: Default frames buffered per client.
DEFAULT_MAX_FRAMES = 256
#: Control frames waiting for one client before it is dropped as dead.
DEFAULT_MAX_CONTROL = 10000


class ClientTooSlow(BridgeError):
    """A client that does not read even the control frames (the connection is closed)."""


class DropBuffer:
    """FIFO of outgoing frames with bounded size; see the module doc.

    Attributes:
        dropped: data frames dropped in all; dropped_by_key: per key (a subscription id).
        sent: frames taken out (handed to the socket).
    """

    def __init__(
        self,
        max_bytes=DEFAULT_MAX_BYTES,
        max_frames=DEFAULT_MAX_FRAMES,
        max_control=DEFAULT_MAX_CONTROL,
    ):
        if max_bytes < 1 or max_frames < 1:
            raise ValueError(
                f'a client buffer holds at least 1 byte and 1 frame, received '
                f'max_bytes={max_bytes}, max_frames={max_frames}'
            )
        self.max_bytes, self.max_frames, self.max_control = max_bytes, max_frames, max_control
        self._frames = deque()  # (frame, size, key or None for control)
        self.bytes = 0
        self.control = 0
        self.dropped = 0
        self.dropped_bytes = 0
        self.dropped_by_key = {}
        self.sent = 0

    def __len__(self):
        return len(self._frames)

    def push(self, frame, key=None, data=False):
        """Queue ``frame``; a data frame (``data=True``, counted under ``key``) may push the
        oldest data frames out, or be dropped itself when larger than the whole buffer.

        Returns the number of data frames dropped by this push.
        """
        size = len(frame)
        if not data:
            if self.control >= self.max_control:
                raise ClientTooSlow(
                    f'{self.control} control frames wait for this client: it does not read'
                )
            self._frames.append((frame, size, None, False))
            self.bytes += size
            self.control += 1
            return 0
        if size > self.max_bytes:
            self._count_drop(key, size)
            return 1
        dropped = 0
        while self._frames and (
            self.bytes + size > self.max_bytes or len(self._frames) + 1 > self.max_frames
        ):
            if not self._drop_oldest_data():
                break
            dropped += 1
        self._frames.append((frame, size, key, True))
        self.bytes += size
        return dropped

    def _drop_oldest_data(self):
        for i, (_, size, key, is_data) in enumerate(self._frames):
            if is_data:
                del self._frames[i]
                self.bytes -= size
                self._count_drop(key, size)
                return True
        return False

    def _count_drop(self, key, size):
        self.dropped += 1
        self.dropped_bytes += size
        self.dropped_by_key[key] = self.dropped_by_key.get(key, 0) + 1

    def pop(self):
        """The oldest frame (IndexError when empty)."""
        frame, size, _, is_data = self._frames.popleft()
        self.bytes -= size
        if not is_data:
            self.control -= 1
        self.sent += 1
        return frame
