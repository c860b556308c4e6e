"""Figures of tracked runs, like the paper's Fig. 21 (needs matplotlib: the [plot] extra)."""

import math

import matplotlib

matplotlib.use('Agg')
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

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
        ax.plot(reference['x'], reference['y'], color='0.6', lw=2.5, alpha=0.6,
                label='reference (odom)')
    ax.plot(x, y, color='tab:blue', lw=1, label='tracked head')
    period = analysis['period_s']
    for c in analysis['cycles']:
        k = np.searchsorted(t, c['t0'])
        if k < t.size:
            ax.annotate('', xy=(x[k] + 0.06 * math.cos(yaw[k]), y[k] + 0.06 * math.sin(yaw[k])),
                        xytext=(x[k], y[k]), arrowprops={'arrowstyle': '->', 'color': 'k',
                                                         'lw': 0.8})
    ax.set_aspect('equal')
    ax.set_xlim(-0.05, tank[0] + 0.05)
    ax.set_ylim(-0.05, tank[1] + 0.05)
    ax.set_xlabel('tank x (m)')
    ax.set_ylabel('tank y (m)')
    o = analysis['overall']
    radius = o.get('turning_radius_m')
    ax.set_title(f'{title} path, heading every {period:g} s cycle\nspeed '
                 f'{o["mean_speed_m_s"]:.3f} m/s, yaw rate {o["mean_yaw_rate_deg_s"]:.1f} '
                 'deg/s' + (f', radius {radius:.2f} m' if radius else ''), fontsize=9)
    ax.legend(fontsize=8, loc='upper right')

    ax = axes[1]
    ts, speed, rate = smoothed_rates(t, x, y, yaw)
    ax.plot(ts, speed, color='tab:blue', lw=0.7, alpha=0.6, label='speed (0.2 s window)')
    cyc_t = [0.5 * (c['t0'] + c['t1']) for c in analysis['cycles']]
    ax.step(cyc_t, [c['speed_m_s'] for c in analysis['cycles']], where='mid', color='tab:blue',
            lw=2, label='per cycle')
    ax.set_xlabel('t (s)')
    ax.set_ylabel('linear speed (m/s)', color='tab:blue')
    ax2 = ax.twinx()
    ax2.plot(ts, rate, color='tab:red', lw=0.7, alpha=0.5)
    ax2.step(cyc_t, [c['yaw_rate_deg_s'] for c in analysis['cycles']], where='mid',
             color='tab:red', lw=2)
    ax2.set_ylabel('yaw rate (deg/s, CCW +)', color='tab:red')
    ax.legend(fontsize=8, loc='upper left')
    ax.set_title('speed and yaw rate', fontsize=9)
    fig.tight_layout()
    fig.savefig(output, dpi=110)
    plt.close(fig)
    return output
