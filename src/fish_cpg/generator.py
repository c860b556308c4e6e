"""The gait generator: oscillator + body curve + chain fit for one robot (no ROS).

This is what the cpg node runs each control tick and what the offline tools (plots, the
simulator's joint-target source) call directly.
"""

import numpy as np

from fish_cpg.body_wave import lateral_displacement, tail_displacement
from fish_cpg.chain import driven_lengths, joint_angles
from fish_cpg.motions import classify
from fish_cpg.oscillator import Oscillator
from fish_msgs_py import contract
from fish_msgs_py.errors import GaitCommandError
from fish_msgs_py.gait import DEFAULT_GAIT, Gait


class GaitGenerator:
    """Joint targets from a gait for a robot with the given links.

    Args:
        gait: the initial :class:`~fish_msgs_py.gait.Gait`.
        link_lengths: full lengths of the links behind the head, head to tail, m.
        head_length: full length of the rigid head, m (places the curve in ``fish_head``).
        settled: start with b = B and m = M (the steady gait) instead of at rest.
    """

    def __init__(self, gait=DEFAULT_GAIT, link_lengths=contract.DRIVEN_LINK_LENGTHS_M,
                 head_length=contract.HEAD_LENGTH_M, settled=False):
        self.link_lengths = np.asarray(link_lengths, dtype=float).ravel()
        if self.link_lengths.size < 1 or np.any(~np.isfinite(self.link_lengths)) or np.any(
                self.link_lengths <= 0):
            raise GaitCommandError(
                f'link_lengths must be one or more finite lengths > 0 m, received '
                f'{list(self.link_lengths)}', 'link_lengths')
        if not (np.isfinite(head_length) and head_length >= 0):
            raise GaitCommandError(
                f'head_length must be finite and >= 0 m, received {head_length}', 'head_length')
        self.head_length = float(head_length)
        self.joint_names = contract.joint_names(self.link_lengths.size)
        self.oscillator = Oscillator()
        self.gait = None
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
                f'with {self.n_joints} joints, received {gait.driven_joints}', 'driven_joints')

    def set_gait(self, gait):
        """Apply a new gait: the commands change, the oscillator state does not."""
        if not isinstance(gait, Gait):
            raise TypeError(f'expected a Gait, received {type(gait).__name__}')
        self.check_gait(gait)
        self.gait = gait
        self.oscillator.set_targets(B=gait.B, M=gait.M, omega=gait.omega, R=gait.R,
                                    k_b=gait.k_b, k_m=gait.k_m)
        drv, self._n_undriven = driven_lengths(self.link_lengths, gait.driven_joints)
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
        return self.oscillator.advance(dt)

    def _curve_args(self):
        g = self.gait
        return g.k, g.c0, g.c1, g.c2

    def joint_targets(self, b=None, m=None, phi=None):
        """Joint angles (rad, head to tail) for the current state, or for arrays b, m, phi.

        Returns an (n_joints,) array for the current state, else (S, n_joints).
        """
        single = b is None
        if single:
            s = self.oscillator.state
            b, m, phi = s.b, s.m, s.phi
        alpha, _ = joint_angles(b, m, phi, *self._curve_args(), self.link_lengths,
                                self.gait.driven_joints)
        return alpha[0] if single else alpha

    def tail_displacement_m(self):
        """h_end (eq. 8) of the current state, in metres to the fish's right."""
        s = self.oscillator.state
        return float(tail_displacement(s.b, s.m, s.phi, *self._curve_args())) * \
            self.driven_length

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
        alpha, fit = joint_angles(s.b, s.m, s.phi, *self._curve_args(), self.link_lengths,
                                  self.gait.driven_joints)
        return alpha[0], self.midline_fish_head(samples, fit=fit)

    def midline_fish_head(self, samples=41, b=None, m=None, phi=None, fit=None):
        """Midline points (x, y) in ``fish_head``, m: head front to tail tip.

        The rigid head and the undriven links lie along -x from the head's front; the driven
        part follows the curve up to the fitted tail tip. The curve frame is ``fish_head``
        rotated 180 degrees about z, so (X, h) maps to (x_joint - X L, -h L).

        Args:
            samples: points along the driven part.
            b, m, phi: oscillator state (default: the current one).
            fit: the chain fit of that state, if already computed.
        """
        if b is None:
            s = self.oscillator.state
            b, m, phi = s.b, s.m, s.phi
        k, c0, c1, c2 = self._curve_args()
        _, n_undriven = driven_lengths(self.link_lengths, self.gait.driven_joints)
        if fit is None:
            _, fit = joint_angles(b, m, phi, k, c0, c1, c2, self.link_lengths,
                                  self.gait.driven_joints)
        x_tail = float(fit.x[0, -1])
        x_joint = -0.5 * self.head_length - float(self.link_lengths[:n_undriven].sum())
        X = np.linspace(0.0, x_tail, max(int(samples), 2))
        h = lateral_displacement(X, b, m, phi, k, c0, c1, c2)
        length = self.driven_length
        curve = np.column_stack([x_joint - X * length, -(h - h[0]) * length])
        return np.vstack([[[0.5 * self.head_length, 0.0]], curve])
