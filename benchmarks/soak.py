"""A long day of the fish, compressed: `fish up --record` with the camera for MINUTES, a gait
change every 10 s through every preset, both cores loaded for the middle third; then the bag
is checked and the figures printed.

Printed: messages per topic per storage file against the nominal rates, with per file the
largest gap in the receive stamps of /fish/joint_targets (within the file and across the
boundary before it) and the p99 of its receive - header stamp; gaps over 100 ms in the
stamps of the 30-50 Hz topics; jumps of odom (more than the fish swims in a period of 20 ms
at 1 m/s); gait commands sent against the changes seen on /fish/gait; every node's RSS once a
minute, and its growth from its value after the first minute (a node still importing and
opening its shared memory at "ready" -- the virtual camera -- is not growing: a leak
shows as growth after that); the sim's achieved real-time factor (its odom stamps over the
recorder's log time); the wall time of `fish bag info` and of rosbags opening the bag. The
camera runs and is tracked, but its frames are not recorded (28 MB/s at 640 x 480). Not
part of CI (`make soak MINUTES=10`).

Run: python benchmarks/soak.py [--minutes 10] [--split-seconds 10] [--keep DIR]
"""

import argparse
import os
import random
import re
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from fish_msgs_py.gait import PRESETS

NOMINAL_HZ = {
    '/fish/joint_targets': 50,
    '/fish/joint_states': 50,
    '/fish/odom': 50,
    '/fish/cpg_state': 50,
    '/fish/body_curve': 50,
    '/fish/head_pose': 30,
    '/fish/head_twist': 30,
}
STAMPED = ('/fish/joint_targets', '/fish/joint_states', '/fish/odom', '/fish/head_pose')
BUSY = 'import time\nend = time.monotonic() + {seconds}\nwhile time.monotonic() < end: pass\n'


def rss_kb(pid):
    try:
        with open(f'/proc/{pid}/status') as f:
            for line in f:
                if line.startswith('VmRSS:'):
                    return int(line.split()[1])
    except OSError:
        return None
    return None


def children_by_name(log_text):
    """{node name: pid} from fish up's "ready in ..." line."""
    m = re.search(r'\[fish up\] ready in [\d.]+ s: (.*?);', log_text)
    if not m:
        return {}
    return {name: int(pid) for name, pid in re.findall(r'(\w+) \(pid (\d+)\)', m.group(1))}


