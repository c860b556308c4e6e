"""The serial link to the board, on its own thread so the ROS executor never blocks.

:class:`SerialLink` owns the port. Callers hand it frames with :meth:`SerialLink.send`
(non-blocking; the newest frame replaces one not yet written, so the driver hands it a
ramp frame only once :meth:`SerialLink.pending` says the last one went out) and periodic
queries with :meth:`SerialLink.add_query`. Its thread

* opens the port (pyserial, ``exclusive=True``) and retries with back-off while it is
  missing or busy, then writes the connect frames (a board-side speed limit, say);
* writes frames, runs due queries (flushing the input first so a late reply cannot be taken
  for the next one), reads each reply with a timeout and decodes it;
* keeps a watchdog on the link: a write or read that fails, or no good reply for
  ``link_timeout`` seconds, closes the port and starts reconnecting;
* counts everything for diagnostics (:meth:`SerialLink.status`).

``port`` is a device path, or any file-like object with ``read(n)``, ``write(b)`` (and
optionally ``reset_input_buffer``), which tests use; such a port is never reopened.
"""

import logging
import termios
import threading
import time
from collections import deque

import numpy as np
import serial

from fish_servo_driver.errors import ProtocolError, ServoError, TransportError

log = logging.getLogger(__name__)

#: What a failing port raises (pyserial wraps most, not tcflush's termios.error).
LINK_ERRORS = (OSError, serial.SerialException, termios.error, TransportError)


