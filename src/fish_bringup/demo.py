"""`fish demo`: the main job, end to end, on the simulated fish.

1. Body curves of the five free-swimming presets (the paper's Figs. 2-7).
2. `fish up` with the sim backend: fish-cpg, fish-sim, fish-sim-camera (its virtual camera) and
   fish-tracker in their own processes over real DDS, every topic recorded into a bag. A
   scripted gait sequence (Cruising-straight, Cruising-turn, C-turn, S-turn) is applied
   with gait commands; every switch is smooth (the oscillator for B, M, omega, R; a blend
   for k, c and the driven joints). The fish's odometry and its tracked head are printed as
   they arrive.
3. The bag, read back with rosbags: the path from odom against the tracked head pose, joint
   targets against joint states, the gait switches, and the speed, yaw rate and turning
   radius of each gait; the body markers' measured midline against the commanded one
   (`fish analyze --midline`: midline.png, like the paper's Fig. 18).
4. The recorded joint targets replayed through the offline simulator from the run's
   starting pose, laid over the recorded path.
5. Offline: the paper's switch Cruising-straight -> S-turn at 4 s, and the Fig. 22 sweep.
"""

import math
import os
import shutil
import threading
import time
from pathlib import Path

import numpy as np

from fish_msgs_py import contract
from fish_msgs_py.gait import PRESETS
from fish_msgs_py.robot import PROTOTYPE
from fish_msgs_py.units import header_seconds, yaw_of

#: (time into the live run in s, gait command): the scripted sequence.
SCRIPT = ((0.0, 'cruising_straight'), (8.0, 'cruising_turn'), (14.0, 'c_turn'), (19.0, 's_turn'))
#: Where the live fish starts (x, y in tank, m; heading +x), so the run stays in the tank:
#: its tail clear of the wall x = 0 (the sim refuses a start in a wall), and no wall met
#: over the script (offline: 0 wall contacts, the body 0.1 m from a wall at its nearest).
START_POSE = (0.6, 1.45)
NS = contract.NAMESPACE


def _serialised(log):
    lock = threading.Lock()

    def out(text):
        with lock:
            log(text)

    return out


def run(output='demo_output', duration=27.0, log=print):
    """Run the demo; returns 0 when every part worked, 1 otherwise."""
    from fish_bringup.plotting import plot_body_curve

    log = _serialised(log)
    out = Path(output)
    out.mkdir(parents=True, exist_ok=True)
    log(f'[1/5] body curves of the five free-swimming presets (Table III) -> {out}/')
    for name in ('cruising_straight', 'cruising_turn', 'c_turn', 'small_radius_turn', 's_turn'):
        log(f'      {plot_body_curve(PRESETS[name], out / f"curve_{name}.png", title=name)}')

    bag = out / 'run_bag'
    if bag.exists():
        shutil.rmtree(bag)
    log(
        f'[2/5] fish up (sim backend, virtual camera, tracker), recording into {bag}; '
        f'{duration:g} s of gaits: ' + ', '.join(f'{c} at {t:g} s' for t, c in SCRIPT)
    )
    events = _live(bag, duration, log)
    if events is None:
        return 1

    log(f'[3/5] the bag, read back with rosbags: {bag}')
    from fish_bringup.bag_record_play import bag_info

    info = bag_info(bag)
    log(
        f'      {info["messages"]} messages in {info["files"]} files, '
        f'{info["duration_s"]:.1f} s, {info["size_bytes"] / 1e6:.0f} MB'
    )
    for topic in (
        f'{NS}/joint_targets',
        f'{NS}/joint_states',
        f'{NS}/odom',
        f'{NS}/head_pose',
        f'{NS}/measured_joint_states',
        f'{NS}/gait',
    ):
        t = info['topics'].get(topic)
        log(f'      {topic:<22} {t["count"] if t else 0:>6} messages')
    run_data = _read_run(bag)
    for line in _segment_table(run_data, events):
        log(f'      {line}')
    for path in _plot_run(run_data, events, out):
        log(f'      {path}')
    for line in _midline(bag, out):
        log(f'      {line}')

    log('[4/5] replay: the recorded joint targets through the offline simulator')
    from fish_bringup.replay import describe, replay

    _, report, paths = replay(bag, out / 'replay')
    for line in describe(report).splitlines():
        log(f'      {line}')
    log(f'      {paths.get("replay_png", paths["json"])}')

    log("[5/5] offline: the paper's switch Cruising-straight -> S-turn at 4 s, and Fig. 22")
    from fish_dynamics_sim import offline

    gait = PRESETS['cruising_straight']
    schedule = [(0.0, gait), (4.0, gait.replace(B=3.0, R=0.7))]
    result = offline.simulate(schedule, 20.0)
    m = result.metrics
    log(
        f'      20 s simulated in {m["wall_time_s"]:.2f} s ({m["backend"]}): S-turn mean yaw '
        f'rate {_number(m["mean_yaw_rate_deg_s"], ".1f")} deg/s, turning radius '
        f'{_number(m["turning_radius_m"], ".3f")} m, speed '
        f'{_number(m["mean_speed_m_s"], ".3f")} m/s'
    )
    window = m.get('metrics_window') or {}
    if window.get('first_wall_contact_s') is not None or window.get('cycles') == 0:
        log(f'      {window.get("reason", "")}')
    for path in offline.write_outputs(result, out / 'switch_to_s_turn').values():
        log(f'      {path}')
    varies = [('B', np.linspace(6, 10, 9)), ('R', np.linspace(6, 10, 9))]
    rows, info = offline.sweep(PRESETS['small_radius_turn'], varies, 20.0, progress=False)
    log(
        f'      Fig. 22 sweep: {info["fish"]} fish x 20 s in {info["wall_time_s"]:.1f} s '
        f'({info["fish_steps_per_s"]:,.0f} fish-steps/s)'
    )
    for path in offline.write_sweep(
        rows, varies, out / 'fig22_sweep', 'small_radius_turn'
    ).values():
        log(f'      {path}')
    log(f'done: everything is in {out}/ (the bag plays with `fish bag play {bag}`)')
    return 0


