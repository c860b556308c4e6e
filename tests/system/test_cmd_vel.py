"""cmd_vel over real DDS: `fish up` (sim, virtual camera, tracker, pilot on head_pose, all on
the sim's /clock) driven like a mobile base. Every figure is from the odom stamps and the
pilot's state (sim time); the deadlines only keep a hang from lasting."""

import math
import time

import numpy as np
from geometry_msgs.msg import Twist, TwistStamped
from test_closed_loop import Track, start  # the closed loop's helpers

from fish_msgs_py import qos
from fish_pilot.velocity import VelocityMap


def twist(v, w):
    msg = Twist()
    msg.linear.x, msg.angular.z = float(v), float(w)
    return msg


def test_a_cmd_vel_step_swims_forward_a_storm_keeps_the_newest_and_a_timeout_rests(fish_up, probe):
    start(fish_up, (0.7, 1.0, 0.0))
    track = Track(probe)
    pub = probe.node.create_publisher(Twist, '/fish/cmd_vel', qos.LATEST)
    stamped = probe.node.create_publisher(TwistStamped, '/fish/cmd_vel_stamped', qos.LATEST)
    probe.spin_until(lambda: pub.get_subscription_count() >= 1, 60, 'the pilot on cmd_vel')
    # a storm: 1,000 commands back to back, the last 0.12 m/s; only the newest counts. Its
    # messages are best effort: a storm sent before the pilot's reader has matched is lost,
    # so storms go every 2 s until one is taken
    deadline = time.monotonic() + 60.0
    while (track.state()['velocity'] or {}).get('commanded') != [0.12, 0.0]:
        assert time.monotonic() < deadline, 'no storm taken in 60 s'
        for k in range(1, 1001):
            pub.publish(twist(0.12 * k / 1000, 0.0))
        probe.spin_for(2.0)
    assert track.state()['mode'] == 'velocity'
    assert track.state()['switch'] == 'cmd_vel took over from idle'
    # the tracker has the fish (the pilot needs a period of poses): swimming
    while track.state()['status'] != 'swimming':
        pub.publish(twist(0.12, 0.0))
        probe.spin_for(0.1)
        assert time.monotonic() < deadline + 60.0, f'never swimming: {track.state()}'
    # then a teleop's 10 Hz for 6 s of sim time; meanwhile two bad commands on the stamped
    # topic, one at a time (its reader keeps only the newest: a second would replace the
    # first before the pilot reads it)
    begin = track.now()
    bad = TwistStamped()
    bad.header.frame_id = 'tank'
    bad.twist = twist(0.3, 0.0)
    nan = TwistStamped()
    nan.header.frame_id = 'fish_head'
    nan.twist = twist(math.nan, 0.0)
    queue, sent = [bad, nan], 0
    # and until the speed PI has settled, the gait in force unchanged for three of its periods
    # (on a loaded machine the poses come late and the PI takes longer), or 40 s have passed
    command, changed = track.state()['command'], track.now()

    def settling():
        steady = track.now() - changed >= 3.0 / command.get('frequency', 1.0)
        return not steady and track.now() < begin + 40.0

    while track.now() < begin + 6.0 or track.state()['velocity']['refused'] < 2 or settling():
        pub.publish(twist(0.12, 0.0))
        if track.state()['command'] != command:
            command, changed = track.state()['command'], track.now()
        refused = track.state()['velocity']['refused']
        if queue and sent == refused and track.now() > begin + 2.0:
            stamped.publish(queue.pop(0))  # once; the next when this one is counted
            sent += 1
        probe.spin_for(0.1)
        assert track.now() < begin + 60.0, f'the bad commands were not refused: {queue}'
    state = track.state()
    assert state['velocity']['refused'] == 2
    assert state['velocity']['commanded'] == [0.12, 0.0]  # the last good one goes on
    assert 'finite' in state['velocity']['refusal']
    swum = track.array(begin)
    # the steady speed over the last two periods of the gait in force (odom, sim time):
    # within 10 % of the reachable range of the command, as offline
    period = 1.0 / state['command']['frequency']
    last = swum[swum[:, 0] >= swum[-1, 0] - 2 * period]
    speed = np.hypot(*(last[-1, 1:3] - last[0, 1:3])) / (last[-1, 0] - last[0, 0])
    reachable = np.ptp(VelocityMap.load().speed)
    assert abs(speed - 0.12) <= 0.1 * reachable, (speed, reachable)
    assert swum[-1, 1] - swum[0, 1] > 0.3  # forward along +x (0.12 m/s for 6 s, less the start)
    assert abs(swum[-1, 2] - 1.0) < 0.3
    # no more commands: by the pilot's clock (sim time), cmd_vel_timeout later it rests
    assert track.wait_state(lambda s: s['status'] == 'timeout', 10.0, 'the timeout')
    timed_out = track.state()
    assert timed_out['velocity']['age_s'] > 0.5
    assert timed_out['command']['M'] == 0.0
    track.wait_sim(7.0, 'the fish coming to rest')
    rest = track.array(track.now() - 2.0)
    assert np.hypot(*(rest[-1, 1:3] - rest[0, 1:3])) < 0.03  # under 1.5 cm/s over 2 s
