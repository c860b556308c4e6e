"""`fish optimize`: gait fields searched with CMA-ES for an objective of the simulated swim.

Each candidate is a gait (the base gait with the varied fields set); a population is one
batched run, one fish per candidate, simulated exactly as `fish simulate` does it (the same
step, target rate, recording and chunks, from the same start), so `fish simulate` of the
best gait reproduces the reported value. A candidate is feasible when its joint targets stay
within the robot's joint angle limits and its joint target rates within the servos' speed
limits (the servo driver's calibration); an infeasible one is not simulated and scores a
penalty that grows with the violation, so the search is led back inside. A candidate that is
simulated but touches a wall (with ``--set walls=1``), goes non-finite or lacks the
objective's metric (a straight swim has no turning radius) is not scored as a swim either:
it is infeasible too, and every infeasible candidate is counted with its reason
(:attr:`OptimizeResult.reasons`).
"""

import math
import time
from collections import Counter
from dataclasses import dataclass, field

import numpy as np

from fish_dynamics_sim.cluster import BatchJob, Runner, kernel_of
from fish_dynamics_sim.cluster import simulate as simulate_batch
from fish_dynamics_sim.errors import OfflineError, OptimizeError
from fish_dynamics_sim.model import build_model
from fish_dynamics_sim.offline import _metrics, parse_range
from fish_dynamics_sim.simulator import DEFAULT_DT, Simulator, run_chunked
from fish_dynamics_sim.targets import DEFAULT_TARGET_RATE_HZ, TargetError, gait_targets
from fish_msgs_py.errors import GaitCommandError
from fish_msgs_py.gait import FIELDS
from fish_msgs_py.metrics import STRAIGHT_HEADING_CHANGE_DEG

#: The gait fields `--vary` may search.
SEARCHABLE = ('M', 'B', 'R', 'k', 'frequency', 'c0', 'c1', 'c2', 'driven_joints')
#: Objectives: name -> (metric, sense): +1 maximise, -1 minimise; the value is read with
#: abs() for ``abs_yaw_rate``.
OBJECTIVES = {
    'speed': ('mean_speed_m_s', +1),
    'abs_yaw_rate': ('mean_yaw_rate_deg_s', +1),
    'turning_radius': ('turning_radius_m', -1),
    'cost_of_transport': ('cost_of_transport', -1),
}
#: Metrics a target objective (NAME=VALUE) may name.
TARGETABLE = (
    'mean_speed_m_s',
    'mean_yaw_rate_deg_s',
    'turning_radius_m',
    'cost_of_transport',
    'strouhal_number',
    'tail_beat_amplitude_m',
)
#: The score of a candidate that went non-finite, or lacks the metric (a straight swim has no
#: radius); an infeasible one scores INFEASIBLE + its violation (rad, rad/s).
INFEASIBLE = 1e6
CMA_SIGMA0 = 0.25  # of each range: a global search within the user's bounds


@dataclass
class Objective:
    """What is optimised: a metric maximised, minimised or brought to a target."""

    text: str
    metric: str
    sense: int = 0  # +1 max, -1 min, 0: target
    target: float = None

    def score(self, metrics):
        """The value CMA-ES minimises (None: the metric is missing)."""
        value = self.value(metrics)
        if value is None:
            return None
        if self.target is not None:
            return abs(value - self.target) / max(abs(self.target), 1e-9)
        return -self.sense * value

    def value(self, metrics):
        if metrics is None:
            return None
        value = metrics.get(self.metric)
        if value is None or not math.isfinite(value):
            return None
        return abs(value) if self.text == 'abs_yaw_rate' else float(value)


