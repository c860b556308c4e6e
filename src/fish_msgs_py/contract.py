"""The ROS contract of the suite: names, frames and the sign convention, each defined once.

Nothing here imports rclpy or message packages, so cores, tests and offline tools can use it
on a machine without ROS. The QoS profiles themselves live in :mod:`fish_msgs_py.qos`, built
from the ``QOS_*`` kinds named here.

Sign convention (used by the cpg, the sim, the servo calibration and the tracker):

* Frames follow REP 103. ``tank``: x along the tank's long side, y to the left, z up, origin at
  a tank corner. ``fish_head``: origin at the centre of the rigid head link, x forward along
  the head, y to the fish's left, z up.
* Joints are numbered head to tail: ``joint_1`` joins the head and the first body link,
  ``joint_5`` the last body link and the tail fin.
* A joint angle is the rotation about +z (counter-clockwise seen from above) of the link
  behind the joint relative to the link in front of it. Because the links behind point
  backwards, a **positive joint angle swings the tail to the fish's right** (-y of
  ``fish_head``).
* The paper's body curve h(x, t) (eq. 7) is drawn in the *curve frame*: ``fish_head``
  rotated by 180 degrees about z, with its origin at the first driven joint. x runs from
  that joint towards the tail, and **h > 0 is to the fish's right**. Being a proper rotation
  it keeps angles: the paper's alpha_i (eq. 46) is the joint angle on the wire, unchanged.
* Hence a positive offset B bends the body to the right and the fish turns to its right:
  clockwise seen from above, a negative yaw rate in ``tank``
  (:data:`YAW_SIGN_OF_POSITIVE_B` = -1). The paper's sign agrees: its positive-B S-turn turns
  the fish clockwise (section IV-B).
* The mirror image of a gait is not B -> -B alone: alpha = b + m cos(phi) is mirrored by
  B -> -B together with R -> 1/R (and the phase shifted by pi), which keeps the fast stroke
  the one towards the bent side. A C-turn to the left is therefore B = -5, M = 5, R = 0.1,
  k = pi/8, which Table I as written (R > 1 for C-turns) reports as ``unclassified``;
  B = -5 with R = 10 bends slowly and restores fast, and turns the fish far less.
"""

from fish_msgs_py.errors import FishMsgsError
from fish_msgs_py.robot import PROTOTYPE

NAMESPACE = '/fish'

# Topics, relative to the node namespace unless they start with '/'.
TOPIC_GAIT_COMMAND = 'gait_command'
TOPIC_GAIT = 'gait'
TOPIC_CPG_STATE = 'cpg_state'
TOPIC_BODY_CURVE = 'body_curve'
TOPIC_BODY_CURVE_MARKER = 'body_curve_marker'
TOPIC_JOINT_TARGETS = 'joint_targets'
TOPIC_JOINT_STATES = 'joint_states'
TOPIC_ODOM = 'odom'
TOPIC_HEAD_POSE = 'head_pose'
TOPIC_HEAD_TWIST = 'head_twist'
TOPIC_TRACKER_STATE = 'tracker_state'
TOPIC_MEASURED_JOINT_STATES = 'measured_joint_states'
TOPIC_MEASURED_BODY = 'measured_body'
TOPIC_IMAGE = '/camera/image_raw'
TOPIC_CAMERA_INFO = '/camera/camera_info'
TOPIC_CLOCK = '/clock'
TOPIC_DIAGNOSTICS = '/diagnostics'
TOPIC_ESTOP = 'estop'
TOPIC_PILOT_GOAL = 'pilot/goal'
TOPIC_PILOT_WAYPOINTS = 'pilot/waypoints'
TOPIC_PILOT_COMMAND = 'pilot/command'
TOPIC_PILOT_STATE = 'pilot/state'
TOPIC_PILOT_PATH = 'pilot/path'
TOPIC_MEASURED_JOINT_STATES = 'measured_joint_states'

# QoS kinds (see fish_msgs_py.qos for the profiles).
QOS_COMMAND = 'command'  # reliable, volatile, depth 10
QOS_LATCHED = 'latched'  # reliable, transient local, depth 1
QOS_SENSOR = 'sensor'  # best effort, volatile, depth 5 (qos_profile_sensor_data)
QOS_TARGETS = 'targets'  # reliable, volatile, depth 5
QOS_RELIABLE = 'reliable'  # reliable, volatile, depth 10
QOS_DEFAULT = 'default'  # rclpy's default (reliable, volatile, depth 10)

