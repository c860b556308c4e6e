"""Running the simulator against a clock: the sim node's timing rules, free of rclpy.

The sim node (:mod:`fish_dynamics_sim.node`) and the replay of a bag
(:mod:`fish_bringup.replay`) share these, and ``tests/fish_dynamics_sim/test_realtime.py``
checks them with made-up clocks and arrival orders:

- :class:`TargetRamp` places each joint target on the sim's clock by its stamp and ramps it
  in over one sender interval (smoothed), so the ramps do not depend on when a message
  happened to arrive;
- :class:`Pacer` says how far the sim integrates on a tick: up to the clock, a late tick
  catching up at most a few ticks' worth, never past the newest target while targets flow,
  and the time of a stall (the process stopped, say) dropped rather than caught up;
- :meth:`Pacer.stamp_ns` stamps a state with the ROS time it belongs to (the epoch plus its
  sim time, so stamps rise with the sim), and :meth:`Pacer.sent_time` maps a target's stamp
  back onto the sim's clock with the same epoch;
- :func:`chunks` splits a catch-up into publish-period pieces, so a late tick publishes every
  state it caught up on, stamped one period apart, rather than one state a long gap after the
  last.
"""

from collections import deque

import numpy as np

#: A late tick integrates at most this many ticks' worth of time to catch up with the clock.
MAX_CATCH_UP_TICKS = 5
#: Targets younger than this (wall s) count as flowing: the sim does not run past the newest.
TARGETS_FLOWING_S = 0.2
#: A target stamped further than this (sim s) from the sim's time is from another host's
#: clock or stale: it is placed at its arrival instead.
STAMP_WINDOW_S = 0.5
#: Targets the ramp keeps (the sim interpolates between the ones around its time).
KEEP_TARGETS = 32


class TargetRamp:
    """Joint targets as a polyline in sim time: each through (sent + interval, value).

    ``interval`` follows the sender's rate (smoothed, each gap counted as at most twice
    the interval, so a sender's stall stretches the next ramps by at most a fifth); a
    target that would land at or before the newest point (a late or reordered message) goes
    just after it, so the polyline's times always increase.
    """

    def __init__(self, n_joints, t=0.0, interval=1.0 / 50.0, keep=KEEP_TARGETS):
        self.interval = float(interval)
        self._keep = keep
        self.reset(t, np.zeros(n_joints))

    def reset(self, t, values):
        """Start again from ``values`` held from sim time ``t`` (an e-stop, a reset)."""
        self.points = deque([(float(t), np.array(values, dtype=float))], maxlen=self._keep)
        self.last_sent = None

    @property
    def newest(self):
        """Sim time of the newest point."""
        return self.points[-1][0]

    @property
    def latest(self):
        """Values of the newest target."""
        return self.points[-1][1]

    def add(self, sent, values, now=None):
        """Add a target sent at sim time ``sent``; returns the sim time it is reached at.

        Args:
            now: the sim's time, when it may have run past the newest point (holding it:
                the sender stalled, or this process did while targets queued). The polyline
                is never changed at or before ``now``: the target ramps in from the held
                value, from ``now``, over one interval, rather than stepping the joint
                targets (which jolts the body: 2 m/s at the head).
        """
        if self.last_sent is not None and 0 < sent - self.last_sent < 1.0:
            # a gap of a stall is not the rate: it counts as at most twice the interval
            gap = min(sent - self.last_sent, 2 * self.interval)
            self.interval = 0.8 * self.interval + 0.2 * gap
        self.last_sent = sent
        earliest = self.newest + 1e-6
        if now is not None and now > self.newest:
            self.points.append((float(now), self.latest))
            earliest = now + self.interval
        at = max(sent + self.interval, earliest)
        self.points.append((at, np.array(values, dtype=float)))
        return at

    def series(self):
        """(times, table) for :meth:`Simulator.run`."""
        return (np.array([t for t, _ in self.points]),
                np.stack([v for _, v in self.points]))


class Pacer:
    """Which sim time the sim integrates to at a wall time, and its stamps.

    Args:
        wall_now: the monotonic clock now, s.
        ros_now_ns: the ROS time now, ns (the time a state at ``sim_time`` is stamped with).
        sim_time: the sim's time now, s.
        rtf: sim seconds per wall second.
        tick: sim seconds per tick (one publish period).
        sim_clock: the sim publishes /clock: a stamp is the sim time itself, and a dropped
            stall leaves the stamps alone (the clock just waited).
    """

    def __init__(self, wall_now, ros_now_ns, sim_time, rtf, tick, sim_clock=False,
                 catch_up_ticks=MAX_CATCH_UP_TICKS, flowing_s=TARGETS_FLOWING_S):
        self.rtf = float(rtf)
        self.tick = float(tick)
        self.sim_clock = sim_clock
        self.flowing_s = flowing_s
        self.origin = wall_now - sim_time / self.rtf
        self.epoch_ns = 0 if sim_clock else int(ros_now_ns) - round(sim_time * 1e9)
        #: a late tick catches up at most this much sim time
        self.catch_up = catch_up_ticks * self.tick
        #: behind the clock by more than this, the sim has stalled (and drops the time): it
        #: is more than waiting for targets (up to ``flowing_s`` and an interval) and one
        #: catch-up can explain, so holding for targets never shifts the stamps
        self.max_lag = self.catch_up + flowing_s * self.rtf + 2 * self.tick
        self.dropped = 0.0
        self.drops = 0

    def clock(self, wall_now):
        """The sim time the clock says it is."""
        return (wall_now - self.origin) * self.rtf

    def due(self, wall_now, sim_time, newest=None, arrived=None):
        """The sim time to integrate to on a tick at ``wall_now``.

        Args:
            newest: sim time of the newest target (None: targets are held, not ramped).
            arrived: wall time the newest target arrived (None: none yet).
        """
        behind = self.clock(wall_now) - sim_time
        if behind > self.max_lag:  # a stall: drop the lost time beyond one catch-up
            lost = behind - self.catch_up
            self.origin += lost / self.rtf
            if not self.sim_clock:
                self.epoch_ns += round(lost * 1e9)
            self.dropped += lost
            self.drops += 1
            behind = self.catch_up
        behind = min(behind, self.catch_up)
        if newest is not None and arrived is not None and wall_now - arrived < self.flowing_s:
            # while targets flow, never run past the newest one: after a stall the targets
            # that came meanwhile wait in the queue, and holding the last would bend the run
            behind = min(behind, newest - sim_time)
        return sim_time + max(behind, 0.0)

    def stamp_ns(self, sim_time):
        """The ROS time (ns) of the state at ``sim_time``."""
        return self.epoch_ns + round(sim_time * 1e9)

    def sent_time(self, stamp_s, sim_time, wall_now):
        """The sim time a target stamped ``stamp_s`` (ROS s) was sent at, or None when it
        cannot be placed by its stamp (no stamp, another host's clock, stale): then it is
        placed at its arrival."""
        if stamp_s <= 0:
            return None
        sent = stamp_s - self.epoch_ns * 1e-9
        if sim_time - STAMP_WINDOW_S < sent < max(sim_time, self.clock(wall_now)) + STAMP_WINDOW_S:
            return sent
        return None


def chunks(steps, per_tick):
    """Split ``steps`` integration steps into near-equal runs of about ``per_tick`` steps
    each (one publish per run): 21 of 20 stays one run, 100 of 20 is five."""
    n = max(1, round(steps / max(per_tick, 1)))
    base, extra = divmod(steps, n)
    return [base + (1 if i < extra else 0) for i in range(n)]
