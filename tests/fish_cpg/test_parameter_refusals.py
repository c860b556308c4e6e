"""A parameter refused at run time, by rclpy's range or by the node's own check, shows on
/diagnostics at WARN with its reason for REFUSAL_WARN_S, and ``ros2 param describe`` gives
the smallest value accepted as a range's minimum.

The node runs in this process on a private rclpy context and is never spun: parameters are
set by the same methods the parameter services call, and /diagnostics is read from what
the node would publish (no discovery, no DDS traffic asserted).
"""

import math

import pytest
import rclpy
from rclpy.parameter import Parameter

from fish_cpg.node import CpgNode
from fish_msgs_py.diagnostics import OK, REFUSAL_WARN_S, WARN, Refusals
from fish_msgs_py.errors import GaitCommandError
from fish_msgs_py.gait import FIELDS


class Clock:
    def __init__(self):
        self.now = 100.0

    def __call__(self):
        return self.now


@pytest.fixture(scope='module')
def context():
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    yield ctx
    rclpy.try_shutdown(context=ctx)


@pytest.fixture
def cpg(context):
    node = CpgNode(context=context)
    clock = Clock()
    node.parameter_refusals = Refusals(clock=clock)
    published = []
    node.pub_diag.publish = published.append
    node.test_clock, node.published = clock, published
    yield node
    node.destroy_node()


def status(node):
    node._publish_diagnostics()
    status = node.published[-1].status[0]
    return status.level, status.message, {kv.key: kv.value for kv in status.values}


def test_a_value_below_the_range_is_refused_and_warns_with_rclpys_reason(cpg):
    assert status(cpg)[0] == OK
    result = cpg.set_parameters_atomically([Parameter('frequency', value=-1.0)])
    assert not result.successful
    assert cpg.get_parameter('frequency').value == 1.0  # unchanged
    level, message, values = status(cpg)
    assert level == WARN
    assert 'parameter refused' in message and 'frequency = -1.0' in message
    assert 'out of range' in message
    assert values['parameters_refused'] == '1'


def test_the_open_end_is_refused_and_warns_then_ok_again_after_the_warn_time(cpg):
    result = cpg.set_parameters([Parameter('frequency', value=0.0)])[0]
    assert not result.successful
    level, message, _ = status(cpg)
    assert level == WARN and 'frequency = 0.0' in message
    cpg.test_clock.now += REFUSAL_WARN_S - 0.5
    assert status(cpg)[0] == WARN
    cpg.test_clock.now += 1.0
    level, message, values = status(cpg)
    assert level == OK and 'refused' not in message
    assert values['parameters_refused'] == '1'
    assert 'frequency = 0.0' in values['last_parameter_refusal']


def test_a_refusal_by_the_nodes_own_check_warns_too(context):
    from fish_pilot.node import PilotNode

    pilot = PilotNode(context=context)
    try:
        pilot.parameter_refusals = Refusals(clock=Clock())
        published = []
        pilot.pub_diag.publish = published.append
        enter = pilot.get_parameter('turn_enter').value
        # in turn_exit's own range, but above turn_enter: the pilot's cross-field check
        result = pilot.set_parameters_atomically([Parameter('turn_exit', value=enter + 10)])
        assert not result.successful and 'turn_exit' in result.reason
        pilot._publish_diagnostics()
        status = published[-1].status[0]
        assert status.level == WARN
        assert f'turn_exit = {enter + 10.0!r}' in status.message
        assert 'must not exceed turn_enter' in status.message
    finally:
        pilot.destroy_node()


def test_a_read_only_parameter_set_at_run_time_warns(cpg):
    result = cpg.set_parameters_atomically([Parameter('control_rate', value=20.0)])
    assert not result.successful
    level, message, _ = status(cpg)
    assert level == WARN and 'control_rate' in message


def test_a_whole_number_for_a_float_is_still_taken_once(cpg):
    result = cpg.set_parameters_atomically([Parameter('frequency', value=2)])
    assert result.successful, result.reason
    assert cpg.get_parameter('frequency').value == 2.0
    assert status(cpg)[0] == OK
    assert cpg.parameter_refusals.count == 0


def test_a_refused_gait_command_is_reported_once_as_a_gait_refusal(cpg):
    from std_msgs.msg import String

    # a command the parser takes (driven_joints <= 64) but the cpg's parameters refuse
    # (this robot has 5 joints): one refusal, of the command, not also one of a parameter
    joints = len(cpg.robot.joints)
    cpg._on_gait_command(String(data=f'{{driven_joints: {joints + 1}}}'))
    level, message, values = status(cpg)
    assert level == WARN and 'gait command refused' in message
    assert 'driven_joints' in message
    assert values['commands_refused'] == '1' and values['parameters_refused'] == '0'


@pytest.mark.parametrize(
    'name', [n for n, s in FIELDS.items() if s.kind is float and s.minimum_exclusive]
)
def test_an_open_minimum_is_described_as_the_smallest_value_accepted(cpg, name):
    low = cpg.describe_parameter(name).floating_point_range[0].from_value
    spec = FIELDS[name]
    assert low > spec.minimum
    assert spec.check(low) == low  # the minimum shown is accepted ...
    with pytest.raises(GaitCommandError):
        spec.check(math.nextafter(low, -math.inf))  # ... and nothing below it is


def test_an_open_end_given_at_start_up_is_refused_with_the_rule_as_the_field_states_it(context):
    from rclpy.exceptions import InvalidParameterValueException

    with pytest.raises(InvalidParameterValueException, match=r'R must be > 0 and <= 1000'):
        CpgNode(context=context, parameter_overrides=[Parameter('R', value=0.0)])


def test_the_virtual_camera_reports_a_refused_occlusion_on_its_diagnostics(context):
    from fish_dynamics_sim.camera_node import CameraNode

    camera = CameraNode(
        context=context,
        parameter_overrides=[
            Parameter('camera_rate', value=30.0),
            Parameter('camera_width', value=64),
            Parameter('camera_height', value=48),
        ],
    )
    try:
        camera.parameter_refusals = Refusals(clock=Clock())
        published = []
        camera.pub_diag.publish = published.append
        camera._publish_diagnostics()
        assert published[-1].status[0].level == OK
        result = camera.set_parameters_atomically([Parameter('camera_occlude', value='tail')])
        assert not result.successful
        camera._publish_diagnostics()
        status = published[-1].status[0]
        assert status.level == WARN and "camera_occlude = 'tail'" in status.message
    finally:
        camera.destroy_node()
