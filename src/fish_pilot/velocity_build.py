"""``fish velocity-map``: the velocity map of a model, by one batched sweep.

Every gait of a grid of tail-beat frequency and offset B (the cruising gait otherwise) swims
from rest in open water (no walls, so that no gait meets one) for ``duration`` s in one
batch of the fast simulator (:func:`fish_dynamics_sim.offline.sweep`); its steady speed
(the centre of mass's path sampled once a cycle, over time: what the pilot measures on the
per-cycle head pose) and yaw rate are the means over the whole cycles of the run's last half.
"""

import math

import numpy as np

from fish_dynamics_sim.offline import sweep
from fish_msgs_py.figures import save_figure
from fish_msgs_py.gait import PRESETS
from fish_pilot.errors import PilotError
from fish_pilot.velocity import MOTION, VelocityMap

#: The default grid: frequencies (Hz) and offsets B, (low, high, count) each.
FREQUENCY_GRID = (0.4, 2.0, 9)
B_GRID = (-4.0, 4.0, 9)
#: Simulated seconds per gait (the metrics come from the last half).
DURATION_S = 16.0


def build_map(
    settings=None,
    robot=None,
    frequency=FREQUENCY_GRID,
    B=B_GRID,
    duration=DURATION_S,
    source='',
    backend='auto',
    progress=False,
):
    """The :class:`~fish_pilot.velocity.VelocityMap` of the model ``settings`` (model
    parameters, as ``fish sweep --set`` takes them) on ``robot``.

    Returns:
        (map, info): the map and the sweep's ``info`` (fish, wall time, backend).
    """
    base = PRESETS[MOTION]
    f_values = np.linspace(*frequency[:2], int(frequency[2]))
    b_values = np.linspace(*B[:2], int(B[2]))
    if f_values.min() <= 0:
        raise PilotError(f'the map frequencies must be > 0 Hz, received {frequency}')
    settings = {**(settings or {}), 'walls': 0.0}
    rows, info = sweep(
        base,
        [('frequency', f_values), ('B', b_values)],
        duration=duration,
        settings=settings,
        grid=True,
        backend=backend,
        progress=progress,
        robot=robot,
    )
    speed = np.full((f_values.size, b_values.size), math.nan)
    yaw = np.full_like(speed, math.nan)
    for n, row in enumerate(rows):
        i, j = divmod(n, b_values.size)
        if row['mean_speed_m_s'] is not None:
            speed[i, j] = row['mean_speed_m_s']
            yaw[i, j] = math.radians(row['mean_yaw_rate_deg_s'])
    fixed = {'M': float(base.M), 'R': float(base.R), 'k': round(float(base.k), 6)}
    return VelocityMap(f_values, b_values, speed, yaw, fixed, source), info


def plot_map(vmap, output, title=''):
    """The reachable set: every gait's (speed, yaw rate), the grid's lines and the edge
    polygon; returns ``output`` (needs matplotlib)."""
    import matplotlib

    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.4, 4.8))
    deg = np.degrees
    for i, f in enumerate(vmap.frequency):
        ax.plot(vmap.speed[i], deg(vmap.yaw_rate[i]), color='tab:blue', lw=0.6, alpha=0.6)
        if i in (0, vmap.frequency.size - 1):
            ax.annotate(
                f'{f:g} Hz',
                (vmap.speed[i].max(), 0.0),
                fontsize=7,
                color='tab:blue',
                xytext=(3, 0),
                textcoords='offset points',
            )
    for j, b in enumerate(vmap.B):
        ax.plot(vmap.speed[:, j], deg(vmap.yaw_rate[:, j]), color='tab:red', lw=0.6, alpha=0.6)
        if j in (0, vmap.B.size - 1):
            ax.annotate(
                f'B = {b:g}',
                (vmap.speed[-1, j], deg(vmap.yaw_rate[-1, j])),
                fontsize=7,
                color='tab:red',
                xytext=(3, 0),
                textcoords='offset points',
            )
    poly = np.vstack([vmap.polygon, vmap.polygon[:1]])
    ax.fill(poly[:, 0], deg(poly[:, 1]), color='tab:green', alpha=0.12, label='reachable')
    ax.plot(poly[:, 0], deg(poly[:, 1]), color='tab:green', lw=1.2)
    ax.plot([0], [0], 'ko', ms=4, label='rest (the stationary gait)')
    ax.set_xlabel('speed (m/s, per cycle)')
    ax.set_ylabel('yaw rate (deg/s, counter-clockwise +)')
    ax.legend(fontsize=8, loc='upper left')
    ax.grid(alpha=0.3)
    return save_figure(
        fig,
        output,
        title or 'reachable set: frequency (blue) x offset B (red) of the cruising gait',
    )
