"""Benchmark of the pilot: its cost per pose (the core alone, and the node), the delay from a
camera frame's stamp to the gait command it causes, and the closed-loop figures of the
issue's scenarios from the offline simulator (arrival times, the lap, cross-track RMS).

The node runs in its own process (as on the robot); this process publishes stamped head
poses to it and stamps each gait command's arrival with the same wall clock. Prints figures;
asserts nothing (the tests assert order and sim-time figures, never milliseconds).

Run: python benchmarks/bench_pilot.py [--poses N] [--skip-dds] [--skip-offline]
"""

import argparse
import math
import os
import platform
import random
import time

import numpy as np

os.environ.setdefault('ROS_DOMAIN_ID', str(random.randint(100, 200)))
os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')


def synthetic_poses(n, rate=30.0, f=1.0, speed=0.12):
    """A fish swimming along x with a 2 cm, 8 deg wobble at f, starting at (0.6, 1.0)."""
    t = np.arange(n) / rate
    x = 0.6 + speed * t
    y = 1.0 + 0.02 * np.sin(2 * math.pi * f * t)
    yaw = math.radians(8) * np.cos(2 * math.pi * f * t)
    return t, x, y, yaw


def bench_core(n):
    from fish_pilot.offline import default_pilot

    out = {}
    for mode in ('heading 20', 'goto 2.6 1.5', 'path 0.6 1.0 2.5 1.0 2.5 1.5 loop'):
        pilot = default_pilot()
        t, x, y, yaw = synthetic_poses(n)
        pilot.request(mode, 0.0)
        costs = np.empty(n)
        for i in range(n):
            start = time.perf_counter()
            pilot.add_pose(t[i], x[i], y[i], yaw[i])
            pilot.step(t[i])
            pilot.state(t[i])
            costs[i] = time.perf_counter() - start
        out[mode.split()[0]] = costs[30:] * 1e6
    return out


def bench_node(n):
    from fish_msgs_py.dds import use_suite_profile

    use_suite_profile()
    import rclpy
    from geometry_msgs.msg import PoseStamped
    from rclpy.node import Node
    from std_msgs.msg import String

    from fish_bringup.processes import start_node, stop_node
    from fish_msgs_py import qos

    proc = start_node('pilot', ros_args=['-p', 'command_rate:=20.0', '-p', 'ki:=0.0'])
    rclpy.init()
    node = Node('bench_pilot')
    pub = node.create_publisher(PoseStamped, '/fish/head_pose', qos.SENSOR)
    cmd = node.create_publisher(String, '/fish/pilot/command', qos.COMMAND)
    got = []
    node.create_subscription(
        String, '/fish/gait_command', lambda m: got.append((time.time(), m.data)), qos.COMMAND
    )
    states = []
    node.create_subscription(String, '/fish/pilot/state', states.append, qos.LATCHED)
    try:
        deadline = time.monotonic() + 30
        while time.monotonic() < deadline and not (
            states and pub.get_subscription_count() and cmd.get_subscription_count()
        ):
            rclpy.spin_once(node, timeout_sec=0.05)
        # a fish at the tank centre whose heading swings slowly by 8 deg round the goal:
        # the controller's B changes at every pose
        cmd.publish(String(data='heading 45'))
        t, x, y, yaw = synthetic_poses(n, speed=0.0)
        x, y = x + 0.9, y
        yaw = yaw + math.radians(45) + math.radians(8) * np.sin(2 * math.pi * 0.2 * t)
        sent = []
        period = 1.0 / 30.0
        next_t = time.monotonic()
        for i in range(n):
            msg = PoseStamped()
            msg.header.frame_id = 'tank'
            stamp = time.time()
            msg.header.stamp.sec = int(stamp)
            msg.header.stamp.nanosec = int((stamp % 1) * 1e9)
            msg.pose.position.x, msg.pose.position.y = float(x[i]), float(y[i])
            msg.pose.orientation.z = math.sin(yaw[i] / 2)
            msg.pose.orientation.w = math.cos(yaw[i] / 2)
            pub.publish(msg)
            sent.append(stamp)
            next_t += period
            while time.monotonic() < next_t:
                rclpy.spin_once(node, timeout_sec=max(0.0, next_t - time.monotonic()))
        end = time.monotonic() + 1.0
        while time.monotonic() < end:
            rclpy.spin_once(node, timeout_sec=0.05)
    finally:
        node.destroy_node()
        rclpy.shutdown()
        stop_node(proc)
    sent = np.array(sent)
    delays = []
    for t_got, _ in got:
        k = np.searchsorted(sent, t_got) - 1  # the newest frame before the command
        if k >= 0:
            delays.append(t_got - sent[k])
    return np.array(delays) * 1e3, len(got), n


