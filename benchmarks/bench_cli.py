"""Benchmark of the command line: how long each command takes, from its start to its end.

Prints, asserts nothing: the min and the median of ``--runs`` runs (default 5) of

  * ``fish --help``, ``fish gait --help``, ``fish-cpg --help`` (and ``ros2 --help`` when
    ros2 is on the PATH, for comparison);
  * ``fish simulate --gait cruising_straight --duration 5 --json`` with numba's cache warm
    (a run first fills it; its seconds are printed apart);
  * ``fish gait c_turn`` (and back to cruising_straight, in turns) against a running cpg:
    one ``fish-cpg`` started here on a private ROS_DOMAIN_ID with
    ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``; a run ends once the cpg has applied the
    gait and answered (``fish gait`` exits 0 then), so its seconds are from the command to
    the gait applied. ``--no-ros`` leaves it out.

Goals (issue 27): --help <= 0.4 s, simulate <= 1.5 s, gait <= 1 s.

Run: python benchmarks/bench_cli.py [--runs N] [--no-ros] [--domain-id ID]
"""

import argparse
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

BIN = Path(sys.executable).parent


def tool(name):
    """The path of a console script of this environment (else the PATH's)."""
    path = BIN / name
    return str(path) if path.exists() else shutil.which(name) or name


def timed(cmd, env=None, expect=0):
    """Wall seconds of one run of ``cmd`` (its output discarded)."""
    start = time.perf_counter()
    done = subprocess.run(
        cmd, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True
    )
    took = time.perf_counter() - start
    if done.returncode != expect:
        raise SystemExit(f'{" ".join(cmd)} exited {done.returncode}: {done.stderr.strip()}')
    return took


def row(label, times, goal=None):
    goal_text = f'   (goal <= {goal:g} s)' if goal else ''
    print(
        f'  {label:58s} min {min(times):5.2f} s, median {statistics.median(times):5.2f} s,'
        f' max {max(times):5.2f} s' + goal_text,
        flush=True,
    )


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--runs', type=int, default=5, help='runs of each (default 5)')
    parser.add_argument('--no-ros', action='store_true', help='leave out fish gait')
    parser.add_argument(
        '--domain-id',
        type=int,
        default=87,
        help='ROS_DOMAIN_ID of the cpg started for fish gait (default 87)',
    )
    args = parser.parse_args()
    runs = args.runs
    fish = tool('fish')
    print(
        f'{os.cpu_count()} cores, load average {os.getloadavg()[0]:.2f}; wall seconds of '
        f'{runs} runs of each'
    )
    row('fish --help', [timed([fish, '--help']) for _ in range(runs)], 0.4)
    row('fish gait --help', [timed([fish, 'gait', '--help']) for _ in range(runs)], 0.4)
    row('fish-cpg --help', [timed([tool('fish-cpg'), '--help']) for _ in range(runs)])
    if shutil.which('ros2'):
        row('ros2 --help (for comparison)', [timed(['ros2', '--help']) for _ in range(runs)])
    with tempfile.TemporaryDirectory(prefix='bench-cli-') as tmp:
        simulate = [
            fish,
            'simulate',
            '--gait',
            'cruising_straight',
            '--duration',
            '5',
            '--json',
            '-o',
            tmp,
        ]
        first = timed(simulate)
        print(
            f"  (the first simulate run, which fills numba's cache when it is empty: "
            f'{first:.2f} s)'
        )
        row(
            'fish simulate --gait cruising_straight --duration 5 --json',
            [timed(simulate) for _ in range(runs)],
            1.5,
        )
    if args.no_ros:
        return
    env = dict(
        os.environ, ROS_DOMAIN_ID=str(args.domain_id), ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST'
    )
    cpg = subprocess.Popen(
        [tool('fish-cpg')],
        env=env,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        start_new_session=True,
    )
    try:
        # the cpg answers once it is up (a generous wait: the first start imports and
        # compiles its chain fit)
        timed([fish, 'gait', 'cruising_straight', '--timeout', '120'], env)
        gaits = ['c_turn', 'cruising_straight']
        times = [timed([fish, 'gait', gaits[i % 2]], env) for i in range(2 * runs)]
        row('fish gait c_turn (a running cpg; command to gait applied)', times[0::2], 1.0)
        row('fish gait cruising_straight (back again)', times[1::2], 1.0)
    finally:
        cpg.send_signal(2)
        try:
            cpg.wait(10)
        except subprocess.TimeoutExpired:
            cpg.kill()
            cpg.wait()


if __name__ == '__main__':
    main()
