"""The sim's virtual overhead camera, ``fish-sim-camera``: odom in, camera frames out.

A node of its own beside ``fish-sim`` (``fish up`` starts and supervises both; ``fish up
--without sim_camera`` leaves it out). It stands where a real camera driver stands: frames
are large, so this participant loads the shared-memory Fast DDS profile, while the sim's
50 Hz loop has none and can never be held up by a shared-memory port opening when a
participant joins (see :mod:`fish_msgs_py.dds`). Each frame shows the head pose of an odom
message and carries its stamp, at ``camera_rate`` frames per second of the sim's time, so
the tracker's poses match odom by stamp exactly. With body markers
(``camera_body_markers``) it also takes ``joint_states`` and draws a frame with the joint
angles of the same stamp (the sim stamps both alike); a frame whose joint states have not
come by the next due frame is drawn without body markers. With every frame it publishes
``/camera/camera_info`` (the same stamp and frame): the true lens, K, plumb_bob D, R the
identity and P = [K | 0] (a pinhole's, D all zeros, without ``camera_k1`` .. ``camera_k3``).
"""

import dataclasses
import sys

from rcl_interfaces.msg import ParameterDescriptor, SetParametersResult
from sensor_msgs.msg import CameraInfo, Image

from fish_dynamics_sim.camera import OCCLUDE, CameraConfig, VirtualCamera, lens_for
from fish_dynamics_sim.simulator import SimulationError
from fish_msgs_py import contract, convert, qos
from fish_msgs_py.diagnostics import OK
from fish_msgs_py.params import FishNode, declare_read_only, declare_robot, help_text
from fish_msgs_py.params import float_range as _range

#: Joint states kept to draw the body markers with the angles of a frame's stamp.
ANGLES_KEPT = 50
#: A frame whose own joint states were not taken is drawn with those interpolated between
#: the two around it, or the nearest, within this, s.
NEAREST_S = 0.05
NODE_NAME = 'sim_camera'

#: name -> (default, description, range); all read-only but camera_occlude.
PARAMETERS = {
    'camera_rate': (
        30.0,
        'frames per simulated second on /camera/image_raw [Hz]',
        _range(0.1, 240),
    ),
    'camera_width': (640, "image width [px] (the image spans the robot's tank)", None),
    'camera_height': (480, 'image height [px] (spans the tank)', None),
    'camera_encoding': ('rgb8', 'rgb8, bgr8 or mono8', None),
    'camera_noise': (0.0, 'sensor noise, sigma per channel (0..255)', _range(0, 100)),
    'camera_blur_px': (0.0, 'blur, Gaussian sigma [px]', _range(0, 20)),
    'camera_lighting_gradient': (
        0.0,
        'brightness falls by this fraction across the image',
        _range(0, 0.95),
    ),
    'camera_occlude': (
        '',
        "hide a marker: '', 'front', 'rear' or 'both' (settable at run "
        'time on /fish/sim_camera, to test losing the fish)',
        None,
    ),
    'camera_distractors': (
        [0.0],
        "flat x0, y0, x1, y1, ... [m] of blobs of the front marker's colour; [0.0]: none",
        None,
    ),
    'camera_seed': (0, 'seed of the camera noise', None),
    'camera_body_markers': (
        'none',
        "body markers to draw: 'none' (default: a camera as "
        "light as before), 'robot' (the robot file's points), "
        'or chain point names joined by commas (joint_1, ..., '
        'tail_tip)',
        None,
    ),
    'camera_body_marker_rgb': ([45.0, 60.0, 225.0], 'body marker colour, R, G, B (0..255)', None),
    'camera_body_marker_radius_m': (0.0, "body marker radius [m]; 0: the robot's", _range(0, 0.5)),
    'camera_k1': (0.0, 'lens: plumb_bob radial k1 (e.g. -0.25, a wide webcam); 0: none', None),
    'camera_k2': (0.0, 'lens: plumb_bob radial k2', None),
    'camera_p1': (0.0, 'lens: plumb_bob tangential p1', None),
    'camera_p2': (0.0, 'lens: plumb_bob tangential p2', None),
    'camera_k3': (0.0, 'lens: plumb_bob radial k3', None),
    'camera_height_m': (
        1.5,
        "the camera's height above the water plane [m] (with a lens: its rays' angles)",
        _range(0.1, 100),
    ),
    'camera_vignetting': (
        0.0,
        'brightness lost at the image corners (fraction, quadratic from the centre)',
        _range(0, 0.95),
    ),
    'camera_board': (
        '',
        'a checkerboard on the water: checkerboard:COLSxROWS:SQUARE_M[:X:Y[:YAW_DEG'
        "[:TILT_DEG]]] (inner corners); '': none",
        None,
    ),
    'camera_aruco': (
        [0.0],
        'ArUco markers (DICT_4X4_50, need OpenCV) on the water: flat id, x, y, side [m], ...; '
        '[0.0]: none',
        None,
    ),
}


