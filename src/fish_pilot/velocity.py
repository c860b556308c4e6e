"""Velocity commands: the velocity map, its inversion, the PI on the measured velocity.

A fish's forward speed and yaw rate come out of its gait. :class:`VelocityMap` holds what a
sweep on the model measured (``fish velocity-map``): on a grid of tail-beat frequency f and
offset B (the other gait fields fixed: the cruising gait), the steady forward speed v and yaw
rate w of each gait. Inverting it gives the gait of a wanted (v, w): scipy's
``LinearNDInterpolator`` over the measured points (in coordinates scaled by each range).

The *reachable set* is the image of the grid: the polygon the grid's edge maps to, plus rest
(the stationary gait, v = w = 0). A wanted (v, w) outside it is brought to its nearest point
(in the same scaled coordinates), which :meth:`VelocityMap.nearest` says.

:class:`VelocityController` corrects the map's error with a PI on the measured per-cycle
speed and yaw rate, sampled once the fish has settled on a gait: the reference it inverts
is the wanted value plus ``kp * error + ki * integral``, brought into the reachable set; the
integral stops while the reference is clamped (no wind-up).

:func:`check_twist` takes a Twist's six components apart: the two the fish follows, the
others to ignore, non-finite ones refused.
"""

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import yaml

from fish_pilot.errors import PilotError

#: The shipped map: the prototype's default model (fish velocity-map writes it).
DEFAULT_MAP_PATH = Path(__file__).parent / 'data' / 'velocity_map.yaml'
#: The gait family of the map: these keys of a gait command besides B and frequency.
MOTION = 'cruising_straight'
#: The Twist components the fish cannot follow (it swims forward and turns about z).
IGNORED_COMPONENTS = ('linear.y', 'linear.z', 'angular.x', 'angular.y')
#: Steps the gait's B and frequency are rounded to: a correction that moves them less sends
#: no new command (and leaves the period the pose filter averages over alone).
B_STEP = 0.05
FREQUENCY_STEP = 0.02


@dataclass(frozen=True)
class Nearest:
    """A wanted velocity brought into the reachable set.

    Attributes:
        speed: forward speed, m/s.
        yaw_rate: yaw rate, rad/s (counter-clockwise positive).
        clamped: whether the wanted one was outside the reachable set.
        rest: whether the nearest point is rest (the stationary gait).
    """

    speed: float
    yaw_rate: float
    clamped: bool
    rest: bool


