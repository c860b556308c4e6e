"""Figures of simulated runs (needs matplotlib: the ``[plot]`` extra)."""

import math

import matplotlib

matplotlib.use('Agg')
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from fish_msgs_py.figures import save_figure  # noqa: E402


def plot_trajectory(result, output, outlines_every_s=1.0):
    """Trajectory in the tank with body outlines (Fig. 16/21 style), speed and yaw rate,
    the hydrodynamic moment (Fig. 14) and the angular impulse per cycle (Fig. 15)."""
    traj, metrics = result.trajectory, result.metrics
    X, Y = traj.link_positions()
    cm, t = traj.cm[0], traj.t
    fig, axes = plt.subplots(2, 2, figsize=(12, 8.5))
    ax = axes[0, 0]
    walls = traj.models[0].walls
    tank = (walls.tank_length_m, walls.tank_width_m)
    ax.add_patch(
        plt.Rectangle(
            (0, 0),
            *tank,
            fill=False,
            color='0.3' if walls.walls else '0.6',
            lw=2 if walls.walls else 1,
            ls='-' if walls.walls else '--',
        )
    )
    ax.plot(cm[:, 0], cm[:, 1], color='tab:blue', lw=1, label='centre of mass')
    head = traj.head_pose()[0]
    ax.plot(head[:, 0], head[:, 1], color='tab:orange', lw=0.6, alpha=0.7, label='head')
    every = max(1, int(round(outlines_every_s / (t[1] - t[0])))) if t.size > 1 else 1
    for i in range(0, t.size, every):
        model = traj.models[0]
        th = traj.link_angles()[0, i]
        half = model.l[::-1]
        xs = np.concatenate(
            [[X[0, i, 0] + half[0] * math.cos(th[0])], X[0, i] - half * np.cos(th)]
        )
        ys = np.concatenate(
            [[Y[0, i, 0] + half[0] * math.sin(th[0])], Y[0, i] - half * np.sin(th)]
        )
        ax.plot(xs, ys, color='0.2', lw=1.2, alpha=0.35 + 0.65 * i / max(t.size - 1, 1))
    ax.set_aspect('equal')
    # the tank, and all of a path that left it (no walls)
    ax.set_xlim(min(-0.1, X.min() - 0.1), max(tank[0] + 0.1, X.max() + 0.1))
    ax.set_ylim(min(-0.1, Y.min() - 0.1), max(tank[1] + 0.1, Y.max() + 0.1))
    ax.set_xlabel('tank x (m)')
    ax.set_ylabel('tank y (m)')
    radius = metrics.get('turning_radius_m')
    speed = metrics['mean_speed_m_s']
    ax.set_title(
        f'(a) trajectory, outline every {outlines_every_s:g} s; '
        + (
            'no metrics (no contact-free cycle)'
            if speed is None
            else f'speed {speed:.3f} m/s, yaw {metrics["mean_yaw_rate_deg_s"]:.1f} deg/s'
        )
        + (f', R {radius:.2f} m' if radius else '')
        + (f'; {metrics["wall_contacts"]} wall contacts' if walls.walls else '; no walls'),
        fontsize=9,
    )
    ax.legend(fontsize=8, loc='upper right')

    ax = axes[0, 1]
    ax.plot(t, traj.forward_speed()[0], color='tab:blue', lw=0.8, label='forward speed (m/s)')
    ax.set_xlabel('t (s)')
    ax.set_ylabel('forward speed (m/s)', color='tab:blue')
    ax2 = ax.twinx()
    ax2.plot(t, np.degrees(traj.yaw_rate()[0]), color='tab:red', lw=0.6, alpha=0.7)
    ax2.set_ylabel('yaw rate (deg/s, CCW +)', color='tab:red')
    window = metrics.get('metrics_window') or {}
    if window.get('start_s') is not None:
        ax.axvspan(window['start_s'], window['end_s'], color='0.9', zorder=0)
    if window.get('first_wall_contact_s') is not None:
        ax.axvline(window['first_wall_contact_s'], color='k', lw=0.8, ls=':')
    ax.set_title(
        '(b) forward speed and yaw rate; shaded: the metrics window'
        + ('' if window.get('first_wall_contact_s') is None else ', dotted: first wall contact'),
        fontsize=9,
    )

    ax = axes[1, 0]
    ax.plot(t, traj.hydrodynamic_moment()[0] * 1e3, color='tab:purple', lw=0.6)
    ax.axhline(0, color='0.6', lw=0.6)
    ax.set_xlabel('t (s)')
    ax.set_ylabel('moment about the CM (mN m, CCW +)')
    ax.set_title('(c) hydrodynamic moment (cf. Fig. 14, which counts clockwise +)', fontsize=9)

    ax = axes[1, 1]
    impulse = np.array(metrics['angular_impulse_per_cycle_N_m_s']) * 1e3
    ax.bar(np.arange(1, impulse.size + 1), impulse, color='tab:green')
    ax.axhline(0, color='0.6', lw=0.6)
    ax.set_xlabel('swimming cycle')
    ax.set_ylabel('angular impulse (mN m s, CCW +)')
    ax.set_title('(d) angular impulse per cycle (cf. Fig. 15)', fontsize=9)
    return save_figure(fig, output, dpi=100)