def main():
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--minutes', type=float, default=10.0)
    parser.add_argument(
        '--split-seconds',
        type=float,
        default=10.0,
        help="the bag's file length (10, fish up's default)",
    )
    parser.add_argument('--keep', metavar='DIR', help='keep the bag in DIR (must not exist)')
    opts = parser.parse_args()
    seconds = opts.minutes * 60.0
    tmp = Path(tempfile.mkdtemp(prefix='fish-soak-'))
    bag = Path(opts.keep) if opts.keep else tmp / 'bag'
    env = dict(os.environ, ROS_DOMAIN_ID=str(random.randint(100, 230)))
    log_path = tmp / 'fish-up.log'
    print(
        f'soak: {opts.minutes:g} min of fish up --record {bag} (camera on, frames not '
        'recorded), a gait change every 10 s, both cores loaded from '
        f'{seconds / 3:.0f} s to {2 * seconds / 3:.0f} s',
        flush=True,
    )
    with open(log_path, 'wb') as log:
        up = subprocess.Popen(
            [
                sys.executable,
                '-u',
                '-m',
                'fish_bringup.cli',
                'up',
                '--record',
                str(bag),
                '--split-seconds',
                str(opts.split_seconds),
                '--record-exclude',
                '/camera/image_raw',
            ],
            env=env,
            stdout=log,
            stderr=subprocess.STDOUT,
        )
    deadline = time.monotonic() + 120
    while '[fish up] ready' not in log_path.read_text(errors='replace'):
        if up.poll() is not None or time.monotonic() > deadline:
            print(log_path.read_text(errors='replace')[-3000:])
            return 1
        time.sleep(0.2)
    pids = children_by_name(log_path.read_text(errors='replace'))

    def sample():
        return {n: rss_kb(p) if p else None for n, p in pids.items()}

    rss = [(0.0, sample())]  # (s since ready, {node: kB})
    presets = [p for p in PRESETS if not p.endswith('_stationary')]
    sent, failed, load = [], 0, []
    t0 = time.monotonic()
    k = 0
    try:
        while time.monotonic() - t0 < seconds:
            elapsed = time.monotonic() - t0
            if not load and elapsed > seconds / 3 and elapsed < 2 * seconds / 3:
                load = [
                    subprocess.Popen([sys.executable, '-c', BUSY.format(seconds=seconds / 3)])
                    for _ in range(os.cpu_count() or 2)
                ]
                print(f'  {elapsed:5.0f} s: cores loaded', flush=True)
            if load and elapsed >= 2 * seconds / 3:
                for p in load:
                    p.terminate()
                load = []
                print(f'  {elapsed:5.0f} s: load off', flush=True)
            name = presets[k % len(presets)]
            k += 1
            out = subprocess.run(
                [sys.executable, '-m', 'fish_bringup.cli', 'gait', name, '--timeout', '20'],
                env=env,
                capture_output=True,
                text=True,
                timeout=60,
            )
            if out.returncode == 0:
                sent.append(name)
            else:
                failed += 1
            if time.monotonic() - t0 >= 60.0 * len(rss):
                rss.append((time.monotonic() - t0, sample()))
            time.sleep(max(0.0, t0 + k * 10.0 - time.monotonic()))
    finally:
        for p in load:
            p.terminate()
        rss.append((time.monotonic() - t0, sample()))
        up.send_signal(2)
        up.wait(60)
    print(f'gait commands: {len(sent)} applied, {failed} refused or unanswered')
    report(bag, sent, rss)
    time_opening(bag, env)
    if not opts.keep:
        shutil.rmtree(tmp, ignore_errors=True)
    return 0


def time_opening(bag, env):
    """The wall time of `fish bag info` (a process) and of rosbags opening the bag."""
    from rosbags.highlevel import AnyReader

    from fish_msgs_py.bags import bag_parts, open_reader

    t = time.perf_counter()
    out = subprocess.run(
        [sys.executable, '-m', 'fish_bringup.cli', 'bag', 'info', str(bag)],
        env=env,
        capture_output=True,
        text=True,
        timeout=300,
    )
    info_s = time.perf_counter() - t
    t = time.perf_counter()
    with AnyReader(bag_parts(bag)) as reader:
        n = sum(c.msgcount for c in reader.connections)
    open_s = time.perf_counter() - t
    t = time.perf_counter()
    open_reader(bag).close()  # each QoS text parsed once
    suite_s = time.perf_counter() - t
    print(
        f'fish bag info: {info_s:.2f} s wall (exit {out.returncode}; '
        f'{out.stdout.splitlines()[0] if out.stdout else out.stderr[-200:]}); rosbags '
        f"AnyReader opens it in {open_s:.2f} s ({n} messages), the suite's open_reader in "
        f'{suite_s:.2f} s'
    )


