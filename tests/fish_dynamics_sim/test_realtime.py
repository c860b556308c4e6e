"""The sim node's timing rules (fish_dynamics_sim.realtime) with made-up clocks.

A small event loop stands in for the node: a sender (the cpg) stamps a target with its ROS
time every 20 ms, the target arrives a little later, and the sim ticks every 20 ms; either
can be paused. Time is integer microseconds, so the loop itself adds no rounding.
"""

import numpy as np
import pytest

from fish_dynamics_sim.realtime import (
    CATCH_UP_LAG_S,
    CATCH_UP_SPEED,
    KEEP_TARGETS,
    MAX_CATCH_UP_TICKS,
    TARGETS_FLOWING_S,
    Pacer,
    TargetRamp,
    chunks,
)

DT = 0.001
TICK = 0.02
ROS_OFFSET = 1.7e9  # the ROS clock reads wall + this


def sender_value(t):
    return np.array([np.sin(2 * np.pi * t), 0.5 * np.cos(2 * np.pi * t)])


def run_loop(
    duration,
    sender_pauses=(),
    sim_pauses=(),
    delay=0.003,
    sim_clock=False,
    depth=None,
    tick_first=False,
):
    """Run the sim loop for ``duration`` wall s. Pauses are (start, length) in wall s: a
    paused sender sends nothing; a paused sim neither ticks nor takes messages (they queue,
    the newest ``depth`` of them when given, as a keep-last subscription keeps them).
    ``tick_first``: a tick due runs before the messages that arrived (the executor's order
    is not fixed).

    Returns a dict: published (sim time, stamp s), targets (sent ROS s, arrival wall s,
    placed sim s, its stamp mapped to sim s), followed (the joint targets the simulator
    integrated, one row per 1 ms step), and the pacer.
    """
    us = lambda s: int(round(s * 1e6))  # noqa: E731

    def paused(t, pauses):
        return any(us(a) <= t < us(a) + us(n) for a, n in pauses)

    pacer = Pacer(0.0, int(ROS_OFFSET * 1e9), 0.0, 1.0, TICK, sim_clock=sim_clock)
    ramp = TargetRamp(2)
    sim_time, arrived_wall = 0.0, None
    queue, published, targets, followed = [], [], [], []
    next_send, next_tick = us(TICK), us(TICK)
    for t in range(0, us(duration) + 1, 1000):
        wall = t * 1e-6
        if t >= next_send:
            next_send += us(TICK)
            if not paused(t, sender_pauses):
                sent_ros = wall + (0.0 if sim_clock else ROS_OFFSET)
                queue.append((t + us(delay), sent_ros))
                if depth is not None:
                    del queue[:-depth]
        if paused(t, sim_pauses):
            continue
        for phase in ('tick', 'take') if tick_first else ('take', 'tick'):
            if phase == 'take':
                for item in [q for q in queue if q[0] <= t]:  # the executor takes them
                    queue.remove(item)
                    sent = pacer.sent_time(item[1], sim_time, wall)
                    at = ramp.add(
                        sim_time if sent is None else sent, sender_value(item[1]), now=sim_time
                    )
                    arrived_wall = wall
                    targets.append((item[1], wall, at, sent))
                continue
            if t < next_tick:
                continue
            next_tick = t + us(TICK)
            due = pacer.due(wall, sim_time, ramp=ramp, arrived=arrived_wall)
            steps = int((due - sim_time) / DT + 1e-9)
            if steps < 1:
                continue
            times, table = ramp.series()
            for n in chunks(steps, round(TICK / DT)):
                # the targets the simulator integrates over this run, on its 1 ms steps
                grid = sim_time + DT * np.arange(1, n + 1)
                followed.append(np.column_stack([np.interp(grid, times, col) for col in table.T]))
                sim_time += n * DT
                published.append((sim_time, pacer.stamp_ns(sim_time) * 1e-9))
    return {
        'published': np.array(published),
        'targets': targets,
        'pacer': pacer,
        'ramp': ramp,
        'sim_time': sim_time,
        'followed': np.vstack(followed),
    }