class VelocityMap:
    """Forward speed and yaw rate of a grid of gaits, and its inverse (see the module doc).

    Args:
        frequency: (F,) the grid's frequencies, Hz, increasing.
        B: (NB,) the grid's offsets B, increasing.
        speed: (F, NB) steady forward speed of each gait, m/s.
        yaw_rate: (F, NB) steady yaw rate of each gait, rad/s.
        fixed: the gait fields held on the whole grid (M, R, k).
        source: where the map came from (the command that made it).
    """

    def __init__(self, frequency, B, speed, yaw_rate, fixed, source=''):
        from scipy.interpolate import LinearNDInterpolator, NearestNDInterpolator

        self.frequency = np.asarray(frequency, float)
        self.B = np.asarray(B, float)
        self.speed = np.asarray(speed, float)
        self.yaw_rate = np.asarray(yaw_rate, float)
        shape = (self.frequency.size, self.B.size)
        if min(shape) < 2 or self.speed.shape != shape or self.yaw_rate.shape != shape:
            raise PilotError(
                f'a velocity map needs a grid of at least 2 x 2 gaits and speed and yaw_rate '
                f'of shape {shape}; received {self.speed.shape} and {self.yaw_rate.shape}: '
                'make it again with fish velocity-map'
            )
        if not (np.isfinite(self.speed).all() and np.isfinite(self.yaw_rate).all()):
            raise PilotError(
                'the velocity map holds non-finite speeds or yaw rates (a gait hit a wall or '
                'failed): make it again with fish velocity-map'
            )
        self.fixed = dict(fixed)
        self.source = source
        self.scale = np.array(
            [
                max(float(np.ptp(self.speed)), 1e-6),
                max(float(np.ptp(self.yaw_rate)), 1e-6),
            ]
        )
        points = np.column_stack([self.speed.ravel(), self.yaw_rate.ravel()]) / self.scale
        F, BB = np.meshgrid(self.frequency, self.B, indexing='ij')
        values = np.column_stack([F.ravel(), BB.ravel()])
        self._linear = LinearNDInterpolator(points, values)
        self._nearest = NearestNDInterpolator(points, values)
        # the grid's edge, in order: the slowest row, the last column, the fastest row
        # back, the first column back
        edge = (
            [(0, j) for j in range(shape[1])]
            + [(i, shape[1] - 1) for i in range(1, shape[0])]
            + [(shape[0] - 1, j) for j in range(shape[1] - 2, -1, -1)]
            + [(i, 0) for i in range(shape[0] - 2, 0, -1)]
        )
        self.polygon = np.array([(self.speed[i, j], self.yaw_rate[i, j]) for i, j in edge])

    # --- files ----------------------------------------------------------------------------
    @classmethod
    def load(cls, path=None):
        """The map in the YAML file ``path`` (default: the shipped one)."""
        path = Path(path) if path else DEFAULT_MAP_PATH
        try:
            data = yaml.safe_load(path.read_text())
        except OSError as exc:
            raise PilotError(
                f'cannot read the velocity map {path}: {exc.strerror}; make one with '
                'fish velocity-map -o FILE'
            ) from None
        except yaml.YAMLError as exc:
            raise PilotError(f'the velocity map {path} is not YAML: {exc}') from None
        try:
            m = data['velocity_map']
            return cls(
                m['frequency'],
                m['B'],
                m['speed_m_s'],
                m['yaw_rate_rad_s'],
                m['fixed'],
                m.get('source', ''),
            )
        except (TypeError, KeyError, ValueError) as exc:
            raise PilotError(
                f'{path} is not a velocity map (velocity_map: frequency, B, speed_m_s, '
                f'yaw_rate_rad_s, fixed; {type(exc).__name__}: {exc}): make it with '
                'fish velocity-map'
            ) from None

    def as_dict(self):
        """The map as the YAML file holds it."""
        return {
            'velocity_map': {
                'source': self.source,
                'motion': MOTION,
                'fixed': self.fixed,
                'frequency': [round(float(v), 6) for v in self.frequency],
                'B': [round(float(v), 6) for v in self.B],
                'speed_m_s': [[round(float(v), 6) for v in row] for row in self.speed],
                'yaw_rate_rad_s': [[round(float(v), 6) for v in row] for row in self.yaw_rate],
            }
        }

    def save(self, path, comment=''):
        """Write the map as YAML (``comment`` lines first, each as ``# ...``)."""
        head = ''.join(f'# {line}\n' for line in comment.splitlines())
        Path(path).write_text(head + yaml.safe_dump(self.as_dict(), sort_keys=False))
        return path

    # --- the reachable set ----------------------------------------------------------------
    @property
    def speed_range(self):
        """(lowest, highest) forward speed while swimming, m/s."""
        return float(self.speed.min()), float(self.speed.max())

    @property
    def yaw_rate_range(self):
        """(lowest, highest) yaw rate, rad/s."""
        return float(self.yaw_rate.min()), float(self.yaw_rate.max())

    def contains(self, speed, yaw_rate):
        """Whether (speed, yaw_rate) lies in the swimming part of the reachable set."""
        x, y = float(speed), float(yaw_rate)
        px, py = self.polygon[:, 0], self.polygon[:, 1]
        qx, qy = np.roll(px, -1), np.roll(py, -1)
        crosses = (py > y) != (qy > y)
        with np.errstate(divide='ignore', invalid='ignore'):
            at = px + (y - py) * (qx - px) / (qy - py)
        return bool(np.count_nonzero(crosses & (x < at)) % 2)

    def nearest(self, speed, yaw_rate):
        """The :class:`Nearest` reachable point to (speed m/s, yaw_rate rad/s)."""
        if self.contains(speed, yaw_rate):
            return Nearest(float(speed), float(yaw_rate), False, False)
        p = np.array([speed, yaw_rate], float) / self.scale
        a = self.polygon / self.scale
        b = np.roll(a, -1, axis=0)
        ab = b - a
        u = np.clip(np.einsum('ij,ij->i', p - a, ab) / np.einsum('ij,ij->i', ab, ab), 0.0, 1.0)
        foot = a + u[:, None] * ab
        d = np.hypot(*(foot - p).T)
        i = int(np.argmin(d))
        if math.hypot(*p) <= d[i]:  # rest is nearer than swimming
            return Nearest(0.0, 0.0, bool(speed or yaw_rate), True)
        v, w = foot[i] * self.scale
        return Nearest(float(v), float(w), True, False)

    # --- the inverse ----------------------------------------------------------------------
    def gait(self, speed, yaw_rate):
        """The gait command (a dict: motion, B, M, frequency, R, k) of a reachable
        (speed, yaw_rate) (bring it in with :meth:`nearest` first)."""
        p = np.array([[speed, yaw_rate]], float) / self.scale
        f, B = self._linear(p)[0]
        if not (math.isfinite(f) and math.isfinite(B)):  # on the edge, by rounding
            f, B = self._nearest(p)[0]
        out = {'motion': MOTION, 'B': _step(B, B_STEP)}
        out.update({k: self.fixed[k] for k in ('M', 'R', 'k') if k in self.fixed})
        out['frequency'] = _step(f, FREQUENCY_STEP)
        return out


