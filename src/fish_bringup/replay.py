"""`fish simulate --from-bag DIR`: a recorded run's joint targets through the simulator.

The recorded ``/fish/joint_targets`` (a hardware run, say) drive the offline simulator from
the pose the run started at (its first ``head_pose``, else its first ``odom``); the simulated
head path is laid over the recorded one, and the gap between them is reported. Targets are
replayed as the live sim takes them (``target_interpolation: linear``), by the same
:class:`fish_dynamics_sim.realtime.TargetRamp`: each one ramped in over one (smoothed)
message interval after its stamp.
"""

import json
import math
from pathlib import Path

import numpy as np

from fish_bringup.errors import BringupError
from fish_msgs_py import bags, contract
from fish_msgs_py.figures import save_figure
from fish_msgs_py.units import header_seconds

TARGETS = f'{contract.NAMESPACE}/{contract.TOPIC_JOINT_TARGETS}'
HEAD_POSE = f'{contract.NAMESPACE}/{contract.TOPIC_HEAD_POSE}'
ODOM = f'{contract.NAMESPACE}/{contract.TOPIC_ODOM}'


class ReplayError(BringupError, ValueError):
    """A bag that cannot be replayed (says what it lacks)."""


def _stamp(msg, logged):
    s = header_seconds(msg)
    return s if s > 0 else logged


def read_targets(path, names=contract.JOINT_NAMES):
    """(times s, (K, n) angles) of the bag's joint targets, ordered by name."""
    if TARGETS not in bags.topics(path):
        raise ReplayError(
            f'{path} has no {TARGETS}: record the run with `fish up --record` '
            f'or `fish bag record --topics {TARGETS} ...`'
        )
    times, rows = [], []
    for _, logged, msg in bags.messages(path, [TARGETS]):
        got = list(msg.name)
        if not set(names) <= set(got):
            continue
        times.append(_stamp(msg, logged))
        rows.append([float(msg.position[got.index(n)]) for n in names])
    if len(times) < 2:
        raise ReplayError(f'{path}: fewer than 2 usable joint targets')
    order = np.argsort(times, kind='stable')
    return np.asarray(times)[order], np.asarray(rows)[order]


def recorded_path(path):
    """(topic, dict t, x, y, yaw) of the bag's head_pose, else odom, else None."""
    topics = bags.topics(path)
    for topic in (HEAD_POSE, ODOM):
        if topic in topics and topics[topic][1] > 0:
            return topic, bags.poses(path, topic)
    return None, None


#: How far from the first joint target a recorded pose may be and still be the start, s.
START_TOLERANCE_S = 0.1


def start_pose(t0, moved_at, rec, topic, odom=None):
    """The pose the replay starts from: ``(pose (x, y, yaw) or None, its topic, a warning)``.

    The recorded path's pose at the first joint target ``t0``; one recorded later still
    holds while the fish has not moved yet (until ``moved_at``, the first target that is not
    straight). A head pose that starts after the fish moved (the camera or the tracker came
    up late) is not the start: the recorded odom's at ``t0`` is taken where there is one,
    else the late pose, with a warning that the two paths start apart.
    """
    if rec is None or not len(rec['t']):
        return None, None, ''

    def at_t0(track):
        k = int(np.argmin(np.abs(track['t'] - t0)))
        return float(track['t'][k]), (
            float(track['x'][k]),
            float(track['y'][k]),
            float(track['yaw'][k]),
        )

    when, pose = at_t0(rec)
    if abs(when - t0) <= START_TOLERANCE_S or when <= moved_at:
        return pose, topic, ''
    if odom is not None and len(odom['t']):
        odom_when, odom_pose = at_t0(odom)
        if abs(odom_when - t0) <= START_TOLERANCE_S or odom_when <= moved_at:
            return odom_pose, ODOM, ''
    return (
        pose,
        topic,
        (
            f'{topic} starts {when - t0:.2f} s after the first joint target, after the fish '
            'moved: the replay starts from its first pose, so the two paths start apart'
        ),
    )


