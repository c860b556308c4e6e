"""`fish fit`: the model's coefficients fitted to measured swims (model identification).

A *case* is one measured swim: what drove the fish (a gait, or a recorded table of joint
targets), where it started, and what was measured of it (any of the swimming metrics of
the suite: ``mean_speed_m_s``, ``mean_yaw_rate_deg_s``, ``turning_radius_m``). A fit
chooses the free parameters (``C_f C_D C_M C_A K_p K_d`` and the servo limits, each within
bounds) that make the simulated metrics of every case match the measured ones, in relative
terms:

    r_ci = sqrt(w_c) (sim_ci - measured_ci) / max(|measured_ci|, floor_i)

(the turning radius as its curvature: r = sqrt(w) (R_measured / R_sim - 1), which is -1
for a simulated fish that swam straight, where the radius itself would jump to infinity)

Every evaluation of the residuals is one batched run of all the cases (one fish each), so
a fit costs about as many simulated seconds as the cases hold times the evaluations. The
parameters are searched in log space (each is a positive scale), so a bound of 0.02:2 is
as easy to search near 0.02 as near 2.

Two methods: weighted least squares (scipy's trust-region reflective ``least_squares``,
with the Jacobian by forward differences, all of its columns in one batched run) and
CMA-ES (the ``cma`` package; one population per batched run). The uncertainty reported for
each parameter comes from the Jacobian at the optimum: cov = s^2 (J^T J)^-1 with s^2 the
residual variance, in log space; a parameter whose 1-sigma range spans more than a factor
of two, or that the data cannot see at all, is *poorly determined*.
"""

import csv
import io
import math
import time
from dataclasses import dataclass, field

import numpy as np
import yaml

from fish_dynamics_sim.cluster import BatchJob, Runner, SimulationFailed, kernel_of
from fish_dynamics_sim.cluster import simulate as simulate_batch
from fish_dynamics_sim.errors import FitError
from fish_dynamics_sim.model import (
    MODEL_PARAMETERS,
    SERVO_PARAMETERS,
    apply_body_settings,
    body_setting,
    build_model,
)
from fish_dynamics_sim.offline import parse_range, wall_contact_time
from fish_dynamics_sim.simulator import DEFAULT_DT, DEFAULT_POSE
from fish_dynamics_sim.targets import DEFAULT_TARGET_RATE_HZ, TargetError, gait_targets
from fish_msgs_py.errors import GaitCommandError, ParameterFileError
from fish_msgs_py.gait import GaitCommand
from fish_msgs_py.metrics import metrics_window, swimming_metrics
from fish_msgs_py.parameter_file import parameter_file_text, read_parameter_file

#: The metrics a case can hold, with the floor of their relative error (a measured speed of
#: 0 m/s is compared on the scale of 1 cm/s, and so on).
METRICS = {'mean_speed_m_s': 0.01, 'mean_yaw_rate_deg_s': 1.0, 'turning_radius_m': 0.05}
#: Parameters that can be fitted: (lowest, highest) they may take, and the default bounds
#: around the start as factors (start / f, start * f).
FITTABLE = {
    'C_f': (1e-4, 10.0),
    'C_D': (1e-3, 100.0),
    'C_M': (1e-3, 100.0),
    'C_A': (1e-3, 100.0),
    'K_p': (1e-2, 1e6),
    'K_d': (1e-5, 1e4),
    # the servo model (off by default: a fit of one starts it within the bounds below)
    'servo_max_speed_rad_s': (1e-2, 1e4),
    'servo_max_torque_N_m': (1e-4, 1e4),
    'servo_deadband_rad': (1e-5, 0.5),
}
#: Per-link body values (``FIELD.LINK``, e.g. ``mass_kg.tail``) and their valid ranges.
BODY_FITTABLE = {'mass_kg': (1e-5, 100.0), 'height_m': (1e-4, 1.0), 'width_m': (1e-4, 1.0)}
DEFAULT_BOUND_FACTOR = 10.0
#: Default bounds of a parameter whose start is 0 (C_A is 0 in the paper's model: no
#: bounds around 0 in log space).
ZERO_START_BOUNDS = {
    'C_f': (1e-3, 1.0),
    'C_D': (1e-2, 10.0),
    'C_M': (1e-2, 10.0),
    'C_A': (1e-2, 10.0),
    'K_p': (1.0, 1e4),
    'K_d': (1e-3, 10.0),
    'servo_max_speed_rad_s': (1.0, 100.0),
    'servo_max_torque_N_m': (0.01, 10.0),
    'servo_deadband_rad': (1e-4, 0.1),
}
#: The relative residual given to each metric of a case the simulator could not finish
#: (it went non-finite).
INFEASIBLE = 10.0
#: Columns of a metrics table besides the metrics.
TABLE_COLUMNS = ('gait', 'frequency', 'weight', 'duration_s', 'label')
DEFAULT_DURATION_S = 20.0
#: A 1-sigma range wider than a factor of this is "poorly determined".
POORLY_DETERMINED_FACTOR = 2.0
#: CMA-ES's first step, as a fraction of each parameter's log range (a local search from
#: the start: far from it the relative errors saturate into plateaus that mislead it).
CMA_SIGMA0 = 0.1


