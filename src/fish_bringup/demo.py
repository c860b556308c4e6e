"""`fish demo`: the main job: the kinematic model and the simulated fish, live and offline.

1. Body curves of the five free-swimming presets (the paper's Figs. 2-7).
2. A live run over real DDS: fish-sim and fish-cpg in their own processes; gait commands
   switch the fish from Cruising-straight to the paper's S-turn switch and to a C-turn,
   and the odometry of the simulated fish is printed and plotted as it arrives.
3. Offline: the paper's switch simulated at full speed, and the Fig. 22 sweep.
"""

import math
import os
import subprocess
import threading
import time
from pathlib import Path

import numpy as np

from fish_msgs_py import contract
from fish_msgs_py.gait import PRESETS

#: (time into the live run in s, gait command).
SCRIPT = ((0.0, 'cruising_straight'), (5.0, '{B: 3, R: 0.7}'), (12.0, 'c_turn'))
#: Where the live fish starts (x, y in tank, m), so the whole run stays in the tank.
START_POSE = (0.5, 1.3)


def _serialised(log):
    lock = threading.Lock()

    def out(text):
        with lock:
            log(text)
    return out


def run(output='demo_output', duration=18.0, log=print):
    """Run the demo; returns 0 when every part worked, 1 otherwise."""
    from fish_bringup.plotting import plot_body_curve

    log = _serialised(log)

    out = Path(output)
    out.mkdir(parents=True, exist_ok=True)
    log(f'[1/3] body curves of the five free-swimming presets (Table III) -> {out}/')
    for name in ('cruising_straight', 'cruising_turn', 'c_turn', 'small_radius_turn',
                 's_turn'):
        log(f'      {plot_body_curve(PRESETS[name], out / f"curve_{name}.png", title=name)}')

    log(f'[2/3] live run over DDS: fish-sim and fish-cpg in their own processes, '
        f'ROS_DOMAIN_ID={os.environ.get("ROS_DOMAIN_ID", "0")}, {duration:g} s')
    live = _live(duration, log)
    ok = live is not None
    if ok:
        times, targets, odom, events = live
        rate = (len(times) - 1) / (times[-1] - times[0]) if len(times) > 1 else 0.0
        log(f'      {len(times)} joint_targets ({rate:.1f} Hz) and {len(odom)} odom messages')
        paths = _plot_live(times, targets, odom, events, out)
        for path in paths:
            log(f'      {path}')

    log("[3/3] offline: the paper's switch Cruising-straight -> S-turn at 4 s, and Fig. 22")
    from fish_dynamics_sim import offline

    gait = PRESETS['cruising_straight']
    schedule = [(0.0, gait), (4.0, gait.replace(B=3.0, R=0.7))]
    result = offline.simulate(schedule, 20.0)
    m = result.metrics
    log(f'      20 s simulated in {m["wall_time_s"]:.2f} s ({m["backend"]}): S-turn mean yaw '
        f'rate {m["mean_yaw_rate_deg_s"]:.1f} deg/s, turning radius '
        f'{m["turning_radius_m"]:.3f} m, speed {m["mean_speed_m_s"]:.3f} m/s')
    for path in offline.write_outputs(result, out / 'switch_to_s_turn').values():
        log(f'      {path}')
    varies = [('B', np.linspace(6, 10, 9)), ('R', np.linspace(6, 10, 9))]
    rows, info = offline.sweep(PRESETS['small_radius_turn'], varies, 20.0, progress=False)
    log(f'      Fig. 22 sweep: {info["fish"]} fish x 20 s in {info["wall_time_s"]:.1f} s '
        f'({info["fish_steps_per_s"]:,.0f} fish-steps/s)')
    for path in offline.write_sweep(rows, varies, out / 'fig22_sweep',
                                    'small_radius_turn').values():
        log(f'      {path}')
    return 0 if ok else 1


