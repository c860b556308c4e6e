"""Heading control and line-of-sight guidance.

* :class:`HeadingController`: heading error -> the offset command B. A positive B turns the
  fish clockwise (:data:`fish_msgs_py.contract.YAW_SIGN_OF_POSITIVE_B`), so B has the sign
  of minus the (counter-clockwise) error. Proportional plus integral, with the integral
  frozen while B is saturated in the error's direction (conditional integration) and itself
  bounded, so it cannot wind up; an optional damping term on the filtered yaw rate.
* :class:`LineOfSight`: integral line-of-sight guidance (Børhaug, Pavlov and Pettersen 2008;
  Kelasidi et al. 2017 for snake robots): on a segment with direction alpha and cross-track
  error e (> 0 left), the heading to steer is alpha - atan((e + sigma y_int) / Delta) with
  y_int' = Delta e / ((e + sigma y_int)^2 + Delta^2). The integral builds the crab angle a
  constant current (or a body asymmetry) needs; sigma = 0 is plain proportional LOS.
"""

import math

from fish_msgs_py.contract import YAW_SIGN_OF_POSITIVE_B


class HeadingController:
    """PI(+D) heading controller with anti-windup; outputs B in [-b_max, b_max].

    Args:
        kp: B per rad of heading error.
        ki: B per rad s of integrated error.
        kd: B per rad/s of yaw rate (damping; acts against the turn already under way).
        b_max: saturation of B.
    """

    def __init__(self, kp, ki, kd, b_max):
        self.kp, self.ki, self.kd, self.b_max = float(kp), float(ki), float(kd), float(b_max)
        self.integral = 0.0  # rad s
        self.saturated = False

    def reset(self):
        self.integral = 0.0
        self.saturated = False

    def update(self, error, dt, yaw_rate=0.0):
        """B for a heading ``error`` (goal - heading, rad, counter-clockwise positive)."""
        turn = self.kp * error + self.ki * self.integral - self.kd * yaw_rate
        if self.ki > 0 and dt > 0:
            # integrate unless that would push further into saturation
            pushes = (turn >= self.b_max and error > 0) or (turn <= -self.b_max and error < 0)
            if not pushes:
                self.integral += error * dt
                bound = self.b_max / self.ki
                self.integral = min(bound, max(-bound, self.integral))
            turn = self.kp * error + self.ki * self.integral - self.kd * yaw_rate
        self.saturated = abs(turn) >= self.b_max
        turn = min(self.b_max, max(-self.b_max, turn))
        # turn > 0 asks for a counter-clockwise turn, which a negative B gives
        return YAW_SIGN_OF_POSITIVE_B * turn


class LineOfSight:
    """Integral line-of-sight guidance along one segment at a time.

    Args:
        lookahead: Delta, m.
        sigma: integral gain (0: proportional LOS).
        integral_limit: bound of sigma * y_int, m (so the crab angle stays bounded).
    """

    def __init__(self, lookahead, sigma, integral_limit):
        self.lookahead = float(lookahead)
        self.sigma = float(sigma)
        self.integral_limit = float(integral_limit)
        self.y_int = 0.0

    def reset(self):
        self.y_int = 0.0

    def heading(self, track, dt):
        """The heading to steer on a segment, given the fish's :class:`~geometry.Track`."""
        e = track.cross
        d = self.lookahead
        if self.sigma > 0 and dt > 0:
            s = e + self.sigma * self.y_int
            self.y_int += d * e / (s * s + d * d) * dt
            bound = self.integral_limit / self.sigma
            self.y_int = min(bound, max(-bound, self.y_int))
        return track.angle - math.atan((e + self.sigma * self.y_int) / d)