def _live(bag, duration, log):
    """Start the system, run the script, stop; returns [(t, command)] or None."""
    from fish_bringup.orchestrator import Orchestrator, load_system, private_environment

    namespace, specs = load_system()
    for spec in specs:
        if spec.name == 'sim':
            spec.ros_args += [
                '-p',
                f'initial_x:={START_POSE[0]}',
                '-p',
                f'initial_y:={START_POSE[1]}',
            ]
        if spec.name == 'sim_camera':
            # the virtual camera draws the body markers, the tracker measures them
            spec.ros_args += ['-p', 'camera_body_markers:=robot']
        if spec.name == 'tracker':
            spec.ros_args += ['-p', f'body_markers:={PROTOTYPE.body_markers.count}']
        if spec.name == 'cpg':
            spec.ros_args += ['-p', 'M:=0.0']  # at rest until the script's first command
    env = private_environment(int(os.environ.get('ROS_DOMAIN_ID', '0')))
    os.environ.update(env)
    # the camera's frames (28 MB/s) stay out of the demo's bag: the tracked poses are in it
    orch = Orchestrator(
        specs,
        namespace,
        record=bag,
        split_seconds=10.0,
        env=env,
        record_exclude=[contract.TOPIC_IMAGE],
        log=lambda line: log(f'      {line}') if _worth_showing(line) else None,
    )
    events = []
    try:
        orch.start()
        took = orch.wait_ready(60.0)
        if took is None:
            log('      the nodes did not come up (see their logs above)')
            return None
        log(f'      ready in {took:.1f} s')
        events = _script(duration, log)
    finally:
        codes = orch.stop()
        log('      stopped: ' + ', '.join(f'{k} exit {v}' for k, v in codes.items()))
    return events if events else None


def _midline(bag, out):
    """The body markers' midline against the commanded one (fish analyze --midline):
    lines to log, and midline.png / midline.json in ``out``."""
    import json

    from fish_bringup.midline_cli import analyze
    from fish_msgs_py.robot import load_robot
    from fish_tracker.errors import TrackerError
    from fish_tracker.midline import MidlineError

    try:
        report = analyze(bag, load_robot(None))
    except (MidlineError, TrackerError) as exc:
        return [f'midline: not compared ({exc})']
    (out / 'midline.json').write_text(json.dumps(report, indent=2))
    lines = [f'midline: {report["measured"]} against {report["commanded"]}']
    for m in report['motions']:
        lags = [j['lag_s'] for j in m['joints'] if j['lag_s'] is not None]
        lag = f', joint lag {1e3 * min(lags):.0f}-{1e3 * max(lags):.0f} ms' if lags else ''
        distance = m['midline_rms_distance']
        lines.append(
            f'  {m["motion"]:<18} RMS distance '
            + ('-' if distance is None else f'{distance:.4f}')
            + f' (unit line){lag}'
        )
    try:
        from fish_tracker.plots import plot_midlines

        lines.append(str(plot_midlines(report, out / 'midline.png')))
    except ImportError:
        pass
    return lines


