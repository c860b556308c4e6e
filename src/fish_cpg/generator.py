"""The gait generator: oscillator + body curve + chain fit for one robot (no ROS).

This is what the cpg node runs each control tick and what the offline tools (plots, the
simulator's joint-target source) call directly.
"""

import numpy as np

from fish_cpg.body_wave import lateral_displacement, tail_displacement
from fish_cpg.chain import driven_lengths, joint_angles
from fish_cpg.errors import RobotSetupError
from fish_cpg.motions import classify
from fish_cpg.oscillator import Oscillator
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