def stamp_offsets(out):
    pub = out['published']
    return pub[:, 1] - pub[:, 0]


def test_steady_ticks_follow_the_clock_one_period_apart():
    out = run_loop(3.0)
    pub = out['published']
    gaps = np.diff(pub[:, 1])
    assert pub.shape[0] >= 3.0 / TICK - 3
    np.testing.assert_allclose(gaps, TICK, atol=1.5 * DT)
    assert out['pacer'].drops == 0
    # a state at sim time s is stamped with the ROS time of s: the offset never moves
    np.testing.assert_allclose(stamp_offsets(out), ROS_OFFSET, atol=1e-6)
    # each target is placed one interval after it was sent, on the sim's clock
    placed = np.array([(at - sent) for _, _, at, sent in out['targets']])
    np.testing.assert_allclose(placed, TICK, atol=1e-6)


def test_a_late_tick_publishes_every_period_it_caught_up_on():
    out = run_loop(2.0, sim_pauses=[(1.0, 0.07)])
    gaps = np.diff(out['published'][:, 1])
    # caught up in pieces of about a period (chunks: at most one and a half): no gap of the
    # 90 ms the pause left
    assert gaps.max() <= 1.5 * TICK + DT, np.sort(gaps)[-3:]
    assert out['pacer'].drops == 0
    assert out['sim_time'] == pytest.approx(2.0, abs=TICK + 2 * DT)


def pace(out, after=0.5):
    """The fastest the joint targets the sim followed changed (after ``after`` sim s, past
    the first target's ramp from rest), as a multiple of the sender's own fastest (its sine
    of amplitude 1 at 1 Hz: 2 pi per s)."""
    followed = out['followed'][int(round(after / DT)) :]
    return np.abs(np.diff(followed, axis=0)).max() / (2 * np.pi * DT)


def lateness(out):
    """Per target, how much later than one interval after its stamp it was placed (s)."""
    return np.array([at - sent - TICK for _, _, at, sent in out['targets'] if sent is not None])


def test_a_sender_stall_holds_the_sim_without_shifting_stamps_or_clamping_targets():
    # a sender stopped longer than TARGETS_FLOWING_S: the sim holds for the newest target,
    # then runs on with it
    stall = TARGETS_FLOWING_S + 0.2
    out = run_loop(3.0, sender_pauses=[(1.0, stall)])
    pacer = out['pacer']
    assert pacer.drops == 0  # waiting for targets is not a stall: no time is dropped
    np.testing.assert_allclose(stamp_offsets(out), ROS_OFFSET, atol=1e-6)
    after = [
        (sent_ros, at, sent)
        for sent_ros, _, at, sent in out['targets']
        if sent_ros - ROS_OFFSET > 1.0 + stall
    ]
    assert after and all(sent is not None for _, _, sent in after)
    late = np.array([at - sent - TICK for _, at, sent in after])
    # the sim ran on with the last target held, so the first after the stall comes late;
    # the ones after it catch up, at most twice their own pace (their places at least half
    # a send interval apart, never piled up a microsecond after the last, which stepped the
    # joint targets), until they are on their stamps again
    assert late[0] > 0.1 and np.all(np.diff(late) <= 1e-6)
    assert np.all(np.diff([at for _, at, _ in after]) >= 0.9 * TICK / CATCH_UP_SPEED)
    # (on their stamps: one interval on, and the interval, smoothed, stretched by the gap
    # comes back to 20 ms over the next second)
    back = np.argmax(late < 0.005)
    assert late[back] < 0.005 and np.all(np.abs(late[back:]) < 0.005)
    assert after[back][0] - after[0][0] <= stall + TICK  # back within the stall's length
    pub = out['published']
    hold = np.diff(pub[:, 1]).max()
    # the hold lasted no longer than the targets counted as flowing (plus their interval
    # and a tick), and the sim then caught up with the clock
    assert hold <= TARGETS_FLOWING_S + 2 * TICK + 2 * DT, hold
    assert out['sim_time'] == pytest.approx(3.0, abs=TICK + 2 * DT)
    # and the joint targets the sim follows never move faster than twice the sender's own
    # fastest: the sender's motion the stall skipped is crossed in half its time,
    # not at once (the held 0.0 met -0.87 within a step once: a jolt of 2 m/s at the head)
    assert pace(out) <= CATCH_UP_SPEED * 1.01, pace(out)


