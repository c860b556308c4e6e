"""Benchmark of the bag recorder: 30 Hz 1280x720 rgb8 frames plus the fish's other topics.

A publisher process sends, for --seconds: /camera/image_raw (1280x720 rgb8, 2.76 MB, 30 Hz,
best effort as a camera driver does), and at 50 Hz /fish/joint_targets (reliable),
/fish/joint_states and /fish/cpg_state (sensor data) and /fish/odom (reliable), each with its
header stamped as it is sent. `fish bag record --split-seconds S` runs in its own process,
as under `fish up --record`. Prints what was published and recorded per topic (the
difference is the drops), the throughput and the recorder's CPU use; then, per topic, the
p99 and the max of (receive stamp - header stamp) over the whole split bag and the largest
gap in its receive stamps (a split that holds up the recorder's callbacks shows in both).

First, in-process (no DDS): the cost of a split at 1, 100 and 1,000 closed files
(``SplitWriter.split`` on the caller's thread, and the time until the closed file is listed
in metadata.yaml), min and median over --window splits from each. Asserts nothing.

Run: python benchmarks/bench_bag.py [--seconds S] [--split-seconds S] [--storage mcap|sqlite3]
     [--files 1000] [--window 10] [--no-live] [--no-splits]
"""

import argparse
import os
import platform
import random
import signal
import statistics
import struct
import subprocess
import sys
import tempfile
import time
from pathlib import Path

os.environ.setdefault('ROS_DOMAIN_ID', str(random.randint(100, 200)))
os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')

PUBLISHER = r"""
import sys, time, json
import rclpy
from builtin_interfaces.msg import Time
from rclpy.node import Node
from nav_msgs.msg import Odometry
from sensor_msgs.msg import Image, JointState
from std_msgs.msg import Float64MultiArray
from fish_msgs_py import convert, qos
from fish_msgs_py.dds import use_suite_profile
use_suite_profile(large_data=True)
seconds = float(sys.argv[1])
rclpy.init()
node = Node('bench_bag_publisher')
pubs = {
    '/camera/image_raw': node.create_publisher(Image, '/camera/image_raw', qos.SENSOR),
    '/fish/joint_targets': node.create_publisher(JointState, '/fish/joint_targets',
                                                 qos.TARGETS),
    '/fish/joint_states': node.create_publisher(JointState, '/fish/joint_states', qos.SENSOR),
    '/fish/cpg_state': node.create_publisher(Float64MultiArray, '/fish/cpg_state', qos.SENSOR),
    '/fish/odom': node.create_publisher(Odometry, '/fish/odom', qos.RELIABLE),
}
deadline = time.monotonic() + 30
while any(p.get_subscription_count() == 0 for p in pubs.values()) and time.monotonic() < deadline:
    time.sleep(0.05)
time.sleep(0.5)
img = Image(width=1280, height=720, encoding='rgb8', step=3840)
img.data = bytes(1280 * 720 * 3)
counts = dict.fromkeys(pubs, 0)
start = time.monotonic()
k = 0
while time.monotonic() - start < seconds:
    k += 1
    time.sleep(max(0.0, start + k * 0.01 - time.monotonic()))  # a 100 Hz tick
    if k % 2 == 0:
        for topic in ('/fish/joint_targets', '/fish/joint_states'):
            js = convert.joint_state([0.1] * 5)
            js.header.stamp = node.get_clock().now().to_msg()
            pubs[topic].publish(js)
            counts[topic] += 1
        pubs['/fish/cpg_state'].publish(Float64MultiArray(data=[0.0, 3.0, 1.0, 0.01]))
        counts['/fish/cpg_state'] += 1
        odom = Odometry()
        odom.header.stamp = node.get_clock().now().to_msg()
        pubs['/fish/odom'].publish(odom)
        counts['/fish/odom'] += 1
    if int((k - 1) * 0.01 * 30) != int(k * 0.01 * 30):  # 30 Hz
        img.header.stamp = node.get_clock().now().to_msg()
        pubs['/camera/image_raw'].publish(img)
        counts['/camera/image_raw'] += 1
time.sleep(1.0)
print(json.dumps(counts), flush=True)
node.destroy_node()
rclpy.try_shutdown()
"""


