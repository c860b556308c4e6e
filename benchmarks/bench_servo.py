"""Benchmark of the servo driver: publish -> bytes at the board, and the sustained send rate.

The driver runs in its own process (as on the robot); the board emulator serves a real
pseudo-terminal in this process and stamps each command's arrival with the monotonic clock
that both processes share. Prints figures; asserts nothing.

Run: python benchmarks/bench_servo.py [--seconds S] [--protocol maestro|ssc32]
"""

import argparse
import bisect
import os
import platform
import random
import subprocess
import sys
import tempfile
import time

import numpy as np

os.environ.setdefault('ROS_DOMAIN_ID', str(random.randint(100, 200)))
os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')

from fish_msgs_py.dds import use_suite_profile  # noqa: E402

use_suite_profile()

import rclpy  # noqa: E402
from rclpy.node import Node  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402

from fish_bringup.processes import start_node, stop_node  # noqa: E402
from fish_msgs_py import convert, qos  # noqa: E402
from fish_servo_driver.calibration import DEFAULT_US_PER_RAD  # noqa: E402
from fish_servo_driver.emulator import MaestroBoard, PtyEmulator, Ssc32Board  # noqa: E402


def arrivals(board, channel):
    if isinstance(board, MaestroBoard):
        return [(r.time, r.value / 4.0) for r in board.commands('target') if r.channel == channel]
    return [(r.time, r.value) for r in board.commands('pulse') if r.channel == channel]


def run(protocol, rate_hz, seconds, send_rate, node, pub):
    board = Ssc32Board() if protocol == 'ssc32' else MaestroBoard()
    with tempfile.TemporaryDirectory() as tmp, PtyEmulator(board, link=f'{tmp}/board') as emu:
        proc = start_node('servo_driver', [
            '-p', f'port:={emu.path}', '-p', f'protocol:={protocol}',
            '-p', f'send_rate:={send_rate}', '-p', 'max_speed_rad_s:=[1000.0,1000.0,1000.0,'
            '1000.0,1000.0]', '-p', 'max_rad:=[1.5,1.5,1.5,1.5,1.5]', '-p',
            'min_rad:=[-1.5,-1.5,-1.5,-1.5,-1.5]'],
            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        try:
            deadline = time.monotonic() + 20
            while pub.get_subscription_count() == 0 and time.monotonic() < deadline:
                rclpy.spin_once(node, timeout_sec=0.05)
            time.sleep(1.0)  # the link up, its first queries done
            n = int(seconds * rate_hz)
            sent = []
            t_next = time.monotonic()
            for i in range(n):
                # every set distinct in joint_5 (the last channel written in a frame)
                angle = -1.0 + (i % 1000) * 0.002  # 1.27 us apart: distinct at 1 us
                # sleep, not spin: a busy loop would hold the GIL from the emulator thread
                time.sleep(max(0.0, t_next - time.monotonic()))
                msg = convert.joint_state([0.1, -0.1, 0.2, -0.2, angle])
                t = time.monotonic()
                pub.publish(msg)
                sent.append((t, 1500.0 + DEFAULT_US_PER_RAD * angle))
                t_next += 1.0 / rate_hz
            time.sleep(0.5)
        finally:
            stop_node(proc)
        got = arrivals(board, 4)
    step = 0.25 if protocol != 'ssc32' else 1.0
    by_value = {}
    for t, pulse in got:
        by_value.setdefault(round(pulse / step), []).append(t)
    latency = []
    for t_pub, pulse in sent:
        times = by_value.get(round(pulse / step), [])
        k = bisect.bisect_left(times, t_pub)
        if k < len(times) and times[k] - t_pub < 0.1:  # else replaced by a newer target
            latency.append(times[k] - t_pub)
    times = np.array([t for t, _ in got])
    span = times[-1] - times[0] if times.size > 1 else float('nan')
    return np.array(latency), len(sent), times.size, (times.size - 1) / span


def main():
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--seconds', type=float, default=10.0, help='per run (default 10)')
    parser.add_argument('--protocol', choices=['maestro', 'ssc32'], default='maestro')
    opts = parser.parse_args()
    print(f'servo driver, {opts.protocol} emulator on a pty, 5 joints; {platform.machine()}, '
          f'{os.cpu_count()} cores, Python {platform.python_version()}', flush=True)
    rclpy.init()
    node = Node('bench_servo')
    pub = node.create_publisher(JointState, '/fish/joint_targets', qos.TARGETS)
    try:
        for rate, send_rate, label in ((50.0, 100.0, 'cpg rate (50 Hz), send_rate 100 Hz'),
                                       (500.0, 1000.0, 'flood (500 Hz), send_rate 1000 Hz'),
                                       (2000.0, 1000.0, 'flood (2000 Hz), send_rate 1000 Hz')):
            lat, n_sent, n_got, sustained = run(opts.protocol, rate, opts.seconds, send_rate,
                                                node, pub)
            ms = lat * 1e3
            print(f'{label}: {n_sent} targets published, {len(lat)} reached the board '
                  f'(the rest replaced by a newer target before the send period), {n_got} '
                  'frames')
            print(f'  publish -> bytes at the board: median {np.median(ms):.3f} ms, '
                  f'p99 {np.percentile(ms, 99):.3f} ms, max {ms.max():.3f} ms '
                  f'(goal at 50 Hz: p99 <= 2 ms)')
            print(f'  sustained frames at the board: {sustained:.1f} per s', flush=True)
    finally:
        node.destroy_node()
        rclpy.try_shutdown()


if __name__ == '__main__':
    sys.exit(main())