@dataclass
class Case:
    """One measured swim.

    Attributes:
        label: shown in the outputs (the file and line it came from).
        measured: metric -> measured value (a subset of :data:`METRICS`).
        gait: the :class:`~fish_msgs_py.gait.Gait` it swam (or None with ``targets``).
        targets: (times s from 0, (K, n) joint angles) that drove it, instead of a gait.
        duration: s simulated; the metrics are taken over its last half (up to ``end_s``).
        period: the swimming period, s (whole cycles of it are measured).
        pose: the start pose of ``fish_head`` (x, y, yaw).
        weight: the case's weight in the sum of squares.
    """

    label: str
    measured: dict
    gait: object = None
    targets: tuple = None
    duration: float = DEFAULT_DURATION_S
    period: float = 1.0
    pose: tuple = DEFAULT_POSE
    weight: float = 1.0
    #: where the measured window ended, s from the start (None: at ``duration``): a measured
    #: swim that touched a wall is measured, and simulated, over the cycles before it
    end_s: float = None


@dataclass
class Parameter:
    """A free parameter: its start and bounds (searched as log values)."""

    name: str
    start: float
    lo: float
    hi: float

    @property
    def z_bounds(self):
        return math.log(self.lo), math.log(self.hi)


@dataclass
class FitResult:
    parameters: list
    start: np.ndarray
    fitted: np.ndarray
    sigma_log: np.ndarray
    correlation: np.ndarray
    before: list
    after: list
    rms_before: float
    rms_after: float
    evaluations: int
    fish_simulated: int
    wall_time_s: float
    method: str
    interrupted: bool = False
    infeasible: list = field(default_factory=list)
    message: str = ''
    infeasible_runs: list = field(default_factory=list)
    #: case label -> why it is not scored at the fitted values (the labels of ``infeasible``)
    infeasible_reasons: dict = field(default_factory=dict)

    def as_dict(self, cases):
        params = []
        for i, p in enumerate(self.parameters):
            s = float(self.sigma_log[i])
            if s > 20.0:  # a factor of 5e8: the data do not see it at all
                s = math.inf
            value = float(self.fitted[i])
            poorly = not math.isfinite(s) or s > math.log(POORLY_DETERMINED_FACTOR)
            params.append(
                {
                    'name': p.name,
                    'lower': p.lo,
                    'upper': p.hi,
                    'start': float(self.start[i]),
                    'fitted': value,
                    # linearised 1-sigma, and the range exp(+-sigma) it stands for in log space
                    'uncertainty': value * s if math.isfinite(s) else None,
                    'relative_uncertainty': s if math.isfinite(s) else None,
                    'range_1sigma': (
                        [value * math.exp(-s), value * math.exp(s)] if math.isfinite(s) else None
                    ),
                    'poorly_determined': poorly,
                    'at_bound': bool(
                        math.isclose(value, p.lo, rel_tol=1e-3)
                        or math.isclose(value, p.hi, rel_tol=1e-3)
                    ),
                }
            )
        names = [p.name for p in self.parameters]
        corr = [
            [None if not math.isfinite(v) else round(float(v), 4) for v in row]
            for row in self.correlation
        ]
        measurements = []
        for c, b, a in zip(cases, self.before, self.after, strict=True):
            measurements.append(
                {
                    'label': c.label,
                    'weight': c.weight,
                    'measured': c.measured,
                    'simulated_before': {k: b.get(k) for k in c.measured},
                    'simulated_after': {k: a.get(k) for k in c.measured},
                }
            )
        return {
            'method': self.method,
            'parameters': params,
            'correlation': {'names': names, 'matrix': corr},
            'rms_relative_error_before': self.rms_before,
            'rms_relative_error_after': self.rms_after,
            'evaluations': self.evaluations,
            'fish_simulated': self.fish_simulated,
            'wall_time_s': self.wall_time_s,
            'interrupted': self.interrupted,
            'infeasible': self.infeasible,
            'infeasible_reasons': self.infeasible_reasons,
            'message': self.message,
            # every (parameters, case) that went non-finite during the search (a penalty of
            # INFEASIBLE per measured value; the search went on)
            'infeasible_runs': {
                'count': len(self.infeasible_runs),
                'first': [
                    {'parameters': p, 'case': c, 'reason': why}
                    for p, c, why in self.infeasible_runs[:20]
                ],
            },
            'measurements': measurements,
        }


