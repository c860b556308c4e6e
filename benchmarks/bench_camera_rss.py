"""The sim camera's RSS over frames, in-process (no DDS): a leak shows as growth per frame.

Drives :class:`fish_dynamics_sim.camera_node.CameraNode`'s own callbacks (``_on_odom``,
``_on_joints``, ``_publish``: the frame's schedule, the joint states kept for body markers,
the render and the ``sensor_msgs/Image`` built from it) on a stand-in node whose publisher
drops the image, for --frames frames of an odom at 50 Hz of sim time and a frame at 30 Hz,
and prints the process's RSS every --every frames, with the joint states kept. What this
leaves out is rclpy's publish and DDS (measured by ``make soak``, RSS per node per minute).

Run: python benchmarks/bench_camera_rss.py [--frames 20000] [--every 2000] [--size 640x480]
     [--noise 0] [--body-markers robot]
"""

import argparse
import math
import os
import platform
import time


def rss_mb():
    with open('/proc/self/status') as f:
        for line in f:
            if line.startswith('VmRSS:'):
                return int(line.split()[1]) / 1024
    return float('nan')


class _Drop:
    def __init__(self):
        self.count = 0

    def publish(self, _msg):
        self.count += 1


def stand_in_camera(width, height, noise, markers):
    """A CameraNode without rclpy.init: its state as __init__ sets it, its callbacks."""
    from fish_dynamics_sim.camera_node import PARAMETERS, CameraNode, camera_from_parameters
    from fish_msgs_py.robot import PROTOTYPE

    class StandIn(CameraNode):
        def __init__(self):  # no Node.__init__: no participant
            p = {k: v[0] for k, v in PARAMETERS.items()}
            p.update(
                camera_width=width,
                camera_height=height,
                camera_noise=noise,
                camera_body_markers=markers,
            )
            self.camera = camera_from_parameters(p, PROTOTYPE)
            self.period = 1.0 / p['camera_rate']
            self._next = None
            self.frames = 0
            self.pub = _Drop()
            self.joint_names = list(PROTOTYPE.joints)
            self._angles = {}
            self._pending = None

    return StandIn()


def main():
    from nav_msgs.msg import Odometry
    from sensor_msgs.msg import JointState

    from fish_msgs_py import convert

    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--frames', type=int, default=20000)
    parser.add_argument('--every', type=int, default=2000)
    parser.add_argument('--size', default='640x480', help='W x H (640x480, the default)')
    parser.add_argument('--noise', type=float, default=0.0)
    parser.add_argument('--body-markers', default='robot', help="'none' or 'robot' (robot)")
    opts = parser.parse_args()
    width, height = (int(v) for v in opts.size.lower().split('x'))
    node = stand_in_camera(width, height, opts.noise, opts.body_markers)
    print(
        f'camera RSS over frames: {width} x {height}, noise {opts.noise:g}, body markers '
        f'{opts.body_markers}; {platform.machine()}, {os.cpu_count()} cores',
        flush=True,
    )
    print(f'{"frames":>7} {"odom":>7} {"RSS MB":>7} {"kept":>5} {"s":>6}')
    t0, k, last = time.perf_counter(), 0, -1
    while node.frames < opts.frames:
        k += 1
        t = 1_000 + k * 0.02  # 50 Hz of sim time
        stamp = convert.time_msg(t)
        js = JointState(
            name=node.joint_names,
            position=[0.3 * math.sin(t + i) for i in range(len(node.joint_names))],
        )
        js.header.stamp = stamp
        odom = Odometry()
        odom.header.stamp = stamp
        odom.pose.pose.position.x = 1.5 + 0.8 * math.cos(0.1 * t)
        odom.pose.pose.position.y = 1.0 + 0.6 * math.sin(0.1 * t)
        q = odom.pose.pose.orientation
        q.x, q.y, q.z, q.w = convert.yaw_quaternion(0.1 * t + math.pi / 2)
        node._on_odom(odom)
        if node.camera.config.body_points:
            node._on_joints(js)
        if node.frames % opts.every == 0 and node.frames != last:
            last = node.frames
            print(
                f'{node.frames:>7} {k:>7} {rss_mb():>7.1f} {len(node._angles):>5} '
                f'{time.perf_counter() - t0:>6.1f}',
                flush=True,
            )


if __name__ == '__main__':
    main()
