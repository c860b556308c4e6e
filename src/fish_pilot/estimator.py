"""The swimming direction under the wobble: a per-cycle average of the head pose.

A swimming fish's head swings from side to side at the tail-beat frequency f, by several
degrees of yaw and a centimetre or two. Steering on the raw yaw would chase that swing. The
filter therefore averages the head pose (position and unwrapped yaw) over exactly one
tail-beat period T = 1/f, which removes the swing and all its harmonics (a boxcar of length
T has zeros at f, 2f, ...). A boxcar is T/2 late, so the estimate is moved forward by the
per-cycle mean rates ((value now - value one period ago) / T, wobble-free for the same
reason) times T/2 plus the pose's age.

Poses that jump further than the fish could swim since the last good one (a mis-tracked
frame, the markers swapped) are dropped and counted; after ``reacquire_after`` such poses in
a row the fish is taken to really be there (the filter restarts from them).
"""

import math
from bisect import bisect_right
from collections import deque
from dataclasses import dataclass
from functools import reduce
from itertools import islice
from operator import add

from fish_pilot.geometry import wrap


@dataclass(frozen=True)
class Estimate:
    """The filtered swimming state, moved forward to the time asked for.

    Attributes:
        t: time of the estimate, s.
        x, y: position of the head centre, m (``tank``).
        heading: swimming direction (per-cycle mean of the head yaw), rad, unwrapped.
        vx, vy: per-cycle mean velocity, m/s.
        yaw_rate: per-cycle mean yaw rate, rad/s.
        age: time since the newest pose, s.
        full: whether a whole period of poses is in (otherwise a shorter average).
    """

    t: float
    x: float
    y: float
    heading: float
    vx: float
    vy: float
    yaw_rate: float
    age: float
    full: bool

    @property
    def position(self):
        return (self.x, self.y)

    @property
    def speed(self):
        return math.hypot(self.vx, self.vy)


class PoseFilter:
    """Per-cycle average of head poses with jump rejection (see the module doc).

    Args:
        max_speed: fastest the fish can swim, m/s; a pose further from the last good one than
            ``max_speed`` times the time between them plus ``jump_tolerance`` is dropped.
        jump_tolerance: allowance for tracking noise, m.
        max_yaw_jump: largest yaw change accepted between two poses, rad (a marker swap
            flips the yaw by pi).
        reacquire_after: dropped poses in a row after which the filter restarts.
        history: seconds of poses kept (at least the longest period used).
    """

    def __init__(
        self, max_speed=0.6, jump_tolerance=0.05, max_yaw_jump=1.5, reacquire_after=5, history=4.0
    ):
        self.max_speed = float(max_speed)
        self.jump_tolerance = float(jump_tolerance)
        self.max_yaw_jump = float(max_yaw_jump)
        self.reacquire_after = int(reacquire_after)
        self.history = float(history)
        self.samples = deque()  # (t, x, y, unwrapped yaw)
        # beside each pose, the trapezoid of x, y and yaw over the time from the pose before
        # (0 for a first pose): what a window sums over its whole segments
        self.areas = (deque(), deque(), deque())
        self.times = deque()  # each pose's stamp (where a window starts is searched in)
        self.dropped = 0
        self.dropped_in_row = 0
        self.restarts = 0

    def reset(self):
        """Forget every pose (after a gap, or the fish moved by hand)."""
        self.samples.clear()
        for column in (*self.areas, self.times):
            column.clear()
        self.dropped_in_row = 0

    @property
    def newest_time(self):
        return self.samples[-1][0] if self.samples else None

    def add(self, t, x, y, yaw):
        """Add a pose; returns False when it was dropped as a jump (or out of order)."""
        if not all(math.isfinite(v) for v in (t, x, y, yaw)):
            self.dropped += 1
            return False
        if self.samples:
            t0, x0, y0, yaw0 = self.samples[-1]
            if t <= t0:
                self.dropped += 1  # out of order or repeated: not news
                return False
            step = wrap(yaw - yaw0)
            reach = self.max_speed * (t - t0) + self.jump_tolerance
            if math.hypot(x - x0, y - y0) > reach or abs(step) > self.max_yaw_jump:
                self.dropped_in_row += 1
                if self.dropped_in_row < self.reacquire_after:
                    self.dropped += 1
                    return False
                self.restarts += 1
                self.reset()
                self._append((t, x, y, yaw))
                return True
            yaw = yaw0 + step
        self.dropped_in_row = 0
        self._append((t, x, y, yaw))
        while self.samples and self.samples[0][0] < t - self.history:
            self.samples.popleft()
            for column in (*self.areas, self.times):
                column.popleft()
        return True

    def _append(self, sample):
        if self.samples:
            previous = self.samples[-1]
            dt = sample[0] - previous[0]
            for i, column in enumerate(self.areas):
                column.append(0.5 * (previous[i + 1] + sample[i + 1]) * dt)
        else:
            for column in self.areas:
                column.append(0.0)
        self.samples.append(sample)
        self.times.append(sample[0])

    def span(self):
        """Seconds of poses held."""
        return self.samples[-1][0] - self.samples[0][0] if self.samples else 0.0

    def estimate(self, period, now=None):
        """The :class:`Estimate` at ``now`` (default: the newest pose) over ``period`` s, or
        None with fewer than two poses."""
        if len(self.samples) < 2 or not period > 0:
            return None
        t1 = self.samples[-1][0]
        now = t1 if now is None else now
        window = min(period, self.span())
        t0 = t1 - window
        means, starts = _window(self.samples, t0, t1, self.areas, self.times)
        mx, my, myaw = (m / window for m in means)
        last = self.samples[-1]
        rates = [(last[i + 1] - starts[i]) / window for i in range(3)]
        lead = window / 2.0 + (now - t1)
        return Estimate(
            t=now,
            x=mx + rates[0] * lead,
            y=my + rates[1] * lead,
            heading=myaw + rates[2] * lead,
            vx=rates[0],
            vy=rates[1],
            yaw_rate=rates[2],
            age=now - t1,
            full=window >= period * 0.999,
        )


