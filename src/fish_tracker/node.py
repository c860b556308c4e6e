"""The tracker node: overhead frames in; the head pose, its velocity and the track state out.

Publishes ``head_pose`` only when both markers are found (stamped with the image's stamp),
``head_twist`` (the filter's velocity and yaw rate, in ``tank``), ``tracker_state``
(latched: ``tracking`` or ``lost: <reason>``, on every change) and ``/diagnostics``. With
body markers (``body_markers`` > 0, by default the robot file's), also
``measured_joint_states`` (the joint angles, the image's stamp; NaN for a joint whose two
links were not both seen) and ``measured_body`` (the head's centre and the body markers
found, head to tail, in ``tank``), for every frame whose head was found and whose body
markers could be ordered; ``/diagnostics`` counts the rest.

**The lens.** With ``camera_info_file`` (a camera_calibration YAML) or, without it, the
``/camera/camera_info`` messages, the marker centroids are undistorted before the
homography (the frame never is). A camera_info that cannot be used (another resolution than
the frames', a zero focal length, a model other than plumb_bob) is refused with the reason,
ERROR on ``/diagnostics``, and the lens in use (or none) is kept.
"""

import sys
import time
from collections import deque

import numpy as np
from geometry_msgs.msg import PoseStamped, TwistStamped
from rcl_interfaces.msg import ParameterDescriptor
from std_msgs.msg import String

from fish_msgs_py import contract, convert, qos
from fish_msgs_py.diagnostics import ERROR, OK, WARN, diagnostic_status
from fish_msgs_py.lens import Lens, LensError
from fish_msgs_py.params import FishNode, declare_read_only, declare_robot, help_text
from fish_msgs_py.params import float_range as _f
from fish_msgs_py.params import int_range as _i
from fish_msgs_py.robot import PROTOTYPE
from fish_msgs_py.runner import run_node
from fish_tracker.body import BODY_MARKERS_HELP, BODY_PARAMETERS, body_config
from fish_tracker.calibration import load_tank
from fish_tracker.detect import GREEN, RED, BlobLimits, MarkerColour
from fish_tracker.errors import TrackerError
from fish_tracker.image import decode
from fish_tracker.tracker import POSITIONS, Tracker, TrackerConfig

NODE_NAME = 'tracker'
#: ``tracker_state`` after ``image_timeout`` without an image.
NO_IMAGES = 'lost: no images'


_L = BlobLimits()
_C = TrackerConfig()
#: Parameters that mirror the robot description: name -> (robot -> value, text, extras).
ROBOT_PARAMETERS = {
    'marker_distance_m': (
        lambda r: r.markers.distance_m,
        'distance between the two markers [m]',
        _f(0.001, 10),
    ),
    'marker_radius_m': (
        lambda r: r.markers.radius_m,
        'marker radius, for the coarse search [m]',
        _f(0.0005, 1),
    ),
    'tank_length_m': (
        lambda r: r.tank.length_m,
        'tank x extent for the default calibration [m]',
        _f(0.01, 1000),
    ),
    'tank_width_m': (
        lambda r: r.tank.width_m,
        'tank y extent for the default calibration [m]',
        _f(0.01, 1000),
    ),
}

