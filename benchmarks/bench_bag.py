"""Benchmark of the bag recorder: 30 Hz 1280x720 rgb8 frames plus the fish's other topics.

A publisher process sends, for --seconds: /camera/image_raw (1280x720 rgb8, 2.76 MB, 30 Hz,
best effort as a camera driver does), and at 50 Hz /fish/joint_targets (reliable),
/fish/joint_states and /fish/cpg_state (sensor data) and /fish/odom (reliable). `fish bag
record` runs in its own process, as under `fish up --record`. Prints what was published
and recorded per topic (the difference is the drops), the throughput and the recorder's
CPU use. Asserts nothing.

Run: python benchmarks/bench_bag.py [--seconds S] [--storage mcap|sqlite3]
"""

import argparse
import os
import platform
import random
import signal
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
        js = convert.joint_state([0.1] * 5)
        for topic in ('/fish/joint_targets', '/fish/joint_states'):
            pubs[topic].publish(js)
            counts[topic] += 1
        pubs['/fish/cpg_state'].publish(Float64MultiArray(data=[0.0, 3.0, 1.0, 0.01]))
        counts['/fish/cpg_state'] += 1
        pubs['/fish/odom'].publish(Odometry())
        counts['/fish/odom'] += 1
    if int((k - 1) * 0.01 * 30) != int(k * 0.01 * 30):  # 30 Hz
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


def main():
    import json

    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--seconds', type=float, default=10.0, help='publishing time (10)')
    parser.add_argument('--storage', choices=['mcap', 'sqlite3'], default='mcap')
    opts = parser.parse_args()
    print(f'bag recorder ({opts.storage}), {opts.seconds:g} s; {platform.machine()}, '
          f'{os.cpu_count()} cores, Python {platform.python_version()}', flush=True)
    with tempfile.TemporaryDirectory() as tmp:
        bag = Path(tmp) / 'bench'
        rec = subprocess.Popen([sys.executable, '-u', '-m', 'fish_bringup.cli', 'bag',
                                'record', str(bag), '--storage', opts.storage],
                               stdout=subprocess.PIPE, stderr=subprocess.STDOUT)
        time.sleep(1.0)
        cpu0 = cpu_seconds(rec.pid)
        pub = subprocess.Popen([sys.executable, '-c', PUBLISHER, str(opts.seconds)],
                               stdout=subprocess.PIPE, stderr=subprocess.STDOUT)
        out, _ = pub.communicate(timeout=opts.seconds + 120)
        published = json.loads(out.decode().strip().splitlines()[-1])
        cpu1 = cpu_seconds(rec.pid)
        rec.send_signal(signal.SIGINT)
        rec.communicate(timeout=60)
        from fish_bringup.bag_record_play import bag_info

        info = bag_info(bag)
    print(f'{"topic":<22} {"published":>9} {"recorded":>9} {"dropped":>8}')
    for topic, n in published.items():
        got = info['topics'].get(topic, {}).get('count', 0)
        print(f'{topic:<22} {n:>9} {got:>9} {n - got:>8}')
    mb = info['size_bytes'] / 1e6
    print(f'bag {mb:.0f} MB in {opts.seconds:g} s: {mb / opts.seconds:.1f} MB/s written; '
          f'recorder CPU {100 * (cpu1 - cpu0) / (opts.seconds + 1.5):.0f} % of one core')


if __name__ == '__main__':
    main()
