"""The heading controller: sign, saturation, anti-windup and a first-order yaw model."""

import math

import pytest
from hypothesis import given
from hypothesis import strategies as st

from fish_msgs_py.contract import YAW_SIGN_OF_POSITIVE_B
from fish_pilot.control import HeadingController

DT = 0.1  # s, a 10 Hz control loop


def test_the_contract_says_a_positive_b_turns_clockwise():
    assert YAW_SIGN_OF_POSITIVE_B == -1


@pytest.mark.parametrize('error', [0.01, 0.3, 1.0, 3.0])
def test_a_counter_clockwise_error_gives_a_negative_b(error):
    # the goal is counter-clockwise of the heading: the fish must turn left, which a
    # negative B does (a positive B turns it clockwise)
    c = HeadingController(kp=2.0, ki=0.0, kd=0.0, b_max=3.0)
    assert c.update(error, DT) < 0
    c.reset()
    assert c.update(-error, DT) > 0
    c.reset()
    assert c.update(0.0, DT) == 0.0


def test_proportional_b_is_minus_kp_times_the_error_below_saturation():
    c = HeadingController(kp=2.0, ki=0.0, kd=0.0, b_max=3.0)
    assert c.update(0.5, DT) == pytest.approx(-1.0)
    assert not c.saturated
    assert c.update(-1.2, DT) == pytest.approx(2.4)


@pytest.mark.parametrize('error', [2.0, 10.0, -2.0, -10.0])
def test_b_saturates_at_b_max(error):
    c = HeadingController(kp=2.0, ki=0.5, kd=0.0, b_max=3.0)
    for _ in range(200):
        b = c.update(error, DT)
        assert abs(b) <= 3.0
    assert b == pytest.approx(-math.copysign(3.0, error))
    assert c.saturated


def test_damping_acts_against_the_turn_under_way():
    # turning counter-clockwise (yaw rate > 0) already: kd adds a clockwise (positive) B
    c = HeadingController(kp=0.0, ki=0.0, kd=1.0, b_max=3.0)
    assert c.update(0.0, DT, yaw_rate=0.5) == pytest.approx(0.5)


class NaiveController:
    """The same PI law with a plain integrator (no anti-windup): the reference for the
    winding up that the real one must avoid."""

    def __init__(self, kp, ki, b_max):
        self.kp, self.ki, self.b_max, self.integral = kp, ki, b_max, 0.0

    def update(self, error, dt):
        self.integral += error * dt
        turn = self.kp * error + self.ki * self.integral
        return -min(self.b_max, max(-self.b_max, turn))


def time_to_push_the_right_way(controller, error, hold_s, dt=DT, limit_s=500.0):
    """Hold ``error`` for ``hold_s``, then flip it: seconds until B pushes against the new
    error (B > 0 for a negative error)."""
    for _ in range(int(round(hold_s / dt))):
        controller.update(error, dt)
    t = 0.0
    while t < limit_s:
        t += dt
        if controller.update(-error, dt) > 0:
            return t
    return math.inf


@pytest.mark.parametrize('kp, ki, error', [(1.0, 0.5, 1.0), (0.5, 0.2, 2.0), (2.0, 1.0, 0.2)])
def test_the_integral_does_not_wind_up_while_saturated(kp, ki, error):
    b_max, hold = 3.0, 200.0
    naive = time_to_push_the_right_way(NaiveController(kp, ki, b_max), error, hold)
    real = time_to_push_the_right_way(HeadingController(kp, ki, 0.0, b_max), error, hold)
    # plain integrator: I = E hold after the hold; after the flip kp (-E) + ki (I - E t) stays
    # > 0 until t = hold - kp / ki
    assert naive == pytest.approx(hold - kp / ki, abs=2 * DT)
    # conditional integration stops once kp E + ki I reaches b_max, so ki I <= b_max - kp E
    # (+ one step); after the flip it pushes the right way once ki (I - E t) < kp E:
    # t <= (b_max - 2 kp E) / (ki E) + one step
    bound = max(0.0, (b_max - 2 * kp * error) / (ki * error)) + 2 * DT + 1e-9
    assert real <= bound
    assert real < naive / 10


@pytest.mark.fuzz
@given(
    st.lists(st.floats(min_value=-4.0, max_value=4.0), min_size=1, max_size=300),
    st.floats(min_value=0.01, max_value=5.0),
    st.floats(min_value=0.0, max_value=20.0),
)
def test_the_integral_stays_within_b_max_over_ki(errors, ki, kp):
    c = HeadingController(kp=kp, ki=ki, kd=0.0, b_max=3.0)
    for e in errors:
        b = c.update(e, DT)
        assert abs(c.integral) <= 3.0 / ki + 1e-12
        assert abs(b) <= 3.0


def closed_loop(kp, ki, goal, disturbance, gain=0.5, lag_s=0.0, duration=120.0, b_max=3.0):
    """heading' = -gain * B + disturbance (a positive B turns clockwise), optionally with a
    first-order lag of the yaw rate: r' = (-gain * B + disturbance - r) / lag_s. B is held
    between 10 Hz control steps; the plant is integrated with 20 Euler substeps."""
    c = HeadingController(kp, ki, 0.0, b_max)
    heading, rate, t, history = 0.0, 0.0, 0.0, []
    sub = 20
    h = DT / sub
    while t < duration:
        b = c.update(goal - heading, DT)
        for _ in range(sub):
            target_rate = -gain * b + disturbance
            if lag_s > 0:
                rate += h * (target_rate - rate) / lag_s
            else:
                rate = target_rate
            heading += h * rate
        t += DT
        history.append((t, heading, b))
    return history


@pytest.mark.parametrize('lag_s', [0.0, 0.3])
@pytest.mark.parametrize('disturbance', [0.0, 0.1, -0.15])
def test_a_heading_step_converges_with_zero_error_despite_a_disturbance(lag_s, disturbance):
    goal = math.radians(90)
    history = closed_loop(kp=2.0, ki=0.5, goal=goal, disturbance=disturbance, lag_s=lag_s)
    late = [abs(goal - heading) for t, heading, _ in history if t > 90.0]
    assert max(late) < 1e-3
    # the B that cancels the disturbance: -gain B + d = 0
    assert history[-1][2] == pytest.approx(disturbance / 0.5, abs=1e-3)


@pytest.mark.parametrize('kp, disturbance', [(2.0, 0.1), (2.0, -0.15), (4.0, 0.2)])
def test_without_the_integral_a_steady_error_of_d_over_g_kp_remains(kp, disturbance):
    gain, goal = 0.5, math.radians(90)
    history = closed_loop(kp=kp, ki=0.0, goal=goal, disturbance=disturbance, gain=gain)
    # at rest heading' = 0 = gain kp (goal - heading) + d, so goal - heading = -d / (gain kp)
    expected = -disturbance / (gain * kp)
    assert goal - history[-1][1] == pytest.approx(expected, abs=1e-6)
    assert abs(expected) > 0.05  # a real error, not a rounding