def _window(samples, t0, t1, areas=None, times=None):
    """Integrals of x, y, yaw over [t0, t1] (linear between samples) and their values at t0.

    Only the samples from the last one at or before t0 on are visited (the older ones add
    nothing): a cost of the window's length, not of the history's. With ``areas`` (the
    filter's trapezoid per segment, beside each sample) the whole segments are summed from
    them, and with ``times`` (each sample's stamp) the window's start is found by bisection.
    The sums are taken in the same order and with the same operations as over every
    sample (a segment wholly inside the window starts at its first sample exactly), so the
    figures do not change.
    """
    if not samples[-1][0] > t0:  # t0 is the newest sample itself (a zero window)
        return [0.0, 0.0, 0.0], list(samples[-1][1:])
    # the first sample after t0, the second at least: samples[k - 1] is at or before t0
    if times is not None:
        k = max(1, bisect_right(times, t0))
    else:
        k = len(samples) - 1
        while k > 1 and samples[k - 1][0] > t0:
            k -= 1
    previous, sample = samples[k - 1], samples[k]
    ta, tb = previous[0], sample[0]
    lo = max(ta, t0)
    u = (lo - ta) / (tb - ta)
    start = [previous[i] + u * (sample[i] - previous[i]) for i in (1, 2, 3)]
    sums = [0.5 * (start[i] + sample[i + 1]) * (tb - lo) for i in range(3)]
    if areas is not None:  # the segments after the first, in order
        whole = [islice(column, k + 1, None) for column in areas]
        return [reduce(add, w, s) for w, s in zip(whole, sums, strict=True)], start
    sx, sy, syaw = sums
    previous = sample
    for sample in islice(samples, k + 1, None):
        ta, tb = previous[0], sample[0]
        sx += 0.5 * (previous[1] + sample[1]) * (tb - ta)
        sy += 0.5 * (previous[2] + sample[2]) * (tb - ta)
        syaw += 0.5 * (previous[3] + sample[3]) * (tb - ta)
        previous = sample
    return [sx, sy, syaw], start