#: name -> (default, description, descriptor extras); read-only: set them at start-up.
PARAMETERS = {
    'front_hue_min': (
        RED.hue_min,
        'front marker hue range start [deg] (wraps past 360)',
        _f(0, 360),
    ),
    'front_hue_max': (RED.hue_max, 'front marker hue range end [deg]', _f(0, 360)),
    'front_sat_min': (RED.sat_min, 'front marker lowest saturation (0..1)', _f(0, 1)),
    'front_val_min': (RED.val_min, 'front marker lowest value (0..1)', _f(0, 1)),
    'rear_hue_min': (GREEN.hue_min, 'rear marker hue range start [deg]', _f(0, 360)),
    'rear_hue_max': (GREEN.hue_max, 'rear marker hue range end [deg]', _f(0, 360)),
    'rear_sat_min': (GREEN.sat_min, 'rear marker lowest saturation (0..1)', _f(0, 1)),
    'rear_val_min': (GREEN.val_min, 'rear marker lowest value (0..1)', _f(0, 1)),
    **{
        name: (default, text, _f(*limits))
        for name, (default, text, limits) in BODY_PARAMETERS.items()
    },
    'min_area': (_L.min_area, 'smallest marker blob [px]', _f(1, 1e6)),
    'max_area': (_L.max_area, 'largest marker blob [px]', _f(1, 1e7)),
    'min_fill': (_L.min_fill, 'lowest blob area over its bounding box (a disc: 0.785)', _f(0, 1)),
    'max_aspect': (_L.max_aspect, 'highest bounding-box aspect ratio of a blob', _f(1, 100)),
    'distance_tolerance': (
        _C.distance_tolerance,
        'accepted relative error of the marker distance',
        _f(0.01, 0.99),
    ),
    'position': (
        _C.position,
        'head position: ' + ' or '.join(POSITIONS) + ' (midpoint: the centre between the markers)',
        {},
    ),
    'roi_margin_px': (
        _C.roi_margin_px,
        'margin of the region of interest around the last markers [px]',
        _f(2, 10000),
    ),
    'coarse_stride': (
        _C.coarse_stride,
        'pixel step of the full-frame search; 0: from the marker size',
        _i(0, 16),
    ),
    'mono_threshold': (
        _C.mono_threshold,
        'mono8 frames: lowest brightness of a marker (0..1)',
        _f(0, 1),
    ),
    'filter_alpha': (_C.filter_alpha, 'alpha of the velocity filter', _f(0.01, 1)),
    'filter_beta': (_C.filter_beta, 'beta of the velocity filter', _f(0.0, 2)),
    'image_timeout': (
        1.0,
        'seconds without an image before tracker_state says "lost: no '
        'images" and /diagnostics warns with the age [s]',
        _f(0.05, 600),
    ),
    'image_points': (
        [0.0],
        'calibration: flat u0, v0, u1, v1, ... [px] of >= 4 points; [0.0]: '
        'the image corners (top-left, top-right, bottom-right, '
        'bottom-left)',
        {},
    ),
    'tank_points': (
        [0.0],
        'calibration: flat x0, y0, ... [m] of the same points in tank; [0.0]: the tank corners',
        {},
    ),
    'calibration_file': (
        '',
        'calibration: the homography file of fish calibrate tank (instead of image_points '
        "and tank_points); '': none",
        {},
    ),
    'camera_info_file': (
        '',
        'the lens: a camera_calibration YAML (camera.yaml); the marker centroids are '
        "undistorted with it. '': /camera/camera_info's, when it is published",
        {},
    ),
}


