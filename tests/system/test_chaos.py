"""Chaos: a recorded run while a random node is killed (SIGKILL) every few seconds."""

import os
import random
import signal
import subprocess
import sys
import time

import numpy as np
from std_msgs.msg import String

from fish_msgs_py import qos

NODES = {'cpg': 'fish_cpg.node', 'sim': 'fish_dynamics_sim.node', 'tracker': 'fish_tracker.node'}
STAMPED = ('/fish/joint_targets', '/fish/joint_states', '/fish/odom')


def test_killed_nodes_are_respawned_and_the_bag_reads_back_whole(fish_up, probe, tmp_path):
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    from fish_msgs_py.bags import bag_parts, storage_files

    bag = tmp_path / 'chaos'
    run = fish_up(
        '--record',
        bag,
        '--split-seconds',
        '4',
        '--record-exclude',
        '/camera/image_raw',
        '--without',
        'sim_camera',
    )
    run.wait_for('[fish up] ready', 60)
    gaits = probe.subscribe(String, '/fish/gait', qos.LATCHED)
    out = subprocess.run(
        [
            sys.executable,
            '-m',
            'fish_bringup.cli',
            'gait',
            '{motion: s_turn, frequency: 1.5}',
            '--timeout',
            '30',
        ],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert out.returncode == 0, out.stderr
    probe.spin_until(lambda: gaits and 'frequency: 1.5' in gaits[-1].data, 20, 'the gait')
    rng = random.Random(7)
    kills = []
    for _ in range(6):
        probe.spin_for(rng.uniform(2.0, 4.0))
        name = rng.choice(sorted(NODES))
        deadline = time.monotonic() + 120
        while not run.pids(NODES[name]) and time.monotonic() < deadline:
            time.sleep(0.05)  # still respawning from an earlier kill
        (pid,) = run.pids(NODES[name])
        os.kill(pid, signal.SIGKILL)
        kills.append((name, pid))
    # every death is respawned: each node runs again, under a new pid (a generous wait: on
    # a loaded machine a respawned node was seen still importing after 30 s)
    # A node counts as back when two scans of /proc 0.1 s apart both find it under a pid
    # that was not killed, and the assertion is on those scans: a scan that meets a process
    # in the middle of its exec or its death sees it come or go (a loaded run's cpg was
    # found by one scan and missing from the next, a moment later)
    for name in NODES:
        dead = {pid for n, pid in kills if n == name}
        deadline = time.monotonic() + 120
        seen = []
        while time.monotonic() < deadline and not (len(seen) >= 2 and all(seen[-2:])):
            live = set(run.pids(NODES[name]))
            seen.append(bool(live) and not live & dead)
            time.sleep(0.1)
        assert len(seen) >= 2 and all(seen[-2:]), (name, run.pids(NODES[name]), dead)
    for name, _ in kills:
        assert f'{name} exited with -9: restarting' in run.text()
    # the cpg came back with the gait it had
    n = len(gaits)
    if any(name == 'cpg' for name, _ in kills):
        probe.spin_until(
            lambda: len(gaits) > n or 'frequency: 1.5' in gaits[-1].data,
            20,
            'the gait after the respawn',
        )
    probe.spin_for(2.0)
    assert 'frequency: 1.5' in gaits[-1].data and 'motion_class: s_turn' in gaits[-1].data
    assert run.stop() == 0, run.text()[-3000:]
    # the bag reads back whole: every closed file, and no stamp twice or backwards per topic
    assert len(storage_files(bag)) >= 5
    parts = bag_parts(bag)
    stamps = {t: [] for t in STAMPED}
    with AnyReader(parts, default_typestore=get_typestore(Stores.ROS2_JAZZY)) as reader:
        conns = [c for c in reader.connections if c.topic in STAMPED]
        for conn, _, raw in reader.messages(connections=conns):
            msg = reader.deserialize(raw, conn.msgtype)
            stamp = getattr(msg, 'header', None)
            if stamp is not None:
                stamps[conn.topic].append(stamp.stamp.sec * 10**9 + stamp.stamp.nanosec)
    for topic in ('/fish/joint_targets', '/fish/joint_states', '/fish/odom'):
        s = np.array(stamps[topic])
        assert s.size > 200, topic
        assert np.all(np.diff(s) > 0), (topic, np.flatnonzero(np.diff(s) <= 0)[:5])
    print('kills:', kills)
