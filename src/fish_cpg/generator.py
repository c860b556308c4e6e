"""The gait generator: oscillator + body curve + chain fit for one robot (no ROS).

This is what the cpg node runs each control tick and what the offline tools (plots, the
simulator's joint-target source) call directly.
"""

import numpy as np

from fish_cpg.body_wave import lateral_displacement, tail_displacement
from fish_cpg.chain import driven_lengths, joint_angles
from fish_cpg.errors import OscillatorError, RobotSetupError
from fish_cpg.motions import classify
from fish_cpg.oscillator import CpgState, Oscillator, advance_phase, critically_damped
from fish_msgs_py import contract
from fish_msgs_py.errors import GaitCommandError
from fish_msgs_py.gait import DEFAULT_GAIT, Gait

#: Seconds over which a change of the curve's shape (k, c0-c2, driven_joints) is blended.
DEFAULT_SHAPE_TRANSITION_S = 0.5
#: The gait fields that shape the curve rather than drive the oscillator.
SHAPE_FIELDS = ('k', 'c0', 'c1', 'c2', 'driven_joints')


def smoothstep(u):
    """3 u^2 - 2 u^3 on [0, 1]: from 0 to 1 with zero slope at both ends."""
    u = np.clip(u, 0.0, 1.0)
    return u * u * (3.0 - 2.0 * u)


