"""`fish calibrate camera` and `fish calibrate tank`: the lens and the tank's homography from
images, a video or a bag (:mod:`fish_tracker.calibration`; OpenCV, no ROS graph).

Frames come from image files (or a directory of them), a video file (every ``--every``-th
frame) or a rosbag2 bag's ``/camera/image_raw`` (read with :mod:`fish_msgs_py.bags`).
"""

import sys
from pathlib import Path

from fish_msgs_py import contract

IMAGE_SUFFIXES = ('.png', '.jpg', '.jpeg', '.bmp', '.tif', '.tiff', '.pgm', '.ppm')
#: Exit status of a calibration refused (bad input, too few views, ...).
EXIT_REFUSED = 2


def add_parser(sub, help_text):
    """`fish calibrate` and its two actions."""
    p = sub.add_parser(
        'calibrate',
        help=help_text,
        description='Calibrate the real camera (its lens, from views of a board) and the '
        'tank (the homography from pixels to tank metres, from ArUco markers or '
        'pixel/tank pairs). Needs OpenCV (the camera extra).',
    )
    what = p.add_subparsers(dest='what', metavar='WHAT', required=True)
    c = what.add_parser(
        'camera',
        help='the lens: camera.yaml (ROS camera_calibration format) from board views',
        description='Find a checkerboard or ChArUco board in every view, fit the pinhole '
        'and plumb_bob distortion (k3 fixed at 0 unless --k3, as ROS camera_calibration), '
        'write camera.yaml, print the RMS reprojection error, the error of each view and '
        'the image coverage, and draw a figure (a view as taken and undistorted, with a '
        'grid). Refuses too few views or too little coverage, with the reason.',
        epilog='exit status: 0 written, 2 refused (the reason is printed).',
    )
    c.add_argument('sources', nargs='+', metavar='IMAGES|VIDEO|BAG')
    c.add_argument(
        '--board',
        required=True,
        metavar='SPEC',
        help='checkerboard:COLSxROWS:SQUARE_M (inner corners, as ROS: 10 x 7 squares is 9x6) '
        'or charuco:COLSxROWS:SQUARE_M:MARKER_M (squares; DICT_4X4_50 markers)',
    )
    c.add_argument('--output', '-o', default='camera.yaml', help='default %(default)s')
    c.add_argument('--figure', metavar='PNG', help='the figure (default: beside --output, .png)')
    c.add_argument('--camera-name', default='camera', help='camera_name in the file')
    c.add_argument(
        '--every',
        type=int,
        default=0,
        metavar='N',
        help='video/bag: every N-th frame (0: about 40 spread over it)',
    )
    c.add_argument('--min-views', type=int, default=None, metavar='N', help='default 8')
    c.add_argument(
        '--min-coverage', type=float, default=None, metavar='F', help='fraction, default 0.5'
    )
    c.add_argument('--k3', action='store_true', help='fit k3 too (a very wide lens)')
    c.add_argument('--topic', default=contract.TOPIC_IMAGE, help='bag: the image topic')
    c.set_defaults(func=camera_main)
    t = what.add_parser(
        'tank',
        help='the tank: a homography file for the tracker (calibration_file)',
        description="Find the markers file's ArUco markers (DICT_4X4_50) in a frame (or "
        'take its pixel/tank pairs), undistort them with --camera, fit the homography '
        'from pixels to tank metres and write it for the tracker (calibration_file); '
        "prints each point's residual in mm. --print-markers writes the printable sheet "
        'of the markers at true size instead.',
        epilog='exit status: 0 written, 2 refused (the reason is printed).',
    )
    t.add_argument('source', nargs='?', metavar='FRAME|VIDEO|BAG')
    t.add_argument('--markers', required=True, metavar='YAML', help='the markers file')
    t.add_argument('--camera', metavar='YAML', help='camera.yaml of fish calibrate camera')
    t.add_argument('--output', '-o', default=None, help='default tank.yaml (sheet: markers.pdf)')
    t.add_argument(
        '--print-markers', action='store_true', help='write the marker sheet (-o .png or .pdf)'
    )
    t.add_argument('--dpi', type=int, default=300, help='the sheet: dots per inch')
    t.add_argument('--frame', type=int, default=0, metavar='N', help='video/bag: the frame to use')
    t.add_argument('--topic', default=contract.TOPIC_IMAGE, help='bag: the image topic')
    t.set_defaults(func=tank_main)


def _is_bag(path):
    return (path.is_dir() and (path / 'metadata.yaml').exists()) or path.suffix in (
        '.mcap',
        '.db3',
    )