class SerialLink:
    """A watched, reconnecting serial link (see module doc).

    Args:
        port: device path (``/dev/ttyACM0``, a pty, a stable symlink) or a file-like port.
        baud: baud rate.
        reply_timeout: seconds to wait for a query's reply.
        link_timeout: seconds without a good reply (when queries run) before the link is
            declared lost.
        reconnect_min: shortest back-off of the open retries, s.
        reconnect_max: longest back-off of the open retries, s.
        write_timeout: seconds a write may block before the link is declared lost.
        on_result: ``on_result(what, value, timestamp)`` from the link thread per decoded reply.
        clock: monotonic seconds.
    """

    def __init__(
        self,
        port,
        baud=115200,
        reply_timeout=0.05,
        link_timeout=0.3,
        reconnect_min=0.05,
        reconnect_max=0.5,
        write_timeout=0.2,
        on_result=None,
        clock=time.monotonic,
    ):
        self.port_spec = port
        self.baud = int(baud)
        self.reply_timeout = float(reply_timeout)
        self.link_timeout = float(link_timeout)
        self.reconnect_min = float(reconnect_min)
        self.reconnect_max = float(reconnect_max)
        self.write_timeout = float(write_timeout)
        self.on_result = on_result
        self.clock = clock
        self._port = None
        self._queries = []  # [query, period, next_due]
        self._connect_frames = b''
        self._frame = None  # (bytes, tag)
        self._wake = threading.Condition()
        self._stop = False
        self._thread = None
        self.state = 'connecting'
        self.state_since = clock()
        self.last_error = ''
        self.connects = 0
        self.losses = 0
        self.open_failures = 0
        self.frames_written = 0
        self.frames_replaced = 0
        self.bytes_written = 0
        self.protocol_errors = 0
        self.reply_timeouts = 0
        self.last_protocol_error = ''
        self.results = {}  # what -> (value, timestamp)
        self._last_good_reply = None
        self.write_latency_s = deque(maxlen=1000)  # s from a frame's tag to its write
        self.query_round_trip_s = deque(maxlen=1000)

    # --- API (any thread) --------------------------------------------------------------

    def start(self):
        self._thread = threading.Thread(target=self._run, name='servo link', daemon=True)
        self._thread.start()
        return self

    def stop(self, timeout=2.0):
        with self._wake:
            self._stop = True
            self._wake.notify_all()
        if self._thread is not None:
            self._thread.join(timeout)
        self._close()

    def send(self, frame, tag=None):
        """Queue ``frame`` for writing (replacing one not yet written). Never blocks.

        ``tag`` is the monotonic time the frame's cause arrived (for the latency figures).
        """
        if not frame:
            return
        with self._wake:
            if self._frame is not None:
                self.frames_replaced += 1
            self._frame = (bytes(frame), tag)
            self._wake.notify_all()

    def pending(self):
        """True while a frame handed to :meth:`send` is not yet written."""
        return self._frame is not None

    def wait_written(self, timeout):
        """Wait until the last frame is written (or the link drops it). Returns True if so."""
        deadline = self.clock() + max(float(timeout), 0.0)
        with self._wake:
            while self._frame is not None and self.connected and not self._stop:
                left = deadline - self.clock()
                if left <= 0:
                    return False
                self._wake.wait(min(left, 0.01))
            return self._frame is None

    def clear_queries(self):
        """Stop the periodic queries (frames then go out without waiting behind a reply)."""
        with self._wake:
            self._queries.clear()
            self._wake.notify_all()

    def add_query(self, query, period):
        """Run ``query`` every ``period`` seconds while connected."""
        with self._wake:
            self._queries.append([query, float(period), 0.0])
            self._wake.notify_all()

    def set_connect_frames(self, frames):
        """Bytes written after every (re)connect, before anything else."""
        self._connect_frames = bytes(frames)

    def thread_alive(self):
        return self._thread is not None and self._thread.is_alive()

    @property
    def connected(self):
        return self.state == 'connected'

    def status(self):
        """A snapshot for diagnostics (plain values)."""

        def stats(values):
            if not values:
                return 'n/a'
            a = np.asarray(values) * 1e3
            return f'median {np.median(a):.2f} ms, p99 {np.percentile(a, 99):.2f} ms'

        return {
            'link': self.state,
            'link_state_for_s': f'{self.clock() - self.state_since:.2f}',
            'port': str(self.port_spec),
            'connects': self.connects,
            'losses': self.losses,
            'open_failures': self.open_failures,
            'last_link_error': self.last_error,
            'frames_written': self.frames_written,
            'frames_replaced_before_write': self.frames_replaced,
            'bytes_written': self.bytes_written,
            'protocol_errors': self.protocol_errors,
            'reply_timeouts': self.reply_timeouts,
            'last_protocol_error': self.last_protocol_error,
            'latency_target_to_write': stats(list(self.write_latency_s)),
            'query_round_trip': stats(list(self.query_round_trip_s)),
        }

    # --- the link thread ---------------------------------------------------------------

    def _set_state(self, state, error=''):
        if error:
            self.last_error = error
        if state != self.state:
            self.state = state
            self.state_since = self.clock()
            (log.warning if state == 'lost' else log.info)(
                'servo link %s%s', state, f': {error}' if error else ''
            )

    def _open(self):
        if not isinstance(self.port_spec, str):
            return self.port_spec
        return serial.Serial(
            self.port_spec,
            self.baud,
            timeout=self.reply_timeout,
            write_timeout=self.write_timeout,
            exclusive=True,
        )

    def _close(self):
        port, self._port = self._port, None
        if port is not None and isinstance(self.port_spec, str):
            try:
                port.close()
            except LINK_ERRORS:
                pass

    def _run(self):
        backoff = self.reconnect_min
        while not self._stop:
            if self._port is None:
                try:
                    self._port = self._open()
                    if self._connect_frames:
                        self._write(self._connect_frames)
                except LINK_ERRORS as exc:
                    self._close()
                    self.open_failures += 1
                    self._set_state(
                        'lost' if self.connects else 'connecting',
                        f'cannot open {self.port_spec}: {_reason(exc)}',
                    )
                    with self._wake:
                        self._wake.wait(backoff)
                    backoff = min(backoff * 2, self.reconnect_max)
                    continue
                backoff = self.reconnect_min
                self.connects += 1
                self._last_good_reply = self.clock()
                for q in self._queries:
                    q[2] = 0.0
                self._set_state('connected')
            try:
                self._serve_once()
            except LINK_ERRORS as exc:
                self.losses += 1
                self._set_state('lost', _reason(exc))
                self._flush()
                self._close()

    def _serve_once(self):
        with self._wake:
            now = self.clock()
            due = min((q[2] for q in self._queries), default=now + 0.1)
            if self._frame is None and not self._stop and due > now:
                self._wake.wait(min(due - now, 0.1))
            frame, self._frame = self._frame, None
        if frame is not None:
            data, tag = frame
            self._write(data)
            self.frames_written += 1
            if tag is not None:
                self.write_latency_s.append(self.clock() - tag)
            with self._wake:
                self._wake.notify_all()
        now = self.clock()
        for q in list(self._queries):
            query, period, next_due = q
            if now >= next_due:
                q[2] = now + period
                self._query(query)
                with self._wake:  # a frame that came in meanwhile goes first
                    if self._frame is not None:
                        return
        if self._queries and self.clock() - self._last_good_reply > self.link_timeout:
            raise TransportError(
                f'no good reply for {self.link_timeout:g} s (is the board '
                'powered, on this port, at this baud rate?)'
            )

    def _write(self, data):
        try:
            n = self._port.write(data)
            flush = getattr(self._port, 'flush', None)
            if flush is not None:
                flush()
        except serial.SerialTimeoutException:
            raise TransportError(f'write blocked for {self.write_timeout:g} s') from None
        if n is not None and n != len(data):
            raise TransportError(f'wrote {n} of {len(data)} bytes')
        self.bytes_written += len(data)

    def _flush(self):
        try:
            if self._port is not None and hasattr(self._port, 'reset_input_buffer'):
                self._port.reset_input_buffer()
        except LINK_ERRORS:
            pass

    def _query(self, query):
        self._flush()
        start = self.clock()
        self._write(query.request)
        reply = self._read(query.reply_length)
        if len(reply) < query.reply_length:
            self.reply_timeouts += 1
            self.protocol_errors += 1
            self.last_protocol_error = (
                f'{query.what}: {len(reply)} of {query.reply_length} reply bytes within '
                f'{self.reply_timeout:g} s'
            )
            return
        try:
            value = query.decode(reply)
        except ProtocolError as exc:
            self.protocol_errors += 1
            self.last_protocol_error = f'{query.what}: {exc}'
            self._flush()
            return
        now = self.clock()
        self.query_round_trip_s.append(now - start)
        self._last_good_reply = now
        self.results[query.what] = (value, now)
        if self.on_result is not None:
            try:
                self.on_result(query.what, value, now)
            except ServoError as exc:
                self.last_protocol_error = f'{query.what}: {exc}'

    def _read(self, n):
        deadline = self.clock() + self.reply_timeout
        out = b''
        while len(out) < n:
            chunk = self._port.read(n - len(out))
            if chunk:
                out += chunk
            elif self.clock() >= deadline:
                break
        return out


def _reason(exc):
    text = str(exc) or type(exc).__name__
    if 'returned no data' in text:
        return f'the port went away (board unplugged or powered off?): {text}'
    if 'exclusively lock' in text:
        return f'the port is in use by another program (another driver?): {text}'
    return text