# --- measurements --------------------------------------------------------------------------


def _gait(text, where):
    try:
        return GaitCommand.parse(text).resolve()
    except (GaitCommandError, ValueError) as exc:
        raise FitError(f'{where}: bad gait {text!r}: {exc}') from None


def _number(text, where, name, positive=False):
    try:
        value = float(text)
    except (TypeError, ValueError):
        raise FitError(f'{where}: {name} must be a number, received {text!r}') from None
    if not math.isfinite(value) or (positive and value <= 0):
        raise FitError(
            f'{where}: {name} must be {"> 0" if positive else "finite"}, received {text!r}'
        )
    return value


def read_metrics_table(path, text=None):
    """Cases from a CSV of measured metrics: the columns ``gait`` (a preset name or a YAML
    mapping, quoted), ``frequency`` (Hz), any of :data:`METRICS`, and optionally
    ``weight`` (default 1), ``duration_s`` (default 20) and ``label``. An empty cell is a
    metric not measured."""
    name = str(path)
    if text is None:
        try:
            with open(path, newline='') as f:
                text = f.read()
        except OSError as exc:
            raise FitError(f'{name}: {exc.strerror}') from None
    reader = csv.DictReader(io.StringIO(text))
    header = reader.fieldnames or []
    if not header:
        raise FitError(
            f'{name}: empty; the first line names the columns: gait, frequency, '
            f'and any of {", ".join(METRICS)}'
        )
    unknown = [c for c in header if c not in METRICS and c not in TABLE_COLUMNS]
    if unknown:
        raise FitError(
            f'{name}, line 1: unknown column(s) {unknown}; valid: '
            f'{", ".join(TABLE_COLUMNS + tuple(METRICS))}'
        )
    for needed in ('gait', 'frequency'):
        if needed not in header:
            raise FitError(f'{name}, line 1: no {needed!r} column')
    if not any(m in header for m in METRICS):
        raise FitError(f'{name}, line 1: no metric column; give any of {", ".join(METRICS)}')
    cases = []
    for row in reader:
        line = reader.line_num
        where = f'{name}, line {line}'
        if None in row or any(v is None for v in row.values()):
            raise FitError(
                f'{where}: {len(header)} columns expected (quote a YAML gait that holds commas)'
            )
        freq = _number(row['frequency'], where, 'frequency', positive=True)
        gait = _gait(row['gait'], where).replace(frequency=freq)
        measured = {}
        for m in METRICS:
            cell = (row.get(m) or '').strip()
            if cell:
                measured[m] = _number(
                    cell, f'{where}, column {m}', m, positive=m == 'turning_radius_m'
                )
        if not measured:
            raise FitError(f'{where}: no metric measured')
        weight = _number(row.get('weight') or 1.0, where, 'weight', positive=True)
        duration = _number(
            row.get('duration_s') or DEFAULT_DURATION_S, where, 'duration_s', positive=True
        )
        if duration < 4.0 * gait.period:
            raise FitError(
                f'{where}: duration_s {duration:g} s is under four periods '
                f'({gait.period:g} s each): the last half would hold no cycle'
            )
        label = (row.get('label') or '').strip() or f'{path}:{line}'
        cases.append(
            Case(label, measured, gait=gait, duration=duration, period=gait.period, weight=weight)
        )
    if not cases:
        raise FitError(f'{name}: no measurements below the header')
    return cases