@pytest.mark.parametrize('stall', [0.15, 0.213, 0.333, 0.7, 1.5, 5.0])
def test_after_any_sender_stall_the_targets_move_at_most_twice_their_pace(stall):
    out = run_loop(3.0 + stall, sender_pauses=[(1.0, stall)])
    assert pace(out) <= CATCH_UP_SPEED * 1.01, pace(out)
    assert np.all(np.abs(lateness(out)[-25:]) < 1e-6)  # on their stamps again
    if stall < TARGETS_FLOWING_S:
        # the sim waited for it: it followed the targets as their stamps say, exactly as
        # a replay of them does (fish_bringup.replay: the same ramp, fed in order)
        assert pace(out) <= 1.01, pace(out)
        replay = TargetRamp(2, keep=None)
        for sent_ros, _, _, _ in out['targets']:
            replay.add(sent_ros - ROS_OFFSET, sender_value(sent_ros))
        times, table = replay.series()
        grid = DT * np.arange(1, out['followed'].shape[0] + 1)
        replayed = np.column_stack([np.interp(grid, times, col) for col in table.T])
        after = grid > 0.5  # past the first target, which meets a sim already running
        np.testing.assert_allclose(out['followed'][after], replayed[after], atol=1e-9)


def test_a_sim_hiccup_is_caught_up_with_every_target_on_its_stamp():
    # the CI machine once stalled the sim 0.36 s (a drop then, and a step in the joint
    # targets: 1.5 m/s at the head): caught up now, nothing is dropped
    out = run_loop(3.0, sim_pauses=[(1.0, 0.36)])
    assert out['pacer'].drops == 0
    assert out['pacer'].worst_lag == pytest.approx(0.36, abs=TICK + 2 * DT)
    np.testing.assert_allclose(stamp_offsets(out), ROS_OFFSET, atol=1e-6)
    assert np.diff(out['published'][:, 1]).max() <= 1.5 * TICK + DT
    np.testing.assert_allclose(lateness(out), 0.0, atol=1e-6)
    assert pace(out) <= 1.01, pace(out)
    assert out['sim_time'] == pytest.approx(3.0, abs=TICK + 2 * DT)


@pytest.mark.parametrize('tick_first', [False, True], ids=['messages-first', 'tick-first'])
@pytest.mark.parametrize('depth', [None, 5, 1], ids=['all-queued', 'keep-5', 'keep-1'])
@pytest.mark.parametrize(
    'sim_pauses',
    [[(1.0, CATCH_UP_LAG_S + 0.2)], [(1.0, 10.0)], [(1.0, 0.3), (1.4, 1.5)]],
    ids=['just-dropped', 'long', 'two'],
)
def test_a_stall_the_sim_drops_never_steps_the_joint_targets(sim_pauses, depth, tick_first):
    # stopped past CATCH_UP_LAG_S, the sim drops the time: the targets that queued (all of
    # them, or a keep-last subscription's newest) and those after it ramp from the held value
    # to where they belong on the clock after the drop, whichever the executor ran first
    out = run_loop(
        sum(n for _, n in sim_pauses) + 4.0,
        sim_pauses=sim_pauses,
        depth=depth,
        tick_first=tick_first,
    )
    pacer = out['pacer']
    assert pacer.drops == 1
    assert pace(out) <= CATCH_UP_SPEED * 1.01, pace(out)
    np.testing.assert_allclose(lateness(out)[-25:], 0.0, atol=1e-6)
    assert np.all(np.diff(out['ramp'].series()[0]) > 0)


