"""Benchmark of the gait generator: chain fits per second and the cost of a control tick.

Prints figures; asserts nothing. Run: python benchmarks/bench_cpg.py [--repeat N]
"""

import argparse
import platform
import time

import numpy as np

from fish_cpg.chain import joint_angles
from fish_cpg.generator import GaitGenerator
from fish_msgs_py.gait import PRESETS


def best_of(fn, repeat):
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return min(times)


def bench_fits(repeat):
    from fish_cpg import _chain_numba

    backends = ['numba', 'numpy'] if _chain_numba.AVAILABLE else ['numpy']
    print(f'chain fit (eqs. 43-46), 5 links, samples spread over one cycle, best of {repeat} runs')
    for name in ('cruising_straight', 'c_turn_stationary', 's_turn'):
        gait = PRESETS[name]
        gen = GaitGenerator(gait, settled=True)
        for backend in backends:
            args = (gait.k, gait.c0, gait.c1, gait.c2, gen.link_lengths, gait.driven_joints)
            kw = {'backend': backend}
            joint_angles(*gen.cycle(2)[1:], *args, **kw)  # compile
            for n in (1000, 10000):
                _, b, m, phi = gen.cycle(n)
                t = best_of(
                    lambda b=b, m=m, phi=phi, args=args, kw=kw: joint_angles(
                        b, m, phi, *args, **kw
                    ),
                    repeat,
                )
                print(f'  {name:<18} {backend:<5} batched  S={n:>6}: {n / t:>10,.0f} fits/s')
            _, b, m, phi = gen.cycle(200)

            def one_by_one(b=b, m=m, phi=phi, args=args, kw=kw):
                for i in range(b.size):
                    joint_angles(b[i], m[i], phi[i], *args, **kw)

            t = best_of(one_by_one, repeat)
            print(f'  {name:<18} {backend:<5} one at a time    : {200 / t:>10,.0f} fits/s')


def bench_tick(repeat, ticks=500):
    print(f'one control tick (advance 20 ms, fit, midline of 41 points), {ticks} ticks')
    gen = GaitGenerator(PRESETS['cruising_straight'], settled=True)

    def core():
        for _ in range(ticks):
            gen.advance(0.02)
            gen.outputs(41)

    t = best_of(core, repeat)
    print(f'  core only (fish_cpg.generator)          : {t / ticks * 1e6:8.1f} us/tick')
    try:
        import rclpy

        from fish_cpg.node import CpgNode
    except ImportError:
        print('  node tick: skipped (rclpy not installed)')
        return
    context = rclpy.Context()
    rclpy.init(context=context)
    node = CpgNode(context=context)
    try:

        def tick():
            for _ in range(ticks):
                node._tick()

        t = best_of(tick, repeat)
        print(
            f'  node tick (core + 4 messages published) : {t / ticks * 1e6:8.1f} us/tick'
            f'  = {t / ticks * 50 * 100:.1f} % of one core at 50 Hz'
        )
    finally:
        node.destroy_node()
        rclpy.try_shutdown(context=context)


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--repeat', type=int, default=5, help='runs per figure (best kept)')
    args = parser.parse_args()
    print(
        f'python {platform.python_version()}, numpy {np.__version__}, '
        f'{platform.machine()}, {platform.processor() or "cpu"}'
    )
    bench_fits(args.repeat)
    bench_tick(args.repeat)


if __name__ == '__main__':
    main()