def run_metrics(t, x, y, yaw, period, duration, contact_s=None, end=None):
    """The metrics of a head track over the whole cycles of the last half of ``duration``
    (as the fit compares them: measured and simulated the same way), those that end by
    ``end`` (s, from t[0]) and by the first wall contact at ``contact_s`` (s).

    Returns:
        {metric: value} of :data:`METRICS`, and ``metrics_window`` (see
        fish_msgs_py.metrics.metrics_window). A window without a whole cycle raises
        :class:`FitError` with the reason.
    """
    t = np.asarray(t, float)
    limit = t[0] + (duration if end is None else min(end, duration))
    keep = t <= limit + 1e-9
    t, x, y = t[keep], np.asarray(x, float)[keep], np.asarray(y, float)[keep]
    heading = np.unwrap(np.asarray(yaw, float)[keep])
    start = t[0] + duration / 2
    window = metrics_window(
        t, period, start=start, contact_s=contact_s, default=f'the last half of {duration:g} s'
    )
    if window.empty:
        if window.first_wall_contact_s is not None:
            raise FitError(window.reason)
        raise FitError(
            f'the analysed window holds no whole cycle of {period:g} s: run longer '
            f'(duration {duration:g} s, period {period:g} s)'
        )
    m = swimming_metrics(t, np.column_stack([x, y]), heading, period, window.start_s, window.end_s)
    return {**{k: m[k] for k in METRICS}, 'metrics_window': window.as_dict()}


# --- parameters ----------------------------------------------------------------------------


def parse_free(text, base_model, robot=None):
    """``NAME`` or ``NAME=LO:HI`` -> :class:`Parameter` (start from ``base_model``).

    ``NAME`` is one of :data:`FITTABLE`, or a per-link body value ``FIELD.LINK`` (FIELD one
    of :data:`BODY_FITTABLE`, LINK a link of ``robot``, default the prototype: e.g.
    ``mass_kg.tail``).
    """
    name, sep, bounds = text.partition('=')
    name = name.strip()
    body = body_setting(name)
    if body is None and name not in FITTABLE:
        raise FitError(
            f'--free {text!r}: {name!r} cannot be fitted; fittable: '
            f'{", ".join(FITTABLE)}, and per link '
            f'{", ".join(f + ".LINK" for f in BODY_FITTABLE)} (e.g. mass_kg.tail)'
        )
    if body is None:
        start = model_value(base_model, name)
        valid_lo, valid_hi = FITTABLE[name]
    else:
        start = _link_value(base_model, robot, text, *body)
        valid_lo, valid_hi = BODY_FITTABLE[body[0]]
    if sep:
        lo, hi = parse_range(text, bounds, '--free', 'C_D=0.05:2', FitError)
        if lo < valid_lo or hi > valid_hi:
            raise FitError(f'--free {text!r}: {name} must stay within {valid_lo:g}:{valid_hi:g}')
    elif start <= 0:
        lo, hi = ZERO_START_BOUNDS[name]
    else:
        lo = max(valid_lo, start / DEFAULT_BOUND_FACTOR)
        hi = min(valid_hi, start * DEFAULT_BOUND_FACTOR)
    if not lo <= start <= hi:
        start = math.sqrt(lo * hi)  # the model's value is outside: start mid-range
    return Parameter(name, float(start), float(lo), float(hi))


def _link_value(model, robot, text, field, link):
    """The ``field`` of link ``link`` in ``model`` (its links named as ``robot``'s)."""
    from fish_msgs_py.robot import PROTOTYPE

    names = [item.name for item in (robot or PROTOTYPE).links]
    if link not in names or len(names) != model.body.n_links:
        raise FitError(
            f'--free {text!r}: the robot has no link {link!r}; its links: {", ".join(names)}'
        )
    arrays = {
        'mass_kg': model.body.masses_kg,
        'height_m': model.body.height_m,
        'width_m': model.body.width_m,
    }
    return float(arrays[field][names.index(link)])


def model_value(model, name):
    """The value of the fittable parameter ``name`` in ``model`` (K_p, K_d and the servos'
    limits: the mean over the joints, a limit that is off as 0)."""
    if name in ('K_p', 'K_d'):
        return float(np.mean(getattr(model, name)))
    if name in SERVO_PARAMETERS:
        value = float(np.mean(getattr(model.servos, SERVO_PARAMETERS[name])))
        return value if math.isfinite(value) else 0.0  # inf is off, as 0 is
    return float(getattr(model.fluid, name))


# --- evaluation ----------------------------------------------------------------------------


