"""Two hosts on this machine: two network namespaces joined by a veth pair, UDP only.

The robot side (the cpg, the sim with its camera, the recorder) runs in one namespace, the
camera PC's tracker in the other, each under its own `fish up --network --nodes ...`, as the
README tells a user with two computers to do. Every participant is UDP only
(``FISH_DDS_UDP_ONLY=1``): namespaces share this machine's /dev/shm, so Fast DDS would
otherwise take them for one host and pass the frames through shared memory, past the link.
The addresses are the test's own two hosts on their own link (198.18.0.0/15, the range set
aside for benchmarking networks). Root only: the test skips with the reason otherwise.
"""

import os
import random
import re
import subprocess
import sys
import time
import uuid

import numpy as np
import pytest

HEAD_POSE = '/fish/head_pose'


def sh(*cmd, check=True):
    return subprocess.run(list(cmd), capture_output=True, text=True, check=check)


@pytest.fixture
def two_hosts():
    if os.geteuid() != 0:
        pytest.skip('two hosts are two network namespaces, and making them needs root')
    tag = uuid.uuid4().hex[:6]
    a, b = f'fishA{tag}', f'fishB{tag}'
    va, vb = f'fa{tag}', f'fb{tag}'
    made = []
    try:
        for ns in (a, b):
            out = sh('ip', 'netns', 'add', ns, check=False)
            if out.returncode != 0:
                pytest.skip(f'cannot make a network namespace here: {out.stderr.strip()}')
            made.append(ns)
        sh('ip', 'link', 'add', va, 'type', 'veth', 'peer', 'name', vb)
        sh('ip', 'link', 'set', va, 'netns', a)
        sh('ip', 'link', 'set', vb, 'netns', b)
        for ns, dev, addr in ((a, va, '198.18.7.1/24'), (b, vb, '198.18.7.2/24')):
            sh('ip', 'netns', 'exec', ns, 'ip', 'link', 'set', 'lo', 'up')
            sh('ip', 'netns', 'exec', ns, 'ip', 'addr', 'add', addr, 'dev', dev)
            sh('ip', 'netns', 'exec', ns, 'ip', 'link', 'set', dev, 'up', 'multicast', 'on')
            # discovery is multicast: it leaves through the link (there is no default route)
            sh('ip', 'netns', 'exec', ns, 'ip', 'route', 'add', '224.0.0.0/4', 'dev', dev)
        yield {'robot': a, 'camera': b, 'robot_link': va}
    finally:
        for ns in made:
            sh('ip', 'netns', 'delete', ns, check=False)


def fish_up_in(ns, args, log_path, env):
    log = open(log_path, 'wb')
    proc = subprocess.Popen(
        [
            'ip',
            'netns',
            'exec',
            ns,
            sys.executable,
            '-u',
            '-m',
            'fish_bringup.cli',
            'up',
            '--network',
            *args,
        ],
        env=env,
        stdout=log,
        stderr=subprocess.STDOUT,
        start_new_session=True,
    )
    proc.log_file = log
    return proc


def wait_for(path, text, proc, timeout):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if text in path.read_text(errors='replace'):
            return
        if proc.poll() is not None:
            break
        time.sleep(0.1)
    raise AssertionError(
        f'{path.name} never said {text!r}:\n{path.read_text(errors="replace")[-3000:]}'
    )