class TrackerNode(FishNode):
    """ROS wrapper of :class:`~fish_tracker.tracker.Tracker`."""

    def __init__(self, **kwargs):
        super().__init__(NODE_NAME, namespace=contract.NAMESPACE, **kwargs)
        self.robot, p = declare_robot(self, ROBOT_PARAMETERS)
        p.update(declare_read_only(self, PARAMETERS))
        self.declare_parameter(
            'body_markers', 0, ParameterDescriptor(description=BODY_MARKERS_HELP, read_only=True)
        )
        p['body_markers'] = self.get_parameter('body_markers').value
        self.tracker = Tracker(config_from_parameters(p, self.robot))
        if p['calibration_file']:
            tank = load_tank(p['calibration_file'])
            self.get_logger().info(
                f'calibration_file {p["calibration_file"]}: {len(tank.image_points)} points, '
                f'made on {tank.image_size[0]} x {tank.image_size[1]} px frames'
                + (
                    f' through the lens of {tank.camera_file}: give that lens to the tracker '
                    '(camera_info_file, or /camera/camera_info) so the centroids are '
                    'undistorted alike'
                    if tank.undistorted
                    else ''
                )
            )
        self.lens_source = 'none'
        self._info_key = None  # the last camera_info taken or refused
        if p['camera_info_file']:
            try:
                self.tracker.set_lens(Lens.from_file(p['camera_info_file']))
            except LensError as exc:
                raise TrackerError(f'camera_info_file: {exc}') from None
            self.lens_source = p['camera_info_file']
        else:
            qos.subscription(self, contract.TOPIC_CAMERA_INFO, self._on_camera_info)
        self.pub_joints = self.pub_body = None
        if self.tracker.config.body is not None:
            self.pub_joints = qos.publisher(self, contract.TOPIC_MEASURED_JOINT_STATES)
            self.pub_body = qos.publisher(self, contract.TOPIC_MEASURED_BODY)
        self.pub_pose = qos.publisher(self, contract.TOPIC_HEAD_POSE)
        self.pub_twist = qos.publisher(self, contract.TOPIC_HEAD_TWIST)
        self.pub_state = qos.publisher(self, contract.TOPIC_TRACKER_STATE)
        self.pub_diag = qos.publisher(self, contract.TOPIC_DIAGNOSTICS)
        qos.subscription(self, contract.TOPIC_IMAGE, self._on_image)
        self.create_timer(1.0, self._publish_diagnostics)
        self.image_timeout = p['image_timeout']
        self.create_timer(min(0.1, self.image_timeout / 2), self._watch_images)
        self.state = None
        self.bad_images = 0
        self.last_bad_image = ''
        self.lost_streak = 0
        self.last_confidence = 0.0
        self.body_state = ''
        self.arrivals = deque(maxlen=100)
        self.processing = deque(maxlen=300)
        self._set_state('waiting for images')
        self.get_logger().info(
            f'tracker up: {contract.TOPIC_IMAGE} -> '
            f'{self.get_namespace()}/{contract.TOPIC_HEAD_POSE}'
        )

    def _on_camera_info(self, msg):
        key = (msg.width, msg.height, msg.distortion_model, tuple(msg.d), tuple(msg.k))
        if key == self._info_key:  # the same as the last, taken or refused
            return
        self._info_key = key
        try:
            lens = Lens.from_camera_info(*key[:3], msg.d, msg.k)
            self.tracker.set_lens(lens)
        except (LensError, TrackerError) as exc:
            self.tracker.lens_error = f'camera_info refused: {exc}'
            self.get_logger().error(
                f'{self.tracker.lens_error} (the lens in use is kept: {self.lens_source})'
            )
            self._publish_diagnostics()
            return
        self.lens_source = f'{contract.TOPIC_CAMERA_INFO} {msg.width} x {msg.height}'
        self.get_logger().info(
            f'lens from {contract.TOPIC_CAMERA_INFO}: {msg.width} x {msg.height}, fx '
            f'{lens.fx:.1f}, fy {lens.fy:.1f}, D {[round(v, 5) for v in lens.coefficients]}'
        )

    def _lens_status(self):
        t = self.tracker
        lens = t.lens
        values = {
            'lens_source': self.lens_source if lens is not None else 'none',
            'image_size': 'n/a' if lens is None else f'{lens.width} x {lens.height}',
            'fx_fy': 'n/a' if lens is None else f'{lens.fx:.2f} {lens.fy:.2f}',
            'distortion': 'n/a' if lens is None else ' '.join(f'{v:g}' for v in lens.coefficients),
        }
        if t.lens_error:
            level, message = ERROR, t.lens_error
        elif lens is None:
            level, message = OK, 'no lens model: the homography alone (a pinhole)'
        else:
            level, message = OK, 'marker centroids undistorted (plumb_bob)'
        return diagnostic_status(
            f'{self.get_fully_qualified_name()}: lens', 'camera', level, message, values
        )

    def _set_state(self, state):
        if state != self.state:
            self.state = state
            self.pub_state.publish(String(data=state))

    def _on_image(self, msg):
        self.arrivals.append(time.monotonic())
        try:
            pixels, kind = decode(msg.encoding, msg.height, msg.width, msg.step, msg.data)
            stamp = convert.header_seconds(msg)
            result = self.tracker.process(pixels, kind, stamp)
        except TrackerError as exc:
            self.bad_images += 1
            self.last_bad_image = str(exc)
            self.get_logger().warn(f'image refused: {exc}', throttle_duration_sec=2.0)
            self._set_state(f'lost: image refused: {exc}')
            return
        self.processing.append(result.processing_s)
        self.last_confidence = result.confidence
        self.body_state = result.body_state
        if not result.found:
            self.lost_streak += 1
            self._set_state(f'lost: {result.reason}')
            return
        self.lost_streak = 0
        self._set_state('tracking')
        pose = PoseStamped()
        pose.header.stamp = msg.header.stamp
        pose.header.frame_id = contract.FRAME_TANK
        pose.pose.position.x, pose.pose.position.y = result.x, result.y
        pose.pose.orientation = convert.quaternion(result.yaw)
        self.pub_pose.publish(pose)
        twist = TwistStamped()
        twist.header = pose.header
        twist.twist.linear.x, twist.twist.linear.y = result.vx, result.vy
        twist.twist.angular.z = result.yaw_rate
        self.pub_twist.publish(twist)
        if self.pub_joints is not None and result.joint_angles is not None:
            joints = convert.joint_state(
                result.joint_angles, self.tracker.config.body.joint_names, stamp=msg.header.stamp
            )
            self.pub_joints.publish(joints)
            points = result.body_points[np.isfinite(result.body_points).all(axis=1)]
            self.pub_body.publish(
                convert.polygon_stamped(
                    np.vstack([result.head_centre, points]),
                    frame_id=contract.FRAME_TANK,
                    stamp=msg.header.stamp,
                )
            )

    def _image_age(self):
        return time.monotonic() - self.arrivals[-1] if self.arrivals else None

    def _watch_images(self):
        age = self._image_age()
        if age is not None and age > self.image_timeout and self.state != NO_IMAGES:
            self.get_logger().warn(
                f'no image on {contract.TOPIC_IMAGE} for {age:.1f} s '
                '(camera stopped, link down?): tracking lost'
            )
            self._set_state(NO_IMAGES)
            self._publish_diagnostics()

    def _publish_diagnostics(self):
        t = self.tracker
        age = self._image_age()
        stale = age is not None and age > self.image_timeout
        # the rate over the last second of arrivals; a stale stream has none
        now = time.monotonic()
        recent = [a for a in self.arrivals if now - a <= 2.0]
        rate = (
            (len(recent) - 1) / (recent[-1] - recent[0])
            if len(recent) > 1 and recent[-1] > recent[0] and not stale
            else 0.0
        )
        ms = np.asarray(self.processing) * 1e3
        if stale:
            level, message = WARN, f'no images for {age:.1f} s (camera stopped, or its link down?)'
        elif self.state == 'tracking':
            level, message = OK, 'tracking'
        elif self.state == 'waiting for images':
            level, message = (
                WARN,
                (
                    f"no images on {contract.TOPIC_IMAGE} yet (is the camera or the sim's "
                    'virtual camera running?)'
                ),
            )
        else:
            level, message = WARN, self.state
        values = {
            'frame_rate_hz': f'{rate:.1f}',
            'last_image_age_s': 'n/a' if age is None else f'{age:.2f}',
            'frames': t.frames,
            'found': t.found,
            'lost_frames': t.lost,
            'lost_streak': self.lost_streak,
            'last_lost_reason': t.last_reason,
            'confidence': f'{self.last_confidence:.2f}',
            'images_refused': self.bad_images,
            'last_refused_image': self.last_bad_image,
            'processing_ms_median': f'{np.median(ms):.2f}' if ms.size else 'n/a',
            'processing_ms_p99': f'{np.percentile(ms, 99):.2f}' if ms.size else 'n/a',
        }
        self.publish_status(
            'head markers',
            'camera',
            level,
            message,
            values,
            more=[self._lens_status(), *self._body_status()],
        )

    def _body_status(self):
        t, body = self.tracker, self.tracker.config.body
        if body is None:
            return []
        # the level and message are the last frame's; the counts are since the start
        values = {
            'body_markers': body.count,
            'frames_measured': t.body_measured,
            'frames_unordered': t.body_unordered,
            'markers_missing': t.body_markers_missing,
            'joints_unmeasured': t.body_joints_unmeasured,
            'last_body_reason': t.last_body_reason,
        }
        return [
            diagnostic_status(
                f'{self.get_fully_qualified_name()}: body markers',
                'camera',
                OK if self.body_state == 'measured' else WARN,
                self.body_state or 'no frame yet',
                values,
            )
        ]