class GaitGenerator:
    """Joint targets from a gait for a robot with the given links.

    B, M, omega and R act through the oscillator and change the targets smoothly by
    themselves (eqs. 2-6). The shape fields k, c0-c2 and driven_joints enter the curve
    directly, so changing them would step the joint targets; a change is therefore blended:
    for ``shape_transition_s`` seconds the targets move from the old shape's angles to the new
    shape's (both for the same oscillator state) along a smoothstep. 0 switches at once, as
    the paper's equations do.

    Args:
        gait: the initial :class:`~fish_msgs_py.gait.Gait`.
        link_lengths: full lengths of the links behind the head, head to tail, m.
        head_length: full length of the rigid head, m (places the curve in ``fish_head``).
        settled: start with b = B and m = M (the steady gait) instead of at rest.
        shape_transition_s: blend time of shape changes, s.
        joint_names: the joints' names, head to tail (default ``joint_1`` ..).
    """

    @classmethod
    def for_robot(cls, gait, robot=None, **kwargs):
        """A generator of ``gait`` with its chain fitted to ``robot``'s links and named by
        its joints (None: the contract's prototype)."""
        if robot is None:
            return cls(gait, **kwargs)
        return cls(
            gait,
            robot.driven_link_lengths_m,
            robot.head_length_m,
            joint_names=robot.joints,
            **kwargs,
        )

    def __init__(
        self,
        gait=DEFAULT_GAIT,
        link_lengths=contract.DRIVEN_LINK_LENGTHS_M,
        head_length=contract.HEAD_LENGTH_M,
        settled=False,
        shape_transition_s=DEFAULT_SHAPE_TRANSITION_S,
        joint_names=None,
    ):
        self.link_lengths = np.asarray(link_lengths, dtype=float).ravel()
        if (
            self.link_lengths.size < 1
            or np.any(~np.isfinite(self.link_lengths))
            or np.any(self.link_lengths <= 0)
        ):
            raise RobotSetupError(
                f'link_lengths must be one or more finite lengths > 0 m, received '
                f'{list(self.link_lengths)}',
                'link_lengths',
            )
        if not (np.isfinite(head_length) and head_length >= 0):
            raise RobotSetupError(
                f'head_length must be finite and >= 0 m, received {head_length}', 'head_length'
            )
        self.head_length = float(head_length)
        self.joint_names = (
            list(joint_names)
            if joint_names is not None
            else contract.joint_names(self.link_lengths.size)
        )
        if len(self.joint_names) != self.link_lengths.size:
            raise RobotSetupError(
                f'{self.link_lengths.size} links need as many joint names, '
                f'received {self.joint_names}',
                'link_lengths',
            )
        if not (np.isfinite(shape_transition_s) and shape_transition_s >= 0):
            raise RobotSetupError(
                f'shape_transition_s must be >= 0 s, received {shape_transition_s}',
                'shape_transition_s',
            )
        self.shape_transition_s = float(shape_transition_s)
        self.oscillator = Oscillator()
        self.gait = None
        self._previous_shape = None  # (k, c0, c1, c2, driven_joints) being blended out
        self.transition_elapsed = 0.0
        self.set_gait(gait)
        if settled:
            self.oscillator.settle()

    @property
    def n_joints(self):
        return self.link_lengths.size

    def check_gait(self, gait):
        """Raise :class:`GaitCommandError` if ``gait`` cannot drive this robot."""
        if gait.driven_joints > self.n_joints:
            raise GaitCommandError(
                f"field 'driven_joints' must be 0 (all) or 1..{self.n_joints} for this robot "
                f'with {self.n_joints} joints, received {gait.driven_joints}',
                'driven_joints',
            )

    def set_gait(self, gait):
        """Apply a new gait: the commands change, the oscillator state does not."""
        if not isinstance(gait, Gait):
            raise TypeError(f'expected a Gait, received {type(gait).__name__}')
        self.check_gait(gait)
        if (
            self.gait is not None
            and self.shape_transition_s > 0
            and any(getattr(gait, f) != getattr(self.gait, f) for f in SHAPE_FIELDS)
        ):
            # blend from the shape being sent now (a blend still under way is cut short: two
            # shape changes within shape_transition_s step by what the first had left)
            self._previous_shape = self._shape(self.gait)
            self.transition_elapsed = 0.0
        self.gait = gait
        self.oscillator.set_targets(
            B=gait.B, M=gait.M, omega=gait.omega, R=gait.R, k_b=gait.k_b, k_m=gait.k_m
        )
        drv, _ = driven_lengths(self.link_lengths, gait.driven_joints)
        self.driven_length = float(drv.sum())

    @property
    def motion_class(self):
        """Table I class of the current gait."""
        return classify(self.gait)

    @property
    def state(self):
        return self.oscillator.state

    def advance(self, dt):
        """Advance the oscillator by ``dt`` s (exact at any step)."""
        self.transition_elapsed += dt
        if self._previous_shape is not None and (
            self.transition_elapsed >= self.shape_transition_s
        ):
            self._previous_shape = None
        return self.oscillator.advance(dt)

    @property
    def in_transition(self):
        return self._previous_shape is not None

    @staticmethod
    def _shape(gait):
        return (gait.k, gait.c0, gait.c1, gait.c2, gait.driven_joints)

    def _angles(self, b, m, phi, shape):
        k, c0, c1, c2, driven = shape
        alpha, fit = joint_angles(b, m, phi, k, c0, c1, c2, self.link_lengths, driven)
        return alpha, fit

    def _blended(self, b, m, phi, elapsed, previous):
        """Angles of the current shape, blended from the ``previous`` shape if any."""
        alpha, fit = self._angles(b, m, phi, self._shape(self.gait))
        if previous is None:
            return alpha, fit
        old, _ = self._angles(b, m, phi, previous)
        w = smoothstep(np.asarray(elapsed, dtype=float) / self.shape_transition_s)
        w = np.reshape(w, (-1, 1)) if np.ndim(w) else w
        return (1.0 - w) * old + w * alpha, fit

    def _curve_args(self):
        g = self.gait
        return g.k, g.c0, g.c1, g.c2

    def joint_targets(self, b=None, m=None, phi=None, elapsed=None):
        """Joint angles (rad, head to tail) for the current state, or for arrays b, m, phi.

        Args:
            elapsed: for arrays, the seconds since the last gait change of each sample (so a
                shape change under way is blended as it would be live); default: now.

        Returns an (n_joints,) array for the current state, else (S, n_joints).
        """
        single = b is None
        if single:
            s = self.oscillator.state
            b, m, phi = s.b, s.m, s.phi
        if elapsed is None:
            elapsed = self.transition_elapsed
        alpha, _ = self._blended(b, m, phi, elapsed, self._previous_shape)
        return alpha[0] if single else alpha

    def tail_displacement_m(self):
        """h_end (eq. 8) of the current state, in metres to the fish's right."""
        s = self.oscillator.state
        return float(tail_displacement(s.b, s.m, s.phi, *self._curve_args())) * self.driven_length

    def cycle(self, frames=20, settled=True):
        """Eq. 43: the state at t = T j / U, j = 1..U, over one period from now.

        Args:
            frames: U, the number of frames per cycle.
            settled: evaluate the steady gait (b = B, m = M) rather than the current b, m.

        Returns:
            (t, b, m, phi) arrays of shape (U,).
        """
        osc = self.oscillator
        if settled:
            saved = osc.state
            osc.settle()
        t = self.gait.period * np.arange(1, frames + 1) / frames
        b, m, phi = osc.sample(t)
        if settled:
            osc.state = saved
        return t, b, m, phi

    def outputs(self, samples=41):
        """(joint targets, midline in ``fish_head``) of the current state from one fit."""
        s = self.oscillator.state
        alpha, fit = self._blended(s.b, s.m, s.phi, self.transition_elapsed, self._previous_shape)
        return alpha[0], self.midline_fish_head(samples, fit=fit)

    def midline_fish_head(self, samples=41, b=None, m=None, phi=None, fit=None):
        """Midline points (x, y) in ``fish_head``, m: head front to tail tip.

        The rigid head and the undriven links lie along -x from the head's front; the driven
        part follows the curve up to the fitted tail tip. The curve frame is ``fish_head``
        rotated 180 degrees about z, so (X, h) maps to (x_joint - X L, -h L).

        Args:
            samples: points along the driven part.
            b: offset state (default: the current one).
            m: amplitude state (default: the current one).
            phi: phase state (default: the current one).
            fit: the chain fit of that state, if already computed.
        """
        if b is None:
            s = self.oscillator.state
            b, m, phi = s.b, s.m, s.phi
        k, c0, c1, c2 = self._curve_args()
        _, n_undriven = driven_lengths(self.link_lengths, self.gait.driven_joints)
        if fit is None:
            _, fit = joint_angles(
                b, m, phi, k, c0, c1, c2, self.link_lengths, self.gait.driven_joints
            )
        x_tail = float(fit.x[0, -1])
        x_joint = -0.5 * self.head_length - float(self.link_lengths[:n_undriven].sum())
        X = np.linspace(0.0, x_tail, max(int(samples), 2))
        h = lateral_displacement(X, b, m, phi, k, c0, c1, c2)
        length = self.driven_length
        curve = np.column_stack([x_joint - X * length, -(h - h[0]) * length])
        return np.vstack([[[0.5 * self.head_length, 0.0]], curve])


