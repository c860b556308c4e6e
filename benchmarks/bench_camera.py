"""fish-camera from a 1280 x 720, 30 frames/s video file: frames per second published.

Writes a looped clip with OpenCV (MJPG, as a webcam's), starts ``fish-camera`` on it in a
private ROS domain, and for ``--duration`` seconds of wall time counts, at a subscriber in
this process: frames received, their rate on the wall clock, their rate in stamp time, and
the node's own count of frames published (from its /diagnostics). Prints the figures.

    python benchmarks/bench_camera.py [--duration 20] [--width 1280 --height 720 --fps 30]
"""

import argparse
import os
import random
import subprocess
import sys
import tempfile
import time
from pathlib import Path


def write_clip(path, width, height, fps, seconds=4):
    import cv2
    import numpy as np

    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*'MJPG'), fps, (width, height))
    rng = np.random.default_rng(0)
    base = rng.integers(0, 255, (height, width, 3), dtype=np.uint8)
    for i in range(int(seconds * fps)):
        writer.write(np.roll(base, 8 * i, axis=1))  # a moving texture, as JPEG sees one
    writer.release()
    return path


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--duration', type=float, default=20.0)
    ap.add_argument('--width', type=int, default=1280)
    ap.add_argument('--height', type=int, default=720)
    ap.add_argument('--fps', type=float, default=30.0)
    args = ap.parse_args()
    os.environ['ROS_DOMAIN_ID'] = str(random.randint(120, 200))
    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'

    import rclpy
    from diagnostic_msgs.msg import DiagnosticArray
    from rclpy.executors import SingleThreadedExecutor
    from sensor_msgs.msg import Image

    from fish_msgs_py import qos
    from fish_msgs_py.dds import use_suite_profile

    tmp = Path(tempfile.mkdtemp(prefix='bench_camera_'))
    clip = write_clip(tmp / 'clip.avi', args.width, args.height, args.fps)
    use_suite_profile(large_data=True)
    rclpy.init()
    node = rclpy.create_node('bench_camera')
    arrivals, stamps, published = [], [], []

    def on_image(msg):
        arrivals.append(time.monotonic())
        stamps.append(msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9)

    def on_diag(msg):
        for s in msg.status:
            if s.name.endswith('/fish/camera: camera'):
                values = {kv.key: kv.value for kv in s.values}
                published.append((time.monotonic(), int(values['frames_published'])))

    node.create_subscription(Image, '/camera/image_raw', on_image, qos.SENSOR)
    node.create_subscription(DiagnosticArray, '/diagnostics', on_diag, qos.DEFAULT)
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    proc = subprocess.Popen(
        [
            sys.executable,
            '-m',
            'fish_tracker.camera_node',
            '--ros-args',
            '-p',
            f'source:={clip}',
            '-p',
            'loop:=true',
        ],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    try:
        deadline = time.monotonic() + 60
        while len(arrivals) < 10 and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.05)
        if len(arrivals) < 10:
            sys.exit('no frames from fish-camera within 60 s')
        n0, p0 = len(arrivals), len(published)
        end = time.monotonic() + args.duration
        while time.monotonic() < end:
            executor.spin_once(timeout_sec=0.05)
    finally:
        proc.send_signal(2)
        proc.wait(timeout=20)
    a, s = arrivals[n0:], stamps[n0:]
    pub = published[p0:]
    mb = args.width * args.height * 3 / 1e6
    print(
        f'fish-camera on a {args.width} x {args.height} {args.fps:g} frames/s MJPG file '
        f'({mb:.1f} MB a frame), {args.duration:g} s:'
    )
    if len(pub) >= 2:
        rate = (pub[-1][1] - pub[0][1]) / (pub[-1][0] - pub[0][0])
        print(f"  published (the node's count, /diagnostics): {rate:.2f} frames/s")
    print(f'  received here: {len(a)} frames, {(len(a) - 1) / (a[-1] - a[0]):.2f} frames/s wall')
    print(f'  their stamps: {(len(s) - 1) / (s[-1] - s[0]):.2f} frames/s of stamp time')
    node.destroy_node()
    rclpy.try_shutdown()


if __name__ == '__main__':
    main()
