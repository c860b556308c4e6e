"""fish-foxglove: messages per second and latency from ROS publish to a Foxglove client.

Starts the sim (its virtual camera at 30 Hz, 640 x 480 rgb8), the cpg and the bridge as
processes over DDS, connects one protocol client (over `websockets`, offering
foxglove.websocket.v1 as @foxglove/ws-protocol does), subscribes the camera and the fish's
streams, and prints per topic: messages per second at the client, MB/s, and the latency from
the message's header stamp (the publisher's clock; for the cpg's joint targets the moment
of publishing, for the camera the simulated moment the frame shows) to its arrival at the
client; then the bridge's /diagnostics, read through the bridge, and the bridge process's
resident memory (VmRSS) sampled every 0.2 s: at the phase's start, its largest, at its end.

    python benchmarks/bench_foxglove.py [--duration 20] [--stuck]

``--stuck``: then a second client connects, subscribes the camera and the joint targets and
never reads; the same figures again (the cpg's rate as a direct ROS subscriber sees it, on
the wall clock: the figure tests/system/test_foxglove.py leaves to this script).
"""

import argparse
import json
import os
import random
import socket
import statistics
import struct
import subprocess
import sys
import threading
import time

TOPICS = [
    '/camera/image_raw',
    '/fish/joint_targets',
    '/fish/joint_states',
    '/fish/odom',
    '/fish/body_curve',
    '/diagnostics',
]


def free_port():
    with socket.socket() as s:
        s.bind(('127.0.0.1', 0))
        return s.getsockname()[1]


def _ros_reference(measuring):
    """A direct ROS subscriber (raw) of the camera and the joint targets, spun on a thread:
    the rate and latency the graph itself delivers, for comparison."""
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from sensor_msgs.msg import Image, JointState

    from fish_msgs_py import qos
    from fish_msgs_py.dds import use_suite_profile

    use_suite_profile(large_data=True)
    rclpy.init()
    node = rclpy.create_node('bench_foxglove_reference')
    got = {'/camera/image_raw': [], '/fish/joint_targets': []}

    def on(topic):
        def cb(data):
            if measuring.is_set():
                sec, nsec = struct.unpack_from('<iI', data, 4)
                got[topic].append((time.time(), sec + nsec * 1e-9))

        return cb

    node.create_subscription(
        Image, '/camera/image_raw', on('/camera/image_raw'), qos.SENSOR, raw=True
    )
    node.create_subscription(
        JointState, '/fish/joint_targets', on('/fish/joint_targets'), qos.TARGETS, raw=True
    )
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    threading.Thread(target=executor.spin, daemon=True).start()
    return got


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--duration', type=float, default=20.0, help='measured seconds')
    ap.add_argument(
        '--stuck', action='store_true', help='measure again with a second client that never reads'
    )
    args = ap.parse_args()
    os.environ.setdefault('ROS_DOMAIN_ID', str(random.randint(101, 200)))
    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    from websockets.sync.client import connect

    from fish_bringup.processes import start_node, stop_all

    port = free_port()
    logs = open(os.devnull, 'wb')
    procs = [
        start_node('sim', stdout=logs, stderr=subprocess.STDOUT),
        start_node(
            'sim_camera',
            ['-p', 'camera_rate:=30.0', '-p', 'camera_width:=640', '-p', 'camera_height:=480'],
            stdout=logs,
            stderr=subprocess.STDOUT,
        ),
        start_node('cpg', stdout=logs, stderr=subprocess.STDOUT),
        start_node('foxglove', ['-p', f'port:={port}'], stdout=logs, stderr=subprocess.STDOUT),
    ]
    try:
        deadline = time.monotonic() + 120
        while True:
            try:
                ws = connect(
                    f'ws://127.0.0.1:{port}',
                    subprotocols=['foxglove.websocket.v1'],
                    max_size=None,
                    open_timeout=30,
                ).__enter__()
                break
            except OSError:
                if time.monotonic() > deadline:
                    raise
                time.sleep(0.3)
        channels, subs = {}, {}
        got = {t: [] for t in TOPICS}  # (arrival wall s, stamp s, bytes)
        last_diag = {}
        measuring = threading.Event()

        def read():
            for frame in ws:
                now = time.time()
                if isinstance(frame, str):
                    msg = json.loads(frame)
                    if msg.get('op') == 'advertise':
                        for ch in msg['channels']:
                            channels[ch['topic']] = ch['id']
                    continue
                if frame[0] != 1:
                    continue
                sub_id = struct.unpack_from('<I', frame, 1)[0]
                topic = subs.get(sub_id)
                payload = frame[13:]
                if topic == '/diagnostics':
                    if b'fish/foxglove' in payload:
                        last_diag['raw'] = bytes(payload)
                    continue
                if topic and measuring.is_set():
                    sec, nsec = struct.unpack_from('<iI', payload, 4)
                    got[topic].append((now, sec + nsec * 1e-9, len(payload)))

        threading.Thread(target=read, daemon=True).start()
        ros_got = _ros_reference(measuring)
        while not all(t in channels for t in TOPICS):
            if time.monotonic() > deadline:
                raise SystemExit(f'not advertised: {sorted(set(TOPICS) - set(channels))}')
            time.sleep(0.2)
        for i, topic in enumerate(TOPICS, 1):
            subs[i] = topic
        ws.send(
            json.dumps(
                {
                    'op': 'subscribe',
                    'subscriptions': [
                        {'id': i, 'channelId': channels[t]} for i, t in subs.items()
                    ],
                }
            )
        )
        time.sleep(3.0)  # the ROS subscriptions match
        for phase in ('one client', 'and a client that never reads')[: 2 if args.stuck else 1]:
            if phase != 'one client':
                stuck = _never_reading_client(port, channels)
                time.sleep(3.0)
            for rows in (*got.values(), *ros_got.values()):
                rows.clear()
            _measure(args.duration, measuring, got, ros_got, last_diag, phase, procs[-1].pid)
        if args.stuck:
            stuck.close()
        ws.close()
    finally:
        stop_all(procs, timeout=5.0)
    return 0


