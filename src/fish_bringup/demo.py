"""`fish demo`: the main job for now: plots of the five presets and a live cpg run."""

import os
import subprocess
import time
from pathlib import Path

import numpy as np

from fish_msgs_py import contract
from fish_msgs_py.gait import PRESETS

#: (time into the run in s, gait command) sent during the live run.
SCRIPT = ((0.0, 'cruising_straight'), (4.0, 'c_turn'), (8.0, '{motion: s_turn}'))


def run(output='demo_output', duration=12.0, log=print):
    """Plot the presets, then start the cpg node, drive it and watch ``joint_targets``.

    Returns:
        0 when joint targets flowed and every gait was applied, 1 otherwise.
    """
    from fish_bringup.plotting import plot_body_curve, plot_joint_targets

    out = Path(output)
    out.mkdir(parents=True, exist_ok=True)
    log(f'[1/3] body curves of the five free-swimming presets (Table III) -> {out}/')
    for name in ('cruising_straight', 'cruising_turn', 'c_turn', 'small_radius_turn',
                 's_turn'):
        path = plot_body_curve(PRESETS[name], out / f'curve_{name}.png', title=name)
        log(f'      {path}')

    log(f'[2/3] live run: fish-cpg in its own process, ROS_DOMAIN_ID='
        f'{os.environ.get("ROS_DOMAIN_ID", "0")}, {duration:g} s')
    times, targets, events, ok = _live(duration, log)
    log('[3/3] summary')
    if len(times) < 2:
        log('      no joint targets arrived: is another process using this ROS domain, or '
            'is the [ros] extra missing?')
        return 1
    rate = (len(times) - 1) / (times[-1] - times[0])
    log(f'      {len(times)} joint_targets messages, {rate:.1f} Hz mean rate '
        f'(control_rate 50 Hz); gaits applied: {", ".join(e[1] for e in events)}')
    path = plot_joint_targets(times, targets, contract.joint_names(targets.shape[1]),
                              out / 'joint_targets.png', events)
    log(f'      {path}')
    return 0 if ok else 1


def _live(duration, log):
    import rclpy
    from rclpy.node import Node
    from sensor_msgs.msg import JointState
    from std_msgs.msg import String

    from fish_bringup.processes import forward_output, start_node, stop_node
    from fish_msgs_py import qos

    proc = start_node('cpg', stdout=subprocess.PIPE, stderr=subprocess.STDOUT)
    forward_output(proc, '      [cpg] ', log)
    context = rclpy.Context()
    rclpy.init(context=context)
    node = Node('fish_demo', context=context, namespace=contract.NAMESPACE)
    executor = rclpy.executors.SingleThreadedExecutor(context=context)
    executor.add_node(node)
    times, targets, gaits = [], [], []
    t0 = [None]

    def on_targets(msg):
        now = time.monotonic()
        times.append(now)
        targets.append(list(msg.position))

    node.create_subscription(JointState, contract.TOPIC_JOINT_TARGETS, on_targets,
                             qos.for_topic(contract.TOPIC_JOINT_TARGETS))
    node.create_subscription(String, contract.TOPIC_GAIT, lambda m: gaits.append(m.data),
                             qos.for_topic(contract.TOPIC_GAIT))
    pub = node.create_publisher(String, contract.TOPIC_GAIT_COMMAND,
                                qos.for_topic(contract.TOPIC_GAIT_COMMAND))
    events, ok = [], True
    try:
        start = time.monotonic()
        while not (times and pub.get_subscription_count() > 0):
            executor.spin_once(timeout_sec=0.05)
            if proc.poll() is not None or time.monotonic() - start > 20:
                log('      the cpg node did not come up (see its log above)')
                return [], np.zeros((0, 5)), [], False
        log(f'      fish-cpg up, joint_targets flowing after {time.monotonic() - start:.1f} s')
        t0[0] = time.monotonic()
        script = list(SCRIPT)
        next_print = 0.0
        while (elapsed := time.monotonic() - t0[0]) < duration:
            if script and elapsed >= script[0][0]:
                _, command = script.pop(0)
                n_gaits = len(gaits)
                pub.publish(String(data=command))
                log(f'      t={elapsed:5.2f} s  gait_command {command!r}')
                events.append((elapsed, command))
                deadline = time.monotonic() + 3.0
                while len(gaits) == n_gaits and time.monotonic() < deadline:
                    executor.spin_once(timeout_sec=0.02)
                if len(gaits) == n_gaits:
                    log('      no new gait was published for it')
                    ok = False
                else:
                    cls = [ln for ln in gaits[-1].splitlines() if ln.startswith('motion_class')]
                    log(f'      gait now: {cls[0] if cls else gaits[-1]!r}')
            executor.spin_once(timeout_sec=0.01)
            if elapsed >= next_print and targets:
                recent = [t for t in times if t > time.monotonic() - 1.0]
                degs = ' '.join(f'{np.degrees(a):+6.1f}' for a in targets[-1])
                log(f'      t={elapsed:5.2f} s  {len(recent):3d} msg/s  joints (deg): {degs}')
                next_print += 1.0
    finally:
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown(context=context)
        stop_node(proc)
    base = t0[0] or 0.0
    return np.array(times) - base, np.array(targets), events, ok