class Evaluator:
    """The cases as one batch: ``metrics(values)`` simulates every case for each parameter
    set in ``values`` (S, P) in one batched run and returns S lists, one entry a case: its
    metrics (a dict), or None for a run not scored as a swim (its reason is kept in
    :attr:`infeasible`)."""

    def __init__(
        self, cases, names, settings=None, robot=None, dt=DEFAULT_DT, backend='auto', runner=None
    ):
        if not cases:
            raise FitError('no measurements to fit')
        self.cases, self.names = list(cases), list(names)
        self.settings, self.robot = dict(settings or {}), robot
        # open water unless asked: a wall contact makes the metrics jump with the parameters
        # (and a measured swim that touched a wall is not one to fit on)
        self.settings.setdefault('walls', 0.0)
        self.dt, self.backend = dt, backend
        # the batches of an evaluation spread over Dask (default: in this process)
        self.runner = runner or Runner()
        self._tables = None
        base = build_model(self.settings, robot)
        self.duration = max(c.duration for c in self.cases)
        any_table = any(c.targets is not None for c in self.cases)
        rate = 2 * DEFAULT_TARGET_RATE_HZ if any_table else DEFAULT_TARGET_RATE_HZ
        n = int(math.ceil((self.duration + 0.1) * rate)) + 1
        self.times = np.arange(n) / rate
        tables = []
        for c in self.cases:
            if c.targets is not None:
                t, table = c.targets
                if table.shape[1] != base.n_joints:
                    raise FitError(
                        f'{c.label}: {table.shape[1]} joints recorded; the fish '
                        f'has {base.n_joints}'
                    )
                tables.append(
                    np.column_stack(
                        [np.interp(self.times, t, table[:, j]) for j in range(table.shape[1])]
                    )
                )
            else:
                try:
                    gt, table = gait_targets(
                        c.gait,
                        self.times[-1],
                        DEFAULT_TARGET_RATE_HZ,
                        link_lengths=base.body.lengths_m[1:],
                    )
                except (TargetError, ValueError) as exc:
                    raise FitError(f'{c.label}: {exc}') from None
                tables.append(
                    np.column_stack(
                        [np.interp(self.times, gt, table[:, j]) for j in range(table.shape[1])]
                    )
                )
        self.tables = np.stack(tables)
        self.poses = [c.pose for c in self.cases]
        self.evaluations = 0
        self.fish_simulated = 0
        # ({name: value}, case label, why) of every run not scored as a swim: it went
        # non-finite, touched a wall or had no whole cycle to measure
        self.infeasible = []

    def models(self, values):
        out = []
        for row in values:
            settings = {**self.settings, **dict(zip(self.names, map(float, row), strict=True))}
            out.append(build_model(settings, self.robot))
        return out

    def metrics(self, values):
        values = np.atleast_2d(np.asarray(values, float))
        per_set = self.models(values)
        models = [m for m in per_set for _ in self.cases]
        poses = np.array([p for _ in per_set for p in self.poses], float)
        index = np.tile(np.arange(len(self.cases)), len(per_set))
        windows = [(c.period, c.duration, c.end_s) for _ in per_set for c in self.cases]
        if self._tables is None:
            self._tables = self.runner.share(self.tables)
        jobs = [
            BatchJob(
                models=models[a:b],
                poses=poses[a:b],
                times=self.times,
                tables=self._tables,
                table_index=index[a:b],
                duration=self.duration,
                dt=self.dt,
                backend=self.backend,
                kernel=kernel_of(len(models)),
                record_dt=0.02,
                chunk_s=None,
                raise_on_error=False,
                catch_simulation_error=True,
                numba_threads=self.runner.numba_threads,
                reduce=case_metrics,
                reduce_args=(windows[a:b],),
            )
            for a, b in self.runner.split(len(models))
        ]
        parts = self.runner.map(simulate_batch, jobs)
        if any(isinstance(p, SimulationFailed) for p in parts):  # as the whole batch would
            flat = ['went non-finite'] * len(models)
        else:
            flat = [m for part in parts for m in part]
        reasons = [m if isinstance(m, str) else None for m in flat]
        flat = [None if isinstance(m, str) else m for m in flat]
        self.evaluations += len(per_set)
        self.fish_simulated += len(models)
        results = [
            flat[k * len(self.cases) : (k + 1) * len(self.cases)] for k in range(len(per_set))
        ]
        for k in range(len(per_set)):
            for c, case in enumerate(self.cases):
                if results[k][c] is None:
                    self.infeasible.append(
                        (
                            dict(zip(self.names, map(float, values[k]), strict=True)),
                            case.label,
                            reasons[k * len(self.cases) + c],
                        )
                    )
        return results


