"""Keep-in-tank over DDS: `fish up` (sim, virtual camera, tracker, pilot on head_pose), then
MINUTES of sim time of `goto` to random points of the tank (seeded; a new one when the last
is reached or after 30 s), on the sim's /clock. Prints the goals reached, the arrival times,
the sim's wall contacts and the pilot's fence and lost-pose events. Not part of CI (it runs
minutes): `make pilot-tank MINUTES=5`.

Run: python benchmarks/pilot_tank.py [--minutes M] [--rtf F] [--seed N]
"""

import argparse
import os
import random
import signal
import subprocess
import sys
import time

import numpy as np
import yaml

os.environ.setdefault('ROS_DOMAIN_ID', str(random.randint(100, 200)))
os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')

from fish_msgs_py.dds import use_suite_profile  # noqa: E402

use_suite_profile()

import rclpy  # noqa: E402
from diagnostic_msgs.msg import DiagnosticArray  # noqa: E402
from nav_msgs.msg import Odometry  # noqa: E402
from std_msgs.msg import String  # noqa: E402

from fish_msgs_py import qos  # noqa: E402
from fish_pilot.config import PilotConfig  # noqa: E402


def main():
    ap = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    ap.add_argument('--minutes', type=float, default=5.0)
    ap.add_argument('--rtf', type=float, default=1.0, help='real-time factor of the sim')
    ap.add_argument('--seed', type=int, default=7)
    ap.add_argument(
        '--goal-timeout',
        type=float,
        default=30.0,
        help='sim s before the next goal when one is not reached',
    )
    args = ap.parse_args()
    margin = PilotConfig().margin
    rng = np.random.default_rng(args.seed)
    log = open('/tmp/pilot_tank_fish_up.log', 'wb')
    up = subprocess.Popen(
        [
            sys.executable,
            '-u',
            '-m',
            'fish_bringup.cli',
            'up',
            '--real-time-factor',
            str(args.rtf),
            '--set',
            'cpg.M=0.0',
            '--ready-timeout',
            '120',
        ],
        stdout=log,
        stderr=subprocess.STDOUT,
        start_new_session=True,
    )
    rclpy.init()
    node = rclpy.create_node('pilot_tank')
    odom, states, diags = [], [], []
    node.create_subscription(Odometry, '/fish/odom', odom.append, qos.RELIABLE)
    node.create_subscription(
        String, '/fish/pilot/state', lambda m: states.append(yaml.safe_load(m.data)), qos.LATCHED
    )
    node.create_subscription(DiagnosticArray, '/diagnostics', diags.append, qos.DEFAULT)
    pub = node.create_publisher(String, '/fish/pilot/command', qos.COMMAND)

    def now():
        s = odom[-1].header.stamp
        return s.sec + s.nanosec * 1e-9

    try:
        wall0 = time.monotonic()
        while not (odom and states and pub.get_subscription_count()):
            rclpy.spin_once(node, timeout_sec=0.1)
            if time.monotonic() - wall0 > 180 or up.poll() is not None:
                raise SystemExit('fish up did not come up: see /tmp/pilot_tank_fish_up.log')
        t0 = now()
        end = t0 + args.minutes * 60.0
        goals, arrivals, refused = [], [], 0
        since = None
        fence_events = lost_events = 0
        last_status = None
        while now() < end:
            state = states[-1]
            if state['status'] != last_status:
                fence_events += state['status'] == 'fence'
                lost_events += state['status'] == 'lost_pose'
                last_status = state['status']
            if since is None or state['status'] == 'reached' or now() - since > args.goal_timeout:
                if since is not None and state['status'] == 'reached':
                    arrivals.append(now() - since)
                x = rng.uniform(margin, 3.0 - margin)
                y = rng.uniform(margin, 2.0 - margin)
                pub.publish(String(data=f'goto {x:.3f} {y:.3f}'))
                goals.append((x, y))
                since = now()
                count = state['request']['count']
                deadline = time.monotonic() + 10
                while states[-1]['request']['count'] <= count and time.monotonic() < deadline:
                    rclpy.spin_once(node, timeout_sec=0.05)
                refused += states[-1]['request']['result'] != 'accepted'
            rclpy.spin_once(node, timeout_sec=0.05)
        wall = time.monotonic() - wall0
        seen = len(diags)
        contacts = None
        deadline = time.monotonic() + 10
        while contacts is None and time.monotonic() < deadline:
            rclpy.spin_once(node, timeout_sec=0.1)
            for msg in diags[seen:]:
                for st in msg.status:
                    values = {kv.key: kv.value for kv in st.values}
                    if st.name.startswith('/fish/sim') and 'wall_contacts' in values:
                        contacts = int(values['wall_contacts'])
        xs = np.array([m.pose.pose.position.x for m in odom])
        ys = np.array([m.pose.pose.position.y for m in odom])
    finally:
        node.destroy_node()
        rclpy.shutdown()
        up.send_signal(signal.SIGINT)
        up.wait(60)
    a = np.array(arrivals)
    print(
        f'# pilot_tank: {args.minutes:g} min of sim time at rtf {args.rtf:g} in {wall:.0f} s '
        f'of wall time, seed {args.seed}'
    )
    print(
        f'goals {len(goals)} ({refused} refused), reached {len(a)}; arrival median '
        f'{np.median(a):.1f} s, max {a.max():.1f} s'
        if a.size
        else 'no goal reached'
    )
    print(
        f'wall contacts (sim): {contacts}; fence events {fence_events}, lost-pose events '
        f'{lost_events}; head x {xs.min():.2f}..{xs.max():.2f}, y {ys.min():.2f}..'
        f'{ys.max():.2f} m'
    )


if __name__ == '__main__':
    main()