def _never_reading_client(port, channels):
    """A client that subscribes the camera and the joint targets and never reads (its
    receive buffer 4 kB), as tests/system/test_foxglove.py's."""
    stuck = socket.create_connection(('127.0.0.1', port))
    stuck.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4096)
    stuck.sendall(
        b'GET / HTTP/1.1\r\nHost: localhost\r\nUpgrade: websocket\r\nConnection: '
        b'Upgrade\r\nSec-WebSocket-Key: dGhlIHNhbXBsZSBub25jZQ==\r\n'
        b'Sec-WebSocket-Version: 13\r\nSec-WebSocket-Protocol: foxglove.websocket.v1'
        b'\r\n\r\n'
    )
    data = json.dumps(
        {
            'op': 'subscribe',
            'subscriptions': [
                {'id': 1, 'channelId': channels['/camera/image_raw']},
                {'id': 2, 'channelId': channels['/fish/joint_targets']},
            ],
        }
    ).encode()
    stuck.sendall(bytes([0x81, 0xFE]) + len(data).to_bytes(2, 'big') + b'\0\0\0\0' + data)
    return stuck


def rss_mb(pid):
    """The resident memory of process ``pid``, MB (None once it is gone)."""
    try:
        with open(f'/proc/{pid}/status') as f:
            for line in f:
                if line.startswith('VmRSS:'):
                    return int(line.split()[1]) / 1024
    except OSError:
        return None
    return None


def _measure(duration, measuring, got, ros_got, last_diag, phase, bridge_pid):
    """One measured phase: the client's and a direct ROS subscriber's figures, and the
    bridge's resident memory."""
    rss = [rss_mb(bridge_pid)]
    measuring.set()
    start = time.time()
    while time.time() - start < duration:
        time.sleep(0.2)
        rss.append(rss_mb(bridge_pid))
    measuring.clear()
    took = time.time() - start
    print(
        f'fish-foxglove, {phase}, {took:.1f} s, sim camera 30 Hz 640x480 rgb8, '
        f'{os.cpu_count()} cores, load {os.getloadavg()[0]:.1f}'
    )
    print(f'{"topic":<22} {"msg/s":>7} {"MB/s":>6} {"latency median":>15} {"p99":>8} {"max":>8}')
    for topic in TOPICS[:-1]:
        rows = got[topic]
        if not rows:
            print(f'{topic:<22} none')
            continue
        lat = sorted((a - s) * 1e3 for a, s, _ in rows)
        p99 = lat[min(len(lat) - 1, int(0.99 * len(lat)))]
        mb_s = sum(r[2] for r in rows) / took / 1e6
        print(
            f'{topic:<22} {len(rows) / took:7.1f} {mb_s:6.2f}'
            f' {statistics.median(lat):12.1f} ms {p99:6.1f} ms {lat[-1]:6.1f} ms'
        )
    if last_diag.get('raw'):
        from rosbags.typesys import Stores, get_typestore

        diag = get_typestore(Stores.ROS2_JAZZY).deserialize_cdr(
            last_diag['raw'], 'diagnostic_msgs/msg/DiagnosticArray'
        )
        for status in diag.status:
            if 'foxglove' in status.name:
                values = {v.key: v.value for v in status.values}
                print(
                    'bridge /diagnostics: '
                    + ', '.join(
                        f'{k} {v}'
                        for k, v in values.items()
                        if k.startswith(('dropped', 'client'))
                    )
                )
    known = [r for r in rss if r is not None]
    if known:
        print(
            f'bridge RSS: {known[0]:.1f} MB at the start, {max(known):.1f} MB at most, '
            f'{known[-1]:.1f} MB at the end'
        )
    print(f'{"direct ROS subscriber":<22} {"msg/s":>7} {"latency median":>15} {"p99":>8}')
    for topic, rows in ros_got.items():
        if rows:
            lat = sorted((a - s) * 1e3 for a, s in rows)
            p99 = lat[min(len(lat) - 1, int(0.99 * len(lat)))]
            print(
                f'{topic:<22} {len(rows) / took:7.1f} {statistics.median(lat):12.1f} ms '
                f'{p99:6.1f} ms'
            )


if __name__ == '__main__':
    sys.exit(main())
