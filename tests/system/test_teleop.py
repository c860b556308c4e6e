"""`fish teleop` in a real terminal (tmux): keys typed in, the screen read back, and the
Twists it publishes on /fish/cmd_vel received by the test's own subscriber (no fish)."""

import os
import shutil
import subprocess
import sys
import time
import uuid

import pytest
from geometry_msgs.msg import Twist

from fish_msgs_py import qos

pytestmark = pytest.mark.skipif(
    shutil.which('tmux') is None, reason='tmux is not installed (apt-get install tmux)'
)


class Tmux:
    """A private tmux server (its own socket) running one command in a 100 x 30 pane."""

    def __init__(self, command):
        self.socket = f'fish-teleop-test-{uuid.uuid4().hex[:8]}'
        env = [f'-e{k}={v}' for k, v in os.environ.items() if k.startswith(('ROS_', 'FISH_'))]
        self.run(
            'new-session', '-d', '-x', '100', '-y', '30', *env, '-s', 'teleop', ' '.join(command)
        )

    def run(self, *args):
        return subprocess.run(
            ['tmux', '-L', self.socket, *args], capture_output=True, text=True, timeout=60
        )

    def keys(self, *keys):
        self.run('send-keys', '-t', 'teleop', *keys)

    def screen(self):
        return self.run('capture-pane', '-p', '-t', 'teleop').stdout

    def alive(self):
        return self.run('has-session', '-t', 'teleop').returncode == 0

    def close(self):
        self.run('kill-server')


def test_fish_teleop_publishes_the_held_key_shows_it_and_q_stops_and_quits(probe, tmp_path):
    received = probe.subscribe(Twist, '/fish/cmd_vel', qos.LATEST)
    log = tmp_path / 'teleop.log'
    # the pane ends when fish teleop does; its last words go to a file to read after
    command = [sys.executable, '-m', 'fish_bringup.cli', 'teleop', '2>', str(log)]
    term = Tmux(command)
    try:
        probe.spin_until(lambda: 'fish teleop ->' in term.screen(), 60, 'the teleop screen')
        probe.spin_until(
            lambda: probe.node.count_publishers('/fish/cmd_vel') >= 1, 60, 'its publisher'
        )
        # a held key: 'i' again and again (as a terminal's key repeat sends it), until the
        # test's subscriber has some of the Twists it publishes
        deadline = time.monotonic() + 60
        while sum(1 for m in received if m.linear.x > 0) < 5:
            assert time.monotonic() < deadline, f'no forward Twist: {term.screen()}'
            term.keys('i')
            probe.spin_for(0.05)
        forward = [m for m in received if m.linear.x > 0]
        assert all((m.linear.x, m.angular.z) == (0.15, 0.0) for m in forward)
        probe.spin_until(lambda: '+0.150' in term.screen(), 60, 'the commanded speed shown')
        screen = term.screen()
        assert 'commanded' in screen and 'measured' in screen
        assert 'no head_twist nor odom yet' in screen  # no fish here: said so
        # a turn key, then q: a zero Twist and the program ends
        term.keys('j')
        probe.spin_until(lambda: received and received[-1].angular.z == 0.2, 60, 'a left turn')
        count = len(received)
        term.keys('q')
        probe.spin_until(
            lambda: len(received) > count and received[-1].linear.x == 0.0, 60, 'the zero Twist'
        )
        probe.spin_until(lambda: not term.alive(), 60, 'fish teleop to quit')
        assert (received[-1].linear.x, received[-1].angular.z) == (0.0, 0.0)
    finally:
        term.close()