def config_from_parameters(p, robot=None):
    """A :class:`TrackerConfig` from the node's parameter values (a dict) and the robot."""
    robot = robot or PROTOTYPE
    image_points, tank_points = list(p['image_points']), list(p['tank_points'])
    calibration_file = p.get('calibration_file', '')
    if calibration_file:
        if image_points != [0.0] or tank_points != [0.0]:
            raise TrackerError(
                f'calibration_file ({calibration_file}) and image_points/tank_points are both '
                'given: give one calibration, the file or the points'
            )
        tank = load_tank(calibration_file)
        # the points as found in the raw frame, OpenCV's pixels (a pixel's centre at its
        # index), half a pixel from the tracker's (its centre at index + 0.5): with a lens
        # the tracker undistorts them itself, as it does its centroids
        image_points = tuple((u + 0.5, v + 0.5) for u, v in tank.raw_image_points)
        tank_points = tank.tank_points
    elif image_points == [0.0] and tank_points == [0.0]:
        image_points = tank_points = None
    else:
        if image_points == [0.0] or tank_points == [0.0]:
            raise TrackerError(
                'set image_points and tank_points together (the same >= 4 '
                'points in the image and in the tank), or neither'
            )
        if len(image_points) % 2 or len(tank_points) != len(image_points):
            raise TrackerError(
                f'image_points ({len(image_points)} values) and tank_points '
                f'({len(tank_points)} values) must be equally long flat x, y lists'
            )
        image_points = tuple(zip(image_points[::2], image_points[1::2], strict=True))
        tank_points = tuple(zip(tank_points[::2], tank_points[1::2], strict=True))
    return TrackerConfig(
        front=MarkerColour(
            p['front_hue_min'], p['front_hue_max'], p['front_sat_min'], p['front_val_min']
        ),
        rear=MarkerColour(
            p['rear_hue_min'], p['rear_hue_max'], p['rear_sat_min'], p['rear_val_min']
        ),
        limits=BlobLimits(p['min_area'], p['max_area'], p['min_fill'], p['max_aspect']),
        marker_distance_m=p['marker_distance_m'],
        marker_radius_m=p['marker_radius_m'],
        distance_tolerance=p['distance_tolerance'],
        position=p['position'],
        roi_margin_px=p['roi_margin_px'],
        coarse_stride=p['coarse_stride'],
        mono_threshold=p['mono_threshold'],
        filter_alpha=p['filter_alpha'],
        filter_beta=p['filter_beta'],
        image_points=image_points,
        tank_points=tank_points,
        tank_size=(p['tank_length_m'], p['tank_width_m']),
        body=body_config(robot, p.get('body_markers', 0), p),
    )


def _help():
    return help_text(
        [
            'usage: fish-tracker [--ros-args -p NAME:=VALUE ... --params-file FILE]',
            '',
            'The camera-tracker node: subscribes /camera/image_raw (rgb8, bgr8, mono8);',
            'publishes /fish/head_pose (only when both markers are found),',
            '/fish/head_twist, /fish/tracker_state (latched) and /diagnostics; with body',
            'markers /fish/measured_joint_states and /fish/measured_body.',
            '',
            f'  body_markers        default 0 (none; the robot file has '
            f'{PROTOTYPE.body_markers.count})',
            f'  {"":19} ' + BODY_MARKERS_HELP,
        ],
        PARAMETERS,
        width=19,
        derived=ROBOT_PARAMETERS,
    )


def main(args=None):
    """Entry point of ``fish-tracker`` (takes ``--ros-args`` like any ROS node)."""
    return run_node(
        TrackerNode, 'fish-tracker', _help(), (TrackerError,), args, large_data=True
    )  # camera frames over shared memory


if __name__ == '__main__':
    sys.exit(main())
