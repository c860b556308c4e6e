"""Synthetic head poses and a kinematic fish for the pilot's tests (no simulator).

Both are written from the fish's kinematics, not from the pilot's code: the head swings
sideways and in yaw at the tail-beat frequency about a centre line (or circle) that the
swimming direction follows.
"""

import math

from fish_msgs_py.gait import DEFAULT_GAIT, GaitCommand


def straight_head(
    t,
    v,
    heading,
    start=(1.0, 1.0),
    wobble_m=0.0,
    wobble_rad=0.0,
    frequency=1.0,
    phase=0.0,
    yaw_phase=0.0,
):
    """Head pose (x, y, yaw) at ``t`` of a fish swimming at ``v`` m/s along ``heading`` from
    ``start``, its head swinging ``wobble_m`` sideways and ``wobble_rad`` in yaw at
    ``frequency`` Hz. Returns also the wobble-free centre (x, y)."""
    s = math.sin(2 * math.pi * frequency * t + phase)
    cx = start[0] + v * t * math.cos(heading)
    cy = start[1] + v * t * math.sin(heading)
    x = cx - wobble_m * s * math.sin(heading)
    y = cy + wobble_m * s * math.cos(heading)
    yaw = heading + wobble_rad * math.sin(2 * math.pi * frequency * t + yaw_phase)
    return (x, y, yaw), (cx, cy)


def turning_head(
    t,
    v,
    yaw_rate,
    heading0,
    centre=(1.5, 1.0),
    wobble_m=0.0,
    wobble_rad=0.0,
    frequency=1.0,
    phase=0.0,
):
    """As :func:`straight_head` for a fish on a circle at constant ``yaw_rate`` (rad/s, > 0
    counter-clockwise) round ``centre``: heading h(t) = heading0 + yaw_rate t, position
    centre + (v / yaw_rate) (sin h, -cos h) (its derivative is v (cos h, sin h))."""
    h = heading0 + yaw_rate * t
    radius = v / yaw_rate
    cx = centre[0] + radius * math.sin(h)
    cy = centre[1] - radius * math.cos(h)
    s = math.sin(2 * math.pi * frequency * t + phase)
    x = cx - wobble_m * s * math.sin(h)
    y = cy + wobble_m * s * math.cos(h)
    yaw = h + wobble_rad * math.sin(2 * math.pi * frequency * t + phase + 0.9)
    return (x, y, yaw), (cx, cy), h


class KinematicFish:
    """A fish that obeys gait commands the simple way.

    Cruising: speed ``speed_per_hz`` * frequency * M / 3 (m/s) along its swimming direction,
    which turns at -``yaw_per_b`` * B rad/s (a positive B turns clockwise, the contract's
    sign). A turn-in-place gait (driven_joints > 0, B != 0): speed ``turn_speed`` and a yaw rate
    of -``turn_yaw_per_b`` * B. The head swings ``wobble_m`` and ``wobble_rad`` at the gait's
    frequency (the phase integrated, so a change of frequency does not jump it).
    """

    def __init__(
        self,
        x,
        y,
        heading,
        speed_per_hz=0.15,
        yaw_per_b=0.15,
        turn_speed=0.03,
        turn_yaw_per_b=0.4,
        wobble_m=0.01,
        wobble_rad=0.15,
        current=(0.0, 0.0),
    ):
        self.x, self.y, self.heading = x, y, heading
        self.speed_per_hz = speed_per_hz
        self.yaw_per_b = yaw_per_b
        self.turn_speed = turn_speed
        self.turn_yaw_per_b = turn_yaw_per_b
        self.wobble_m = wobble_m
        self.wobble_rad = wobble_rad
        self.current = current
        self.gait = DEFAULT_GAIT
        self.phase = 0.0
        self.commands = []

    def apply(self, text, now):
        self.gait = GaitCommand.parse(text).resolve(self.gait)
        self.commands.append((now, text, self.gait))

    @property
    def turning_in_place(self):
        return self.gait.driven_joints > 0 and self.gait.B != 0

    def rates(self):
        g = self.gait
        if self.turning_in_place:
            return self.turn_speed * (g.M > 0), -self.turn_yaw_per_b * g.B
        speed = self.speed_per_hz * g.frequency * g.M / 3.0
        return speed, -self.yaw_per_b * g.B * (g.M > 0)

    def advance(self, dt, substeps=10):
        h = dt / substeps
        for _ in range(substeps):
            speed, yaw_rate = self.rates()
            self.x += h * (speed * math.cos(self.heading) + self.current[0])
            self.y += h * (speed * math.sin(self.heading) + self.current[1])
            self.heading += h * yaw_rate
            self.phase += 2 * math.pi * self.gait.frequency * h

    def head(self):
        """The head pose (x, y, yaw) the camera sees."""
        amplitude = self.gait.M / 3.0
        s = math.sin(self.phase)
        x = self.x - self.wobble_m * amplitude * s * math.sin(self.heading)
        y = self.y + self.wobble_m * amplitude * s * math.cos(self.heading)
        yaw = self.heading + self.wobble_rad * amplitude * math.sin(self.phase + 0.8)
        return x, y, math.atan2(math.sin(yaw), math.cos(yaw))


def run(pilot, fish, t0, t1, rate=30.0, poses=True, on_step=None):
    """Drive ``pilot`` with ``fish`` from ``t0`` to ``t1`` s: each step the fish moves, its
    head pose goes to the pilot (unless ``poses`` is False or a callable(t) that says no),
    the pilot steps and its command (if any) goes to the fish. Returns [(t, text or None,
    state)] and the time reached."""
    out = []
    n = int(round((t1 - t0) * rate))
    t = t0
    for k in range(1, n + 1):
        t = t0 + k / rate
        fish.advance(1.0 / rate)
        if poses is True or (callable(poses) and poses(t)):
            pilot.add_pose(t, *fish.head())
        text = pilot.step(t)
        if text is not None:
            fish.apply(text, t)
        state = pilot.state(t)
        out.append((t, text, state))
        if on_step:
            on_step(t, text, state, fish)
    return out, t