def _worth_showing(line):
    return not ('[INFO]' in line and ('[bag]' not in line)) and 'recording /' not in line


def _script(duration, log):
    from fish_msgs_py.dds import use_suite_profile

    use_suite_profile()
    import rclpy
    from rclpy.node import Node
    from std_msgs.msg import String

    from fish_msgs_py import qos

    context = rclpy.Context()
    rclpy.init(context=context)
    node = Node('fish_demo', context=context, namespace=NS)
    executor = rclpy.executors.SingleThreadedExecutor(context=context)
    executor.add_node(node)
    odom, poses, gaits, events, failed = [], [], [], [], []
    qos.subscription(node, contract.TOPIC_ODOM, odom.append)
    qos.subscription(node, contract.TOPIC_HEAD_POSE, poses.append)
    qos.subscription(node, contract.TOPIC_GAIT, lambda m: gaits.append(m.data))
    pub = qos.publisher(node, contract.TOPIC_GAIT_COMMAND)
    try:
        start = time.monotonic()
        while not (odom and poses and pub.get_subscription_count() > 0):
            executor.spin_once(timeout_sec=0.05)
            if time.monotonic() - start > 30:
                log(
                    '      no odometry or head pose arrived: is another process using '
                    'this ROS domain?'
                )
                return []
        t0 = time.monotonic()
        script = list(SCRIPT)
        next_print = 0.0
        while (elapsed := time.monotonic() - t0) < duration:
            if script and elapsed >= script[0][0]:
                _, command = script.pop(0)
                applied = _command(pub, String(data=command), gaits, executor)
                events.append((time.time(), command))
                if not applied:
                    failed.append(command)
                cls = [
                    ln.split(': ')[1]
                    for ln in (gaits[-1] if gaits else '').splitlines()
                    if ln.startswith('motion_class')
                ]
                log(
                    f'      t={elapsed:5.2f} s  gait_command {command!r} -> '
                    + (cls[0] if applied and cls else 'NOT APPLIED (no new gait published)')
                )
            executor.spin_once(timeout_sec=0.01)
            if elapsed >= next_print:
                o = odom[-1].pose.pose
                yaw = yaw_of(o.orientation)
                p = poses[-1].pose.position
                log(
                    f'      t={elapsed:5.2f} s  odom ({o.position.x:.3f}, {o.position.y:.3f}) '
                    f'm, heading {math.degrees(yaw):+6.1f} deg; tracked head '
                    f'({p.x:.3f}, {p.y:.3f}) m'
                )
                next_print += 2.0
    finally:
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown(context=context)
    if failed:
        log(f'      ERROR: the cpg never took {failed}: is another process using this ROS domain?')
        return []
    return events


def _command(pub, msg, gaits, executor, tries=3, wait=1.0):
    """Publish a gait command until the cpg publishes a new gait (a command sent just as a
    subscription matches can be missed; a preset command is idempotent, so resending is
    safe). Returns whether it was applied."""
    for _ in range(tries):
        n = len(gaits)
        pub.publish(msg)
        deadline = time.monotonic() + wait
        while time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.02)
            if len(gaits) > n:
                return True
    return False


def _read_run(bag):
    """Arrays of the recorded run (times in s of the ROS clock)."""
    from fish_msgs_py import bags

    data = {'odom': bags.poses(bag, f'{NS}/odom'), 'head': bags.poses(bag, f'{NS}/head_pose')}
    for topic, key in ((f'{NS}/joint_targets', 'targets'), (f'{NS}/joint_states', 'states')):
        t, q = [], []
        for _, logged, msg in bags.messages(bag, [topic]):
            stamp = header_seconds(msg)
            t.append(stamp or logged)
            q.append(list(msg.position))
        data[key] = (np.array(t), np.array(q))
    return data


