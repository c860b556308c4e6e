"""Calibration: the pulse formula, direction, limits, rate limit, files and their errors."""

import math

import numpy as np
import pytest
import yaml

from fish_servo_driver.calibration import Calibration, JointCalibration
from fish_servo_driver.errors import CalibrationError


def two_joints():
    return Calibration(
        {
            'joint_1': JointCalibration(
                channel=3,
                neutral_us=1450.0,
                direction=1,
                us_per_rad=600.0,
                min_rad=-0.5,
                max_rad=0.8,
            ),
            'joint_2': JointCalibration(
                channel=7,
                neutral_us=1600.0,
                direction=-1,
                us_per_rad=500.0,
                min_us=1000.0,
                max_us=1900.0,
                max_speed_rad_s=2.0,
            ),
        }
    )


def test_pulses_follow_neutral_plus_direction_times_scale():
    cal = two_joints()
    pulses = cal.to_pulses([0.25, 0.4])
    assert pulses[0] == pytest.approx(1450.0 + 600.0 * 0.25)
    assert pulses[1] == pytest.approx(1600.0 - 500.0 * 0.4)
    np.testing.assert_allclose(cal.to_angles(pulses), [0.25, 0.4])
    assert cal.channels == [3, 7]


def test_angle_limits_and_pulse_limits_both_clamp_and_are_reported():
    cal = two_joints()
    angles, clamped = cal.limit_angles([1.0, -1.0])
    # joint_1: max_rad 0.8; joint_2: direction -1, so -1 rad wants 2100 us > max_us 1900
    assert angles[0] == 0.8
    assert cal.to_pulses(angles)[1] == pytest.approx(1900.0)
    assert angles[1] == pytest.approx(-(1900.0 - 1600.0) / 500.0)
    assert clamped.tolist() == [True, True]
    _, clamped = cal.limit_angles([0.1, 0.1])
    assert clamped.tolist() == [False, False]


def test_rate_limit_caps_the_step_per_send():
    cal = two_joints()
    out, slowed = cal.rate_limit([0.0, 0.0], [0.5, 0.5], dt=0.01)
    assert out[0] == pytest.approx(0.2)  # default 20 rad/s * 0.01 s
    assert out[1] == pytest.approx(0.02)  # 2 rad/s * 0.01 s
    assert slowed.tolist() == [True, True]


def test_yaml_file_round_trips_and_fills_defaults(tmp_path):
    path = tmp_path / 'cal.yaml'
    path.write_text(
        yaml.safe_dump(
            {
                'joints': {
                    'joint_1': {'channel': 2, 'neutral_us': 1510, 'direction': -1},
                    'joint_2': {'channel': 5},
                }
            }
        )
    )
    cal = Calibration.from_yaml(path)
    assert cal.names == ['joint_1', 'joint_2'] and cal.channels == [2, 5]
    assert cal.neutral_us.tolist() == [1510.0, 1500.0]
    assert cal.direction.tolist() == [-1, 1]
    assert cal.us_per_rad[1] == pytest.approx(2000 / math.pi)
    again = Calibration.from_mapping(cal.to_mapping())
    assert again.to_mapping() == cal.to_mapping()


@pytest.mark.parametrize(
    'joints, match',
    [
        ({'joint_1': {'channel': 0, 'direction': 2}}, 'joint_1: direction must be 1 or -1'),
        ({'joint_1': {'channel': 0, 'us_per_rad': -3}}, 'us_per_rad must be > 0'),
        ({'joint_1': {'channel': 0, 'min_rad': 1, 'max_rad': 0}}, 'min_rad must be below max_rad'),
        ({'joint_1': {'channel': 0, 'neutral_us': 3000}}, 'neutral_us must be within'),
        ({'joint_1': {'channel': 0}, 'joint_2': {'channel': 0}}, 'share a channel'),
        ({'joint_1': {'channel': 0, 'neutral': 1500}}, "unknown field\\(s\\) \\['neutral'\\]"),
        ({'joint_1': {'channel': 0, 'max_us': 'high'}}, 'max_us must be a number'),
        ({'joint_1': {'channel': 1.5}}, 'channel must be an integer'),
        ({'joint_1': {'channel': 0, 'max_speed_rad_s': float('nan')}}, 'must be a finite number'),
    ],
)
def test_bad_calibrations_name_the_joint_and_field(joints, match):
    with pytest.raises(CalibrationError, match=match):
        Calibration.from_mapping({'joints': joints})


def test_missing_or_broken_files_say_so(tmp_path):
    with pytest.raises(CalibrationError, match='No such file'):
        Calibration.from_yaml(tmp_path / 'nope.yaml')
    bad = tmp_path / 'bad.yaml'
    bad.write_text('joints: [1, 2')
    with pytest.raises(CalibrationError, match='not valid YAML'):
        Calibration.from_yaml(bad)
    bad.write_text('- 1\n- 2\n')
    with pytest.raises(CalibrationError, match='"joints" mapping'):
        Calibration.from_yaml(bad)


def test_arrays_of_the_wrong_length_are_refused():
    with pytest.raises(CalibrationError, match='neutral_us has 2 values for 3 joints'):
        Calibration.from_arrays(['joint_1', 'joint_2', 'joint_3'], neutral_us=[1500, 1500])


def test_a_channel_that_is_not_a_number_is_refused():
    with pytest.raises(CalibrationError, match="channel must be an integer, received 'a'"):
        Calibration.from_mapping({'joints': {'joint_1': {'channel': 'a'}}})