def parse_objective(text):
    """The :class:`Objective` of ``--objective``: a name of :data:`OBJECTIVES` (a metric and
    its sense), or ``NAME=VALUE``, a metric of :data:`TARGETABLE` brought to VALUE."""
    name, sep, target = text.partition('=')
    name = name.strip()
    if sep:
        if name not in TARGETABLE:
            raise OptimizeError(
                f'--objective {text!r}: a target names one of {", ".join(TARGETABLE)}'
            )
        try:
            value = float(target)
        except ValueError:
            raise OptimizeError(f'--objective {text!r}: the target must be a number') from None
        if not math.isfinite(value) or (name != 'mean_yaw_rate_deg_s' and value <= 0):
            raise OptimizeError(
                f'--objective {text!r}: the target must be finite'
                + ('' if name == 'mean_yaw_rate_deg_s' else ' and > 0')
            )
        return Objective(text, name, 0, value)
    if name not in OBJECTIVES:
        raise OptimizeError(
            f'unknown objective {text!r}; valid: {", ".join(OBJECTIVES)}, or a '
            f'target NAME=VALUE with NAME one of {", ".join(TARGETABLE)}'
        )
    metric, sense = OBJECTIVES[name]
    return Objective(name, metric, sense)


@dataclass
class Bound:
    name: str
    lo: float
    hi: float

    @property
    def integer(self):
        return FIELDS[self.name].kind is int


def parse_bound(text):
    """The :class:`Bound` of ``--vary NAME=LO:HI``: a gait field of :data:`SEARCHABLE`,
    both ends valid values of it and LO < HI."""
    name, _, rng = text.partition('=')
    name = name.strip()
    if name not in SEARCHABLE:
        raise OptimizeError(
            f'--vary {text!r}: {name!r} cannot be searched; searchable gait '
            f'fields: {", ".join(SEARCHABLE)}'
        )
    lo, hi = parse_range(text, rng, '--vary', 'M=1:6', OptimizeError)
    spec = FIELDS[name]
    try:
        spec.check(int(lo) if spec.kind is int else lo)
        spec.check(int(hi) if spec.kind is int else hi)
    except GaitCommandError as exc:
        raise OptimizeError(f'--vary {text!r}: {exc}') from None
    return Bound(name, lo, hi)


@dataclass
class Limits:
    """The robot's limits per joint (wire order): angle bounds, rad, and speed, rad/s."""

    min_rad: np.ndarray
    max_rad: np.ndarray
    max_speed_rad_s: np.ndarray

    def violation(self, times, table):
        """How far the joint targets go past the limits: the sum over the joints of the
        worst excess in angle (rad) and in rate (rad/s); 0 within them."""
        over = np.maximum(table - self.max_rad, 0.0).max(axis=0) + np.maximum(
            self.min_rad - table, 0.0
        ).max(axis=0)
        rates = np.abs(np.diff(table, axis=0)) / np.diff(times)[:, None]
        fast = np.maximum(rates - self.max_speed_rad_s, 0.0).max(axis=0)
        return float(over.sum() + fast.sum())


@dataclass
class OptimizeResult:
    objective: Objective
    bounds: list
    base_gait: object
    base_value: float
    best_gait: object
    best_value: float
    best_metrics: dict
    # (evaluation, score, value, feasible, why not feasible or '')
    history: list = field(default_factory=list)
    evaluations: int = 0
    infeasible: int = 0
    reasons: dict = field(default_factory=dict)  # why not feasible -> candidates
    failed: int = 0
    wall_time_s: float = 0.0
    message: str = ''
    interrupted: bool = False
    failed_runs: list = field(default_factory=list)  # (gait, why): GaitEvaluator.failed_runs
    base_trajectory: object = None
    best_trajectory: object = None