def offline_figures():
    from fish_dynamics_sim.model import build_model
    from fish_msgs_py.gait import PRESETS
    from fish_pilot.offline import Camera, default_pilot, fly, per_cycle

    rest = PRESETS['cruising_straight'].replace(M=0.0)
    cam = Camera(noise_m=0.002, noise_rad=0.05, delay_s=0.05)
    rows = []
    started = time.perf_counter()
    r = fly(
        default_pilot(),
        [(0.0, 'goto 2.5 1.5')],
        40.0,
        pose=(1.0, 1.0, math.pi),
        camera=cam,
        gait=rest,
    )
    reached = r.status_times('reached')
    rows.append(
        (
            'goto 2.5 1.5 from (1.0, 1.0) facing away',
            'reached at',
            f'{reached[0]:.1f} s' if reached else 'not reached',
        )
    )
    goal = math.degrees(math.atan2(2, 3))
    r = fly(
        default_pilot(cruise_frequency=0.5),
        [(0.0, f'heading {goal}')],
        41.0,
        pose=(0.45, 0.45, math.radians(goal - 90)),
        camera=cam,
        gait=rest,
    )
    hp = r.trajectory.head_pose()[0]
    pc = per_cycle(r.trajectory.t, hp[:, 2], 2.0)
    err = np.degrees(np.abs((pc - math.radians(goal) + math.pi) % (2 * math.pi) - math.pi))
    t = r.trajectory.t
    inside = np.nonzero(err < 10)[0]
    rows.append(
        (
            'heading step of 90 deg (0.5 Hz)',
            'first within 10 deg',
            f'{t[inside[0]]:.1f} s' if inside.size else 'never',
        )
    )
    rows.append(('', 'worst error in 20..40 s', f'{err[(t >= 20) & (t <= 40)].max():.1f} deg'))
    corners = [(0.7, 0.6), (2.3, 0.6), (2.3, 1.4), (0.7, 1.4)]
    text = 'path ' + ' '.join(f'{x} {y}' for x, y in corners) + ' loop'
    r = fly(default_pilot(), [(0.0, text)], 75.0, camera=cam, gait=rest)
    passed = r.pilot.passed
    lap = passed[4] - passed[0] if len(passed) >= 5 else float('nan')
    hp = r.trajectory.head_pose()[0]
    miss = [float(np.min(np.hypot(hp[:, 0] - cx, hp[:, 1] - cy))) for cx, cy in corners]
    X, Y = r.trajectory.link_positions()
    clear = float(min(X.min(), 3 - X.max(), Y.min(), 2 - Y.max()))
    rows.append(('rectangle lap 1.6 x 0.8 m', 'lap time', f'{lap:.1f} s'))
    rows.append(
        ('', 'closest approach to the corners', ', '.join(f'{m:.3f}' for m in miss) + ' m')
    )
    rows.append(('', 'closest link to a wall', f'{clear:.2f} m'))
    model = build_model({'current_y': 0.02})
    for sigma in (8.0, 0.0):
        r = fly(
            default_pilot(los_sigma=sigma),
            [(0.0, 'path 0.5 1.0 2.5 1.0')],
            22.0,
            pose=(0.45, 1.0, 0.0),
            model=model,
            camera=cam,
            gait=rest,
        )
        hp = r.trajectory.head_pose()[0]
        pcp = per_cycle(r.trajectory.t, hp[:, :2], 1.0)
        reached = r.status_times('reached')
        end = reached[0] if reached else r.trajectory.t[-1]
        keep = (pcp[:, 0] >= 1.0) & (r.trajectory.t <= end)
        rms = float(np.sqrt(np.mean((pcp[keep, 1] - 1.0) ** 2)))
        rows.append(
            (
                f'line in a 0.02 m/s cross current, sigma {sigma:g}'
                + (' (plain LOS)' if sigma == 0 else ' (integral LOS)'),
                'cross-track RMS after 0.5 m',
                f'{rms * 100:.1f} cm',
            )
        )
    return rows, time.perf_counter() - started


def main():
    ap = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    ap.add_argument('--poses', type=int, default=900, help='poses per measurement')
    ap.add_argument('--skip-dds', action='store_true')
    ap.add_argument('--skip-offline', action='store_true')
    args = ap.parse_args()
    print(
        f'# bench_pilot on {platform.node()} ({os.cpu_count()} cores), '
        f'python {platform.python_version()}'
    )
    for mode, us in bench_core(args.poses).items():
        print(
            f'core, {mode:8s}: add_pose + step + state per pose: median {np.median(us):.0f} us, '
            f'p99 {np.percentile(us, 99):.0f} us'
        )
    if not args.skip_dds:
        delays, commands, poses = bench_node(args.poses)
        print(
            f'node over DDS: {poses} poses at 30 Hz -> {commands} gait commands '
            f'(command_rate 20 Hz); frame stamp -> gait command received: median '
            f'{np.median(delays):.2f} ms, p99 {np.percentile(delays, 99):.2f} ms, max '
            f'{delays.max():.2f} ms'
        )
    if not args.skip_offline:
        rows, wall = offline_figures()
        print(
            f'offline closed loop (camera: 2 mm, 0.05 rad noise, 50 ms delay, 30 Hz); '
            f'{wall:.0f} s of wall time:'
        )
        for a, b, c in rows:
            print(f'  {a:58s} {b:32s} {c}')


if __name__ == '__main__':
    main()