def test_a_target_after_a_long_silence_ramps_in_from_the_held_value():
    # the first target reaches a sim that has held zeros for a second (a late discovery)
    pacer = Pacer(0.0, int(ROS_OFFSET * 1e9), 0.0, 1.0, TICK)
    ramp = TargetRamp(2)
    at = ramp.add(1.0, [0.8, -0.4], now=1.0)
    times, table = ramp.series()
    assert at == pytest.approx(1.0 + TICK)
    assert np.interp(1.0, times, table[:, 0]) == 0.0  # still held at the sim's time
    assert np.interp(1.0 + TICK / 2, times, table[:, 0]) == pytest.approx(0.4)
    assert pacer.drops == 0


def test_a_process_stall_drops_the_time_once_and_stamps_stay_on_the_ros_clock():
    out = run_loop(14.0, sim_pauses=[(2.0, 10.0)])
    pacer = out['pacer']
    assert pacer.drops == 1
    catch_up = MAX_CATCH_UP_TICKS * TICK
    assert pacer.dropped == pytest.approx(10.0 - catch_up, abs=2 * TICK)
    offsets = stamp_offsets(out)
    # stamps rise strictly, and jump once by the dropped time
    assert np.all(np.diff(out['published'][:, 1]) > 0)
    assert offsets[0] == pytest.approx(ROS_OFFSET, abs=1e-6)
    assert offsets[-1] == pytest.approx(ROS_OFFSET + pacer.dropped, abs=1e-6)
    # after the stall, a target stamped now still maps onto the sim's clock: the sim's
    # stamps and the targets' placing shifted together
    last_ros, last_wall, _, sent = out['targets'][-1]
    assert sent is not None
    assert sent == pytest.approx(
        pacer.clock(last_wall) - (last_wall + ROS_OFFSET - last_ros), abs=1e-6
    )


def test_on_sim_clock_a_stall_leaves_the_stamps_as_sim_time():
    out = run_loop(6.0, sim_pauses=[(1.0, 3.0)], sim_clock=True)
    assert out['pacer'].drops == 1
    np.testing.assert_allclose(stamp_offsets(out), 0.0, atol=1e-6)


@pytest.mark.parametrize(
    'stamp, expected',
    [
        (0.0, None),  # no stamp: placed at its arrival
        (ROS_OFFSET + 10.0 - 3.0, None),  # three seconds stale
        (ROS_OFFSET + 10.0 + 100.0, None),  # another host's clock
        (ROS_OFFSET + 9.99, 9.99),
    ],
)
def test_sent_time_places_by_stamp_only_near_the_sims_clock(stamp, expected):
    pacer = Pacer(10.0, int((ROS_OFFSET + 10.0) * 1e9), 10.0, 1.0, TICK)
    got = pacer.sent_time(stamp, 10.0, 10.0)
    assert (got is None) if expected is None else got == pytest.approx(expected, abs=1e-6)


def test_the_ramp_follows_the_senders_rate_and_keeps_times_increasing():
    ramp = TargetRamp(1)
    for k in range(40):  # a 10 Hz sender
        ramp.add(0.1 * k, [float(k)])
    assert ramp.interval == pytest.approx(0.1, rel=1e-3)
    newest, before = ramp.newest, ramp.series()
    at = ramp.add(0.5, [99.0])  # a late, reordered message: the message that came last wins
    times, table = ramp.series()
    # half an interval after the newest (not a microsecond after it, which stepped), the
    # rest as it was (less the oldest: the ramp keeps KEEP_TARGETS points)
    assert at == pytest.approx(newest + ramp.interval / CATCH_UP_SPEED)
    assert table[-1, 0] == 99.0 and times.size == KEEP_TARGETS
    np.testing.assert_array_equal(times[:-1], before[0][1:])
    np.testing.assert_array_equal(table[:-1], before[1][1:])
    # the same with the sim between the last two points: the message replaces the newest,
    # half an interval on, and nothing at or before the sim's time changes
    now = ramp.newest - 0.05
    seen = np.interp(now, times, table[:, 0])
    at = ramp.add(0.6, [-99.0], now=now)
    times, table = ramp.series()
    assert np.interp(now, times, table[:, 0]) == pytest.approx(seen)
    assert at == pytest.approx(now + ramp.interval / CATCH_UP_SPEED)
    assert table[-1, 0] == -99.0
    assert 99.0 not in table[:, 0] and np.all(np.diff(times) > 0)
    ramp.reset(7.0, [0.0])
    times, table = ramp.series()
    assert times.tolist() == [7.0] and table.tolist() == [[0.0]]


