"""Mode velocity (cmd_vel) on the offline closed loop: figures, and two figures drawn.

Prints: the time `fish velocity-map` takes for the default grid; for steps of (speed, yaw
rate) inside the reachable set, the steady-state error (% of each reachable range, over the
last 3 periods of a 10 s step) and the settling time (periods: from the step to the end of
the last per-cycle measure outside 10 % of the range), on the map's own model and on models
whose drag coefficient C_D is 25 % and 50 % off (with the PI, and with the map alone); the
cost of one cmd_vel in the pilot core. With --figures DIR it draws the reachable set
(velocity_map.png) and commanded against measured over a scripted teleop session
(teleop_session.png).

    .venv/bin/python benchmarks/bench_velocity.py [--figures docs/figures]
"""

import argparse
import math
import time
from pathlib import Path

import numpy as np
import yaml

from fish_bringup.teleop_keys import MOVES, TeleopKeys
from fish_dynamics_sim.model import build_model
from fish_pilot.config import PilotConfig
from fish_pilot.offline import cmd_vel_requests, fly
from fish_pilot.pilot import Pilot
from fish_pilot.velocity import VelocityMap
from fish_pilot.velocity_build import build_map, plot_map

STEPS = [(0.0, (0.15, 0.0)), (10.0, (0.10, 0.10)), (20.0, (0.22, -0.2)), (30.0, (0.06, 0.05))]
DURATION = 40.0
OPEN_WATER = (60.0, 60.0)
START = (30.0, 30.0, 0.0)
#: The scripted session: (time s, key); a held key repeats every 1/30 s until the next.
SESSION = [
    (0.0, 'i'),
    (6.0, 'u'),
    (12.0, 'w'),
    (12.2, 'w'),
    (12.4, 'i'),
    (18.0, 'o'),
    (24.0, None),  # released: the fish is sent to rest
    (28.0, 'j'),
    (34.0, ' '),
]
SESSION_S = 40.0


def per_cycle(result, t0, t1):
    """(times, speed, yaw rate, period) of the simulated fish, each over the period of the
    gait in force centred at the time (from its centre of mass and head yaw)."""
    traj = result.trajectory
    t, cm = traj.t, traj.cm[0]
    heading = np.unwrap(traj.head_pose()[0][:, 2])
    stamps = np.array([c[0] for c in result.commands] or [0.0])
    freqs = np.array([yaml.safe_load(c[1]).get('frequency', 1.0) for c in result.commands] or [1])
    grid = np.arange(t0, t1, 0.02)
    period = 1.0 / freqs[np.clip(np.searchsorted(stamps, grid, side='right') - 1, 0, None)]
    lo, hi = grid - period / 2, grid + period / 2
    keep = (lo >= t0) & (hi <= t1)
    grid, period, lo, hi = grid[keep], period[keep], lo[keep], hi[keep]
    dx = np.interp(hi, t, cm[:, 0]) - np.interp(lo, t, cm[:, 0])
    dy = np.interp(hi, t, cm[:, 1]) - np.interp(lo, t, cm[:, 1])
    turn = np.interp(hi, t, heading) - np.interp(lo, t, heading)
    return grid, np.hypot(dx, dy) / period, turn / period, period


def steps_figures(vmap, model_settings, **pilot_settings):
    pilot = Pilot(PilotConfig().replace(**pilot_settings), tank=OPEN_WATER, velocity_map=vmap)
    model = build_model({'walls': 0.0, **model_settings})
    r = fly(pilot, cmd_vel_requests(STEPS, DURATION), DURATION, model=model, pose=START)
    rows = []
    band = np.array([np.ptp(vmap.speed), np.ptp(vmap.yaw_rate)])
    for k, (t0, (v, w)) in enumerate(STEPS):
        t1 = STEPS[k + 1][0] if k + 1 < len(STEPS) else DURATION
        grid, speed, yaw, period = per_cycle(r, t0, t1)
        ok = (np.abs(speed - v) <= 0.1 * band[0]) & (np.abs(yaw - w) <= 0.1 * band[1])
        bad = np.flatnonzero(~ok)
        settled = (grid[bad[-1]] + period[bad[-1]] / 2 - t0) if bad.size else 0.0
        last = grid > t1 - 3 * period[-1]
        rows.append(
            (
                v,
                w,
                100 * abs(speed[last].mean() - v) / band[0],
                100 * abs(yaw[last].mean() - w) / band[1],
                settled / period[-1],
            )
        )
    return rows