def cpu_seconds(pid):
    with open(f'/proc/{pid}/stat') as f:
        fields = f.read().split(') ')[-1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf('SC_CLK_TCK')


def split_costs(storage, files, window):
    """Split a bag in-process ``files + window`` times (12 topics with a QoS each, 10 small
    messages each a file, as the fish's topics in 0.2 s); returns
    {closed files: ([split s], [listed s])} for the ``window`` splits from 1, 100, 1000."""
    import numpy as np
    from rosbags.typesys import Stores, get_typestore

    from fish_msgs_py import qos
    from fish_msgs_py.qos import to_bag_qos
    from fish_msgs_py.split_bag import SplitWriter

    ts = get_typestore(Stores.ROS2_JAZZY)
    cls = ts.types['sensor_msgs/msg/JointState']
    data = ts.serialize_cdr(
        cls(
            header=ts.types['std_msgs/msg/Header'](
                stamp=ts.types['builtin_interfaces/msg/Time'](sec=1, nanosec=0), frame_id=''
            ),
            name=['j0', 'j1', 'j2', 'j3', 'j4'],
            position=np.full(5, 0.1),
            velocity=np.zeros(0),
            effort=np.zeros(0),
        ),
        cls.__msgtype__,
    )
    marks = [m for m in (1, 100, 1000) if m <= files]
    out = {m: ([], []) for m in marks}
    with tempfile.TemporaryDirectory() as tmp:
        writer = SplitWriter(Path(tmp) / 'splits', storage=storage)
        writer.open()
        handles = [
            writer.add_connection(
                f'/fish/topic_{i}',
                cls.__msgtype__,
                typestore=ts,
                offered_qos_profiles=[to_bag_qos(qos.SENSOR)],
            )
            for i in range(12)
        ]  # as many topics as fish up records
        flush = getattr(writer, 'flush', lambda: None)  # (the recorder before its writer
        listing = []  # thread listed within split)
        if hasattr(writer, '_list'):  # the writer thread's closing and listing of one file

            def timed(*args, _list=writer._list):
                t = time.perf_counter()
                _list(*args)
                listing.append(time.perf_counter() - t)

            writer._list = timed
        stamp = 10**18
        n = 0
        while n < files + window:
            for _ in range(10):
                for h in handles:
                    stamp += 1_000_000
                    writer.write(h, stamp, data)
            t0 = time.perf_counter()
            writer.split()
            t1 = time.perf_counter()
            flush()  # the next file's messages would not wait for this
            n += 1
            for m in marks:
                if m <= n < m + window:  # m to m + window - 1 files closed before it
                    out[m][0].append(t1 - t0)
                    out[m][1].append(listing[-1] if listing else t1 - t0)
        writer.close()
    return out


def print_split_costs(costs):
    print(
        f'{"closed files":>12} {"split min":>10} {"split med":>10} {"listed min":>11} '
        f'{"listed med":>11}   (ms; split: what the caller waits; listed: the file closed, '
        'moved and listed in metadata.yaml)'
    )
    for m, (split, listed) in costs.items():
        print(
            f'{m:>12} {1e3 * min(split):>10.2f} {1e3 * statistics.median(split):>10.2f} '
            f'{1e3 * min(listed):>11.2f} {1e3 * statistics.median(listed):>11.2f}'
        )


def stamp_figures(bag):
    """Per topic with a header: (count, p99 and max of receive - header stamp in s, largest
    gap of the receive stamps in s, where it is, files)."""
    import numpy as np

    from fish_bringup.bag_record_play import open_reader

    rx, lat = {}, {}
    reader = open_reader(bag)
    try:
        for conn, t, raw in reader.messages():
            rx.setdefault(conn.topic, []).append(t)
            if conn.msgtype != 'std_msgs/msg/Float64MultiArray':  # a header comes first
                sec, nsec = struct.unpack_from('<iI', raw, 4)
                lat.setdefault(conn.topic, []).append(t - (sec * 10**9 + nsec))
    finally:
        reader.close()
    out = {}
    for topic, stamps in sorted(rx.items()):
        s = np.sort(np.array(stamps, dtype=np.int64))
        gaps = np.diff(s) * 1e-9 if s.size > 1 else np.zeros(1)
        d = np.array(lat.get(topic, [np.nan]), dtype=float) * 1e-9
        out[topic] = (s.size, float(np.percentile(d, 99)), float(np.max(d)), float(gaps.max()))
    return out


def main():
    import json

    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--seconds', type=float, default=10.0, help='publishing time (10)')
    parser.add_argument(
        '--split-seconds', type=float, default=1.0, help="the recorder's file length (1)"
    )
    parser.add_argument('--storage', choices=['mcap', 'sqlite3'], default='mcap')
    parser.add_argument(
        '--files', type=int, default=1000, help='closed files reached in-process (1000)'
    )
    parser.add_argument(
        '--window',
        type=int,
        default=10,
        help='splits measured from each of 1, 100, 1000 closed files (10)',
    )
    parser.add_argument('--no-splits', action='store_true', help='skip the in-process part')
    parser.add_argument('--no-live', action='store_true', help='skip the part over DDS')
    opts = parser.parse_args()
    print(
        f'bag recorder ({opts.storage}); {platform.machine()}, '
        f'{os.cpu_count()} cores, Python {platform.python_version()}',
        flush=True,
    )
    if not opts.no_splits:
        print(
            f'split cost in-process, {opts.files} files + {opts.window} (load average '
            f'{os.getloadavg()[0]:.1f}):',
            flush=True,
        )
        print_split_costs(split_costs(opts.storage, opts.files, opts.window))
    if opts.no_live:
        return
    print(f'live: {opts.seconds:g} s over DDS, files of {opts.split_seconds:g} s', flush=True)
    with tempfile.TemporaryDirectory() as tmp:
        bag = Path(tmp) / 'bench'
        rec = subprocess.Popen(
            [
                sys.executable,
                '-u',
                '-m',
                'fish_bringup.cli',
                'bag',
                'record',
                str(bag),
                '--storage',
                opts.storage,
                '--split-seconds',
                str(opts.split_seconds),
            ],
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
        )
        time.sleep(1.0)
        cpu0 = cpu_seconds(rec.pid)
        pub = subprocess.Popen(
            [sys.executable, '-c', PUBLISHER, str(opts.seconds)],
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
        )
        out, _ = pub.communicate(timeout=opts.seconds + 120)
        published = json.loads(out.decode().strip().splitlines()[-1])
        cpu1 = cpu_seconds(rec.pid)
        rec.send_signal(signal.SIGINT)
        rec.communicate(timeout=60)
        from fish_bringup.bag_record_play import bag_info

        info = bag_info(bag)
        figures = stamp_figures(bag)
    print(
        f'{"topic":<22} {"published":>9} {"recorded":>9} {"dropped":>8} '
        f'{"p99 ms":>7} {"max ms":>7} {"gap ms":>7}   (receive - header stamp; largest '
        'gap of receive stamps)'
    )
    for topic, n in published.items():
        got = info['topics'].get(topic, {}).get('count', 0)
        _, p99, worst, gap = figures.get(topic, (0, float('nan'), float('nan'), float('nan')))
        print(
            f'{topic:<22} {n:>9} {got:>9} {n - got:>8} {1e3 * p99:>7.1f} '
            f'{1e3 * worst:>7.1f} {1e3 * gap:>7.1f}'
        )
    mb = info['size_bytes'] / 1e6
    print(
        f'bag {mb:.0f} MB in {opts.seconds:g} s ({info["files"]} files): '
        f'{mb / opts.seconds:.1f} MB/s written; '
        f'recorder CPU {100 * (cpu1 - cpu0) / (opts.seconds + 1.5):.0f} % of one core'
    )


if __name__ == '__main__':
    main()