def test_random_stalls_of_both_never_step_the_joint_targets():
    # sender and sim stopped at random (overlapping, short and long), a keep-last queue or
    # none, either executor order: the joint targets the sim follows never move faster than
    # twice the sender's pace, their times always rise, and they end on their stamps. (The
    # bound is 2.1, not 2: the smoothed interval shrinks back after a gap, placing targets
    # up to 4 % closer than they were sent.)
    rng = np.random.default_rng(7)

    def pauses():
        return [
            (
                rng.uniform(0.6, 3.0),
                rng.uniform(0.01, 0.4) if rng.random() < 0.5 else rng.uniform(0.4, 2.5),
            )
            for _ in range(rng.integers(0, 3))
        ]

    for k in range(36):
        sender, sim = pauses(), pauses()
        out = run_loop(
            6.0 + sum(n for _, n in sender + sim),
            sender_pauses=sender,
            sim_pauses=sim,
            depth=(None, 5, 1)[k % 3],
            tick_first=bool(k % 2),
        )
        where = (sender, sim, k)
        assert pace(out) <= 2.1, (pace(out), where)
        assert np.all(np.diff(out['ramp'].series()[0]) > 0), where
        np.testing.assert_allclose(lateness(out)[-10:], 0.0, atol=1e-6, err_msg=str(where))


@pytest.mark.parametrize(
    'steps, per, expected',
    [
        (20, 20, [20]),
        (21, 20, [21]),
        (19, 20, [19]),
        (1, 20, [1]),
        (30, 20, [15, 15]),
        (39, 20, [20, 19]),
        (100, 20, [20] * 5),
    ],
)
def test_chunks(steps, per, expected):
    assert chunks(steps, per) == expected


def test_joint_targets_estop_zeroes_holds_and_counts_what_it_ignores():
    from fish_dynamics_sim.realtime import JointTargets

    t = JointTargets(3, 'hold', stale_s=1.0)
    assert t.taking()
    t.add([0.1, 0.2, 0.3], None, 5.0, wall_now=100.0)
    times, table = t.table(5.0)
    assert list(times) == [5.0] and table.tolist() == [[0.1, 0.2, 0.3]]
    assert t.set_estop(True, 5.0).startswith('e-stop engaged')
    assert t.set_estop(True, 5.0) is None  # no change, nothing said
    assert t.table(6.0)[1].tolist() == [[0.0, 0.0, 0.0]]
    assert not t.taking() and not t.taking()
    assert (t.ignored_in_estop, t.received) == (2, 1)
    assert t.problems(wall_now=200.0) == ['e-stop engaged: joints held at 0']
    assert t.set_estop(False, 6.0).startswith('e-stop released')
    assert t.taking()


def test_joint_targets_say_stale_and_refused_together():
    from fish_dynamics_sim.realtime import JointTargets

    t = JointTargets(2)
    assert t.problems(wall_now=10.0) == [] and t.age(10.0) is None  # never: not stale
    t.add([0.0, 0.0], 0.0, 0.0, wall_now=10.0)
    assert t.problems(wall_now=10.9) == []
    said = t.problems(wall_now=12.5, refusal='joint targets refused: 2 names')
    assert said[0].startswith('no joint targets for 2.5 s') and said[1].endswith('2 names')


def test_joint_targets_refuse_an_unknown_interpolation():
    from fish_dynamics_sim.errors import SimulationError
    from fish_dynamics_sim.realtime import JointTargets

    with pytest.raises(SimulationError, match="'linear' or 'hold', received 'cubic'"):
        JointTargets(2, 'cubic')