def session(vmap):
    """The scripted teleop session in open water: (keys' ticks, flight)."""
    keys = TeleopKeys()
    script = list(SESSION)
    ticks, requests = [], []
    held = None
    next_repeat = 0.0
    for step in range(int(SESSION_S * 100) + 1):
        now = step / 100
        while script and script[0][0] <= now + 1e-9:
            _, key = script.pop(0)
            if key is None or key == ' ':  # released, or the stop key
                held = None
                if key:
                    keys.press(key, now)
            elif key in MOVES:  # held: the terminal repeats it after 0.5 s, 30 a second
                held = key
                keys.press(key, now)
                next_repeat = now + 0.5
            else:  # a step key, once; the held key goes on
                keys.press(key, now)
        if held is not None and now >= next_repeat:
            keys.press(held, now)
            next_repeat = now + 1 / 30
        tick = keys.tick(now)
        if tick is not None:
            ticks.append((now, tick.speed, tick.yaw_rate))
            requests.append(
                (now, lambda p, t, v=tick.speed, w=tick.yaw_rate: p.command_velocity(v, w, t))
            )
    pilot = Pilot(PilotConfig(), tank=OPEN_WATER, velocity_map=vmap)
    model = build_model({'walls': 0.0})
    return ticks, fly(pilot, requests, SESSION_S, model=model, pose=START)


def plot_session(vmap, ticks, result, output):
    import matplotlib

    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    from fish_msgs_py.figures import save_figure

    grid, speed, yaw, _ = per_cycle(result, 0.0, SESSION_S)
    tk = np.array(ticks)
    st = np.array([t for t, _ in result.states])
    target = np.array(
        [
            (s['velocity']['target'] or [np.nan, np.nan])
            if s['mode'] == 'velocity' and s['status'] not in ('timeout',)
            else [0.0, 0.0]
            for _, s in result.states
        ],
        float,
    )
    fig, axes = plt.subplots(2, 1, figsize=(9, 6), sharex=True)
    for ax, col, meas, unit, scale in (
        (axes[0], 1, speed, 'speed (m/s)', 1.0),
        (axes[1], 2, yaw, 'yaw rate (deg/s, CCW +)', math.degrees(1)),
    ):
        ax.step(tk[:, 0], tk[:, col] * scale, where='post', color='0.6', lw=1, label='cmd_vel')
        ax.plot(st, target[:, col - 1] * scale, color='tab:green', lw=1, label='nearest reachable')
        ax.plot(grid, meas * scale, color='tab:orange', lw=1.2, label='measured (per cycle)')
        ax.set_ylabel(unit)
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=8, loc='upper right')
    axes[1].set_xlabel('sim time (s)')
    for t, key in SESSION:
        axes[0].annotate(
            'release' if key is None else repr(key),
            (t, axes[0].get_ylim()[1]),
            fontsize=7,
            va='top',
        )
    return save_figure(fig, output, 'a scripted fish teleop session (offline loop, open water)')


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--figures', metavar='DIR', help='write the two figures there')
    args = parser.parse_args()
    build_map(frequency=(1.0, 2.0, 2), B=(-1.0, 1.0, 2), duration=4.0)  # numba loaded first
    started = time.perf_counter()
    vmap, info = build_map()
    print(
        f'fish velocity-map (default grid): {info["fish"]} gaits x 16 s in '
        f'{time.perf_counter() - started:.1f} s wall ({info["backend"]})'
    )
    shipped = VelocityMap.load()
    print(
        f'reachable: speed {shipped.speed_range[0]:.3f}..{shipped.speed_range[1]:.3f} m/s, '
        f'yaw rate {math.degrees(shipped.yaw_rate_range[0]):.1f}..'
        f'{math.degrees(shipped.yaw_rate_range[1]):.1f} deg/s'
    )
    cases = [
        ('map model, PI', {}, {}),
        ('map model, map alone', {}, {'speed_ki': 0.0, 'yaw_ki': 0.0}),
        ('C_D 0.25 (+25 %), PI', {'C_D': 0.25}, {}),
        ('C_D 0.25 (+25 %), map alone', {'C_D': 0.25}, {'speed_ki': 0.0, 'yaw_ki': 0.0}),
        ('C_D 0.3 (+50 %), PI', {'C_D': 0.3}, {}),
        ('C_D 0.3 (+50 %), map alone', {'C_D': 0.3}, {'speed_ki': 0.0, 'yaw_ki': 0.0}),
    ]
    print('steps of 10 s (speed m/s, yaw rate rad/s): steady error % of range, settling periods')
    for name, model_settings, pilot_settings in cases:
        rows = steps_figures(shipped, model_settings, **pilot_settings)
        cells = '  '.join(
            f'({v:g}, {w:g}): {ev:4.1f} % {ew:4.1f} % {s:4.1f} P' for v, w, ev, ew, s in rows
        )
        print(f'  {name:28} {cells}')
    pilot = Pilot(PilotConfig(), tank=OPEN_WATER, velocity_map=shipped)
    n = 20000
    started = time.perf_counter()
    for k in range(n):
        pilot.command_velocity(0.1 + 1e-6 * k, 0.05, k * 1e-3)
    per = (time.perf_counter() - started) / n
    print(f'one cmd_vel in the core: {per * 1e6:.0f} us ({1 / per:,.0f} a second at most)')
    if args.figures:
        out = Path(args.figures)
        out.mkdir(parents=True, exist_ok=True)
        print(plot_map(shipped, out / 'velocity_map.png'))
        ticks, result = session(shipped)
        print(plot_session(shipped, ticks, result, out / 'teleop_session.png'))


if __name__ == '__main__':
    main()
