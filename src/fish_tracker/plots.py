"""Figures of tracked runs, like the paper's Fig. 21 (needs matplotlib: the [plot] extra)."""

import math
from pathlib import Path

import matplotlib

matplotlib.use('Agg')
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from fish_msgs_py.figures import save_figure  # noqa: E402
from fish_tracker.trajectory import clean_track, smoothed_rates  # noqa: E402


def plot_track(track, analysis, output, title='', reference=None, tank=(3.0, 2.0)):
    """The path with the heading once a cycle, and speed and yaw rate over time.

    Args:
        track: dict of arrays t, x, y, yaw (the tracked head).
        analysis: :func:`fish_tracker.trajectory.analyze` of it.
        reference: optional dict t, x, y, yaw drawn underneath (e.g. the sim's odom).
    """
    t, x, y, yaw = clean_track(track['t'], track['x'], track['y'], track['yaw'])
    fig, axes = plt.subplots(1, 2, figsize=(13, 5), gridspec_kw={'width_ratios': [1.2, 1]})
    ax = axes[0]
    ax.add_patch(plt.Rectangle((0, 0), *tank, fill=False, color='0.5', lw=1))
    if reference is not None:
        ax.plot(
            reference['x'],
            reference['y'],
            color='0.6',
            lw=2.5,
            alpha=0.6,
            label='reference (odom)',
        )
    ax.plot(x, y, color='tab:blue', lw=1, label='tracked head')
    period = analysis['period_s']
    for c in analysis['cycles']:
        k = np.searchsorted(t, c['t0'])
        if k < t.size:
            ax.annotate(
                '',
                xy=(x[k] + 0.06 * math.cos(yaw[k]), y[k] + 0.06 * math.sin(yaw[k])),
                xytext=(x[k], y[k]),
                arrowprops={'arrowstyle': '->', 'color': 'k', 'lw': 0.8},
            )
    ax.set_aspect('equal')
    ax.set_xlim(-0.05, tank[0] + 0.05)
    ax.set_ylim(-0.05, tank[1] + 0.05)
    ax.set_xlabel('tank x (m)')
    ax.set_ylabel('tank y (m)')
    o = analysis['overall']
    radius = o.get('turning_radius_m')
    contact = (analysis.get('metrics_window') or {}).get('first_wall_contact_s')
    ax.set_title(
        f'{title} path, heading every {period:g} s cycle\n'
        + (
            'no metrics (no whole cycle before the wall contact)'
            if o['mean_speed_m_s'] is None
            else f'speed {o["mean_speed_m_s"]:.3f} m/s, yaw rate '
            f'{o["mean_yaw_rate_deg_s"]:.1f} deg/s'
            + (f', radius {radius:.2f} m' if radius else '')
        )
        + ('' if contact is None else f'; wall contact at {contact:.1f} s'),
        fontsize=9,
    )
    ax.legend(fontsize=8, loc='upper right')

    ax = axes[1]
    ts, speed, rate = smoothed_rates(t, x, y, yaw)
    cyc_t = [0.5 * (c['t0'] + c['t1']) for c in analysis['cycles']]
    ax.set_xlabel('t (s)')
    # the speed on the left axis, the yaw rate on a twin: each smoothed and per cycle
    for axis, values, key, colour, alpha, labels, ylabel in (
        (ax, speed, 'speed_m_s', 'tab:blue', 0.6, ('speed (0.2 s window)', 'per cycle'),
         'linear speed (m/s)'),
        (ax.twinx(), rate, 'yaw_rate_deg_s', 'tab:red', 0.5, (None, None),
         'yaw rate (deg/s, CCW +)'),
    ):  # fmt: skip
        axis.plot(ts, values, color=colour, lw=0.7, alpha=alpha, label=labels[0])
        per_cycle = [c[key] for c in analysis['cycles']]
        axis.step(cyc_t, per_cycle, where='mid', color=colour, lw=2, label=labels[1])
        axis.set_ylabel(ylabel, color=colour)
    ax.legend(fontsize=8, loc='upper left')
    ax.set_title('speed and yaw rate', fontsize=9)
    return save_figure(fig, output)


def plot_midlines(report, output, lag_key='lag_s'):
    """Fig. 18: per motion, the measured joint points over the commanded midline at each phase
    of a cycle (normalised: the links behind the head span a unit line), and per joint the
    lag and amplitude ratio.

    Args:
        report: :func:`fish_bringup.midline_cli.analyze`'s dict (``motions``), or
            ``analyze_track``'s.
        lag_key: the joints' lag to draw: ``lag_s``, or ``lag_from_least_s`` (a phase-fitted
            command's: from the joint that lags least).
    """
    lag_label = 'lag from the least, ms' if lag_key == 'lag_from_least_s' else 'lag, ms'
    motions = report['motions']
    fig, axes = plt.subplots(
        2,
        len(motions),
        figsize=(4.2 * len(motions) + 1, 7.5),
        squeeze=False,
        gridspec_kw={'height_ratios': [1.6, 1]},
    )
    for col, m in enumerate(motions):
        ax = axes[0, col]
        colours = plt.cm.viridis(np.linspace(0, 0.9, len(m['phases'])))
        for c, ph in zip(colours, m['phases'], strict=True):
            cmd = np.array(ph['commanded'], dtype=float)
            meas = np.array([[np.nan if v is None else v for v in p] for p in ph['measured']])
            ax.plot(cmd[:, 0], cmd[:, 1], '-', color=c, lw=1.2)
            ax.plot(meas[:, 0], meas[:, 1], 'o', color=c, ms=4, mfc='none')
        ax.plot([], [], 'k-', lw=1.2, label='commanded (theory)')
        ax.plot([], [], 'ko', ms=4, mfc='none', label='measured')
        ax.set_title(
            f'{m["motion"]} ({len(m["phases"])} phases)'
            + (f', time offset {m["time_offset_s"]:.3f} s' if 'time_offset_s' in m else '')
        )
        ax.set_xlabel('x / L (joint_1 to the tail)')
        ax.set_ylabel("y / L (fish's right +)")
        ax.set_aspect('equal', adjustable='datalim')
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8, loc='best')
        ax = axes[1, col]
        names = [j['joint'] for j in m['joints']]
        lag = [np.nan if j[lag_key] is None else 1e3 * j[lag_key] for j in m['joints']]
        ratio = [
            np.nan if j['amplitude_ratio'] is None else j['amplitude_ratio'] for j in m['joints']
        ]
        x = np.arange(len(names))
        ax.bar(x - 0.2, lag, 0.4, color='tab:blue', label=lag_label)
        ax.set_xticks(x, names, fontsize=8)
        ax.set_xlim(-0.6, len(names) - 0.4)  # undriven joints (no lag) keep their place
        ax.set_ylabel(lag_label, color='tab:blue')
        twin = ax.twinx()
        twin.plot(x + 0.2, ratio, 's', color='tab:red')
        twin.axhline(1.0, color='tab:red', lw=0.8, ls=':')
        twin.set_ylabel('amplitude ratio', color='tab:red')
        twin.set_ylim(0, max(1.2, np.nanmax(ratio) * 1.1 if np.isfinite(ratio).any() else 1))
    title = f'{Path(report["source"]).name}: {report["measured"]} against {report["commanded"]}'
    return save_figure(fig, output, title)