def _bag_frames(path, topic, every):
    import numpy as np

    from fish_msgs_py import bags
    from fish_tracker.image import decode

    count = bags.topics(path).get(topic, (None, 0))[1]
    step = every or max(1, count // 40)
    for i, (_, _, msg) in enumerate(bags.messages(path, [topic])):
        if i % step:
            continue
        pixels, kind = decode(msg.encoding, msg.height, msg.width, msg.step, msg.data)
        image = pixels if kind == 'mono' else np.ascontiguousarray(pixels[:, :, ::-1])
        yield f'{path.name}#{i}', image


def _video_frames(path, every):
    from fish_tracker.calibration import CalibrationError, cv2_module

    cv2 = cv2_module()
    cap = cv2.VideoCapture(str(path))
    if not cap.isOpened():
        raise CalibrationError(f'{path} does not open as a video (nor is it an image or a bag)')
    step = every or max(1, int(cap.get(cv2.CAP_PROP_FRAME_COUNT) or 0) // 40)
    try:
        i = 0
        while cap.grab():
            if i % step == 0:
                ok, image = cap.retrieve()
                if ok:
                    yield f'{path.name}#{i}', image
            i += 1
    finally:
        cap.release()


def _image(path):
    from fish_tracker.calibration import CalibrationError, cv2_module

    image = cv2_module().imread(str(path), 1)
    if image is None:
        raise CalibrationError(f'{path} does not read as an image')
    return image


def frames(sources, every=0, topic=contract.TOPIC_IMAGE):
    """(name, BGR image) of every source: image files, directories of them, videos, bags.

    A video or a bag gives every ``every``-th frame (0: about 40 spread over it)."""
    from fish_tracker.calibration import CalibrationError

    for text in sources:
        path = Path(text)
        if not path.exists():
            raise CalibrationError(f'{path}: no such file or directory')
        if _is_bag(path):
            found = False
            for frame in _bag_frames(path, topic, every):
                found = True
                yield frame
            if not found:
                raise CalibrationError(f'{path}: the bag has no {topic} frame (--topic?)')
        elif path.is_dir():
            files = sorted(p for p in path.iterdir() if p.suffix.lower() in IMAGE_SUFFIXES)
            if not files:
                raise CalibrationError(f'{path}: no image in it ({", ".join(IMAGE_SUFFIXES)})')
            for f in files:
                yield f.name, _image(f)
        elif path.suffix.lower() in IMAGE_SUFFIXES:
            yield path.name, _image(path)
        else:
            yield from _video_frames(path, every)


def camera_main(args):
    """`fish calibrate camera`."""
    from fish_msgs_py.bags import BagLayoutError
    from fish_tracker import calibration as cal
    from fish_tracker.camera_info import write_calibration
    from fish_tracker.errors import TrackerError

    try:
        board = cal.Board.parse(args.board)
        views = list(frames(args.sources, args.every, args.topic))
        result = cal.calibrate_camera(
            views,
            board,
            min_views=cal.MIN_VIEWS if args.min_views is None else args.min_views,
            min_coverage=cal.MIN_COVERAGE if args.min_coverage is None else args.min_coverage,
            fit_k3=args.k3,
            camera_name=args.camera_name,
        )
    except (TrackerError, BagLayoutError) as exc:
        print(f'fish calibrate camera: {exc}', file=sys.stderr)
        return EXIT_REFUSED
    c = result.calibration
    output = write_calibration(c, args.output)
    print(f'{board}: found in {len(result.view_errors_px)} of {len(views)} views')
    for name, error in result.view_errors_px.items():
        print(f'  {name}: {error:.3f} px')
    for name in result.skipped:
        print(f'  {name}: board not found')
    d = ', '.join(f'{v:.5f}' for v in c.D)
    print(
        f'{c.width} x {c.height} px: fx {c.K[0, 0]:.2f}, fy {c.K[1, 1]:.2f}, cx {c.K[0, 2]:.2f}, '
        f'cy {c.K[1, 2]:.2f} px; plumb_bob k1, k2, p1, p2, k3: {d}'
    )
    print(f'RMS reprojection error {result.rms_px:.3f} px; coverage {result.coverage:.0%}')
    figure = Path(args.figure) if args.figure else output.with_suffix('.png')
    first = dict(views)[next(iter(result.view_errors_px))]
    cal.camera_figure(result, first, figure)
    print(f'wrote {output} and {figure}')
    return 0


def tank_main(args):
    """`fish calibrate tank`."""
    import numpy as np

    from fish_msgs_py.bags import BagLayoutError
    from fish_tracker import calibration as cal
    from fish_tracker.camera_info import load_calibration
    from fish_tracker.errors import TrackerError

    try:
        layout = cal.load_markers(args.markers)
        if args.print_markers:
            output = cal.write_marker_sheet(layout, args.output or 'markers.pdf', args.dpi)
            print(
                f'wrote {output}: {len(layout.markers)} markers of {layout.size_m * 1e3:g} mm '
                f'at {args.dpi} dpi; print at 100 % (no "fit to page") and measure one'
            )
            return 0
        if not args.source:
            raise cal.CalibrationError('give the FRAME, VIDEO or BAG to find the markers in')
        camera = load_calibration(args.camera) if args.camera else None
        image = _nth_frame(args.source, args.frame, args.topic)
        result = cal.calibrate_tank(image, layout, camera, args.camera or '')
    except (TrackerError, BagLayoutError) as exc:
        print(f'fish calibrate tank: {exc}', file=sys.stderr)
        return EXIT_REFUSED
    output = cal.write_tank(result, args.output or 'tank.yaml')
    lens = f'undistorted with {args.camera}' if args.camera else 'not undistorted (no --camera)'
    print(f'{len(result.labels)} reference points, {lens}:')
    for label, (x, y), r in zip(
        result.labels, result.tank_points, result.residuals_mm, strict=True
    ):
        print(f'  {label} at x {x:.3f}, y {y:.3f} m: residual {r:.2f} mm')
    if result.missing:
        print(f'  not found: markers {", ".join(str(i) for i in result.missing)}')
    rms = float(np.sqrt(np.mean(result.residuals_mm**2)))
    print(f'RMS residual {rms:.2f} mm, largest {result.residuals_mm.max():.2f} mm')
    print(f'wrote {output}: give it to the tracker as -p calibration_file:={output}')
    return 0


def _nth_frame(source, n, topic):
    from fish_tracker.calibration import CalibrationError

    for i, (_, image) in enumerate(frames([source], every=1, topic=topic)):
        if i == n:
            return image
    raise CalibrationError(f'{source} has no frame {n}')
