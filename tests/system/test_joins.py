"""The control loop never stalls when a process joins the graph (issue 10, item 0).

Before the per-role Fast DDS profiles, one join in three froze the cpg's or the sim's
publish() for about 330 ms (a shared-memory port's healthy check, see fish_msgs_py.dds).
Here `fish up --record` runs with the camera and the tracker while a process joins every
2 s, alternately `fish gait` and a bare rclpy node with Fast DDS's own defaults (shared
memory included); then the bag's stamps are checked. The worst gaps in milliseconds are
printed by benchmarks/bench_join_stall.py; the bound here is what tells a freeze of that kind
from a tick a busy machine runs late.
"""

import math
import os
import subprocess
import sys
import time

import numpy as np

BARE = r"""
import os, time
for v in ('FASTDDS_DEFAULT_PROFILES_FILE', 'FASTRTPS_DEFAULT_PROFILES_FILE', 'FISH_DDS_AUTO'):
    os.environ.pop(v, None)  # Fast DDS's defaults: shared memory and UDP
if 'FISH_DDS_RANGE' in os.environ:
    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = os.environ.pop('FISH_DDS_RANGE')
import rclpy
from sensor_msgs.msg import JointState
from nav_msgs.msg import Odometry
rclpy.init()
node = rclpy.create_node('joiner')
got = []
node.create_subscription(JointState, '/fish/joint_targets', got.append, 10)
node.create_subscription(Odometry, '/fish/odom', got.append, 10)
end = time.monotonic() + 1.5
while time.monotonic() < end:
    rclpy.spin_once(node, timeout_sec=0.05)
node.destroy_node()
rclpy.try_shutdown()
"""


def test_joins_leave_no_gap_in_joint_targets_and_no_jump_in_odom(fish_up, tmp_path):
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    from fish_msgs_py.bags import bag_parts

    bag = tmp_path / 'joins'
    # open water: 20 s of cruising from the centre meets the wall, whose contact jolts the
    # head faster than the 1 m/s this test takes for a freeze's catch-up (seen: 1.09 m/s)
    run = fish_up('--record', bag, '--record-exclude', '/camera/image_raw',
                  '--set', 'sim.camera_width=320', '--set', 'sim.camera_height=240',
                  '--set', 'sim.walls=false')
    run.wait_for('[fish up] ready', 60)
    time.sleep(2.0)
    joins_from = time.time()  # the stamps are ROS (system) time
    joiners = []
    for k in range(8):
        if k % 2:
            cmd = [sys.executable, '-m', 'fish_bringup.cli', 'gait',
                   ('cruising_straight', 'cruising_turn')[(k // 2) % 2], '--timeout', '20']
        else:
            cmd = [sys.executable, '-c', BARE]
        joiners.append(subprocess.Popen(cmd, env=os.environ.copy(),
                                        stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL))
        time.sleep(2.0)
    for p in joiners:
        p.wait(60)
    time.sleep(1.0)
    assert run.stop() == 0, run.text()[-3000:]
    stamps = {'/fish/joint_targets': [], '/fish/odom': []}
    odom_xy = []
    with AnyReader(bag_parts(bag), default_typestore=get_typestore(Stores.ROS2_JAZZY)) as r:
        conns = [c for c in r.connections if c.topic in stamps]
        for conn, _, raw in r.messages(connections=conns):
            msg = r.deserialize(raw, conn.msgtype)
            stamps[conn.topic].append(msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9)
            if conn.topic == '/fish/odom':
                odom_xy.append((msg.pose.pose.position.x, msg.pose.pose.position.y))
    period = 0.02  # both at 50 Hz
    for topic, s in stamps.items():
        s = np.array(s)
        assert s.size > 20 / period * 0.9, (topic, s.size)  # the whole run is there
        gaps = np.diff(s)
        assert np.all(gaps > 0), topic
        print(f'{topic}: {s.size} stamps, worst gaps {np.round(np.sort(gaps)[-3:] * 1e3, 1)} ms, '
              f'{np.mean(gaps > 3 * period):.2%} over {3 * period * 1e3:.0f} ms')
        # the freeze held publish() for a healthy check's 333 ms; a tick that a busy
        # two-core machine schedules late (seen: 63 ms once, unloaded) is not that. Under
        # 300 ms no such freeze can hide; the worst gaps are bench_join_stall.py's figures
        assert gaps.max() < 0.300, (topic, np.sort(gaps)[-5:])
        # and the stream stays regular: late ticks are rare (seen: 0.2 % idle, 1.4 % with
        # both cores busy with other test runs), a freeze's repeats would not be
        assert np.mean(gaps > 3 * period) < 0.05, (topic, np.sort(gaps)[-10:])
    t_odom = np.array(stamps['/fish/odom'])
    steps = np.hypot(*np.diff(np.array(odom_xy), axis=0).T)
    speed = (steps / np.diff(t_odom))[t_odom[1:] > joins_from - 1.0]
    # the head moves (forward and side to side) at well under 1 m/s; the freeze's catch-up
    # jumped 4-6 cm from one sample to the next, 20 ms apart: 2-3 m/s. Checked from the
    # joins on: a sim that meets the cpg late at start-up takes its first target at full
    # swing, ramped in over one interval, a jolt of about 1 m/s that is not a join's
    print(f'odom: fastest head {speed.max():.3f} m/s from the joins on')
    assert speed.max() < 1.0, (speed.max(), steps.max())
    assert math.isfinite(steps.sum())
