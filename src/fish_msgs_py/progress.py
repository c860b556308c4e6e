"""The suite's progress bars: tqdm on stderr, for the offline tools (no ROS).

tqdm redraws one line in place on a terminal; elsewhere (a log file, a pipe, CI) it writes
at most every :data:`LOG_INTERVAL_S`. A run shorter than :data:`DELAY_S` shows nothing.
"""

import sys

#: A run that ends within this many seconds shows no bar.
DELAY_S = 1.0
#: Seconds between two updates of a bar that does not go to a terminal.
LOG_INTERVAL_S = 5.0


class _Watched:
    """A stream that notes whether anything was written to it (tqdm's bar or not)."""

    def __init__(self, stream):
        self.stream, self.wrote = stream, False

    def write(self, text):
        self.wrote = self.wrote or bool(text)
        return self.stream.write(text)

    def __getattr__(self, name):  # flush, isatty, fileno, encoding ... of the stream
        return getattr(self.stream, name)


class Progress:
    """A progress bar of ``total`` (seconds simulated, tasks, frames) called with the
    amount done so far.

    Args:
        total: the amount the bar fills at (0 or None: unknown).
        label: what is running (the bar's description).
        stream: where the bar goes (default stderr).
        enabled: False shows nothing (``--json`` output stays clean).
        unit: the unit of ``total``, as shown after the counts.
    """

    def __init__(self, total, label, stream=None, enabled=True, unit=' s'):
        from tqdm import tqdm

        stream = stream or sys.stderr
        tty = hasattr(stream, 'isatty') and stream.isatty()
        self._stream = _Watched(stream)
        self.bar = tqdm(
            total=total or None,
            desc=label,
            unit=unit.strip() or 'it',
            file=self._stream,
            disable=not enabled,
            delay=DELAY_S,
            mininterval=0.1 if tty else LOG_INTERVAL_S,
            dynamic_ncols=True,
        )

    def update(self, done, total=None):
        """``done`` of ``total`` (the bar's own total when None) are done now; the bar
        closes when it is full."""
        if self.bar.disable:  # not enabled, or full and closed
            return
        if total and total != self.bar.total:
            self.bar.total = total
        self.bar.update(done - self.bar.n)
        if self.bar.total and done >= self.bar.total:
            # a bar tqdm drew it ends itself; one that every update was held back from
            # (the log interval) is drawn once, full, here
            if not self._stream.wrote and self.bar.format_dict['elapsed'] >= DELAY_S:
                self.bar.refresh()  # the full bar, where the interval held every update back
                self._stream.write('\n')
            self.bar.close()

    __call__ = update