#: topic -> (ROS type, QoS kind): the contract's topic table (docs/reference/contract.md).
TOPICS = {
    TOPIC_GAIT_COMMAND: ('std_msgs/msg/String', QOS_COMMAND),
    TOPIC_GAIT: ('std_msgs/msg/String', QOS_LATCHED),
    TOPIC_CPG_STATE: ('std_msgs/msg/Float64MultiArray', QOS_SENSOR),
    TOPIC_BODY_CURVE: ('geometry_msgs/msg/PolygonStamped', QOS_SENSOR),
    TOPIC_BODY_CURVE_MARKER: ('visualization_msgs/msg/Marker', QOS_SENSOR),
    TOPIC_JOINT_TARGETS: ('sensor_msgs/msg/JointState', QOS_TARGETS),
    TOPIC_JOINT_STATES: ('sensor_msgs/msg/JointState', QOS_SENSOR),
    TOPIC_ODOM: ('nav_msgs/msg/Odometry', QOS_RELIABLE),
    TOPIC_HEAD_POSE: ('geometry_msgs/msg/PoseStamped', QOS_SENSOR),
    TOPIC_HEAD_TWIST: ('geometry_msgs/msg/TwistStamped', QOS_SENSOR),
    TOPIC_TRACKER_STATE: ('std_msgs/msg/String', QOS_LATCHED),
    TOPIC_MEASURED_JOINT_STATES: ('sensor_msgs/msg/JointState', QOS_SENSOR),
    TOPIC_MEASURED_BODY: ('geometry_msgs/msg/PolygonStamped', QOS_SENSOR),
    TOPIC_IMAGE: ('sensor_msgs/msg/Image', QOS_SENSOR),
    TOPIC_CAMERA_INFO: ('sensor_msgs/msg/CameraInfo', QOS_SENSOR),
    TOPIC_CLOCK: ('rosgraph_msgs/msg/Clock', QOS_DEFAULT),
    TOPIC_DIAGNOSTICS: ('diagnostic_msgs/msg/DiagnosticArray', QOS_DEFAULT),
    TOPIC_ESTOP: ('std_msgs/msg/Bool', QOS_LATCHED),
    TOPIC_PILOT_GOAL: ('geometry_msgs/msg/PoseStamped', QOS_COMMAND),
    TOPIC_PILOT_WAYPOINTS: ('nav_msgs/msg/Path', QOS_COMMAND),
    TOPIC_PILOT_COMMAND: ('std_msgs/msg/String', QOS_COMMAND),
    TOPIC_PILOT_STATE: ('std_msgs/msg/String', QOS_LATCHED),
    TOPIC_PILOT_PATH: ('nav_msgs/msg/Path', QOS_LATCHED),
}

FRAME_TANK = 'tank'
FRAME_FISH_HEAD = 'fish_head'
FRAME_CAMERA = 'camera'

# The prototype's numbers, from its robot file (fish_msgs_py/data/robots/prototype.yaml):
#: Number of actuated joints of the prototype (five servos, head to tail).
N_JOINTS = PROTOTYPE.n_joints
#: Full lengths of the prototype's links behind the head, head to tail (section IV-D), m.
DRIVEN_LINK_LENGTHS_M = PROTOTYPE.driven_link_lengths_m
#: Full length of the rigid head link, m.
HEAD_LENGTH_M = PROTOTYPE.head_length_m

#: Sign of the tank-frame yaw rate that a positive offset B produces (see module doc).
YAW_SIGN_OF_POSITIVE_B = -1
#: Side of the fish that a positive joint angle, a positive h and a positive B bend towards.
POSITIVE_BEND_SIDE = 'right'


def joint_names(n=N_JOINTS):
    """Joint names ``joint_1`` .. ``joint_n``, head to tail."""
    if n < 1:
        raise FishMsgsError(f'a fish has at least one joint; received n={n}')
    return [f'joint_{i}' for i in range(1, n + 1)]


JOINT_NAMES = tuple(joint_names())
