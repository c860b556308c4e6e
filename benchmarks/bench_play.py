"""Benchmark of `fish bag play`'s pacing: how close to the recorded timing messages arrive.

Writes a bag of 200 JointState messages at irregular offsets (5-80 ms apart) with rosbags,
plays it with `fish bag play --wait` in its own process and stamps each arrival in this
one. Prints, per storage, the error of each arrival against the recorded offset (aligned at
the median), as the tests assert only order and counts. Asserts nothing.

Run: python benchmarks/bench_play.py [--messages N] [--repeat R]
"""

import argparse
import os
import platform
import random
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

os.environ.setdefault('ROS_DOMAIN_ID', str(random.randint(100, 200)))
os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')

from fish_msgs_py.dds import use_suite_profile  # noqa: E402

use_suite_profile()

import rclpy  # noqa: E402
from rclpy.node import Node  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402

from fish_msgs_py import qos  # noqa: E402


def write_bag(path, offsets, storage):
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore

    ts = get_typestore(Stores.ROS2_JAZZY)
    js = ts.types['sensor_msgs/msg/JointState']
    with Writer(path, version=9, storage_plugin=StoragePlugin[storage]) as w:
        conn = w.add_connection('/fish/joint_targets', 'sensor_msgs/msg/JointState', typestore=ts)
        for i, t in enumerate(offsets):
            msg = js(
                header=ts.types['std_msgs/msg/Header'](
                    stamp=ts.types['builtin_interfaces/msg/Time'](sec=i, nanosec=0), frame_id=''
                ),
                name=['joint_1'],
                position=np.array([float(i)]),
                velocity=np.array([]),
                effort=np.array([]),
            )
            w.write(conn, int(1e18 + t * 1e9), ts.serialize_cdr(msg, js.__msgtype__))


def play_once(node, storage, n, seed):
    rng = np.random.default_rng(seed)
    offsets = np.cumsum(rng.uniform(0.005, 0.08, n))
    arrivals = []
    sub = node.create_subscription(
        JointState,
        '/fish/joint_targets',
        lambda m: arrivals.append((time.monotonic(), int(m.position[0]))),
        qos.RELIABLE,
    )
    try:
        with tempfile.TemporaryDirectory() as tmp:
            bag = Path(tmp) / 'timed'
            write_bag(bag, offsets, storage)
            play = subprocess.Popen(
                [
                    sys.executable,
                    '-m',
                    'fish_bringup.cli',
                    'bag',
                    'play',
                    str(bag),
                    '--wait',
                    '20',
                ],
                stdout=subprocess.DEVNULL,
                stderr=subprocess.DEVNULL,
            )
            deadline = time.monotonic() + offsets[-1] + 40
            while len(arrivals) < n and time.monotonic() < deadline:
                rclpy.spin_once(node, timeout_sec=0.001)
            play.wait(30)
    finally:
        node.destroy_subscription(sub)
    got = dict((i, t) for t, i in arrivals)
    index = np.array(sorted(got))
    t = np.array([got[i] for i in index])
    error = t - offsets[index]
    return error - np.median(error), len(arrivals)


def main():
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--messages', type=int, default=200)
    parser.add_argument('--repeat', type=int, default=3)
    opts = parser.parse_args()
    print(
        f'fish bag play pacing, {opts.messages} messages 5-80 ms apart; '
        f'{platform.machine()}, {os.cpu_count()} cores, Python '
        f'{platform.python_version()}',
        flush=True,
    )
    rclpy.init()
    node = Node('bench_play')
    try:
        for storage in ('MCAP', 'SQLITE3'):
            errors, got = [], 0
            for r in range(opts.repeat):
                e, k = play_once(node, storage, opts.messages, seed=r)
                errors.append(e)
                got += k
            ms = np.abs(np.concatenate(errors)) * 1e3
            print(
                f'{storage}: {got} of {opts.messages * opts.repeat} arrived; |error| '
                f'median {np.median(ms):.2f} ms, p99 {np.percentile(ms, 99):.2f} ms, max '
                f'{ms.max():.2f} ms',
                flush=True,
            )
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == '__main__':
    sys.exit(main())