class GaitEvaluator:
    """Simulates candidate gaits as `fish simulate` does, one batched run per population."""

    def __init__(
        self,
        settings=None,
        robot=None,
        duration=12.0,
        dt=DEFAULT_DT,
        backend='auto',
        limits=None,
        runner=None,
    ):
        if not (math.isfinite(duration) and duration > 0):
            raise OptimizeError(f'--duration must be > 0 s, received {duration}')
        self.model = build_model(settings, robot)
        self.pose = (*robot.tank.centre, 0.0) if robot is not None else (1.5, 1.0, 0.0)
        self.duration, self.dt, self.backend = duration, dt, backend
        self.limits = limits
        self.runner = runner or Runner()
        self.evaluations = self.infeasible = self.failed = 0
        # (gait, why) of every candidate simulated or built in vain: it went non-finite, its
        # metrics could not be measured, or the chain cannot follow it (a candidate outside
        # the joint limits is not simulated and not listed: it is only counted)
        self.failed_runs = []

    def targets(self, gait):
        return gait_targets(
            gait,
            self.duration + 1.0 / DEFAULT_TARGET_RATE_HZ,
            DEFAULT_TARGET_RATE_HZ,
            link_lengths=self.model.body.lengths_m[1:],
        )

    def run(self, gaits, keep=False):
        """(metrics or None, violation, why not feasible or '') of every gait, in order.

        A gait outside the joint limits is not simulated (its violation > 0); one the chain
        cannot follow has the violation :data:`INFEASIBLE`. With ``keep`` the gaits are run
        in this process and ``(rows, trajectory, index)`` is returned: ``index`` lists the
        gaits that were simulated, in the trajectory's fish order.
        """
        out = [None] * len(gaits)
        tables, index, times = [], [], None
        for i, gait in enumerate(gaits):
            try:
                times, table = self.targets(gait)
            except (TargetError, ValueError) as exc:  # a gait the chain cannot follow
                out[i] = (None, INFEASIBLE, str(exc))
                self.failed_runs.append((gait, str(exc)))
                continue
            v = self.limits.violation(times, table) if self.limits is not None else 0.0
            if v > 0:
                out[i] = (None, v, OUTSIDE_LIMITS)
                continue
            tables.append(table)
            index.append(i)
        self.evaluations += len(gaits)
        traj = None
        if index and keep:  # the trajectories are wanted here: one run in this process
            sim = Simulator(
                [self.model] * len(index), dt=self.dt, backend=self.backend, poses=self.pose
            )
            traj = run_chunked(
                sim,
                times,
                np.stack(tables),
                self.duration,
                0.01,
                chunk_s=max(1.0, self.duration / 20),
                table_index=np.arange(len(index)),
                raise_on_error=False,
            )
            rows = candidate_metrics(traj, [gaits[i] for i in index], self.duration)
        elif index:
            tables = np.stack(tables)
            jobs = [
                BatchJob(
                    models=[self.model] * (b - a),
                    poses=self.pose,
                    times=times,
                    tables=tables[a:b],
                    table_index=np.arange(b - a),
                    duration=self.duration,
                    dt=self.dt,
                    backend=self.backend,
                    kernel=kernel_of(len(index)),
                    record_dt=0.01,
                    chunk_s=max(1.0, self.duration / 20),
                    raise_on_error=False,
                    numba_threads=self.runner.numba_threads,
                    reduce=candidate_metrics,
                    reduce_args=([gaits[i] for i in index[a:b]], self.duration),
                )
                for a, b in self.runner.split(len(index))
            ]
            rows = [r for part in self.runner.map(simulate_batch, jobs) for r in part]
        if index:
            for i, (failed, metrics, why) in zip(index, rows, strict=True):
                self.failed += failed
                out[i] = (metrics, 0.0, why)
                if metrics is None and not keep:
                    self.failed_runs.append((gaits[i], why))
        self.infeasible += sum(1 for o in out if o[1] > 0)
        if keep:
            return out, traj, index
        return out


def candidate_metrics(traj, gaits, duration):
    """(went non-finite, metrics or None, why not) of every fish of ``traj`` (a task's part of
    a population)."""
    out = []
    for f, gait in enumerate(gaits):
        if traj.failed[f]:
            out.append((True, None, 'went non-finite'))
            continue
        try:
            metrics = _metrics(traj, f, gait.period, duration, gait)
        except OfflineError as exc:
            out.append((False, None, str(exc)))
            continue
        contact = metrics['metrics_window']['first_wall_contact_s']
        if contact is not None:  # not a free swim: its metrics are not the gait's
            out.append((False, None, f'{TOUCHED_A_WALL} at {contact:.2f} s'))
            continue
        out.append((False, metrics, ''))
    return out