def body_points(value, robot):
    """The chain points of ``camera_body_markers`` (see its description)."""
    value = str(value).strip()
    if value == 'robot':
        return tuple(robot.body_markers.points)
    if value in ('none', ''):
        return ()
    return tuple(v.strip() for v in value.split(',') if v.strip())


def camera_from_parameters(p, robot, build=True):
    """The :class:`VirtualCamera` of the camera parameters ``p`` and a robot (``build``
    False: only their check, without the lens table and the targets drawn; None)."""
    flat = list(p['camera_distractors'])
    flat = [] if flat == [0.0] else flat
    if len(flat) % 2:
        raise SimulationError(f'camera_distractors is a flat x, y list; received {flat}')
    aruco = list(p.get('camera_aruco', [0.0]))
    aruco = [] if aruco == [0.0] else aruco
    if len(aruco) % 4:
        raise SimulationError(
            f'camera_aruco is a flat list of id, x, y, side [m] per marker; received {aruco}'
        )
    try:
        config = CameraConfig(
            width=p['camera_width'],
            height=p['camera_height'],
            tank_size=robot.tank.size,
            marker_distance_m=robot.markers.distance_m,
            marker_radius_m=robot.markers.radius_m,
            head_semi_axes_m=(0.5 * robot.head_length_m, 0.02),
            encoding=p['camera_encoding'],
            noise_sigma=p['camera_noise'],
            blur_sigma_px=p['camera_blur_px'],
            lighting_gradient=p['camera_lighting_gradient'],
            occlude=p['camera_occlude'],
            distractors=[(x, y, 'front') for x, y in zip(flat[::2], flat[1::2], strict=True)],
            body_points=body_points(p['camera_body_markers'], robot),
            body_rgb=tuple(int(v) for v in p['camera_body_marker_rgb']),
            body_marker_radius_m=p['camera_body_marker_radius_m'] or (robot.body_markers.radius_m),
            head_length_m=robot.head_length_m,
            link_lengths_m=robot.driven_link_lengths_m,
            joint_names=tuple(robot.joints),
            link_widths_m=tuple(robot.width_m),
            k1=p.get('camera_k1', 0.0),
            k2=p.get('camera_k2', 0.0),
            p1=p.get('camera_p1', 0.0),
            p2=p.get('camera_p2', 0.0),
            k3=p.get('camera_k3', 0.0),
            camera_height_m=p.get('camera_height_m', 1.5),
            vignetting=p.get('camera_vignetting', 0.0),
            board=p.get('camera_board', ''),
            aruco=tuple(tuple(aruco[i : i + 4]) for i in range(0, len(aruco), 4)),
        )
        if not build:
            lens_for(config.check())
            return None
        return VirtualCamera(config, rng=p['camera_seed'])
    except ValueError as exc:
        raise SimulationError(str(exc)) from None


