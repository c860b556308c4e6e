"""Joint-target series for the simulator: from gaits (via fish_cpg) or from a CSV file.

A series is (times, table): ``times`` (T,) in s, increasing; ``table`` (T, n_joints) joint
angles in rad in wire order (joint_1 .. joint_n, head to tail). The simulator interpolates
linearly between samples and holds the end values beyond them.
"""

import csv

import numpy as np

from fish_cpg.generator import GaitGenerator
from fish_dynamics_sim.errors import TargetError
from fish_msgs_py import contract, tables
from fish_msgs_py.gait import Gait

#: Default rate at which offline runs sample the joint targets, Hz.
DEFAULT_TARGET_RATE_HZ = 100.0


def gait_targets(
    schedule,
    duration,
    rate_hz=DEFAULT_TARGET_RATE_HZ,
    link_lengths=contract.DRIVEN_LINK_LENGTHS_M,
    settled=False,
):
    """Joint targets of a gait schedule, sampled at ``rate_hz`` from t = 0 to ``duration``.

    Args:
        schedule: a :class:`Gait`, or a list of (start time in s, Gait), the first at 0.
            Each gait is applied as a command at its time: the oscillator state carries over.
        duration: s.
        rate_hz: samples per second.
        link_lengths: lengths of the links behind the head (one joint each), m.
        settled: start with b = B, m = M (the steady gait) rather than from rest.

    Returns:
        (times, table) in wire order.
    """
    if isinstance(schedule, Gait):
        schedule = [(0.0, schedule)]
    schedule = sorted(schedule, key=lambda item: item[0])
    if not schedule or schedule[0][0] != 0.0:
        raise TargetError('a gait schedule starts at t = 0 s')
    if not (duration > 0 and rate_hz > 0):
        raise TargetError(f'duration and rate must be > 0, received {duration}, {rate_hz}')
    n = int(np.ceil(duration * rate_hz)) + 1
    times = np.arange(n) / rate_hz
    gen = GaitGenerator(schedule[0][1], link_lengths, settled=settled)
    table = np.zeros((n, gen.n_joints))
    bounds = [t for t, _ in schedule[1:]] + [np.inf]
    t_now = 0.0
    for (start, gait), end in zip(schedule, bounds, strict=True):
        if start != t_now:
            gen.advance(start - t_now)
            t_now = start
        gen.set_gait(gait)
        idx = np.nonzero((times >= start) & (times < end))[0]
        if idx.size:
            since = times[idx] - start
            b, m, phi = gen.oscillator.sample(since)
            table[idx] = gen.joint_targets(b, m, phi, elapsed=gen.transition_elapsed + since)
    return times, table


def read_csv(path):
    """Read a joint-target CSV: a header ``t,joint_1,...,joint_n`` (or ``time``), rows in s
    and rad. Raises :class:`TargetError` naming the line of the first bad row."""
    try:
        with open(path, newline='') as fh:
            rows = list(csv.reader(fh))
    except OSError as exc:
        raise TargetError(f'cannot read joint targets {path}: {exc.strerror}') from None
    if not rows:
        raise TargetError(f'{path} is empty; expected a header t,joint_1,...')
    header = [h.strip() for h in rows[0]]
    if header[0] not in ('t', 'time', 'time_s') or len(header) < 2:
        raise TargetError(
            f'{path}: the header must be t,joint_1,...,joint_n; found {",".join(header)}'
        )
    expected = contract.joint_names(len(header) - 1)
    if header[1:] != expected:
        raise TargetError(
            f'{path}: joint columns must be {",".join(expected)} (head to tail); '
            f'found {",".join(header[1:])}'
        )
    data = []
    for line, row in enumerate(rows[1:], start=2):
        if not row or all(not cell.strip() for cell in row):
            continue
        try:
            values = [float(cell) for cell in row]
        except ValueError:
            raise TargetError(f'{path}:{line}: not a number in {row}') from None
        if len(values) != len(header) or not np.all(np.isfinite(values)):
            raise TargetError(f'{path}:{line}: expected {len(header)} finite numbers, got {row}')
        data.append(values)
    if not data:
        raise TargetError(f'{path} has a header but no rows')
    data = np.array(data)
    if np.any(np.diff(data[:, 0]) <= 0):
        line = int(np.argmax(np.diff(data[:, 0]) <= 0)) + 3
        raise TargetError(f'{path}:{line}: times must increase')
    return data[:, 0], data[:, 1:]


def write_csv(path, times, table):
    """Write a joint-target CSV readable by :func:`read_csv`."""
    tables.write_csv(
        path,
        ['t', *contract.joint_names(table.shape[1])],
        ([f'{t:.6f}', *(f'{v:.9g}' for v in row)] for t, row in zip(times, table, strict=True)),
        lineterminator='\r\n',
    )
