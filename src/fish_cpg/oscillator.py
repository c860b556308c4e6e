"""The CPG oscillator of the general kinematic model (eqs. 2-6), integrated exactly.

State: offset b and its rate b', amplitude m and its rate m', phase phi.

* b and m are critically damped second-order responses to the commands B and M
  (eqs. 2-3, natural rate k/2). Between commands their inputs are constant, so they are
  advanced in closed form: exact at any step size.
* phi advances at a piecewise-constant rate (eq. 4): omega (1 + R) / (2 R) while
  sin(phi) > 0 and omega (1 + R) / 2 while sin(phi) < 0. The period is 2 pi / omega for every
  R and the sin(phi) > 0 part lasts R times the sin(phi) < 0 part. The phase is advanced
  through an exact piecewise-linear map between phase and time within a cycle, so the
  switch at sin(phi) = 0 is never smeared by a step.
* A command changes only the targets (B, M, omega, R, k_b, k_m), never the state, so the
  output alpha = b + m cos(phi) (eq. 6) is continuous across commands.

All functions take numpy arrays and broadcast, so many sample times are evaluated at once.
"""

from dataclasses import dataclass

import numpy as np

from fish_cpg.errors import OscillatorError

TWO_PI = 2.0 * np.pi


def critically_damped(x0, v0, target, rate, t):
    """Closed-form solution of x'' = rate (0.25 rate (target - x) - x') (eqs. 2-3).

    Args:
        x0: value at t = 0.
        v0: rate at t = 0.
        target: the constant command (B or M).
        rate: k_b or k_m, 1/s (> 0).
        t: time since t = 0, s (>= 0); arrays broadcast.

    Returns:
        (x, v) at t.
    """
    a = 0.5 * rate
    e0 = np.asarray(x0, dtype=float) - target
    c2 = v0 + a * e0
    t = np.asarray(t, dtype=float)
    decay = np.exp(-a * t)
    x = target + (e0 + c2 * t) * decay
    v = (v0 - a * c2 * t) * decay
    return x, v


def phase_rates(omega, R):
    """Phase rates (eq. 4) while sin(phi) > 0 and while sin(phi) < 0, rad/s."""
    return omega * (1.0 + R) / (2.0 * R), omega * (1.0 + R) / 2.0


def advance_phase(phi0, t, omega, R):
    """Exact phase after time ``t`` from ``phi0`` under eq. 4 with constant omega and R.

    Args:
        phi0: phase at t = 0, rad (any real value).
        t: elapsed time, s (>= 0); arrays broadcast.
        omega: angular frequency, rad/s (> 0).
        R: time ratio (> 0).

    Returns:
        (phi, cycles): the phase wrapped to [0, 2 pi) and the whole number of times it
        wrapped past 2 pi since ``phi0`` (as float array), so that the unwrapped phase is
        ``phi + 2 pi cycles``, up to the wrap of ``phi0`` itself.
    """
    w_pos, w_neg = phase_rates(omega, R)
    half_pos = np.pi / w_pos  # time spent with sin(phi) > 0 per cycle
    period = half_pos + np.pi / w_neg
    psi0 = np.mod(phi0, TWO_PI)
    # A value that rounds to 2 pi belongs to the next cycle's start.
    psi0 = np.where(psi0 >= TWO_PI, 0.0, psi0)
    tau0 = np.where(psi0 <= np.pi, psi0 / w_pos, half_pos + (psi0 - np.pi) / w_neg)
    tau = tau0 + np.asarray(t, dtype=float)
    cycles = np.floor(tau / period)
    rest = tau - cycles * period
    psi = np.where(rest <= half_pos, rest * w_pos, np.pi + (rest - half_pos) * w_neg)
    wrapped = psi >= TWO_PI
    psi = np.where(wrapped, psi - TWO_PI, psi)
    cycles = cycles + wrapped
    return psi, cycles


@dataclass
class CpgState:
    """State of the oscillator: b, b', m, m' and phi in [0, 2 pi), plus whole cycles done."""

    b: float = 0.0
    db: float = 0.0
    m: float = 0.0
    dm: float = 0.0
    phi: float = 0.0
    cycles: int = 0

    @property
    def alpha(self):
        """Oscillator output alpha = b + m cos(phi) (eq. 6)."""
        return self.b + self.m * np.cos(self.phi)


class Oscillator:
    """The CPG of eqs. 2-6 with exact stepping.

    Args:
        B: offset command.
        M: amplitude command.
        omega: angular frequency command, rad/s.
        R: time-ratio command.
        k_b: convergence rate of b to B, 1/s.
        k_m: convergence rate of m to M, 1/s.
        state: initial state (default: all zero, i.e. a fish at rest).
    """

    def __init__(self, B=0.0, M=0.0, omega=2.0 * np.pi, R=1.0, k_b=10.0, k_m=10.0, state=None):
        self.state = state if state is not None else CpgState()
        self.set_targets(B=B, M=M, omega=omega, R=R, k_b=k_b, k_m=k_m)

    def set_targets(self, B, M, omega, R, k_b, k_m):
        """Change the commands (not the state): the output stays continuous."""
        if not (omega > 0 and R > 0 and k_b > 0 and k_m > 0):
            raise OscillatorError(
                f'omega, R, k_b and k_m must be > 0; received omega={omega}, R={R}, '
                f'k_b={k_b}, k_m={k_m}'
            )
        self.B, self.M, self.omega, self.R = float(B), float(M), float(omega), float(R)
        self.k_b, self.k_m = float(k_b), float(k_m)

    def advance(self, dt):
        """Advance the state by ``dt`` seconds (exact; any step size)."""
        if dt < 0:
            raise OscillatorError(f'dt must be >= 0 s, received {dt}')
        s = self.state
        b, db = critically_damped(s.b, s.db, self.B, self.k_b, dt)
        m, dm = critically_damped(s.m, s.dm, self.M, self.k_m, dt)
        phi, cycles = advance_phase(s.phi, dt, self.omega, self.R)
        self.state = CpgState(
            float(b), float(db), float(m), float(dm), float(phi), s.cycles + int(cycles)
        )
        return self.state

    def sample(self, t):
        """(b, m, phi) at times ``t`` (s, >= 0, relative to now) under the current commands.

        Vectorised; does not change the state. This is eq. 43's b(Tj/U), m(Tj/U),
        phi(Tj/U) when ``t = T j / U``.
        """
        t = np.asarray(t, dtype=float)
        if np.any(t < 0):
            raise OscillatorError('sample times must be >= 0 s (from the current state on)')
        s = self.state
        b, _ = critically_damped(s.b, s.db, self.B, self.k_b, t)
        m, _ = critically_damped(s.m, s.dm, self.M, self.k_m, t)
        phi, _ = advance_phase(s.phi, t, self.omega, self.R)
        return b, m, phi

    def settle(self):
        """Put b and m on their commands with zero rate (the steady gait), keeping phi."""
        self.state = CpgState(self.B, 0.0, self.M, 0.0, self.state.phi, self.state.cycles)
        return self.state