def _segment_table(data, events):
    """Speed, yaw rate and turning radius of each scripted gait, from odom."""
    from fish_tracker.trajectory import analyze

    o = data['odom']
    ends = [e[0] for e in events[1:]] + [o['t'][-1]]
    lines = ['gait               speed (m/s)  yaw rate (deg/s)  radius (m)  tracked vs odom (mm)']
    for (start, command), end in zip(events, ends, strict=True):
        sel = (o['t'] >= start + 1.0) & (o['t'] <= end)  # after a second of settling
        if sel.sum() < 10:
            continue
        try:
            r = analyze(o['t'][sel], o['x'][sel], o['y'][sel], o['yaw'][sel], 1.0)['overall']
        except ValueError:
            continue
        h = data['head']
        hs = (h['t'] >= start) & (h['t'] <= end)
        gap = np.hypot(
            np.interp(h['t'][hs], o['t'], o['x']) - h['x'][hs],
            np.interp(h['t'][hs], o['t'], o['y']) - h['y'][hs],
        )
        radius = r['turning_radius_m']
        lines.append(
            f'{command:<18} {r["mean_speed_m_s"]:11.3f}  '
            f'{r["mean_yaw_rate_deg_s"]:16.1f}  '
            f'{radius if radius is None else round(radius, 3)!s:>10}  '
            f'{np.median(gap) * 1e3 if gap.size else float("nan"):8.2f} median'
        )
    return lines


def _number(value, spec):
    """``value`` formatted by ``spec``; a metric with no value (null) as 'n/a'."""
    return 'n/a' if value is None else format(value, spec)


def _plot_run(data, events, out):
    from fish_bringup.plotting import _pyplot
    from fish_msgs_py.figures import save_figure

    plt = _pyplot()
    o, h = data['odom'], data['head']
    t0 = o['t'][0]
    starts = [e[0] for e in events] + [o['t'][-1] + 1]
    colours = plt.cm.tab10(np.arange(len(events)))
    fig, ax = plt.subplots(figsize=(9, 6.2))
    ax.add_patch(plt.Rectangle((0, 0), 3.0, 2.0, fill=False, color='0.5'))
    for k, (start, command) in enumerate(events):
        sel = (o['t'] >= start) & (o['t'] < starts[k + 1])
        ax.plot(
            o['x'][sel], o['y'][sel], color=colours[k], lw=3, alpha=0.45, label=f'{command} (odom)'
        )
    ax.plot(h['x'], h['y'], 'k.', ms=1.2, label='tracked head pose (camera)')
    for start, _ in events:
        x, y = np.interp(start, o['t'], o['x']), np.interp(start, o['t'], o['y'])
        ax.plot(x, y, 'kx', ms=7)
    ax.set_aspect('equal')
    ax.set_xlim(-0.05, 3.05)
    ax.set_ylim(-0.05, 2.05)
    ax.set_xlabel('tank x (m)')
    ax.set_ylabel('tank y (m)')
    ax.set_title(
        'the run: odom (ground truth) and the tracked head pose; x: gait switches', fontsize=10
    )
    ax.legend(fontsize=8, loc='lower left')
    paths = [save_figure(fig, out / 'run_path.png')]

    (tt, qt), (ts, qs) = data['targets'], data['states']
    fig, axes = plt.subplots(3, 1, figsize=(11, 7), sharex=True)
    for ax, j in zip(axes, (0, 2, 4), strict=True):
        ax.plot(tt - t0, np.degrees(qt[:, j]), color='tab:blue', lw=0.8, label='joint_targets')
        ax.plot(
            ts - t0,
            np.degrees(qs[:, j]),
            color='tab:orange',
            lw=0.8,
            alpha=0.8,
            label='joint_states',
        )
        for start, command in events:
            ax.axvline(start - t0, color='0.4', lw=0.8, ls='--')
            if j == 0:
                ax.text(start - t0 + 0.1, ax.get_ylim()[1], command, fontsize=8, va='top')
        ax.set_ylabel(f'joint_{j + 1} (deg)')
    axes[0].legend(fontsize=8, loc='lower right')
    axes[-1].set_xlabel('t (s)')
    paths.append(
        save_figure(
            fig,
            out / 'run_joints.png',
            'joint targets (cpg) against joint states (sim); dashed: gait switches',
        )
    )
    return paths
