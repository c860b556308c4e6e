"""The system tests, run again and again, unloaded and with every core loaded: a flake table.

Runs ``pytest -n 3 --dist loadgroup tests/system`` (as ``make test`` does) ``--runs`` times
without load and ``--runs`` times while ``--load`` busy processes (default: one per core)
spin, each run in a fresh private ROS domain (a domain per worker), and prints a table of
test x run (. passed, F failed, E error, s skipped) with the message of every failure. The
load is stress-ng's ``--cpu N`` when stress-ng is installed, else as many Python busy
loops: the same two cores at 100 %. Not part of CI (`make stress`).

Run: python benchmarks/stress.py [--runs 5] [--load N] [--only loaded|unloaded] [-k EXPR]
"""

import argparse
import os
import random
import shutil
import subprocess
import sys
import tempfile
import time
import xml.etree.ElementTree as ET
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
BUSY = 'import time\nend = time.monotonic() + {seconds}\nwhile time.monotonic() < end: pass\n'


def start_load(n, seconds):
    if shutil.which('stress-ng'):
        return [
            subprocess.Popen(
                ['stress-ng', '--cpu', str(n), '--timeout', f'{seconds}s', '--quiet'],
                stdout=subprocess.DEVNULL,
                stderr=subprocess.DEVNULL,
            )
        ], 'stress-ng --cpu'
    return [
        subprocess.Popen([sys.executable, '-c', BUSY.format(seconds=seconds)]) for _ in range(n)
    ], 'python busy loops'


def stop_load(procs):
    for p in procs:
        p.terminate()
    for p in procs:
        try:
            p.wait(5)
        except subprocess.TimeoutExpired:
            p.kill()


def run_once(label, extra, timeout):
    """One pytest run of tests/system; returns {test: (outcome, message)} and the wall s."""
    with tempfile.TemporaryDirectory() as tmp:
        report = Path(tmp) / 'junit.xml'
        env = dict(os.environ, FISH_TEST_DOMAIN_ID=str(random.randint(11, 90)))
        started = time.monotonic()
        cmd = [
            sys.executable,
            '-m',
            'pytest',
            '-q',
            '-p',
            'no:cacheprovider',
            '-n',
            '3',
            '--dist',
            'loadgroup',
            'tests/system',
            f'--junitxml={report}',
            *extra,
        ]
        try:
            subprocess.run(
                cmd,
                cwd=ROOT,
                env=env,
                stdout=subprocess.DEVNULL,
                stderr=subprocess.DEVNULL,
                timeout=timeout,
            )
        except subprocess.TimeoutExpired:
            return {'(the whole run)': ('E', f'timed out after {timeout} s')}, timeout
        wall = time.monotonic() - started
        out = {}
        if not report.exists():
            return {'(the whole run)': ('E', 'pytest wrote no report')}, wall
        for case in ET.parse(report).getroot().iter('testcase'):
            name = f'{case.get("classname", "").split(".")[-1]}::{case.get("name")}'
            outcome, message = '.', ''
            for child in case:
                if child.tag == 'failure':
                    outcome, message = 'F', child.get('message', '')
                elif child.tag == 'error':
                    outcome, message = 'E', child.get('message', '')
                elif child.tag == 'skipped':
                    outcome = 's'
            out[name] = (outcome, message.splitlines()[0][:200] if message else '')
        print(
            f'  {label}: {sum(o == "." for o, _ in out.values())} passed, '
            f'{sum(o in "FE" for o, _ in out.values())} failed in {wall:.0f} s',
            flush=True,
        )
        for name, (outcome, message) in out.items():
            if outcome in 'FE':
                print(f'    {name}: {message}', flush=True)
        return out, wall


def main():
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--runs', type=int, default=5, help='runs of each kind (default 5)')
    parser.add_argument(
        '--load',
        type=int,
        default=os.cpu_count() or 2,
        help='busy processes while loaded (default: one per core)',
    )
    parser.add_argument('--only', choices=['loaded', 'unloaded'], default=None)
    parser.add_argument('-k', default=None, help='pytest -k expression (default: all)')
    parser.add_argument('--timeout', type=float, default=1800, help='s per run (1800)')
    opts = parser.parse_args()
    extra = ['-k', opts.k] if opts.k else []
    kinds = [k for k in ('unloaded', 'loaded') if opts.only in (None, k)]
    results = {}  # column label -> {test: (outcome, message)}
    for kind in kinds:
        print(f'{kind}: {opts.runs} runs of tests/system', flush=True)
        for i in range(opts.runs):
            label = f'{kind[0].upper()}{i + 1}'
            load, how = ([], '') if kind == 'unloaded' else start_load(opts.load, opts.timeout)
            if how:
                print(f'  ({opts.load} x {how})', flush=True)
            try:
                results[label], _ = run_once(label, extra, opts.timeout)
            finally:
                stop_load(load)
    tests = sorted({t for r in results.values() for t in r})
    width = max(len(t) for t in tests) if tests else 10
    print()
    print(f'{"test":<{width}}  ' + ' '.join(f'{c:>3}' for c in results))
    for test in tests:
        print(
            f'{test:<{width}}  '
            + ' '.join(f'{results[c].get(test, ("-", ""))[0]:>3}' for c in results)
        )
    failures = [(c, t, m) for c, r in results.items() for t, (o, m) in r.items() if o in 'FE']
    for kind in kinds:
        cols = [c for c in results if c[0] == kind[0].upper()]
        n = sum(1 for c, _, _ in failures if c in cols)
        print(f'{kind}: {n} failures in {len(cols)} runs')
    for c, t, m in failures:
        print(f'  {c} {t}: {m}')
    return 1 if failures else 0


if __name__ == '__main__':
    sys.exit(main())
