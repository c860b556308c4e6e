"""Running the simulator against a clock: the sim node's timing rules, free of rclpy.

The sim node (:mod:`fish_dynamics_sim.node`) and the replay of a bag
(:mod:`fish_bringup.replay`) share these, and ``tests/fish_dynamics_sim/test_realtime.py``
checks them with made-up clocks and arrival orders:

- :class:`TargetRamp` places each joint target on the sim's clock by its stamp and ramps it
  in over one sender interval (smoothed), so the ramps do not depend on when a message
  happened to arrive; targets that cannot be on their stamps (after a hold, a dropped stall,
  a burst placed at arrival, a reordered message) ramp from the held value and catch up at
  most :data:`CATCH_UP_SPEED` times their own pace, so the joint targets never step;
- :class:`Pacer` says how far the sim integrates on a tick: up to the clock, a late tick or a
  hiccup of up to :data:`CATCH_UP_LAG_S` catching up a few ticks' worth a tick, never past
  the newest target while targets flow, and the time of a longer stall (the process stopped,
  say) dropped rather than caught up, the ramp told so;
- :meth:`Pacer.stamp_ns` stamps a state with the ROS time it belongs to (the epoch plus its
  sim time, so stamps rise with the sim), and :meth:`Pacer.sent_time` maps a target's stamp
  back onto the sim's clock with the same epoch;
- :func:`chunks` splits a catch-up into publish-period pieces, so a late tick publishes every
  state it caught up on, stamped one period apart, rather than one state a long gap after the
  last.
"""

from collections import deque

import numpy as np

from fish_dynamics_sim.errors import SimulationError

#: A late tick integrates at most this many ticks' worth of time to catch up with the clock.
MAX_CATCH_UP_TICKS = 5
#: Behind the clock by up to this (wall s) the sim catches up, a few ticks' worth a tick (a
#: busy machine's hiccup: 0.36 s seen on a shared two-core CI machine); further behind, it
#: has been stopped (SIGSTOP, a debugger, a suspended laptop) and drops the time.
CATCH_UP_LAG_S = 1.0
#: Targets younger than this (wall s) count as flowing: the sim does not run past the newest,
#: so a stall of the sender up to this long is followed as its stamps say (as a replay of
#: the recorded targets follows it: 0.2 s here once made live and replayed runs part by
#: centimetres after the 0.2-0.3 s stalls of a loaded machine's cpg).
TARGETS_FLOWING_S = 0.5
#: A target stamped further than this (sim s) from the sim's time is from another host's
#: clock or stale: it is placed at its arrival instead.
STAMP_WINDOW_S = 0.5
#: Targets the ramp keeps (the sim interpolates between the ones around its time), unless
#: more lie ahead of the sim's time.
KEEP_TARGETS = 32
#: Behind its own times, the ramp runs the targets at most this many times as fast as they
#: were sent, until it is back on their times.
CATCH_UP_SPEED = 2.0
#: A gap between two targets' own times counts as at most this much (s) for that: a ramp
#: across a long silence lasts at most this over CATCH_UP_SPEED.
MAX_RAMP_GAP_S = 0.5