#: The reason of a candidate whose swim touched a wall (followed by `` at T s``).
TOUCHED_A_WALL = 'touched a wall'
#: The reason of a candidate outside the robot's joint limits.
OUTSIDE_LIMITS = 'outside the joint limits'


def missing_reason(objective, metrics):
    """Why a swim's ``metrics`` lack the ``objective``'s metric."""
    if objective.metric != 'turning_radius_m':
        return f'no {objective.metric}'
    if metrics['cycles'] < 2:
        return (
            f'no turning_radius_m: {metrics["cycles"]} whole cycle in the window, a circle '
            'needs 3 samples (swim longer)'
        )
    return (
        f'no turning_radius_m: a straight swim (its heading turned less than '
        f'{STRAIGHT_HEADING_CHANGE_DEG:g} deg)'
    )


def reason_kind(why):
    """The kind of a reason, to count them: ``touched a wall at 3.20 s`` -> ``touched a
    wall``; the others as they are."""
    return TOUCHED_A_WALL if why.startswith(TOUCHED_A_WALL) else why


def optimize(
    base_gait,
    bounds,
    objective,
    settings=None,
    robot=None,
    limits=None,
    duration=12.0,
    max_evaluations=400,
    seed=1,
    dt=DEFAULT_DT,
    backend='auto',
    progress=None,
    popsize=None,
    runner=None,
):
    """CMA-ES over the ``bounds`` (a unit box, integers rounded) from the base gait (one
    field alone: a batched zoom, as CMA-ES needs two); Ctrl-C ends it with the best so far.

    Returns an :class:`OptimizeResult`: the best gait and value (None when no candidate was
    feasible), the base's, every evaluation's history and the reasons of the infeasible.

    ``runner``: a :class:`~fish_dynamics_sim.cluster.Runner` cutting each population into
    tasks over Dask (default: serial, in this process); the search is the same either way.
    """
    import cma

    if not bounds:
        raise OptimizeError('nothing to search: give at least one --vary NAME=LO:HI')
    if len({b.name for b in bounds}) != len(bounds):
        raise OptimizeError('a gait field is named twice in --vary')
    if max_evaluations < 1:
        raise OptimizeError(f'--evaluations must be at least 1, received {max_evaluations}')
    started = time.perf_counter()
    ev = GaitEvaluator(settings, robot, duration, dt, backend, limits, runner)
    lo = np.array([b.lo for b in bounds])
    span = np.array([b.hi - b.lo for b in bounds])

    def gait_of(u):
        changes = {}
        for b, x in zip(bounds, lo + np.clip(u, 0.0, 1.0) * span, strict=True):
            changes[b.name] = int(round(x)) if b.integer else float(x)
        return base_gait.replace(**changes)

    reasons = Counter()  # why each infeasible candidate of the search is one

    def scores(gaits):
        rows = ev.run(gaits)
        out = []
        for metrics, violation, why in rows:
            s = objective.score(metrics)
            if violation > 0:
                s = INFEASIBLE + violation
            elif metrics is None:
                s = INFEASIBLE
            elif s is None:
                s, why = INFEASIBLE, missing_reason(objective, metrics)
            out.append((s, metrics, why if s >= INFEASIBLE else ''))
        return out

    ((base_score, base_metrics, base_why),) = scores([base_gait])
    best = {'score': base_score, 'gait': base_gait, 'metrics': base_metrics}
    history = [(1, base_score, objective.value(base_metrics), base_score < INFEASIBLE, base_why)]
    if base_why:
        reasons[reason_kind(base_why)] += 1
    # start from the base gait where it lies in the box, else the box's centre
    u0 = []
    for b in bounds:
        v = getattr(base_gait, b.name)
        u0.append(min(max((v - b.lo) / (b.hi - b.lo), 0.0), 1.0) if b.lo <= v <= b.hi else 0.5)
    opts = {
        'bounds': [0.0, 1.0],
        'seed': seed,
        'verbose': -9,
        'maxfevals': max_evaluations,
        'tolfun': 1e-9,
        'tolx': 1e-6,
    }
    if popsize:
        opts['popsize'] = popsize
    es = (
        cma.CMAEvolutionStrategy(u0, CMA_SIGMA0, opts)
        if len(bounds) > 1
        else _Zoom(popsize or 8, max_evaluations)
    )
    interrupted, message = False, ''
    try:
        while not es.stop() and ev.evaluations < max_evaluations:
            us = np.array(es.ask())
            gaits = []
            for u in us:
                try:
                    gaits.append(gait_of(u))
                except (GaitCommandError, ValueError):
                    gaits.append(None)
            valid = [g for g in gaits if g is not None]
            scored = iter(scores(valid))
            values = []
            for g in gaits:
                s, metrics, why = (
                    (INFEASIBLE * 2, None, 'not a valid gait') if g is None else next(scored)
                )
                values.append(s)
                if why:
                    reasons[reason_kind(why)] += 1
                history.append((ev.evaluations, s, objective.value(metrics), s < INFEASIBLE, why))
                if s < best['score']:
                    best.update(score=s, gait=g, metrics=metrics)
            es.tell(list(us), values)
            if progress:
                progress(ev.evaluations, objective.value(best['metrics']))
        why = ', '.join(f'{k}={v}' for k, v in es.stop().items())
        message = ('CMA-ES: ' if len(bounds) > 1 else 'batched zoom (one field): ') + (
            why or f'the budget of {max_evaluations} evaluations'
        )
    except KeyboardInterrupt:
        interrupted, message = True, 'interrupted: the best gait so far'
    # what the search saw (the runs below, for the figure, are not counted)
    failed, failed_runs = ev.failed, list(ev.failed_runs)
    # the base and the best once more, for their paths (and the best's value, reproduced)
    (rows, traj, index) = ev.run([base_gait, best['gait']], keep=True)
    trajectories = {i: f for f, i in enumerate(index)}
    return OptimizeResult(
        objective=objective,
        bounds=bounds,
        base_gait=base_gait,
        base_value=objective.value(base_metrics),
        best_gait=best['gait'],
        best_value=objective.value(best['metrics']),
        best_metrics=best['metrics'],
        history=history,
        evaluations=len(history),
        infeasible=sum(reasons.values()),
        reasons=dict(reasons.most_common()),
        failed=failed,
        wall_time_s=time.perf_counter() - started,
        message=message,
        interrupted=interrupted,
        failed_runs=failed_runs,
        base_trajectory=(traj, trajectories.get(0)),
        best_trajectory=(traj, trajectories.get(1)),
    )


class _Zoom:
    """CMA-ES needs two dimensions at least; one field is searched by batched zooming: a
    grid of ``n`` points over the interval, then the interval narrowed to the best point's
    neighbours, and so on (the same ask/tell as CMA-ES)."""

    def __init__(self, n, max_evaluations):
        self.n, self.budget, self.used = max(3, int(n)), max_evaluations, 0
        self.lo, self.hi = 0.0, 1.0
        self.points = None

    def stop(self):
        if self.used >= self.budget:
            return {'maxfevals': self.budget}
        if self.hi - self.lo < 1e-6:
            return {'tolx': 1e-6}
        return {}

    def ask(self):
        self.points = np.linspace(self.lo, self.hi, self.n)
        return [np.array([u]) for u in self.points]

    def tell(self, us, values):
        self.used += len(us)
        i = int(np.argmin(values))
        step = (self.hi - self.lo) / (self.n - 1)
        self.lo, self.hi = max(0.0, self.points[i] - step), min(1.0, self.points[i] + step)