def plot_sweep(rows, varies, output, label='', grid=False):
    """One panel per varied parameter: turning radius, yaw rate and speed (Fig. 22 style);
    a two-parameter grid is drawn as maps of speed and yaw rate instead."""
    names = [n for n, _ in varies]
    if grid and len(names) == 2:
        return _plot_grid(rows, varies, output, label)
    fig, axes = plt.subplots(1, len(names), figsize=(5.5 * len(names), 4.2), squeeze=False)
    for ax, name in zip(axes[0], names, strict=True):
        sel = [r for r in rows if grid or r['swept'] == name]
        x = np.array([r[name] for r in sel])
        radius = _values(sel, 'turning_radius_m')
        yaw = np.abs(_values(sel, 'mean_yaw_rate_deg_s'))
        speed = _values(sel, 'mean_speed_m_s')
        ax.plot(x, radius, 'o-', color='tab:blue', label='turning radius (m)')
        ax.set_xlabel(name)
        ax.set_ylabel('turning radius (m)', color='tab:blue')
        ax2 = ax.twinx()
        ax2.plot(x, yaw, 's--', color='tab:red', label='|yaw rate| (deg/s)')
        ax2.set_ylabel('|mean yaw rate| (deg/s)', color='tab:red')
        measured = speed[np.isfinite(speed)]
        ax.set_title(
            f'effect of {name}; '
            + (
                f'speed {measured.min():.3f}-{measured.max():.3f} m/s'
                if measured.size
                else 'no metrics (no contact-free cycle)'
            )
            + (
                f'; {int(np.sum(~np.isfinite(speed)))} without'
                if 0 < measured.size < speed.size
                else ''
            ),
            fontsize=9,
        )
    return save_figure(fig, output, f'sweep {label}', dpi=100)


def _values(rows, key):
    """(len(rows),) the ``key`` of every row, NaN where it is None (no metrics window)."""
    return np.array([np.nan if r[key] is None else r[key] for r in rows], dtype=float)


def _plot_grid(rows, varies, output, label):
    (nx, xs), (ny, ys) = varies
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.5))
    for ax, key, title in (
        (axes[0], 'mean_speed_m_s', 'mean speed (m/s)'),
        (axes[1], 'mean_yaw_rate_deg_s', 'mean yaw rate (deg/s, CCW +)'),
    ):
        grid = _values(rows, key).reshape(len(xs), len(ys))
        image = ax.imshow(
            grid.T,
            origin='lower',
            aspect='auto',
            cmap='viridis',
            extent=(*_cell_edges(xs), *_cell_edges(ys)),
        )
        fig.colorbar(image, ax=ax, label=title)
        ax.set_xlabel(nx)
        ax.set_ylabel(ny)
        ax.set_title(title, fontsize=9)
    return save_figure(fig, output, f'sweep {label}: {nx} x {ny}', dpi=100)


def _cell_edges(values):
    """The outer edges of cells centred on evenly spaced ``values``."""
    half = 0.5 * (values[1] - values[0]) if len(values) > 1 else 0.5
    return values[0] - half, values[-1] + half
