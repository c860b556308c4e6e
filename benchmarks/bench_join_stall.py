"""Does a participant joining the graph stall a running 50 Hz publisher? (issue 10, item 0)

Processes (each its own rclpy participant, all on a private ROS domain, localhost only):

* ``ctrl``   -- the cpg stand-in: publishes sensor_msgs/JointState (5 joints) at 50 Hz from a
  timer and records how long each ``publish()`` takes and the gap between publishes.
* ``rec``    -- the recorder stand-in: subscribes (reliable) to the joint targets and to the
  camera topic, and like a recorder subscribes to every new topic it discovers.
* ``imgpub`` -- the camera stand-in: 640 x 480 rgb8 sensor_msgs/Image at 30 Hz, best effort.
* ``imgsub`` -- the tracker stand-in: subscribes (best effort) to the frames and counts the
  whole ones.
* ``join``   -- N short-lived ``python -c`` rclpy nodes, one every ``--every`` seconds, each
  creating a publisher, publishing once, waiting ~1 s and exiting.

Each *variant* chooses the Fast DDS profile (or none) per role, plus extra environment.
Prints, per variant, the worst publish() duration and worst gap before the joins ("quiet")
and during them, how many joins were followed by a stall, the worst joint-target latency at
the recorder, and frames received / sent.

Run:  python benchmarks/bench_join_stall.py [--variant suite default ...|all] [--joins 20]

``perrole_mixed`` is the set-up the suite ships (fish_msgs_py.dds): the image carriers on the
shared-memory profile, every other participant on UDPv4 at 127.0.0.1; ``suite`` is the one
before it (every participant on the shared-memory profile).
"""

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
SUITE = HERE.parent / 'src' / 'fish_msgs_py' / 'data' / 'fastdds_profile.xml'
VARS = ('FASTDDS_DEFAULT_PROFILES_FILE', 'FASTRTPS_DEFAULT_PROFILES_FILE')
ROLES = ('ctrl', 'sim', 'rec', 'imgpub', 'imgsub', 'join')
IMAGE_ROLES = ('rec', 'imgpub', 'imgsub')  # the recorder, the camera, the tracker

XML_HEAD = (
    '<?xml version="1.0" encoding="UTF-8"?>\n'
    '<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">\n'
)


def shm_udp_xml(segment, max_msg=None, udp_extra=''):
    mm = f'<maxMessageSize>{max_msg}</maxMessageSize>' if max_msg else ''
    return (
        XML_HEAD
        + f"""  <transport_descriptors>
    <transport_descriptor><transport_id>shm</transport_id><type>SHM</type>
      <segment_size>{segment}</segment_size>{mm}</transport_descriptor>
    <transport_descriptor><transport_id>udp</transport_id><type>UDPv4</type>{udp_extra}
    </transport_descriptor>
  </transport_descriptors>
  <participant profile_name="p" is_default_profile="true"><rtps>
    <userTransports><transport_id>shm</transport_id><transport_id>udp</transport_id></userTransports>
    <useBuiltinTransports>false</useBuiltinTransports>
  </rtps></participant>
</profiles>
"""
    )


LO_UDP = (
    '<interfaceWhiteList><address>127.0.0.1</address></interfaceWhiteList>'
    '<maxInitialPeersRange>32</maxInitialPeersRange>'
)
LO_PEERS = (
    '<builtin><initialPeersList><locator><udpv4><address>127.0.0.1</address></udpv4>'
    '</locator></initialPeersList></builtin>'
)


def lo_xml(shm):
    """Localhost-only done in the profile itself (for ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET:
    under LOCALHOST, rmw_fastrtps 8.4 appends its own default SHM + UDPv4 transports to the
    profile's, so a participant has two SHM transports, or one when the profile has none)."""
    shm_t = (
        (
            '<transport_descriptor><transport_id>shm</transport_id><type>SHM</type>'
            '<segment_size>33554432</segment_size><maxMessageSize>16777216</maxMessageSize>'
            '</transport_descriptor>'
        )
        if shm
        else ''
    )
    shm_id = '<transport_id>shm</transport_id>' if shm else ''
    return (
        XML_HEAD
        + f"""  <transport_descriptors>{shm_t}
    <transport_descriptor><transport_id>udp</transport_id><type>UDPv4</type>{LO_UDP}
    </transport_descriptor>
  </transport_descriptors>
  <participant profile_name="p" is_default_profile="true"><rtps>{LO_PEERS}
    <userTransports>{shm_id}<transport_id>udp</transport_id></userTransports>
    <useBuiltinTransports>false</useBuiltinTransports>
  </rtps></participant>
</profiles>
"""
    )