class VelocityController:
    """The map's gait of a wanted velocity, corrected by a sampled PI on the measured one.

    The correction is sampled once every ``hold`` s (three tail-beat periods, from the
    pilot): a new gait bends the body, which swings the head and kicks the per-cycle yaw
    rate for a cycle or so, so a measurement is only taken once the gait has been held a
    period to settle and two more to measure over. At each sample k the error e_k (wanted -
    measured) updates the integral I += e_k * hold (unless the reference is clamped: no
    wind-up) and the reference becomes wanted + kp e_k + ki I until the next sample. A new
    wanted velocity starts afresh (the map's own gait, no integral).

    Args:
        vmap: the :class:`VelocityMap`.
        speed_kp, speed_ki: forward speed gains (1, 1/s).
        yaw_kp, yaw_ki: yaw rate gains (1, 1/s).
    """

    def __init__(self, vmap, speed_kp, speed_ki, yaw_kp, yaw_ki):
        self.map = vmap
        self.kp = np.array([speed_kp, yaw_kp], float)
        self.ki = np.array([speed_ki, yaw_ki], float)
        self.reset()

    def reset(self):
        """Forget the integral, the error and the last wanted velocity."""
        self.integral = np.zeros(2)
        self.error = np.zeros(2)
        self.reference = None
        self.wanted = None
        self.last_sample = -math.inf
        self.samples = 0

    def update(self, wanted, measured, now, hold):
        """The gait command (None: rest) for a reachable ``wanted`` (speed, yaw_rate) given
        the ``measured`` one (None: none yet) at ``now`` (s); ``hold`` s between samples."""
        wanted = np.asarray(wanted, float)
        if self.wanted is None or np.any(np.abs(wanted - self.wanted) > 1e-3 * self.map.scale):
            self.integral = np.zeros(2)  # learnt at another velocity: it says little here
            self.error = np.zeros(2)
            self.last_sample = now
        self.wanted = wanted
        if measured is not None and now - self.last_sample >= hold:
            error = wanted - np.asarray(measured, float)
            integral = self.integral + error * (now - self.last_sample)
            bound = np.where(self.ki > 0, self.map.scale / np.maximum(self.ki, 1e-12), 0.0)
            integral = np.clip(integral, -bound, bound)
            if not self.map.nearest(*(wanted + self.kp * error + self.ki * integral)).clamped:
                self.integral = integral  # conditional integration: no wind-up
            self.error = error
            self.last_sample = now
            self.samples += 1
        near = self.map.nearest(*(wanted + self.kp * self.error + self.ki * self.integral))
        self.reference = (near.speed, near.yaw_rate)
        if near.rest or (wanted == 0).all():
            return None
        return self.map.gait(near.speed, near.yaw_rate)


def _step(value, step):
    return round(round(float(value) / step) * step, 6)


def check_twist(linear, angular):
    """(speed, yaw_rate, ignored) of a Twist's ``linear`` and ``angular`` (x, y, z) each.

    ``ignored`` names the non-zero components the fish cannot follow (``linear.y`` ...).

    Raises:
        PilotError: a component is NaN or infinite (the command is refused whole).
    """
    values = {}
    for group, vec in (('linear', linear), ('angular', angular)):
        for axis, v in zip('xyz', vec, strict=True):
            values[f'{group}.{axis}'] = float(v)
    bad = [f'{k}={v}' for k, v in values.items() if not math.isfinite(v)]
    if bad:
        raise PilotError(
            f'cmd_vel refused: {", ".join(bad)} is not finite; send finite linear.x '
            '(forward, m/s) and angular.z (yaw rate, rad/s, counter-clockwise positive)'
        )
    ignored = tuple(k for k in IGNORED_COMPONENTS if values[k] != 0.0)
    return values['linear.x'], values['angular.z'], ignored