def test_the_tracker_on_a_second_host_reaches_the_recorder_and_recovers_a_cut(two_hosts, tmp_path):
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    from fish_msgs_py.bags import bag_parts
    from fish_msgs_py.dds import clear_suite_choice

    env = clear_suite_choice(dict(os.environ))
    env.update(ROS_DOMAIN_ID=str(random.randint(100, 230)), FISH_DDS_UDP_ONLY='1')
    env.pop('ROS_AUTOMATIC_DISCOVERY_RANGE', None)
    bag = tmp_path / 'robot_bag'
    robot_log, camera_log = tmp_path / 'robot.log', tmp_path / 'camera.log'
    # an S-turn circles (radius about 0.6 m, clockwise) inside the camera's view for the
    # whole test; straight on, the fish would leave the tank before the link comes back
    robot = fish_up_in(
        two_hosts['robot'],
        [
            '--nodes',
            'cpg,sim,sim_camera',
            '--record',
            str(bag),
            '--record-exclude',
            '/camera/image_raw',
            '--split-seconds',
            '5',
            '--set',
            'cpg.motion=s_turn',
            '--set',
            'sim.initial_y=1.4',
        ],
        robot_log,
        env,
    )
    camera = fish_up_in(two_hosts['camera'], ['--nodes', 'tracker'], camera_log, env)
    procs = (robot, camera)
    try:
        wait_for(robot_log, '[fish up] ready', robot, 90)
        wait_for(camera_log, '[fish up] ready', camera, 90)
        both_ready = time.monotonic()
        assert re.search(
            r'--nodes: [a-z_, ]*tracker[a-z_, ]* not started here', robot_log.read_text()
        )
        # the recorder on the robot host picks the remote head_pose up once discovered
        wait_for(robot_log, f'recording {HEAD_POSE}', robot, 60)
        discovered = time.monotonic() - both_ready
        started = time.time()
        time.sleep(6.0)
        cut = time.time()
        sh(
            'ip',
            'netns',
            'exec',
            two_hosts['robot'],
            'ip',
            'link',
            'set',
            two_hosts['robot_link'],
            'down',
        )
        time.sleep(5.0)
        sh(
            'ip',
            'netns',
            'exec',
            two_hosts['robot'],
            'ip',
            'link',
            'set',
            two_hosts['robot_link'],
            'up',
        )
        restored = time.time()
        sh(
            'ip',
            'netns',
            'exec',
            two_hosts['robot'],
            'ip',
            'route',
            'replace',
            '224.0.0.0/4',
            'dev',
            two_hosts['robot_link'],
        )
        time.sleep(15.0)
        assert robot.poll() is None and camera.poll() is None  # nothing crashed
    finally:
        for p in procs:
            if p.poll() is None:
                p.send_signal(2)
        for p in procs:
            try:
                p.wait(30)
            except subprocess.TimeoutExpired:
                os.killpg(p.pid, 9)
                p.wait(5)
            p.log_file.close()
    assert robot.returncode == 0 and camera.returncode == 0, (
        robot_log.read_text()[-2000:],
        camera_log.read_text()[-2000:],
    )
    for log in (robot_log, camera_log):
        assert 'restarting' not in log.read_text()
    arrivals = []
    with AnyReader(bag_parts(bag), default_typestore=get_typestore(Stores.ROS2_JAZZY)) as r:
        conns = [c for c in r.connections if c.topic == HEAD_POSE]
        arrivals = [t * 1e-9 for _, t, _ in r.messages(connections=conns)]
    t = np.array(arrivals)
    before = t[(t > started + 1.0) & (t < cut)]
    # the camera rate (30 Hz): frames cross the link to the tracker, poses come back. Measured
    # 29.4-30.0 Hz on a free machine, 8 Hz on a loaded one and 1.7 Hz with both cores busy
    # with other tests, so the test counts poses (at least 3 in the 5 s before the cut: a
    # flow, not a stray pose, which even 1.7 Hz gives nearly three times over) and prints the rate
    rate = before.size / (cut - started - 1.0)
    assert before.size >= 3, (before.size, rate)
    after = t[t > restored]
    assert after.size > 0, 'tracking never reached the recorder again after the link came back'
    back = after[0] - restored
    # the README's figure (within 10 s: Fast DDS's liveliness and discovery on a link that was
    # down) is the printed one; the test asks only that tracking came back in the 15 s given
    assert after.size >= 3, (after.size, back)  # and stayed: tracking, not one stray pose
    print(
        f'head_pose over the link: {rate:.1f} Hz; recorded {discovered:.2f} s after both '
        f'sides were ready; back {back:.2f} s after the link'
    )