def case_metrics(traj, windows):
    """The metrics of every fish of ``traj`` (a task's part of an evaluation), or why there
    are none (a str: it went non-finite, touched a wall, or its window held no whole cycle:
    the swim is not scored); ``windows``: (period, duration, end) of each fish's case."""
    out = []
    for f, (period, duration, end) in enumerate(windows):
        head = traj.head_pose()[f]
        if traj.failed[f] or not np.all(np.isfinite(head)):
            out.append('went non-finite')
            continue
        contact = wall_contact_time(traj, f)
        if contact is not None and (end is None or contact < end):
            # not a free swim over the window compared: not one to compare with a measured one
            # (a contact after the end of a measured swim's window, which stopped at its own
            # contact, is outside what is compared)
            out.append(f'touched a wall at {contact:.2f} s')
            continue
        try:
            out.append(
                run_metrics(traj.t, head[:, 0], head[:, 1], head[:, 2], period, duration, end=end)
            )
        except FitError as exc:
            out.append(str(exc))
    return out


def residuals(cases, results):
    """The relative residual vector of one parameter set's ``results`` (see the module)."""
    out = []
    for case, got in zip(cases, results, strict=True):
        w = math.sqrt(case.weight)
        for name, measured in case.measured.items():
            if got is None:
                out.append(w * INFEASIBLE)
                continue
            value = got[name]
            if name == 'turning_radius_m':
                # compared as curvature 1/R: continuous through a straight swim (0), where a
                # radius jumps to infinity
                curvature = 0.0 if value is None else 1.0 / value
                out.append(w * (curvature * measured - 1.0))
                continue
            out.append(w * (value - measured) / max(abs(measured), METRICS[name]))
    return np.array(out)


def rms(r, cases):
    """The root mean square of the residuals ``r``, each case weighted as in the cost."""
    total = sum(c.weight * len(c.measured) for c in cases)
    return float(math.sqrt(float(np.sum(r * r)) / total))


class _Tracker:
    """Keeps the best parameter set seen (what Ctrl-C leaves) and reports progress."""

    def __init__(self, cases, progress):
        self.cases, self.progress = cases, progress
        self.best_z, self.best_cost, self.best_results = None, math.inf, None

    def see(self, z, results):
        r = residuals(self.cases, results)
        cost = float(np.sum(r * r))
        if cost < self.best_cost:
            self.best_z, self.best_cost, self.best_results = np.array(z), cost, results
        return r, cost


def fit(
    cases,
    free,
    settings=None,
    robot=None,
    method='lsq',
    max_evaluations=200,
    dt=DEFAULT_DT,
    backend='auto',
    progress=None,
    seed=1,
    diff_step=0.01,
    runner=None,
):
    """Fit the ``free`` :class:`Parameter` list to the ``cases``.

    Args:
        method: ``lsq`` (scipy least_squares, trust-region reflective) or ``cmaes``.
        max_evaluations: parameter sets simulated at most (each a batched run of the cases).
        progress: callable(evaluations, rms relative error of the best so far) or None.
        diff_step: the forward-difference step of the Jacobian, in log parameter.
        runner: a :class:`~fish_dynamics_sim.cluster.Runner`: every evaluation's batch (the
            cases of one or of several parameter sets, as the Jacobian's columns or a CMA-ES
            population) cut into tasks over Dask; the result is the same (default: serial).

    Returns:
        :class:`FitResult`. Ctrl-C during the search ends it with the best so far.
    """
    if not free:
        raise FitError('nothing to fit: give at least one --free NAME')
    if method not in ('lsq', 'cmaes'):
        raise FitError(f'unknown method {method!r}; valid: lsq, cmaes')
    if max_evaluations < 1:
        raise FitError(f'--evaluations must be at least 1, received {max_evaluations}')
    started = time.perf_counter()
    names = [p.name for p in free]
    ev = Evaluator(cases, names, settings, robot, dt, backend, runner)
    z0 = np.log([p.start for p in free])
    lo = np.array([p.z_bounds[0] for p in free])
    hi = np.array([p.z_bounds[1] for p in free])
    tracker = _Tracker(cases, progress)
    total = sum(c.weight * len(c.measured) for c in cases)

    def evaluate(zs):
        results = ev.metrics(np.exp(np.atleast_2d(zs)))
        out = [tracker.see(z, res) for z, res in zip(np.atleast_2d(zs), results, strict=True)]
        if progress:
            progress(ev.evaluations, math.sqrt(tracker.best_cost / total))
        return out

    ((r0, _),) = evaluate(z0[None, :])
    before = tracker.best_results
    interrupted, message = False, ''
    try:
        if method == 'lsq':
            message = _least_squares(evaluate, z0, lo, hi, max_evaluations, diff_step, ev)
        else:
            message = _cmaes(evaluate, z0, lo, hi, max_evaluations, seed, ev)
    except KeyboardInterrupt:
        interrupted, message = True, 'interrupted: the best parameters so far'
    z_best = tracker.best_z
    # the Jacobian at the optimum (one batched run), for the uncertainty
    sigma, corr, after = _uncertainty(evaluate, z_best, lo, hi, diff_step, tracker)
    r_after = residuals(cases, after)
    infeasible = [c.label for c, res in zip(cases, after, strict=True) if res is None]
    last_reason = {label: why for _, label, why in ev.infeasible}  # the latest run's
    return FitResult(
        parameters=free,
        start=np.exp(z0),
        fitted=np.exp(z_best),
        sigma_log=sigma,
        correlation=corr,
        before=[res or {} for res in before],
        after=[res or {} for res in after],
        rms_before=rms(r0, cases),
        rms_after=rms(r_after, cases),
        evaluations=ev.evaluations,
        fish_simulated=ev.fish_simulated,
        wall_time_s=time.perf_counter() - started,
        method=method,
        interrupted=interrupted,
        infeasible=infeasible,
        message=message,
        infeasible_runs=list(ev.infeasible),
        infeasible_reasons={label: last_reason.get(label) for label in infeasible},
    )