def report(bag, sent, rss):
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    from fish_msgs_py.bags import storage_files

    ts = get_typestore(Stores.ROS2_JAZZY)
    parts = storage_files(bag)  # one storage file at a time: rates per file
    print(f'bag: {len(parts)} files')
    print(
        f'{"file":>5} '
        + ' '.join(f'{t.split("/")[-1][:11]:>11}' for t in NOMINAL_HZ)
        + f' {"gap ms":>7} {"edge ms":>7} {"late p99":>8}   (messages per s; nominal '
        + ', '.join(f'{v}' for v in NOMINAL_HZ.values())
        + '; joint_targets: largest '
        'receive gap in the file and from the file before, p99 of receive - header ms)'
    )
    stamps = {t: [] for t in STAMPED}
    last_rx = None
    odom_xy, odom_stamp, odom_log, gaits = [], [], [], []
    for i, part in enumerate(parts):
        with AnyReader([part], default_typestore=ts) as reader:
            counts, first, last = {}, None, None
            rx, late = [], []
            for conn, log_ns, raw in reader.messages():
                first = log_ns if first is None else first
                last = log_ns
                counts[conn.topic] = counts.get(conn.topic, 0) + 1
                if conn.topic in STAMPED or conn.topic == '/fish/gait':
                    msg = reader.deserialize(raw, conn.msgtype)
                    if conn.topic == '/fish/gait':
                        gaits.append(msg.data)
                        continue
                    s = msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9
                    stamps[conn.topic].append(s)
                    if conn.topic == '/fish/joint_targets':
                        rx.append(log_ns)
                        late.append(log_ns * 1e-9 - s)
                    if conn.topic == '/fish/odom':
                        p = msg.pose.pose.position
                        odom_xy.append((p.x, p.y))
                        odom_stamp.append(s)
                        odom_log.append(log_ns * 1e-9)
            span = max((last - first) * 1e-9, 1e-9) if first is not None else float('nan')
            rx = np.sort(np.array(rx, dtype=np.int64))
            gap = np.diff(rx).max() * 1e-6 if rx.size > 1 else float('nan')
            edge = (rx[0] - last_rx) * 1e-6 if rx.size and last_rx is not None else float('nan')
            last_rx = rx[-1] if rx.size else last_rx
            p99 = np.percentile(late, 99) * 1e3 if late else float('nan')
            print(
                f'{i:>5} '
                + ' '.join(f'{counts.get(t, 0) / span:>11.1f}' for t in NOMINAL_HZ)
                + f' {gap:>7.0f} {edge:>7.0f} {p99:>8.1f}'
            )
    print('stamp gaps over 100 ms:')
    for topic, values in stamps.items():
        s = np.sort(np.array(values))
        gaps = np.diff(s)
        big = gaps[gaps > 0.1]
        dup = int(np.sum(gaps == 0))
        print(
            f'  {topic}: {len(s)} messages, {big.size} gaps > 100 ms'
            + (f' (worst {big.max() * 1e3:.0f} ms)' if big.size else '')
            + (f', {dup} duplicate stamps' if dup else '')
        )
    xy = np.array(odom_xy)
    if xy.shape[0] > 1:
        order = np.argsort(odom_stamp)
        step = np.linalg.norm(np.diff(xy[order], axis=0), axis=1)
        jumps = step[step > 0.02]
        print(
            f'odom jumps over 2 cm between consecutive samples: {jumps.size}'
            + (f' (worst {jumps.max() * 100:.1f} cm)' if jumps.size else '')
            + f'; path {step.sum():.1f} m'
        )
        rtf = (max(odom_stamp) - min(odom_stamp)) / (max(odom_log) - min(odom_log))
        print(f'sim real-time factor achieved (odom stamps over log time): {rtf:.4f}')
    changes = sum(1 for a, b in zip(gaits, gaits[1:], strict=False) if a != b) + bool(gaits)
    print(
        f'/fish/gait: {len(gaits)} messages, {changes} distinct in a row; commands applied: '
        f'{len(sent)}'
    )
    print(
        'RSS (MB) per node: at ready, after 1 min, at the end, growth from after 1 min; '
        'then once a minute'
    )
    names = list(rss[-1][1])
    ready, end = rss[0][1], rss[-1][1]
    minute = rss[1][1] if len(rss) > 2 else ready
    for name in names:
        a, b, r = minute.get(name), end.get(name), ready.get(name)
        growth = '' if not (a and b) else f'  {100 * (b - a) / a:+.1f} %'
        series = ' '.join(f'{v[1].get(name) / 1024:.0f}' if v[1].get(name) else '-' for v in rss)
        print(
            f'  {name:<14} {r / 1024 if r else float("nan"):8.1f} '
            f'{a / 1024 if a else float("nan"):8.1f} '
            f'{b / 1024 if b else float("nan"):8.1f}{growth:>9}   [{series}]'
        )


if __name__ == '__main__':
    sys.exit(main())