def camera_info(lens):
    """The ``sensor_msgs/CameraInfo`` of a :class:`fish_msgs_py.lens.Lens` (no header)."""
    f = lens.camera_info_fields()
    msg = CameraInfo()
    msg.width, msg.height = f['width'], f['height']
    msg.distortion_model = f['distortion_model']
    msg.d, msg.k, msg.r, msg.p = f['d'], f['k'], f['r'], f['p']
    return msg


#: Period of the camera's /diagnostics, s (wall).
DIAGNOSTICS_PERIOD_S = 1.0


class CameraNode(FishNode):
    """Renders a frame from odom every 1 / camera_rate seconds of the odom stamps."""

    def __init__(self, **kwargs):
        super().__init__(NODE_NAME, namespace=contract.NAMESPACE, **kwargs)
        robot, _ = declare_robot(self)
        p = declare_read_only(self, {k: v for k, v in PARAMETERS.items() if k != 'camera_occlude'})
        self.declare_parameter(
            'camera_occlude',
            '',
            ParameterDescriptor(
                description=PARAMETERS['camera_occlude'][1],
                additional_constraints="one of '', front, rear, both",
            ),
        )
        p['camera_occlude'] = self.get_parameter('camera_occlude').value
        self.camera = camera_from_parameters(p, robot)
        self.add_on_set_parameters_callback(self._on_parameters)
        self.period = 1.0 / p['camera_rate']
        self._next = None
        self.frames = 0
        self.pub = qos.publisher(self, contract.TOPIC_IMAGE)
        self.pub_info = qos.publisher(self, contract.TOPIC_CAMERA_INFO)
        self.info = camera_info(self.camera.lens)
        # the newest odom only: a camera slower than its rate (1280 x 720 with noise takes
        # 150 ms a frame on a busy machine) drops frames, as a real one would, rather than
        # drawing a backlog later and later
        qos.subscription(self, contract.TOPIC_ODOM, self._on_odom, depth=1)
        self.joint_names = list(robot.joints)
        self._angles = {}  # stamp -> joint angles, the last few
        self._pending = None  # (stamp, odom) of a due frame waiting for its joint states
        if self.camera.config.body_points:
            # the newest joint states too: a frame's angles are its stamp's, else those
            # interpolated between the two around it. (Not a deeper queue: the executor
            # takes one message per subscription per wait, so while slow frames are drawn
            # in the callback a deep queue falls behind by up to its depth, and frames then
            # have no angles within NEAREST_S: no markers at all, with noise at 1280 x 720.
            # Drawing in a thread of its own would let it keep every state.)
            qos.subscription(self, contract.TOPIC_JOINT_STATES, self._on_joints, depth=1)
        # its own /diagnostics: the frames drawn, and a refused camera_occlude (WARN, 10 s)
        self.pub_diag = qos.publisher(self, contract.TOPIC_DIAGNOSTICS)
        self.create_timer(DIAGNOSTICS_PERIOD_S, self._publish_diagnostics)
        self.get_logger().info(
            f'virtual camera up: {p["camera_width"]} x '
            f'{p["camera_height"]} {p["camera_encoding"]} at '
            f'{p["camera_rate"]:g} Hz of sim time'
        )

    def _publish_diagnostics(self):
        cfg = self.camera.config
        self.publish_status(
            'virtual camera',
            'sim camera',
            OK,
            f'drawing at {1.0 / self.period:g} Hz of sim time',
            {'frames': self.frames, 'occlude': repr(cfg.occlude)},
        )

    def _on_parameters(self, params):
        for param in params:
            if param.name == 'camera_occlude':
                if param.value not in OCCLUDE:
                    return SetParametersResult(
                        successful=False,
                        reason=f"camera_occlude must be one of '', front, "
                        f'rear, both; received {param.value!r}',
                    )
                self.camera.config = dataclasses.replace(self.camera.config, occlude=param.value)
                self.get_logger().info(f'camera_occlude now {param.value!r}')
        return SetParametersResult(successful=True)

    def _on_odom(self, msg):
        t = convert.time_seconds(msg.header.stamp)
        if self._next is None or t < self._next - 2 * self.period:  # first, or time went back
            self._next = t
        if t + 1e-9 < self._next:
            return
        # the sim's own schedule: a frame at the first state at or after one is due
        self._next = max(self._next + self.period, t)
        if not self.camera.config.body_points:
            self._publish(msg)
            return
        if self._pending is not None:  # its joint states never came: the nearest ones
            self._publish(self._pending[1], self._angles_at(self._pending[0]))
        key = (msg.header.stamp.sec, msg.header.stamp.nanosec)
        angles = self._angles_at(key, exact=True)
        if angles is not None:
            self._pending = None
            self._publish(msg, angles)
        else:
            self._pending = (key, msg)

    def _on_joints(self, msg):
        try:
            by_name = dict(zip(msg.name, msg.position, strict=True))
            angles = [float(by_name[n]) for n in self.joint_names]
        except (KeyError, ValueError):
            return
        key = (msg.header.stamp.sec, msg.header.stamp.nanosec)
        self._angles[key] = angles
        while len(self._angles) > ANGLES_KEPT:
            self._angles.pop(next(iter(self._angles)))
        if self._pending is not None and self._pending[0] <= key:
            # its own, or one after it (its own was not taken): interpolated to its stamp
            (pending, odom), self._pending = self._pending, None
            self._publish(odom, self._angles_at(pending))

    def _angles_at(self, key, exact=False):
        """The joint angles at stamp ``key``: its own; else (unless ``exact``, and then
        also when the two around it are known) interpolated between the stored ones around
        it, or the nearest, within NEAREST_S; None when there are none."""
        if key in self._angles:
            return self._angles[key]
        t = key[0] + key[1] * 1e-9
        before = after = None
        for k in self._angles:
            s = k[0] + k[1] * 1e-9
            if s < t and (before is None or s > before[0]):
                before = (s, k)
            elif s > t and (after is None or s < after[0]):
                after = (s, k)
        if before and after and after[0] - before[0] <= 2 * NEAREST_S:
            w = (t - before[0]) / (after[0] - before[0])
            a, b = self._angles[before[1]], self._angles[after[1]]
            return [(1 - w) * x + w * y for x, y in zip(a, b, strict=True)]
        if exact:
            return None
        near = min((x for x in (before, after) if x), default=None, key=lambda x: abs(x[0] - t))
        return self._angles[near[1]] if near and abs(near[0] - t) <= NEAREST_S else None

    def _publish(self, msg, joint_angles=None):
        p, q = msg.pose.pose.position, msg.pose.pose.orientation
        yaw = convert.yaw_of(q)
        pixels = self.camera.render(p.x, p.y, yaw, joint_angles)
        image = Image()
        image.header.stamp = msg.header.stamp
        image.header.frame_id = contract.FRAME_CAMERA
        image.height, image.width = pixels.shape[:2]
        image.encoding = self.camera.config.encoding
        image.step = image.width * (1 if pixels.ndim == 2 else 3)
        image.data = pixels.tobytes()
        self.pub.publish(image)
        self.info.header = image.header
        self.pub_info.publish(self.info)
        self.frames += 1


def _help():
    return help_text(
        [
            'usage: fish-sim-camera [--ros-args -p NAME:=VALUE ... --params-file FILE]',
            '',
            "The sim's virtual overhead camera, beside fish-sim (fish up starts both):",
            'subscribes /fish/odom (and /fish/joint_states for body markers); publishes',
            '/camera/image_raw with the odom stamps.',
        ],
        PARAMETERS,
        derived={},
    )


def main(args=None):
    from fish_msgs_py.runner import run_node

    return run_node(
        CameraNode, 'fish-sim-camera', _help(), (SimulationError,), args, large_data=True
    )


if __name__ == '__main__':
    sys.exit(main())