class GaitBatch:
    """N gait generators of one robot in arrays: each with its own gait and oscillator state,
    all advanced and sampled in one numpy call, their joint targets in one chain fit per
    curve shape in use (the fish on one gait's shape share it).

    Fish ``f`` gives the numbers of a :class:`GaitGenerator` of the same links that was
    given the same gaits at the same times (the tests hold them equal to the last digit):
    the same closed forms (:func:`~fish_cpg.oscillator.critically_damped`,
    :func:`~fish_cpg.oscillator.advance_phase`), the same fit, the same blend of a shape
    change. What a training environment of many fish calls each camera frame instead of N
    generators (``fish_learn.envs``).

    Args:
        n: number of fish.
        gait: every fish's initial :class:`~fish_msgs_py.gait.Gait`, at rest.
        link_lengths: full lengths of the links behind the head, head to tail, m.
        head_length: full length of the rigid head, m.
        shape_transition_s: blend time of shape changes, s (see :class:`GaitGenerator`).
    """

    def __init__(
        self,
        n,
        gait=DEFAULT_GAIT,
        link_lengths=contract.DRIVEN_LINK_LENGTHS_M,
        head_length=contract.HEAD_LENGTH_M,
        shape_transition_s=DEFAULT_SHAPE_TRANSITION_S,
    ):
        n = int(n)
        if n < 1:
            raise RobotSetupError(f'a batch needs n >= 1 fish, received {n}', 'n')
        # one generator checks the links, the head and the blend time, and every gait
        self._check = GaitGenerator(
            gait, link_lengths, head_length, shape_transition_s=shape_transition_s
        )
        self.link_lengths = self._check.link_lengths
        self.shape_transition_s = self._check.shape_transition_s
        self.n = n
        z = np.zeros(n)
        self.b, self.db, self.m, self.dm, self.phi = (z.copy() for _ in range(5))
        self.cycles = np.zeros(n, dtype=np.int64)
        self.B, self.M, self.omega, self.R, self.k_b, self.k_m = (z.copy() for _ in range(6))
        self.transition_elapsed = z.copy()
        self.gaits = [None] * n
        self._shapes = [None] * n  # each fish's curve shape (k, c0, c1, c2, driven_joints)
        self._previous = [None] * n  # the shape being blended out, per fish
        for f in range(n):
            self.reset(f, gait)

    @property
    def n_joints(self):
        return self.link_lengths.size

    def reset(self, f, gait):
        """Fish ``f`` as a new generator of ``gait``: at rest, no blend under way."""
        self.b[f] = self.db[f] = self.m[f] = self.dm[f] = self.phi[f] = 0.0
        self.cycles[f] = 0
        self.gaits[f] = None
        self._previous[f] = None
        self.transition_elapsed[f] = 0.0
        self.set_gait(f, gait)

    def set_gait(self, f, gait):
        """Fish ``f``'s new gait (:meth:`GaitGenerator.set_gait`): the commands change, the
        state does not; a change of shape is blended."""
        if not isinstance(gait, Gait):
            raise TypeError(f'expected a Gait, received {type(gait).__name__}')
        self._check.check_gait(gait)
        # Oscillator.set_targets' check (on the checking generator's oscillator), before any
        # change: a refused gait leaves the fish as it was
        self._check.oscillator.set_targets(
            B=gait.B, M=gait.M, omega=gait.omega, R=gait.R, k_b=gait.k_b, k_m=gait.k_m
        )
        old = self.gaits[f]
        if (
            old is not None
            and self.shape_transition_s > 0
            and any(getattr(gait, k) != getattr(old, k) for k in SHAPE_FIELDS)
        ):
            self._previous[f] = GaitGenerator._shape(old)
            self.transition_elapsed[f] = 0.0
        self.gaits[f] = gait
        self._shapes[f] = GaitGenerator._shape(gait)
        self.B[f], self.M[f], self.omega[f], self.R[f] = gait.B, gait.M, gait.omega, gait.R
        self.k_b[f], self.k_m[f] = gait.k_b, gait.k_m

    def state(self, f):
        """Fish ``f``'s :class:`~fish_cpg.oscillator.CpgState`."""
        return CpgState(
            float(self.b[f]),
            float(self.db[f]),
            float(self.m[f]),
            float(self.dm[f]),
            float(self.phi[f]),
            int(self.cycles[f]),
        )

    def advance(self, dt):
        """Advance every fish by ``dt`` s (exact at any step)."""
        if dt < 0:
            raise OscillatorError(f'dt must be >= 0 s, received {dt}')
        self.transition_elapsed += dt
        for f in np.nonzero(self.transition_elapsed >= self.shape_transition_s)[0]:
            self._previous[f] = None
        self.b, self.db = critically_damped(self.b, self.db, self.B, self.k_b, dt)
        self.m, self.dm = critically_damped(self.m, self.dm, self.M, self.k_m, dt)
        self.phi, cycles = advance_phase(self.phi, dt, self.omega, self.R)
        self.cycles += cycles.astype(np.int64)

    def sample(self, t):
        """(b, m, phi), each (N, S), at the times ``t`` (S,) from now under each fish's
        commands (:meth:`Oscillator.sample`, every fish at once)."""
        t = np.asarray(t, dtype=float)
        if np.any(t < 0):
            raise OscillatorError('sample times must be >= 0 s (from the current state on)')
        col = (slice(None), None)
        b, _ = critically_damped(self.b[col], self.db[col], self.B[col], self.k_b[col], t)
        m, _ = critically_damped(self.m[col], self.dm[col], self.M[col], self.k_m[col], t)
        phi, _ = advance_phase(self.phi[col], t, self.omega[col], self.R[col])
        return b, m, phi

    def joint_targets(self, t):
        """Joint angles (N, S, n_joints), rad, head to tail, at the times ``t`` (S,) from now
        (:meth:`GaitGenerator.joint_targets` of each fish's sampled states, a shape change
        under way blended as it goes on over ``t``)."""
        t = np.asarray(t, dtype=float).ravel()
        b, m, phi = self.sample(t)
        out = self._angles(b, m, phi, self._shapes)
        blending = [f for f in range(self.n) if self._previous[f] is not None]
        if blending:
            rows = np.array(blending)
            old = self._angles(b[rows], m[rows], phi[rows], [self._previous[f] for f in rows])
            elapsed = self.transition_elapsed[rows][:, None] + t[None, :]
            w = smoothstep(elapsed / self.shape_transition_s)[:, :, None]
            out[rows] = (1.0 - w) * old + w * out[rows]
        return out

    def _angles(self, b, m, phi, shapes):
        """Angles (F, S, n_joints) of F rows of samples, row f on ``shapes[f]``: one fit per
        distinct shape."""
        F, S = b.shape
        out = np.empty((F, S, self.n_joints))
        groups = {}
        for f, shape in enumerate(shapes):
            groups.setdefault(shape, []).append(f)
        for (k, c0, c1, c2, driven), rows in groups.items():
            rows = np.array(rows)
            alpha, _ = joint_angles(
                b[rows].ravel(),
                m[rows].ravel(),
                phi[rows].ravel(),
                k,
                c0,
                c1,
                c2,
                self.link_lengths,
                driven,
            )
            out[rows] = alpha.reshape(rows.size, S, -1)
        return out
