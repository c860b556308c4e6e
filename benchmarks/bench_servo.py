"""Benchmark of the servo driver: publish -> bytes at the board, the sustained send rate, and
the timing of its safety events (e-stop, watchdog, unplug and reconnect, SIGINT shutdown).

The driver runs in its own process (as on the robot); the board emulator serves a real
pseudo-terminal in this process and stamps each command's arrival with the monotonic clock
that both processes share. Prints figures; asserts nothing (the tests assert the order of
these events, never their milliseconds).

Run: python benchmarks/bench_servo.py [--seconds S] [--protocol maestro|ssc32] [--repeat N]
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
    return [
        (r.time, r.value or 0.0)
        for r in board.commands()
        if r.channel == channel and r.command in ('pulse', 'off')
    ]


def run(protocol, rate_hz, seconds, send_rate, node, pub):
    board = Ssc32Board() if protocol == 'ssc32' else MaestroBoard()
    with tempfile.TemporaryDirectory() as tmp, PtyEmulator(board, link=f'{tmp}/board') as emu:
        proc = start_node(
            'servo_driver',
            [
                '-p',
                f'port:={emu.path}',
                '-p',
                f'protocol:={protocol}',
                '-p',
                f'send_rate:={send_rate}',
                '-p',
                'max_speed_rad_s:=[30.0,30.0,30.0,30.0,30.0]',
                '-p',
                'max_rad:=[1.5,1.5,1.5,1.5,1.5]',
                '-p',
                'min_rad:=[-1.5,-1.5,-1.5,-1.5,-1.5]',
            ],
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
        )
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


def events(protocol, node, pub, repeat):
    """Wall times of the safety events, each over ``repeat`` tries (ms)."""
    from std_msgs.msg import Bool

    estop_pub = node.create_publisher(Bool, '/fish/estop', qos.LATCHED)
    figures = {
        'e-stop publish -> neutral at the board': [],
        'last target -> first neutral frame (command_timeout 0.5 s)': [],
        'unplug -> link lost on /diagnostics': [],
        'board back -> first frame': [],
        'SIGINT -> pulses off (ramp from 1 rad at 20 rad/s)': [],
    }
    from diagnostic_msgs.msg import DiagnosticArray

    diag = []
    node.create_subscription(DiagnosticArray, '/diagnostics', diag.append, qos.DEFAULT)

    def spin_until(predicate, timeout=10.0):
        deadline = time.monotonic() + timeout
        while not predicate() and time.monotonic() < deadline:
            rclpy.spin_once(node, timeout_sec=0.002)
        return predicate()

    def link_state():
        for msg in reversed(diag):
            for st in msg.status:
                for kv in st.values:
                    if kv.key == 'link':
                        return kv.value
        return None

    for _ in range(repeat):
        board = Ssc32Board() if protocol == 'ssc32' else MaestroBoard()
        with tempfile.TemporaryDirectory() as tmp, PtyEmulator(board, link=f'{tmp}/board') as emu:
            proc = start_node(
                'servo_driver',
                [
                    '-p',
                    f'port:={emu.path}',
                    '-p',
                    f'protocol:={protocol}',
                    '-p',
                    'on_timeout:=neutral',
                ],
                stdout=subprocess.DEVNULL,
                stderr=subprocess.DEVNULL,
            )
            try:
                spin_until(lambda: pub.get_subscription_count() > 0, 20)
                estop_pub.publish(Bool(data=False))
                time.sleep(1.0)

                def ch0(board=board):
                    return arrivals(board, 0)

                def drive(angle, seconds):
                    end = time.monotonic() + seconds
                    while time.monotonic() < end:
                        pub.publish(convert.joint_state([angle] * 5))
                        last = time.monotonic()
                        spin_until(lambda: False, 0.02)
                    return last

                drive(0.4, 0.5)
                t = time.monotonic()
                estop_pub.publish(Bool(data=True))
                if spin_until(lambda: ch0() and ch0()[-1][1] == 1500.0, 5):
                    figures['e-stop publish -> neutral at the board'].append(ch0()[-1][0] - t)
                estop_pub.publish(Bool(data=False))
                last = drive(0.4, 0.5)
                n = len(ch0())
                if spin_until(lambda n=n: len(ch0()) > n + 1, 5):
                    first = [a for a, p in ch0() if a > last and p < ch0()[n - 1][1]]
                    if first:
                        figures[
                            'last target -> first neutral frame (command_timeout 0.5 s)'
                        ].append(first[0] - last)
                drive(0.1, 1.5)  # diagnostics at 1 Hz: connected
                t = time.monotonic()
                emu.unplug(reconnect_after=1.0)
                diag.clear()
                if spin_until(lambda: link_state() == 'lost', 5):
                    figures['unplug -> link lost on /diagnostics'].append(time.monotonic() - t)
                spin_until(lambda: emu.plugged, 5)
                back = time.monotonic()
                n = len(ch0())
                end = back + 5
                while len(ch0()) <= n and time.monotonic() < end:
                    pub.publish(convert.joint_state([0.2] * 5))
                    spin_until(lambda: False, 0.02)
                if len(ch0()) > n:
                    figures['board back -> first frame'].append(ch0()[n][0] - back)
                drive(1.0, 1.0)
                t = time.monotonic()
                proc.send_signal(2)
                proc.wait(10)
                off = [a for a, p in ch0() if a > t and p == 0.0]
                if off:
                    figures['SIGINT -> pulses off (ramp from 1 rad at 20 rad/s)'].append(
                        off[0] - t
                    )
            finally:
                stop_node(proc)
    for label, values in figures.items():
        ms = np.array(values) * 1e3
        if ms.size:
            print(
                f'  {label}: median {np.median(ms):.1f} ms, max {ms.max():.1f} ms '
                f'({ms.size} of {repeat})',
                flush=True,
            )
        else:
            print(f'  {label}: not seen', flush=True)


def main():
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--seconds', type=float, default=10.0, help='per run (default 10)')
    parser.add_argument('--protocol', choices=['maestro', 'ssc32'], default='maestro')
    parser.add_argument(
        '--repeat', type=int, default=5, help='tries of each safety event (default 5)'
    )
    opts = parser.parse_args()
    print(
        f'servo driver, {opts.protocol} emulator on a pty, 5 joints; {platform.machine()}, '
        f'{os.cpu_count()} cores, Python {platform.python_version()}',
        flush=True,
    )
    rclpy.init()
    node = Node('bench_servo')
    pub = node.create_publisher(JointState, '/fish/joint_targets', qos.TARGETS)
    try:
        for rate, send_rate, label in (
            (50.0, 100.0, 'cpg rate (50 Hz), send_rate 100 Hz'),
            (500.0, 1000.0, 'flood (500 Hz), send_rate 1000 Hz'),
            (2000.0, 1000.0, 'flood (2000 Hz), send_rate 1000 Hz'),
        ):
            lat, n_sent, n_got, sustained = run(
                opts.protocol, rate, opts.seconds, send_rate, node, pub
            )
            ms = lat * 1e3
            print(
                f'{label}: {n_sent} targets published, {len(lat)} reached the board '
                f'(the rest replaced by a newer target before the send period), {n_got} '
                'frames'
            )
            print(
                f'  publish -> bytes at the board: median {np.median(ms):.3f} ms, '
                f'p99 {np.percentile(ms, 99):.3f} ms, max {ms.max():.3f} ms '
                f'(goal at 50 Hz: p99 <= 2 ms)'
            )
            print(f'  sustained frames at the board: {sustained:.1f} per s', flush=True)
        print(
            'safety events (defaults: 20 rad/s, send_rate 100 Hz, on_timeout neutral):', flush=True
        )
        events(opts.protocol, node, pub, opts.repeat)
    finally:
        node.destroy_node()
        rclpy.try_shutdown()


if __name__ == '__main__':
    sys.exit(main())