def replay(path, output, dt=None, backend='auto', period=None, model=None):
    """Run the replay; returns (SimulationResult, report dict, {name: path written})."""
    from fish_dynamics_sim import offline
    from fish_dynamics_sim.realtime import TargetRamp
    from fish_dynamics_sim.simulator import DEFAULT_DT

    times, table = read_targets(path)
    topic, rec = recorded_path(path)
    t0 = times[0]
    interval = float(np.median(np.diff(times)))
    moving = np.flatnonzero(np.abs(table).max(axis=1) > 1e-3)
    moved_at = float(times[moving[0]]) if moving.size else math.inf
    odom = None
    if topic == HEAD_POSE and ODOM in bags.topics(path):
        odom = bags.poses(path, ODOM)
    pose, pose_from, pose_note = start_pose(t0, moved_at, rec, topic, odom)
    # placed on the sim's clock as the live sim places them: each ramped in over one
    # (smoothed) interval after its stamp
    ramp = TargetRamp(table.shape[1], keep=None)
    for t, row in zip(times, table, strict=True):
        ramp.add(t - t0, row)
    sim_times, sim_table = ramp.series()
    duration = float(sim_times[-1])
    result = offline.simulate(
        None,
        duration,
        dt=dt or DEFAULT_DT,
        model=model,
        joint_targets=(sim_times, sim_table),
        period=period,
        backend=backend,
        **({'pose': pose} if pose else {}),
    )
    report = {
        'bag': str(path),
        'targets': int(times.size),
        'target_interval_s': interval,
        'duration_s': duration,
        'initial_pose': pose,
        'initial_pose_from': pose_from,
        'compared_with': topic,
        'warning': pose_note,
    }
    if np.abs(table[0]).max() > 1e-3:
        report['warning'] = (
            'the recording starts with the fish already swimming (its first joint target is '
            'not straight): the replay starts from rest, so the two paths part; record from '
            'rest (fish up --record --set cpg.M=0.0, then a gait command) to compare like with '
            'like'
        )
    if rec is not None:
        traj = result.trajectory
        head = traj.head_pose()[0]
        sel = (rec['t'] >= t0) & (rec['t'] <= t0 + traj.t[-1])
        tr = rec['t'][sel] - t0
        sx = np.interp(tr, traj.t, head[:, 0])
        sy = np.interp(tr, traj.t, head[:, 1])
        gap = np.hypot(sx - rec['x'][sel], sy - rec['y'][sel])
        if gap.size:
            report.update(
                gap_rms_m=float(np.sqrt(np.mean(gap**2))),
                gap_max_m=float(gap.max()),
                gap_final_m=float(gap[-1]),
            )
    out = Path(output)
    paths = offline.write_outputs(result, out)
    (out / 'replay.json').write_text(json.dumps(report, indent=2) + '\n')
    paths['replay_json'] = out / 'replay.json'
    try:
        paths['replay_png'] = plot_replay(result, rec, topic, t0, out / 'replay.png')
    except ImportError:
        pass
    return result, report, paths


def plot_replay(result, rec, topic, t0, output):
    from fish_bringup.plotting import _pyplot

    plt = _pyplot()
    head = result.trajectory.head_pose()[0]
    fig, ax = plt.subplots(figsize=(8, 5.6))
    ax.add_patch(plt.Rectangle((0, 0), 3.0, 2.0, fill=False, color='0.5'))
    if rec is not None:
        ax.plot(rec['x'], rec['y'], color='0.55', lw=3, alpha=0.6, label=f'recorded {topic}')
    ax.plot(
        head[:, 0],
        head[:, 1],
        color='tab:red',
        lw=1,
        label='simulated from the recorded joint targets',
    )
    ax.plot(head[0, 0], head[0, 1], 'ko', ms=4)
    ax.set_aspect('equal')
    ax.set_xlim(-0.1, 3.1)
    ax.set_ylim(-0.1, 2.1)
    ax.set_xlabel('tank x (m)')
    ax.set_ylabel('tank y (m)')
    ax.set_title('replay through the sim', fontsize=10)
    ax.legend(fontsize=8)
    return save_figure(fig, output)


def describe(report):
    lines = [
        f'replayed {report["targets"]} joint targets ({report["duration_s"]:.1f} s, every '
        f'{report["target_interval_s"] * 1e3:.1f} ms) from {report["bag"]}'
    ]
    if report.get('initial_pose'):
        x, y, yaw = report['initial_pose']
        lines.append(
            f'  start pose ({x:.3f}, {y:.3f}) m, {math.degrees(yaw):.1f} deg, from '
            f'{report.get("initial_pose_from") or report["compared_with"]}'
        )
    if report.get('warning'):
        lines.append(f'  warning: {report["warning"]}')
    if 'gap_rms_m' in report:
        lines.append(
            f'  simulated vs recorded head: rms {report["gap_rms_m"] * 1e3:.1f} mm, '
            f'max {report["gap_max_m"] * 1e3:.1f} mm, final '
            f'{report["gap_final_m"] * 1e3:.1f} mm'
        )
    return '\n'.join(lines)
