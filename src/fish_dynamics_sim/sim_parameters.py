"""The sim node's parameters: the tables ``fish-sim`` declares (read-only, but the current).

Data, not glue: the node (:mod:`fish_dynamics_sim.node`), its ``--help`` and the docs'
parameter table are made from these. The virtual camera is a node of its own
(``fish-sim-camera``, :mod:`fish_dynamics_sim.camera_node`) with its own parameters.
"""

from fish_dynamics_sim.simulator import DEFAULT_DT, DEFAULT_POSE
from fish_msgs_py.params import float_range as _range
from fish_msgs_py.robot import PROTOTYPE

#: Parameters that mirror the robot description: name -> (robot -> value, text, extras).
ROBOT_PARAMETERS = {
    'lengths_m': (lambda r: r.lengths_m, 'full link lengths, head first [m]', None),
    'masses_kg': (lambda r: r.masses_kg, 'link masses, head first [kg]', None),
    'height_m': (
        lambda r: r.height_m,
        'ellipse semi-axis a normal to the swimming plane, per link [m]',
        None,
    ),
    'width_m': (
        lambda r: r.width_m,
        'ellipse semi-axis b in the swimming plane, per link [m]',
        None,
    ),
}

#: name -> (default, description, range or None); all read-only: set them at start-up.
PARAMETERS = {
    'C_f': (0.03, 'tangential drag coefficient (eqs. 35, 41)', _range(0, 100)),
    'C_D': (0.2, 'normal drag coefficient (eq. 41)', _range(0, 100)),
    'C_M': (1.0, 'added inertia coefficient of the fluid torque (eq. 35)', _range(0, 100)),
    'C_A': (0.0, 'normal added-mass coefficient (eq. 40)', _range(0, 100)),
    'rho': (1000.0, 'water density [kg/m^3]', _range(0, 1e5)),
    'current_x': (
        0.0,
        'constant current along tank x [m/s] (settable at run time)',
        _range(-10, 10),
    ),
    'current_y': (
        0.0,
        'constant current along tank y [m/s] (settable at run time)',
        _range(-10, 10),
    ),
    'K_p': (100.0, 'PD stiffness of every joint (eq. 47) [N m/rad]', _range(0, 1e6)),
    'K_d': (0.1, 'PD damping of every joint (eq. 47) [N m s/rad]', _range(0, 1e4)),
    'dt': (DEFAULT_DT, 'integration step [s]', _range(1e-5, 0.01)),
    'real_time_factor': (
        1.0,
        'simulated seconds per wall second; /clock is published when it is not 1',
        _range(0.01, 1000),
    ),
    'publish_clock': (False, 'publish /clock even at real time', None),
    'publish_rate': (
        50.0,
        'rate of joint_states and odom in simulated time [Hz]',
        _range(1, 1000),
    ),
    'initial_x': (
        DEFAULT_POSE[0],
        "initial x of fish_head in tank [m] (default: the robot's tank centre)",
        _range(-100, 100),
    ),
    'initial_y': (
        DEFAULT_POSE[1],
        "initial y of fish_head in tank [m] (default: the robot's tank centre)",
        _range(-100, 100),
    ),
    'initial_yaw': (
        DEFAULT_POSE[2],
        'initial heading of fish_head in tank [rad] (+x)',
        _range(-10, 10),
    ),
    'walls': (
        True,
        "the tank's walls stop every link (a contact force with friction along "
        'the wall, see the docs); false: open water, the model without walls',
        None,
    ),
    'tank_length': (
        PROTOTYPE.tank.length_m,
        "the walls' extent along tank x, from the origin [m] (default: the robot's tank)",
        _range(0.1, 100),
    ),
    'tank_width': (
        PROTOTYPE.tank.width_m,
        "the walls' extent along tank y, from the origin [m] (default: the robot's tank)",
        _range(0.1, 100),
    ),
    'servo_max_speed_rad_s': (
        0.0,
        "every joint servo's speed limit: its commanded position follows the target at "
        'most this fast, so a fast beat loses amplitude [rad/s] (0: off; a hobby servo '
        'at 0.1 s per 60 degrees: 10.5)',
        _range(0, 1e4),
    ),
    'servo_max_torque_N_m': (
        0.0,
        "every joint servo's torque limit: the PD torque is clipped to it [N m] (0: off)",
        _range(0, 1e4),
    ),
    'servo_deadband_rad': (
        0.0,
        "every joint servo's deadband: a position error inside it gives no torque [rad] (0: off)",
        _range(0, 0.5),
    ),
    'backend': ('auto', 'integrator backend: auto, numba or numpy', None),
    'target_interpolation': (
        'linear',
        'how targets move between messages: linear (ramp from the last target to '
        'the new one over one message interval: the continuous model, one '
        'interval late) or hold (steps, as a bare servo board; at 50 Hz the '
        'jerky tail adds about 30 % to the cruising speed)',
        None,
    ),
}

#: The parameters of the current, settable at run time.
CURRENT = ('current_x', 'current_y')


def table_for(robot):
    """:data:`PARAMETERS` with the defaults that come from ``robot``'s tank: the initial pose
    at its centre, the walls its extent."""
    tank = robot.tank
    defaults = {
        'initial_x': tank.centre[0],
        'initial_y': tank.centre[1],
        'tank_length': tank.length_m,
        'tank_width': tank.width_m,
    }
    return {
        name: (defaults.get(name, default), text, extras)
        for name, (default, text, extras) in PARAMETERS.items()
    }
