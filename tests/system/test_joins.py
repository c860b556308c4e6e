"""The control loop never stalls when a process joins the graph (issue 10, item 0).

Before the per-role Fast DDS profiles, one join in three froze the cpg's or the sim's
publish() for about 330 ms: sending to a joiner's shared-memory port, Fast DDS opened it and
could sleep in the port's healthy check while holding the participant's send lock (see
fish_msgs_py.dds). Here `fish up --record` runs with the camera and the tracker while a
process joins every 2 s, alternately `fish gait` and a bare rclpy node with Fast DDS's own
defaults (shared memory included). The test checks the cause, not the milliseconds: the
cpg's and the sim's processes never map a Fast DDS shared-memory file (so they have no such
port to open), while a bare joiner does (so the check can fail); and in the bag, every
joint target and odom sample is there in order, with no jump of the head (a freeze's
catch-up jumped it 4-6 cm in 20 ms). How long the worst gaps last is a matter of the
machine's load: benchmarks/bench_join_stall.py measures them, and this test prints them.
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
with open('/proc/self/maps') as f:
    files = {line.split(maxsplit=5)[5].strip() for line in f if '/dev/shm/fastrtps' in line}
print('shared-memory files:', len(files), flush=True)
node.destroy_node()
rclpy.try_shutdown()
"""


def shared_memory_files(pid):
    """The Fast DDS shared-memory files (segments and ports) a process has mapped."""
    try:
        with open(f'/proc/{pid}/maps') as f:
            return {line.split(maxsplit=5)[5].strip() for line in f if '/dev/shm/fastrtps' in line}
    except OSError:  # it has gone (a respawn): nothing mapped
        return set()


def test_joins_open_no_shared_memory_port_in_the_control_loop_and_jolt_nothing(fish_up, tmp_path):
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    from fish_msgs_py.bags import bag_parts

    bag = tmp_path / 'joins'
    # open water: 20 s of cruising from the centre meets the wall, whose contact jolts the
    # head faster than the 1 m/s this test takes for a freeze's catch-up (seen: 1.09 m/s)
    run = fish_up(
        '--record',
        bag,
        '--record-exclude',
        '/camera/image_raw',
        '--set',
        'sim_camera.camera_width=320',
        '--set',
        'sim_camera.camera_height=240',
        '--set',
        'sim.walls=false',
    )
    run.wait_for('[fish up] ready', 60)
    control = {'cpg': run.pids('fish_cpg.node'), 'sim': run.pids('fish_dynamics_sim.node')}
    assert all(len(p) == 1 for p in control.values()), control
    mapped = {name: set() for name in control}

    def look():
        for name, pids in control.items():
            mapped[name] |= shared_memory_files(pids[0])

    time.sleep(2.0)
    joins_from = time.time()  # the stamps are ROS (system) time
    joiners = []
    for k in range(8):
        if k % 2:
            cmd = [
                sys.executable,
                '-m',
                'fish_bringup.cli',
                'gait',
                ('cruising_straight', 'cruising_turn')[(k // 2) % 2],
                '--timeout',
                '20',
            ]
        else:
            cmd = [sys.executable, '-c', BARE]
        joiners.append(
            subprocess.Popen(
                cmd,
                env=os.environ.copy(),
                stdout=subprocess.PIPE,
                stderr=subprocess.DEVNULL,
                text=True,
            )
        )
        for _ in range(4):
            time.sleep(0.5)
            look()
    bare_maps = []
    for k, p in enumerate(joiners):
        out, _ = p.communicate(timeout=60)
        assert p.returncode == 0, (k, out)
        if k % 2 == 0:
            bare_maps.append(int(out.split('shared-memory files: ')[-1]))
    look()
    time.sleep(1.0)
    look()
    # the joiners with Fast DDS's defaults used shared memory, and the control loop never
    # mapped any: it has no shared-memory port to open for them, which is what froze it
    assert all(n > 0 for n in bare_maps), bare_maps
    assert mapped == {'cpg': set(), 'sim': set()}, mapped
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
        # the whole run is there, in order (a loose count: a busy machine runs ticks late)
        assert s.size > 20 / period * 0.8, (topic, s.size)
        gaps = np.diff(s)
        assert np.all(gaps > 0), topic
        print(
            f'{topic}: {s.size} stamps, worst gaps {np.round(np.sort(gaps)[-3:] * 1e3, 1)} ms, '
            f'{np.mean(gaps > 3 * period):.2%} over {3 * period * 1e3:.0f} ms'
        )
    t_odom = np.array(stamps['/fish/odom'])
    steps = np.hypot(*np.diff(np.array(odom_xy), axis=0).T)
    speed = (steps / np.diff(t_odom))[t_odom[1:] > joins_from - 1.0]
    # the head moves (forward and side to side) at well under 1 m/s (about 0.2 here); the
    # freeze's catch-up jumped 4-6 cm from one sample to the next, 20 ms apart: 2-3 m/s.
    # Whatever stalls the cpg or the sim on a busy machine, the sim ramps its targets
    # without a step (fish_dynamics_sim.realtime), so no stall of any length jolts the
    # head either (once, before that: a 0.36 s stall of the sim made 1.5 m/s). Checked from
    # the joins on: a sim that meets the cpg late at start-up takes its first target at
    # full swing, ramped in over one interval, a jolt of about 1 m/s that is not a join's
    print(f'odom: fastest head {speed.max():.3f} m/s from the joins on')
    assert speed.max() < 1.0, (speed.max(), steps.max())
    assert math.isfinite(steps.sum())
