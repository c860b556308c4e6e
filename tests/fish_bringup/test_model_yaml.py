"""`fish fit`'s model.yaml is a parameter file the sim node accepts: every name one of its
declared parameters, every value of the declared type and within the declared range (rclpy
refuses anything else at start-up). rclpy parses the file; no node, no DDS."""

import pytest

from fish_bringup.cli import main

rclpy_parameter = pytest.importorskip('rclpy.parameter', reason='the node side needs rclpy')
from fish_dynamics_sim.node import PARAMETERS  # noqa: E402


def test_model_yaml_holds_only_the_sim_node_s_parameters_with_their_types(tmp_path):
    table = tmp_path / 'runs.csv'
    table.write_text('gait,frequency,mean_speed_m_s,duration_s\nc_turn,1,0.03,4\n')
    out = tmp_path / 'fit'
    assert (
        main(
            [
                'fit',
                str(table),
                '--free',
                'C_D',
                '--free',
                'K_p',
                '--free',
                'servo_max_speed_rad_s=5:50',
                '--set',
                'walls=1',
                '--set',
                'K_d=0.2',
                '--set',
                'current_x=0.01',
                '--set',
                'tank_length=3',
                '--evaluations',
                '2',
                '-o',
                str(out),
            ]
        )
        == 0
    )
    params = rclpy_parameter.parameter_dict_from_yaml_file(
        str(out / 'model.yaml'), use_wildcard=True
    )
    assert set(params) == {
        'C_D',
        'K_p',
        'servo_max_speed_rad_s',
        'walls',
        'K_d',
        'current_x',
        'tank_length',
    }
    Type = rclpy_parameter.Parameter.Type
    for name, msg in params.items():
        assert name in PARAMETERS, name
        default, _, extras = PARAMETERS[name]
        assert msg.value.type == Type.from_parameter_value(default).value, name
        if extras and 'floating_point_range' in extras:
            (r,) = extras['floating_point_range']
            assert r.from_value <= msg.value.double_value <= r.to_value, name
    assert params['walls'].value.bool_value is True