class TargetRamp:
    """Joint targets as a polyline in sim time: each through (sent + interval, value).

    ``interval`` follows the sender's rate (smoothed, each gap counted as at most twice
    the interval, so a sender's stall stretches the next ramps by at most a fifth).

    A target is placed at its own time (sent + interval) whenever it can be. It cannot when
    the polyline has run behind the targets' times: the sim held the last target past the
    newest point (the sender stalled, or this process did while targets queued), it dropped
    the time of a stall (:meth:`drop`), or a message came late or out of order. Then the
    polyline catches up at most :data:`CATCH_UP_SPEED` times as fast as the targets were
    sent: a target goes no sooner after the newest point than the time between the two
    targets' own places (at most :data:`MAX_RAMP_GAP_S`) over that speed. So the joint
    targets never step: after the sim held through a 0.7 s stall of the cpg, the jump the
    cpg made is crossed in 0.25 s, and the targets after it follow at twice their pace until
    they are back on their own times. Times always increase, and the polyline is never
    changed at or before the sim's time.
    """

    def __init__(self, n_joints, t=0.0, interval=1.0 / 50.0, keep=KEEP_TARGETS):
        self.interval = float(interval)
        self._keep = keep
        self.reset(t, np.zeros(n_joints))

    def reset(self, t, values):
        """Start again from ``values`` held from sim time ``t`` (an e-stop, a reset)."""
        # (sim time, values, the time the point's target was sent for: sent + interval)
        self.points = deque([(float(t), np.array(values, dtype=float), None)])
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
            now: the sim's time, when it may have run past the newest point (holding it).
                The polyline is never changed at or before ``now``: the target ramps in
                from the held value, from ``now``, rather than stepping the joint targets
                (a step jolts the body: 2 m/s at the head).
        """
        if self.last_sent is not None and 0 < sent - self.last_sent < 1.0:
            # a gap of a stall is not the rate: it counts as at most twice the interval
            gap = min(sent - self.last_sent, 2 * self.interval)
            self.interval = 0.8 * self.interval + 0.2 * gap
        self.last_sent = sent
        own = sent + self.interval
        self._place(own, np.array(values, dtype=float), now)
        return self.newest

    def _place(self, own, values, now):
        start, _, start_own = self.points[-1]
        stale = False
        while start_own is not None and own <= start_own + 1e-6:
            # no later than the newest target (placed at its arrival in a burst, or out of
            # order): the message that came last wins. It takes the place of the points the
            # sim has yet to reach (after ``now``) that are no older than it; after the
            # others it ramps in over one interval at the catch-up speed
            if len(self.points) > 1 and now is not None and start > now:
                self._split(now)
                self.points.pop()
                start, _, start_own = self.points[-1]
            else:
                stale = True
                break
        if now is not None and now > start:  # held past the newest point: ramp from now
            self.points.append((float(now), self.latest, start_own))
            start = float(now)
        if start_own is None:  # the first target (after a reset): in over one interval
            earliest = start + self.interval
        elif stale:  # its own time is taken: it keeps the newest's (so later ones still
            # count from their own) and comes half an interval on
            own = start_own + 1e-6
            earliest = start + self.interval / CATCH_UP_SPEED
        else:  # no faster than CATCH_UP_SPEED times the targets' own pace
            earliest = start + min(own - start_own, MAX_RAMP_GAP_S) / CATCH_UP_SPEED
        self.points.append((max(own, earliest, start + 1e-6), values, own))
        # keep ``keep`` points, but never one the sim has yet to pass: a burst of targets
        # after a stall must not push out the point the sim is between
        while (
            self._keep is not None
            and len(self.points) > self._keep
            and (now is None or self.points[1][0] <= now)
        ):
            self.points.popleft()

    def _split(self, now):
        """Put a point at ``now`` on the last segment when it spans ``now``, so that what
        follows can change without changing the polyline at or before ``now``."""
        if now is None or len(self.points) < 2:
            return
        (t0, v0, own0), (t1, v1, own1) = self.points[-2], self.points[-1]
        if t0 < now < t1:
            w = (now - t0) / (t1 - t0)
            own = None if own0 is None or own1 is None else own0 + w * (own1 - own0)
            self.points.insert(len(self.points) - 1, (float(now), v0 + w * (v1 - v0), own))

    def drop(self, now, lost):
        """The sim dropped ``lost`` s of its clock at sim time ``now`` (a stall it does not
        catch up). The targets placed after ``now`` were placed on the clock before; on the
        clock now they belong ``lost`` earlier, so those the sim is already past are gone but
        the one for ``now`` (interpolated between them), and the joint targets ramp there
        from the value held at ``now``, catching up with their own times as :meth:`add`
        does."""
        if lost <= 0:
            return
        times, table = self.series()
        held = np.array([np.interp(now, times, col) for col in table.T])
        # the held value's own time, on the clock now (None: the value since a reset)
        known = [(t, own) for t, _, own in self.points if own is not None]
        held_own = (
            np.interp(now, *zip(*known, strict=True)) - lost
            if known and now >= known[0][0]
            else None
        )
        later = [(own - lost, v) for t, v, own in self.points if t > now and own is not None]
        while len(self.points) > 1 and self.points[-1][0] > now:
            self.points.pop()
        t_last = self.points[-1][0]
        if t_last < now:
            self.points.append((float(now), held, held_own))
        else:
            self.points[-1] = (t_last, held, held_own)
        if self.last_sent is not None:
            self.last_sent -= lost
        past = [(own, v) for own, v in later if own <= now + 1e-6]
        ahead = [(own, v) for own, v in later if own > now + 1e-6]
        if past:  # the target for now: between the last the sim is past and the next
            own, v = past[-1]
            if ahead:
                own1, v1 = ahead[0]
                own, v = now, v + (now - own) / (own1 - own) * (v1 - v)
            self._place(own, v, None)
        for own, v in ahead:
            self._place(own, v, None)

    def series(self):
        """(times, table) for :meth:`Simulator.run`."""
        return (np.array([t for t, _, _ in self.points]), np.stack([v for _, v, _ in self.points]))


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

    def __init__(
        self,
        wall_now,
        ros_now_ns,
        sim_time,
        rtf,
        tick,
        sim_clock=False,
        catch_up_ticks=MAX_CATCH_UP_TICKS,
        flowing_s=TARGETS_FLOWING_S,
    ):
        self.rtf = float(rtf)
        self.tick = float(tick)
        self.sim_clock = sim_clock
        self.flowing_s = flowing_s
        self.origin = wall_now - sim_time / self.rtf
        self.epoch_ns = 0 if sim_clock else int(ros_now_ns) - round(sim_time * 1e9)
        #: a late tick catches up at most this much sim time
        self.catch_up = catch_up_ticks * self.tick
        #: behind the clock by more than this, the sim has stalled (and drops the time): it
        #: is more than a busy machine's hiccup (CATCH_UP_LAG_S), waiting for targets (up to
        #: ``flowing_s`` and an interval) and one catch-up can explain, so holding for targets
        #: never shifts the stamps
        self.max_lag = max(
            CATCH_UP_LAG_S * self.rtf, self.catch_up + flowing_s * self.rtf + 2 * self.tick
        )
        #: the worst lag behind the clock seen, sim s (a hiccup's, or a stall's)
        self.worst_lag = 0.0
        self.dropped = 0.0
        self.drops = 0

    def clock(self, wall_now):
        """The sim time the clock says it is."""
        return (wall_now - self.origin) * self.rtf

    def due(self, wall_now, sim_time, ramp=None, arrived=None):
        """The sim time to integrate to on a tick at ``wall_now``.

        Args:
            ramp: the :class:`TargetRamp` the sim follows (None: targets are held, not
                ramped): the sim does not run past its newest point while targets flow, and
                a drop of the clock is passed on to it (:meth:`TargetRamp.drop`).
            arrived: wall time the newest target arrived (None: none yet).
        """
        behind = self.clock(wall_now) - sim_time
        self.worst_lag = max(self.worst_lag, behind)
        if behind > self.max_lag:  # a stall: drop the lost time beyond one catch-up
            lost = behind - self.catch_up
            self.origin += lost / self.rtf
            if not self.sim_clock:
                self.epoch_ns += round(lost * 1e9)
            self.dropped += lost
            self.drops += 1
            behind = self.catch_up
            if ramp is not None:
                ramp.drop(sim_time, lost)
        behind = min(behind, self.catch_up)
        if ramp is not None and arrived is not None and wall_now - arrived < self.flowing_s:
            # while targets flow, never run past the newest one: after a stall the targets
            # that came meanwhile wait in the queue, and holding the last would bend the run
            behind = min(behind, ramp.newest - sim_time)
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


class JointTargets:
    """The sim's joint-target input, free of rclpy: what the node's subscriptions hand on,
    what the integrator takes, and the status it reports.

    Targets ramp in along a :class:`TargetRamp` (``interpolate``, the default) or the last
    one is held. An e-stop sets every target to 0 at once and ignores targets until it is
    released (as the servo driver sends neutral); refused targets are counted by the
    caller's :class:`~fish_msgs_py.diagnostics.Refusals`.

    Args:
        n_joints: the number of joints.
        interpolation: ``'linear'`` (ramp) or ``'hold'``.
        stale_s: targets older than this (wall s) are reported as stale.
    """

    def __init__(self, n_joints, interpolation='linear', stale_s=1.0):
        if interpolation not in ('linear', 'hold'):
            raise SimulationError(
                f"target_interpolation must be 'linear' or 'hold', received {interpolation!r}"
            )
        self.interpolate, self.stale_s = interpolation == 'linear', stale_s
        self.values = np.zeros(n_joints)
        self.ramp = TargetRamp(n_joints)
        self.estop = False
        self.received = 0
        self.ignored_in_estop = 0
        #: wall time (monotonic) of the last target taken, or None
        self.last_wall = None

    def set_estop(self, engaged, sim_time):
        """Engage or release the e-stop; returns what changed, or None."""
        engaged = bool(engaged)
        changed = engaged != self.estop
        self.estop = engaged
        if changed and engaged:
            self.reset(sim_time)
            return 'e-stop engaged: joints held at 0; targets ignored'
        return 'e-stop released: waiting for new joint targets' if changed else None

    def taking(self):
        """Whether a target message is taken now; False (and counted) while the e-stop
        holds."""
        if self.estop:
            self.ignored_in_estop += 1
        return not self.estop

    def add(self, positions, sent, sim_time, wall_now):
        """Take a target sent at sim time ``sent`` (None: place it at ``sim_time``)."""
        self.ramp.add(sim_time if sent is None else sent, positions, now=sim_time)
        self.values = np.asarray(positions, dtype=float)
        self.received += 1
        self.last_wall = wall_now

    def reset(self, sim_time):
        """Every target to 0 from ``sim_time`` on (an e-stop, a reset)."""
        self.values = np.zeros_like(self.values)
        self.ramp.reset(sim_time, self.values)

    def table(self, sim_time):
        """(times, table) for the simulator: the ramp's polyline (held at its end), or the
        last target from ``sim_time`` (hold)."""
        if not self.interpolate:
            return np.array([sim_time]), self.values[None, :]
        return self.ramp.series()

    def age(self, wall_now):
        """Wall seconds since the last target taken, or None (never)."""
        return None if self.last_wall is None else wall_now - self.last_wall

    def problems(self, wall_now, refusal=''):
        """What is wrong with the input, as /diagnostics says it: the e-stop, or targets
        that stopped coming, and ``refusal`` (what the caller says of a recent refusal; both,
        when both: refused targets are not targets); an empty list when nothing is."""
        if self.estop:
            return ['e-stop engaged: joints held at 0']
        age = self.age(wall_now)
        said = []
        if age is not None and age > self.stale_s:
            said.append(
                f'no joint targets for {age:.1f} s: holding the last (is the cpg or your '
                'controller running?)'
            )
        if refusal:
            said.append(refusal)
        return said