def _jacobian(evaluate, z, r, lo, hi, h):
    """Forward differences, every column in one batched run; a step that would leave the
    bounds is taken backwards."""
    steps = np.where(z + h <= hi, h, -h)
    zs = z[None, :] + np.diag(steps)
    rows = evaluate(zs)
    return np.column_stack([(ri - r) / s for (ri, _), s in zip(rows, steps, strict=True)])


def _least_squares(evaluate, z0, lo, hi, max_evaluations, h, ev):
    from scipy.optimize import least_squares

    cache = {}

    def fun(z):
        if ev.evaluations >= max_evaluations:
            raise _Budget
        ((r, _),) = evaluate(z[None, :])
        cache[z.tobytes()] = r
        return r

    def jac(z):
        if ev.evaluations + len(z) > max_evaluations:
            raise _Budget
        r = cache.get(z.tobytes())
        if r is None:
            r = fun(z)
        return _jacobian(evaluate, z, r, lo, hi, h)

    z_start = np.clip(z0, lo, hi)
    try:
        out = least_squares(
            fun,
            z_start,
            jac=jac,
            bounds=(lo, hi),
            method='trf',
            x_scale=1.0,
            xtol=1e-4,
            ftol=1e-6,
            gtol=1e-8,
        )
        return f'least squares: {out.message}'
    except _Budget:
        return f'least squares: stopped at the budget of {max_evaluations} evaluations'


def _cmaes(evaluate, z0, lo, hi, max_evaluations, seed, ev):
    import cma

    # search the unit box (each parameter's log range mapped onto 0..1)
    span = hi - lo
    u0 = (np.clip(z0, lo, hi) - lo) / span
    es = cma.CMAEvolutionStrategy(
        u0,
        CMA_SIGMA0,
        {
            'bounds': [0.0, 1.0],
            'seed': seed,
            'verbose': -9,
            'maxfevals': max_evaluations,
            'tolfun': 1e-8,
            'tolx': 1e-5,
        },
    )
    while not es.stop():
        us = np.array(es.ask())
        costs = [cost for _, cost in evaluate(lo + us * span)]
        es.tell(list(us), costs)
        if ev.evaluations >= max_evaluations:
            break
    return f'CMA-ES: {", ".join(f"{k}={v}" for k, v in es.stop().items()) or "budget"}'


class _Budget(Exception):
    pass


