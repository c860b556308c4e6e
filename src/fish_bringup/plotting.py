"""Figures: the body curve through one cycle (the paper's Figs. 1-7)."""

import numpy as np

from fish_cpg.body_wave import lateral_displacement, max_amplitude, tail_displacement
from fish_cpg.generator import GaitGenerator
from fish_cpg.motions import classify
from fish_msgs_py.figures import save_figure


def _pyplot():
    try:
        import matplotlib
    except ImportError:
        raise SystemExit(
            'plots need matplotlib: pip install "robofish[plot]" (or matplotlib)'
        ) from None
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    return plt


def plot_body_curve(gait, output, title=None, frames=20, cycles=3, robot=None):
    """Write a PNG of the gait's midline over one cycle and its tail displacement.

    Panel (a): the curve h(x) of eq. 7 at U = ``frames`` instants of one steady cycle
    (eq. 43), coloured by time, with the fitted joints of the robot on it. Panel (b): h_end
    (eq. 8) over ``cycles`` periods, with the bounds +-H of eq. 9. Both in the curve frame:
    x from the first driven joint to the tail (L = 1), h > 0 to the fish's right.

    Returns:
        The output path.
    """
    plt = _pyplot()
    gen = GaitGenerator.for_robot(gait, robot, settled=True)
    t, b, m, phi = gen.cycle(frames)
    _, fit = _fit(gen, b, m, phi)
    x = np.linspace(0.0, 1.0, 200)
    k, c0, c1, c2 = gait.k, gait.c0, gait.c1, gait.c2

    fig, (ax_curve, ax_tail) = plt.subplots(
        1, 2, figsize=(11, 4.2), gridspec_kw={'width_ratios': [1.1, 1]}
    )
    colours = plt.cm.viridis(np.linspace(0, 1, frames))
    for j in range(frames):
        ax_curve.plot(
            x, lateral_displacement(x, b[j], m[j], phi[j], k, c0, c1, c2), color=colours[j], lw=1.0
        )
        ax_curve.plot(fit.x[j], fit.y[j], 'o', color=colours[j], ms=2.5)
    ax_curve.axhline(0.0, color='0.6', lw=0.6)
    ax_curve.set_xlabel('x along the head-tail axis (driven length = 1)')
    ax_curve.set_ylabel("h(x, t)  (> 0: fish's right)")
    ax_curve.set_title(f'(a) midline over one cycle, U = {frames} frames (eq. 43)')
    sm = plt.cm.ScalarMappable(cmap='viridis', norm=plt.Normalize(0, gait.period))
    fig.colorbar(sm, ax=ax_curve, label='t (s)')

    ts = np.linspace(0.0, cycles * gait.period, 600)
    bs, ms, ps = gen.oscillator.sample(ts)
    ax_tail.plot(
        ts, tail_displacement(bs, ms, ps, k, c0, c1, c2), color='tab:blue', label='h_end (eq. 8)'
    )
    H = max_amplitude(gait.B, gait.M, c0, c1, c2)
    for sign in (1, -1):
        ax_tail.axhline(
            sign * H, color='tab:red', ls='--', lw=0.8, label='+-H (eq. 9)' if sign == 1 else None
        )
    ax_tail.axhline(0.0, color='0.6', lw=0.6)
    ax_tail.set_xlabel('t (s)')
    ax_tail.set_ylabel('h_end')
    ax_tail.set_title('(b) end of the curve')
    ax_tail.legend(loc='upper right', fontsize=8)

    label = title or classify(gait)
    return save_figure(
        fig,
        output,
        f'{label}: B={gait.B:g}, M={gait.M:g}, R={gait.R:g}, '
        f'k={gait.k:.4g}, f={gait.frequency:g} Hz, c=({gait.c0:g}, {gait.c1:g}, '
        f'{gait.c2:g}), class: {classify(gait)}',
    )


def _fit(gen, b, m, phi):
    from fish_cpg.chain import joint_angles

    g = gen.gait
    return joint_angles(b, m, phi, g.k, g.c0, g.c1, g.c2, gen.link_lengths, g.driven_joints)