def udp_xml(udp_extra='', participant_extra=''):
    return (
        XML_HEAD
        + f"""  <transport_descriptors>
    <transport_descriptor><transport_id>udp</transport_id><type>UDPv4</type>{udp_extra}
    </transport_descriptor>
  </transport_descriptors>
  <participant profile_name="p" is_default_profile="true"><rtps>
    <userTransports><transport_id>udp</transport_id></userTransports>
    <useBuiltinTransports>false</useBuiltinTransports>{participant_extra}
  </rtps></participant>
</profiles>
"""
    )


BIGBUF = '<sendBufferSize>4194304</sendBufferSize><receiveBufferSize>4194304</receiveBufferSize>'
# name -> (profile xml text or 'SUITE' or None per role group, extra env)
# spec: dict role -> xml (str) | 'SUITE' | None ; env: dict
MB = 1024 * 1024


def variants():
    v = {}
    allr = lambda x: {r: x for r in ROLES}  # noqa: E731
    v['suite'] = (allr('SUITE'), {})
    v['default'] = (allr(None), {})
    v['udp'] = (allr(udp_xml()), {})
    v['udp_bigbuf'] = (allr(udp_xml(BIGBUF)), {})
    v['async'] = (allr('SUITE'), {'RMW_FASTRTPS_PUBLICATION_MODE': 'ASYNCHRONOUS'})
    v['large_data'] = (allr(None), {'FASTDDS_BUILTIN_TRANSPORTS': 'LARGE_DATA'})
    for mb in (1, 4, 8, 16):
        v[f'shm{mb}m'] = (allr(shm_udp_xml(mb * MB, min(mb * MB // 2, 16 * MB))), {})
    v['shm32m_nomax'] = (allr(shm_udp_xml(32 * MB)), {})
    # the suite profile with a short shared-memory healthy check (default 1000 ms: a port
    # opener sleeps healthy_check_timeout_ms / 3 between checks)
    v['suite_hc60'] = (
        allr(
            SUITE.read_text().replace(
                '<maxMessageSize>16777216</maxMessageSize>',
                '<maxMessageSize>16777216</maxMessageSize>\n      '
                '<healthy_check_timeout_ms>60</healthy_check_timeout_ms>',
            )
        ),
        {},
    )
    # per role: only the image carriers get the big segment
    per = {r: ('SUITE' if r in IMAGE_ROLES else None) for r in ROLES}
    v['perrole'] = (per, {})
    # the same, but the joining participants are big-segment ones too (e.g. the tracker
    # or the recorder being started while the cpg runs)
    per2 = dict(per, join='SUITE')
    v['perrole_bigjoin'] = (per2, {})
    # image carriers: the big segment; every other participant (control loops, CLIs):
    # UDP only, so it never opens a shared-memory port
    per3 = {r: ('SUITE' if r in IMAGE_ROLES else udp_xml()) for r in ROLES}
    v['perrole_udp'] = (per3, {})
    v['perrole_udp_bigjoin'] = (dict(per3, join='SUITE'), {})
    # localhost-only in the profile, rmw's range SUBNET: exactly the profile's transports
    sub = {'ROS_AUTOMATIC_DISCOVERY_RANGE': 'SUBNET'}
    v['suite_lo'] = (allr(lo_xml(True)), sub)
    v['udp_lo'] = (allr(lo_xml(False)), sub)
    v['udp_lo_bigbuf'] = (allr(lo_xml(False).replace(LO_UDP, LO_UDP + BIGBUF)), sub)
    v['perrole_lo'] = ({r: lo_xml(r in IMAGE_ROLES) for r in ROLES}, sub)
    # the deployable mix: image carriers keep the suite profile under LOCALHOST (two SHM
    # transports, as today); every other participant: UDPv4 on 127.0.0.1 only, range SUBNET
    # (so rmw adds nothing), i.e. no shared memory at all
    ctl = (lo_xml(False), sub)
    mixed = {r: ('SUITE' if r in IMAGE_ROLES else ctl) for r in ROLES}
    v['perrole_mixed'] = (mixed, {})
    v['perrole_mixed_bigjoin'] = (dict(mixed, join='SUITE'), {})
    v['perrole_lo_bigjoin'] = (
        dict({r: lo_xml(r in IMAGE_ROLES) for r in ROLES}, join=lo_xml(True)),
        sub,
    )
    return v


def role_env(base, spec, role, tmp):
    env = dict(base)
    for k in VARS:
        env.pop(k, None)
    x = spec.get(role)
    if isinstance(x, tuple):  # (profile, extra environment of this role)
        x, more = x
        env.update(more)
    if x == 'SUITE':
        path = str(SUITE)
    elif x:
        path = os.path.join(tmp, f'{role}.xml')
        with open(path, 'w') as f:
            f.write(x)
    else:
        path = None
    if path:
        for k in VARS:
            env[k] = path
    return env


# ----------------------------------------------------------------------------- children


def child_ctrl(out, until):
    import rclpy
    from sensor_msgs.msg import JointState

    rclpy.init()
    node = rclpy.create_node('ctrl')
    pub = node.create_publisher(JointState, '/fish/joint_targets', 10)
    msg = JointState(name=[f'j{i}' for i in range(5)], position=[0.0] * 5)
    starts, durs = [], []
    pc = time.monotonic

    def tick():
        t = time.time()
        msg.header.stamp.sec = int(t)
        msg.header.stamp.nanosec = int((t % 1) * 1e9)
        t0 = pc()
        pub.publish(msg)
        t1 = pc()
        starts.append(t0)
        durs.append(t1 - t0)

    node.create_timer(0.02, tick)
    from std_msgs.msg import String

    ncmd = [0]
    node.create_subscription(
        String, '/fish/gait_command', lambda m: ncmd.__setitem__(0, ncmd[0] + 1), 10
    )
    print('READY', flush=True)
    while time.monotonic() < until:
        rclpy.spin_once(node, timeout_sec=0.05)
    json.dump({'starts': starts, 'durs': durs, 'cmds': ncmd[0]}, open(out, 'w'))
    node.destroy_node()
    rclpy.shutdown()


def child_rec(out, until):
    import importlib

    import rclpy
    from rclpy.qos import QoSProfile, ReliabilityPolicy, qos_profile_sensor_data
    from sensor_msgs.msg import Image, JointState

    rclpy.init()
    node = rclpy.create_node('rec')
    lat, n = [], [0]

    def get_message(t):  # 'pkg/msg/Type' -> class
        pkg, _, typ = t.split('/')
        return getattr(importlib.import_module(f'{pkg}.msg'), typ)

    def on_js(m):
        lat.append(time.time() - (m.header.stamp.sec + m.header.stamp.nanosec * 1e-9))

    def on_any(m):
        n[0] += 1

    subs = {
        '/fish/joint_targets': node.create_subscription(
            JointState,
            '/fish/joint_targets',
            on_js,
            QoSProfile(depth=50, reliability=ReliabilityPolicy.RELIABLE),
        ),
        '/camera/image_raw': node.create_subscription(
            Image, '/camera/image_raw', on_any, qos_profile_sensor_data
        ),
    }
    last = 0.0
    while time.monotonic() < until:
        rclpy.spin_once(node, timeout_sec=0.02)
        if time.monotonic() - last > 0.5:  # a recorder follows new topics
            last = time.monotonic()
            for name, types in node.get_topic_names_and_types():
                if (
                    name not in subs
                    and not name.startswith('/rosout')
                    and name != '/parameter_events'
                ):
                    try:
                        subs[name] = node.create_subscription(
                            get_message(types[0]), name, on_any, 10
                        )
                    except Exception:  # noqa: BLE001
                        subs[name] = None
    json.dump({'lat': lat, 'other': n[0], 'topics': len(subs)}, open(out, 'w'))
    node.destroy_node()
    rclpy.shutdown()


def child_sim(out, until):
    import rclpy
    from nav_msgs.msg import Odometry
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from sensor_msgs.msg import JointState

    rclpy.init()
    node = rclpy.create_node('sim')
    n = [0]
    node.create_subscription(
        JointState,
        '/fish/joint_targets',
        lambda m: n.__setitem__(0, n[0] + 1),
        QoSProfile(depth=5, reliability=ReliabilityPolicy.RELIABLE),
    )
    pub = node.create_publisher(Odometry, '/fish/odom', 10)
    pub2 = node.create_publisher(JointState, '/fish/joint_states', 10)
    od, js = Odometry(), JointState(name=[f'j{i}' for i in range(5)], position=[0.0] * 5)
    node.create_timer(0.02, lambda: (pub.publish(od), pub2.publish(js)))
    while time.monotonic() < until:
        rclpy.spin_once(node, timeout_sec=0.05)
    json.dump({'targets': n[0]}, open(out, 'w'))
    node.destroy_node()
    rclpy.shutdown()


def child_imgpub(out, until):
    width, height = (int(x) for x in os.environ['BENCH_IMAGE'].split('x'))
    import rclpy
    from rclpy.qos import qos_profile_sensor_data
    from sensor_msgs.msg import Image

    rclpy.init()
    node = rclpy.create_node('imgpub')
    pub = node.create_publisher(Image, '/camera/image_raw', qos_profile_sensor_data)
    msg = Image(width=width, height=height, encoding='rgb8', step=width * 3)
    msg.data = bytes(width * height * 3)
    sent = [0]
    waiting = [True]

    def tick():
        if waiting[0]:  # wait for both the tracker and the recorder
            if pub.get_subscription_count() < 2:
                return
            waiting[0] = False
        msg.header.frame_id = str(sent[0])
        pub.publish(msg)
        sent[0] += 1

    node.create_timer(1 / 30, tick)
    while time.monotonic() < until:
        rclpy.spin_once(node, timeout_sec=0.05)
    json.dump({'sent': sent[0]}, open(out, 'w'))
    node.destroy_node()
    rclpy.shutdown()


def child_imgsub(out, until):
    w, h = (int(x) for x in os.environ['BENCH_IMAGE'].split('x'))
    nbytes = w * h * 3
    import rclpy
    from rclpy.qos import qos_profile_sensor_data
    from sensor_msgs.msg import Image

    rclpy.init()
    node = rclpy.create_node('imgsub')
    got = {'whole': 0, 'bad': 0}

    def cb(m):
        got['whole' if len(m.data) == nbytes else 'bad'] += 1

    node.create_subscription(Image, '/camera/image_raw', cb, qos_profile_sensor_data)
    # stay a little longer than the publisher, to catch the last frames
    while time.monotonic() < until + 1.0:
        rclpy.spin_once(node, timeout_sec=0.05)
    json.dump(got, open(out, 'w'))
    node.destroy_node()
    rclpy.shutdown()


JOINERS = {
    # a CLI that publishes one message (e.g. a gait command), then exits
    'pub': r"""
import sys, time, rclpy
from std_msgs.msg import String
rclpy.init()
n = rclpy.create_node('joiner_%d')
p = n.create_publisher(String, %r, 10)
p.publish(String(data='x'))
t = time.monotonic()
while time.monotonic() - t < 1.0:
    rclpy.spin_once(n, timeout_sec=0.1)
n.destroy_node(); rclpy.shutdown()
""",
    # the same, but slow between the participant's creation and its node (a heavy CLI)
    'slow': r"""
import sys, time, rclpy
from std_msgs.msg import String
rclpy.init()
time.sleep(1.5)
n = rclpy.create_node('joiner_%d')
p = n.create_publisher(String, %r, 10)
p.publish(String(data='x'))
t = time.monotonic()
while time.monotonic() - t < 1.0:
    rclpy.spin_once(n, timeout_sec=0.1)
n.destroy_node(); rclpy.shutdown()
""",
    # an echo of the joint targets (matches the 50 Hz writer)
    'echo': r"""
import sys, time, rclpy
from sensor_msgs.msg import JointState
rclpy.init()
n = rclpy.create_node('joiner_%d')
s = n.create_subscription(JointState, '/fish/joint_targets', lambda m: None, 10)
t = time.monotonic()
while time.monotonic() - t < 1.5:
    rclpy.spin_once(n, timeout_sec=0.1)
n.destroy_node(); rclpy.shutdown()
""",
}


# ----------------------------------------------------------------------------- driver


def stats(starts, durs, t_from, t_to):
    d = [x for s, x in zip(starts, durs, strict=False) if t_from <= s < t_to]
    g = [b - a for a, b in zip(starts, starts[1:], strict=False) if t_from <= a < t_to]
    return (max(d) if d else float('nan'), max(g) if g else float('nan'), len(d))


def run_variant(name, spec, extra, args, tmp):
    base = dict(os.environ)
    base.update(
        ROS_DOMAIN_ID=str(args.domain),
        ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST',
        RMW_IMPLEMENTATION='rmw_fastrtps_cpp',
        PYTHONUNBUFFERED='1',
        BENCH_IMAGE=args.image,
    )
    if args.preload:
        base['LD_PRELOAD'] = args.preload
    for k in ('FASTDDS_BUILTIN_TRANSPORTS', 'RMW_FASTRTPS_PUBLICATION_MODE'):
        base.pop(k, None)
    base.update(extra)
    quiet, nj, every = args.quiet, args.joins, args.every
    t0 = time.monotonic() + args.settle  # joins-phase timing relative to this
    t_quiet = t0 + quiet
    until = t_quiet + nj * every + 1.5
    procs = {}
    outs = {r: os.path.join(tmp, f'{name}.{r}.json') for r in ROLES}
    me = [sys.executable, os.path.abspath(__file__)]
    order = ['rec', 'sim', 'imgsub', 'imgpub', 'ctrl']
    if args.no_images:
        order.remove('imgsub')
        order.remove('imgpub')
    for r in order:
        procs[r] = subprocess.Popen(
            me + ['--child', r, outs[r], repr(until)],
            env=role_env(base, spec, r, tmp),
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            text=True,
        )
    # wait until ctrl is up
    line = procs['ctrl'].stdout.readline()
    if 'READY' not in line:
        print('ctrl did not start:', line, procs['ctrl'].stdout.read()[:2000])
    if time.monotonic() > t0:
        print(f'  [{name}] warning: start-up overran the settle time', file=sys.stderr)
    while time.monotonic() < t_quiet:
        time.sleep(0.05)
    joins = []
    jenv = role_env(base, spec, 'join', tmp)
    for k in range(nj):
        tj = t_quiet + k * every
        while time.monotonic() < tj:
            time.sleep(0.01)
        code = JOINERS[args.join_kind]
        code = code % ((k, args.join_topic.replace('{k}', str(k))) if '%r' in code else (k,))
        p = subprocess.Popen(
            [sys.executable, '-c', code],
            env=jenv,
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
        )
        joins.append((time.monotonic(), p))
    for _, p in joins:
        try:
            p.wait(timeout=10)
        except subprocess.TimeoutExpired:
            p.kill()
    res = {}
    for r, p in procs.items():
        try:
            p.wait(timeout=max(5, until - time.monotonic() + 10))
        except subprocess.TimeoutExpired:
            p.kill()
            p.wait()
        try:
            res[r] = json.load(open(outs[r]))
        except (OSError, ValueError):
            res[r] = None
            print(f'  [{name}] {r} produced no result:', (p.stdout.read() or '')[-800:])
    sleeps = {}
    if args.preload:
        pids = {p.pid: r for r, p in procs.items()}
        pids.update({p.pid: 'join' for _, p in joins})
        for pid, r in pids.items():
            try:
                n = (
                    open(os.path.join(args.preload_log_dir, f'log.{pid}'))
                    .read()
                    .count('open_port_internal')
                )
            except OSError:
                n = 0
            if n:
                sleeps[r] = sleeps.get(r, 0) + n
    c = res['ctrl'] or {'starts': [], 'durs': []}
    st, du = c['starts'], c['durs']
    qd, qg, _ = stats(st, du, t0, t_quiet)
    jd, jg, _ = stats(st, du, t_quiet, until)
    # a join "stalls" when a gap > threshold lies within [join start, join start + every)
    stalled = 0
    worst_per_join = []
    for tj, _ in joins:
        _, g, _ = stats(st, du, tj, tj + every)
        worst_per_join.append(g)
        stalled += g > args.threshold
    lat = (res['rec'] or {}).get('lat') or [float('nan')]
    late = sum(x > 0.1 for x in lat)
    sent = (res.get('imgpub') or {}).get('sent', 0)
    got = res.get('imgsub') or {}
    return dict(
        variant=name,
        q_dur=qd * 1e3,
        q_gap=qg * 1e3,
        j_dur=jd * 1e3,
        j_gap=jg * 1e3,
        stalled=stalled,
        joins=nj,
        lat=max(lat) * 1e3,
        late=late,
        frames=f'{got.get("whole", 0)}/{sent}'
        + (f' (+{got["bad"]} bad)' if got.get('bad') else ''),
        per_join=[round(g * 1e3) for g in worst_per_join],
        stalls_at=[
            (round(a, 3), round((b - a) * 1e3))
            for a, b in zip(st, st[1:], strict=False)
            if b - a > args.threshold
        ],
        joins_at=[round(tj, 3) for tj, _ in joins],
        hc_sleeps=sleeps,
    )


def main():
    if len(sys.argv) > 1 and sys.argv[1] == '--child':
        role, out, until = sys.argv[2], sys.argv[3], float(sys.argv[4])
        {
            'ctrl': child_ctrl,
            'rec': child_rec,
            'imgpub': child_imgpub,
            'sim': child_sim,
            'imgsub': child_imgsub,
        }[role](out, until)
        return
    allv = variants()
    ap = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    ap.add_argument(
        '--variant', nargs='+', default=['suite', 'default'], help='|'.join(allv) + '|all'
    )
    ap.add_argument('--joins', type=int, default=20)
    ap.add_argument('--every', type=float, default=2.0, help='seconds between joins')
    ap.add_argument('--quiet', type=float, default=6.0, help='seconds before the joins')
    ap.add_argument('--settle', type=float, default=4.0, help='start-up seconds, not measured')
    ap.add_argument(
        '--threshold',
        type=float,
        default=0.06,
        help='a gap between publishes above this (s) counts as a stall',
    )
    ap.add_argument('--domain', type=int, default=173)
    ap.add_argument('--no-images', action='store_true')
    ap.add_argument('--image', default='640x480', help='camera frame size, rgb8')
    ap.add_argument(
        '--preload',
        help='an LD_PRELOAD library for every process (a sleep logger '
        'writing <log dir>/log.<pid>)',
    )
    ap.add_argument('--preload-log-dir', default='/tmp/shim')
    ap.add_argument('--join-kind', choices=list(JOINERS), default='pub')
    ap.add_argument(
        '--join-topic',
        default='/fish/gait_command',
        help="the joiners' topic; '/joiner_{k}' gives each its own",
    )
    args = ap.parse_args()
    names = list(allv) if args.variant == ['all'] else args.variant
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for n in names:
            spec, extra = allv[n]
            print(f'running {n} ...', file=sys.stderr, flush=True)
            r = run_variant(n, spec, extra, args, tmp)
            print('  ', json.dumps(r), file=sys.stderr, flush=True)
            rows.append(r)
    hdr = (
        f'{"variant":16} {"quiet dur":>9} {"quiet gap":>9} {"join dur":>9} {"join gap":>9}'
        f' {"stalled":>8} {"max lat":>8} {">100ms":>6}  frames whole/sent'
    )
    print(
        f'\nms; {args.joins} joins every {args.every} s; stall = gap > '
        f'{args.threshold * 1e3:.0f} ms'
    )
    print(hdr)
    for r in rows:
        print(
            f'{r["variant"]:16} {r["q_dur"]:9.1f} {r["q_gap"]:9.1f} {r["j_dur"]:9.1f} '
            f'{r["j_gap"]:9.1f} {str(r["stalled"]) + "/" + str(r["joins"]):>8} '
            f'{r["lat"]:8.1f} {r["late"]:6d}  {r["frames"]}'
            + (f'   healthy-check sleeps {r["hc_sleeps"]}' if args.preload else '')
        )


if __name__ == '__main__':
    main()