def _uncertainty(evaluate, z, lo, hi, h, tracker):
    ((r, _),) = evaluate(z[None, :])
    after = tracker.best_results if np.array_equal(tracker.best_z, z) else None
    J = _jacobian(evaluate, z, r, lo, hi, h)
    m, p = J.shape
    dof = max(m - p, 1)
    s2 = float(r @ r) / dof
    n = p
    sigma = np.full(n, math.inf)
    corr = np.full((n, n), math.nan)
    # columns the data cannot see stay infinite; the rest from the pseudo-inverse
    seen = np.linalg.norm(J, axis=0) > 1e-9 * max(1.0, float(np.abs(J).max(initial=0.0)))
    if seen.any():
        Js = J[:, seen]
        u, sv, vt = np.linalg.svd(Js, full_matrices=False)
        ok = sv > sv[0] * 1e-8
        inv = (vt[ok].T / sv[ok] ** 2) @ vt[ok]
        cov = s2 * inv
        idx = np.flatnonzero(seen)
        d = np.sqrt(np.maximum(np.diag(cov), 0.0))
        # a direction the singular values dropped makes its parameters unseen too
        if not ok.all():
            weak = np.abs(vt[~ok]).max(axis=0) > 1e-3
            d = np.where(weak, math.inf, d)
        sigma[idx] = d
        with np.errstate(invalid='ignore', divide='ignore'):
            c = cov / np.outer(d, d)
        corr[np.ix_(idx, idx)] = c
    if after is None:
        after = tracker.best_results
    return sigma, corr, after


# --- outputs -------------------------------------------------------------------------------


def model_yaml(result, settings=None):
    """The fitted model as a ROS parameter file for fish-sim (also ``fish simulate --model``):
    the fixed ``--set`` values and the fitted ones."""
    # typed as fish-sim declares them (walls is a bool there)
    params = {
        k: (bool(v) if k == 'walls' else float(v))
        for k, v in (settings or {}).items()
        if not body_setting(k)
    }
    for p, v in zip(result.parameters, result.fitted, strict=True):
        if not body_setting(p.name):  # per-link values go to the robot file (robot_yaml)
            params[p.name] = float(v)
    return parameter_file_text(params)


def body_values(result, settings=None):
    """{FIELD.LINK: value} of the fixed and fitted per-link body values (empty: none)."""
    out = {k: float(v) for k, v in (settings or {}).items() if body_setting(k)}
    out.update(
        {
            p.name: float(v)
            for p, v in zip(result.parameters, result.fitted, strict=True)
            if body_setting(p.name)
        }
    )
    return out


def robot_yaml(robot, values):
    """A robot file: ``robot`` with the per-link ``values`` ({FIELD.LINK: value}) in place
    of its own (``--robot FILE`` of every node and tool takes it)."""
    fitted = apply_body_settings(values, robot)
    data = {
        'name': f'{fitted.name}_fitted',
        'links': [
            {
                'name': link.name,
                'length_m': link.length_m,
                'mass_kg': link.mass_kg,
                'height_m': link.height_m,
                'width_m': link.width_m,
            }
            for link in fitted.links
        ],
        'joints': list(fitted.joints),
        'markers': {'distance_m': fitted.markers.distance_m, 'radius_m': fitted.markers.radius_m},
        'tank': {'length_m': fitted.tank.length_m, 'width_m': fitted.tank.width_m},
    }
    if fitted.body_markers.points:
        data['body_markers'] = {
            'radius_m': fitted.body_markers.radius_m,
            'points': list(fitted.body_markers.points),
        }
    return yaml.safe_dump(data, sort_keys=False, default_flow_style=None)


def read_model_file(path):
    """{name: value} of the model parameters (:data:`MODEL_PARAMETERS`) in a ROS parameter
    file (as model.yaml), every node section's; other parameters are left out.

    Raises:
        FitError: the file cannot be read, is not a parameter file, a model parameter is not
            a finite number, or it holds parameters but no model parameter.
    """
    try:
        sections = read_parameter_file(path)
    except ParameterFileError as exc:
        raise FitError(str(exc)) from None
    out, seen = {}, 0
    for params in sections.values():
        seen += len(params)
        for k, v in params.items():
            if k in MODEL_PARAMETERS:
                if isinstance(v, bool):
                    v = float(v)
                if not isinstance(v, (int, float)) or not math.isfinite(v):
                    raise FitError(f'{path}: {k} must be a finite number, received {v!r}')
                out[k] = float(v)
    if seen and not out:  # (empty: a fit of link values only, which are in robot.yaml)
        raise FitError(f'{path}: no model parameter in it (known: {", ".join(MODEL_PARAMETERS)})')
    return out