def _live(duration, log):
    from fish_msgs_py.dds import use_suite_profile

    use_suite_profile()
    import rclpy
    from nav_msgs.msg import Odometry
    from rclpy.node import Node
    from sensor_msgs.msg import JointState
    from std_msgs.msg import String

    from fish_bringup.processes import forward_output, start_node, stop_node
    from fish_msgs_py import qos

    procs = []
    ros_args = {'sim': ['-p', f'initial_x:={START_POSE[0]}', '-p', f'initial_y:={START_POSE[1]}'],
                'cpg': []}
    for name in ('sim', 'cpg'):
        proc = start_node(name, ros_args[name], stdout=subprocess.PIPE,
                          stderr=subprocess.STDOUT)
        forward_output(proc, f'      [{name}] ', log)
        procs.append(proc)
    context = rclpy.Context()
    rclpy.init(context=context)
    node = Node('fish_demo', context=context, namespace=contract.NAMESPACE)
    executor = rclpy.executors.SingleThreadedExecutor(context=context)
    executor.add_node(node)
    times, targets, odom, gaits, events = [], [], [], [], []

    def on_targets(msg):
        times.append(time.monotonic())
        targets.append(list(msg.position))

    def on_odom(msg):
        q = msg.pose.pose.orientation
        odom.append((time.monotonic(), msg.pose.pose.position.x, msg.pose.pose.position.y,
                     2 * math.atan2(q.z, q.w), msg.twist.twist.linear.x))

    node.create_subscription(JointState, contract.TOPIC_JOINT_TARGETS, on_targets,
                             qos.for_topic(contract.TOPIC_JOINT_TARGETS))
    node.create_subscription(Odometry, contract.TOPIC_ODOM, on_odom,
                             qos.for_topic(contract.TOPIC_ODOM))
    node.create_subscription(String, contract.TOPIC_GAIT, lambda m: gaits.append(m.data),
                             qos.for_topic(contract.TOPIC_GAIT))
    pub = node.create_publisher(String, contract.TOPIC_GAIT_COMMAND,
                                qos.for_topic(contract.TOPIC_GAIT_COMMAND))
    try:
        start = time.monotonic()
        while not (times and odom and pub.get_subscription_count() > 0):
            executor.spin_once(timeout_sec=0.05)
            if any(p.poll() is not None for p in procs) or time.monotonic() - start > 30:
                log('      the nodes did not come up (see their logs above)')
                return None
        log(f'      both nodes up, messages flowing after {time.monotonic() - start:.1f} s')
        t0 = time.monotonic()
        del times[:], targets[:], odom[:]
        script = list(SCRIPT)
        next_print = 0.0
        while (elapsed := time.monotonic() - t0) < duration:
            if script and elapsed >= script[0][0]:
                _, command = script.pop(0)
                n_gaits = len(gaits)
                pub.publish(String(data=command))
                events.append((elapsed, command))
                deadline = time.monotonic() + 3.0
                while len(gaits) == n_gaits and time.monotonic() < deadline:
                    executor.spin_once(timeout_sec=0.02)
                cls = [ln.split(': ')[1] for ln in (gaits[-1] if gaits else '').splitlines()
                       if ln.startswith('motion_class')]
                log(f'      t={elapsed:5.2f} s  gait_command {command!r} -> '
                    f'{cls[0] if cls else "no gait published"}')
            executor.spin_once(timeout_sec=0.01)
            if elapsed >= next_print and odom:
                _, x, y, yaw, v = odom[-1]
                degs = ' '.join(f'{math.degrees(a):+5.0f}' for a in targets[-1])
                log(f'      t={elapsed:5.2f} s  fish at ({x:.2f}, {y:.2f}) m, heading '
                    f'{math.degrees(yaw):+6.1f} deg, {v:+.3f} m/s; targets (deg) {degs}')
                next_print += 1.0
    finally:
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown(context=context)
        for proc in procs:
            stop_node(proc)
    if len(times) < 2 or len(odom) < 2:
        log('      no messages arrived: is another process using this ROS domain?')
        return None
    return (np.array(times) - t0, np.array(targets),
            np.column_stack([np.array(odom)[:, 0] - t0, np.array(odom)[:, 1:]]), events)


def _plot_live(times, targets, odom, events, out):
    from fish_bringup.plotting import _pyplot, plot_joint_targets

    paths = [plot_joint_targets(times, targets, contract.joint_names(targets.shape[1]),
                                out / 'live_joint_targets.png', events)]
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(8, 5.6))
    ax.add_patch(plt.Rectangle((0, 0), 3.0, 2.0, fill=False, color='0.5'))
    bounds = [e[0] for e in events] + [odom[-1, 0] + 1]
    colours = plt.cm.tab10(np.arange(len(events)))
    for k, (t_ev, label) in enumerate(events):
        sel = (odom[:, 0] >= t_ev) & (odom[:, 0] < bounds[k + 1])
        ax.plot(odom[sel, 1], odom[sel, 2], color=colours[k], lw=1.5, label=label)
    every = max(1, len(odom) // 25)
    ax.quiver(odom[::every, 1], odom[::every, 2], np.cos(odom[::every, 3]),
              np.sin(odom[::every, 3]), scale=30, width=0.003, color='0.3')
    ax.set_aspect('equal')
    ax.set_xlim(-0.1, 3.1)
    ax.set_ylim(-0.1, 2.1)
    ax.set_xlabel('tank x (m)')
    ax.set_ylabel('tank y (m)')
    ax.set_title('live run: /fish/odom of the simulated fish (arrows: heading)')
    ax.legend(fontsize=8)
    fig.tight_layout()
    path = out / 'live_trajectory.png'
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return paths + [path]
