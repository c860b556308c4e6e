"""Body markers: frames drawn here with markers at known chain points, and the ordering core.

The truth is computed here: the chain is laid out from the head pose and the joint angles
with the prototype's link lengths written below (the contract's convention: a joint angle is
the counter-clockwise turn of the link behind it from the link ahead), and drawn by this
suite's own renderer (:func:`test_tracker.draw_frame`), then noised and blurred here.
"""

import math

import numpy as np
import pytest
from scipy import ndimage
from test_tracker import angle_error, draw_frame, markers

from fish_msgs_py.robot import PROTOTYPE
from fish_tracker.body import BodyConfig, OrderError, order_markers
from fish_tracker.detect import MarkerColour
from fish_tracker.errors import TrackerError
from fish_tracker.tracker import Tracker, TrackerConfig

W, H = 1280, 720
BLUE_RGB = np.array([45, 60, 225], dtype=float)
HEAD_M = 0.115  # the prototype's head, m
LINKS_M = (0.08, 0.08, 0.08, 0.08, 0.11)  # its links behind the head, m
BODY_R = 0.005  # body marker radius, m


def chain(x, y, yaw, alphas, head=HEAD_M, links=LINKS_M):
    """Joint points and the tail tip (tank) of a head pose and joint angles, head to tail."""
    theta = yaw + math.pi
    p = np.array([x, y]) + 0.5 * head * np.array([math.cos(theta), math.sin(theta)])
    out = [p]
    for length, a in zip(links, alphas, strict=True):
        theta += a
        p = p + length * np.array([math.cos(theta), math.sin(theta)])
        out.append(p)
    return np.array(out)


def body_discs(points, skip=()):
    return [(px, py, BODY_R, BLUE_RGB) for i, (px, py) in enumerate(points) if i not in skip]


def degrade(frame, rng, noise=4.0, blur=1.0):
    """Blur (Gaussian, px) then sensor noise (sigma per channel) on a frame drawn here."""
    f = ndimage.gaussian_filter(frame.astype(np.float32), sigma=(blur, blur, 0))
    f += rng.normal(0.0, noise, f.shape).astype(np.float32)
    return np.clip(np.rint(f), 0, 255).astype(np.uint8)


def body_tracker(**kwargs):
    return Tracker(TrackerConfig(body=BodyConfig(**kwargs)))


def random_fish(rng, max_angle=0.6):
    yaw = rng.uniform(-math.pi, math.pi)
    back = np.array([math.cos(yaw), math.sin(yaw)])
    # keep the whole body (0.55 m behind the head's centre) inside the tank
    while True:
        x, y = rng.uniform(0.65, 2.35), rng.uniform(0.65, 1.35)
        if np.all(
            (np.array([x, y]) - 0.55 * back > 0.05)
            & (np.array([x, y]) - 0.55 * back < (2.95, 1.95))
        ):
            break
    return x, y, yaw, rng.uniform(-max_angle, max_angle, 5)


def test_joint_angles_within_1_degree_at_1280x720_with_noise_and_blur():
    rng = np.random.default_rng(7)
    tracker = body_tracker()
    worst, worst_mid = 0.0, 0.0
    for i in range(40):
        x, y, yaw, alphas = random_fish(rng)
        pts = chain(x, y, yaw, alphas)
        frame = degrade(draw_frame(markers(x, y, yaw) + body_discs(pts)), rng)
        r = tracker.process(frame, 'colour', i / 30)
        assert r.found and r.body_state == 'measured', r.body_state
        errors = [
            math.degrees(angle_error(a, b)) for a, b in zip(r.joint_angles, alphas, strict=True)
        ]
        worst = max(worst, *errors)
        # the midline in fish_head: x forward, y to the fish's left
        c, s = math.cos(yaw), math.sin(yaw)
        truth = (pts - (x, y)) @ np.array([[c, -s], [s, c]])
        worst_mid = max(worst_mid, float(np.max(np.hypot(*(r.midline - truth).T))))
        assert np.allclose(r.body_points, pts, atol=0.004)
    assert worst <= 1.0, worst
    assert worst_mid <= 0.004, worst_mid


def test_the_sign_is_the_contract_s_a_positive_angle_swings_the_tail_to_the_right():
    x, y, yaw = 1.5, 1.0, 0.0  # heading +x: the fish's right is -y
    pts = chain(x, y, yaw, [0.0, 0.0, 0.0, 0.0, 0.4])
    assert pts[-1][1] < y  # the drawing agrees with the contract's words
    r = body_tracker().process(draw_frame(markers(x, y, yaw) + body_discs(pts)), 'colour', 0)
    assert r.joint_angles[4] == pytest.approx(0.4, abs=math.radians(1))
    assert np.all(np.abs(r.joint_angles[:4]) < math.radians(1))


#: joints (0-based) whose angle needs marker k: the links on both sides of each joint
NEEDS = {0: {0, 1}, 1: {0, 1, 2}, 2: {1, 2, 3}, 3: {2, 3, 4}, 4: {3, 4}, 5: {4}}


@pytest.mark.parametrize('hidden', range(6))
def test_an_occluded_body_marker_gives_nan_for_its_joints_and_the_others_stay_right(hidden):
    rng = np.random.default_rng(11 + hidden)
    tracker = body_tracker()
    for i in range(6):
        x, y, yaw, alphas = random_fish(rng)
        pts = chain(x, y, yaw, alphas)
        frame = degrade(draw_frame(markers(x, y, yaw) + body_discs(pts, skip={hidden})), rng)
        r = tracker.process(frame, 'colour', i / 30)
        assert r.found and r.body_missing == 1, r.body_state
        nan = {j for j in range(5) if math.isnan(r.joint_angles[j])}
        assert nan == NEEDS[hidden]
        for j in set(range(5)) - nan:
            assert math.degrees(angle_error(r.joint_angles[j], alphas[j])) <= 1.0
        assert np.isnan(r.body_points[hidden]).all()
    assert tracker.body_joints_unmeasured == 6 * len(NEEDS[hidden])
    assert tracker.body_markers_missing == 6


@pytest.mark.parametrize('extra', [(0.4, 0.4), (2.6, 1.7), 'beside', 'ahead'])
def test_an_extra_blob_of_the_body_colour_off_the_body_is_ignored(extra):
    rng = np.random.default_rng(3)
    x, y, yaw, alphas = 1.6, 1.0, 0.3, np.array([0.2, -0.3, 0.4, -0.2, 0.5])
    pts = chain(x, y, yaw, alphas)
    left = np.array([-math.sin(yaw), math.cos(yaw)])
    if extra == 'beside':  # 0.15 m to the left of joint_3: near the body, on no ring
        extra = tuple(pts[2] + 0.15 * left)
    elif extra == 'ahead':  # in front of the head
        extra = (x + 0.12 * math.cos(yaw), y + 0.12 * math.sin(yaw))
    discs = markers(x, y, yaw) + body_discs(pts) + [(extra[0], extra[1], BODY_R, BLUE_RGB)]
    tracker = body_tracker()
    for i in range(2):  # the full reach, then the region of interest
        r = tracker.process(degrade(draw_frame(discs), rng), 'colour', i / 30)
        assert r.body_state == 'measured'
        assert np.all(
            np.degrees([angle_error(a, b) for a, b in zip(r.joint_angles, alphas, strict=True)])
            <= 1.0
        )
    assert tracker.body_unordered == 0


def test_a_blob_that_could_be_a_marker_makes_the_frame_unordered_and_is_counted():
    x, y, yaw, alphas = 1.6, 1.0, 0.0, np.zeros(5)
    pts = chain(x, y, yaw, alphas)
    # 80 mm from the marker at joint_3, 30 degrees off the body's line: it fits marker 4's ring
    decoy = pts[2] + 0.08 * np.array([-math.cos(0.5), math.sin(0.5)])
    frame = draw_frame(markers(x, y, yaw) + body_discs(pts) + [(*decoy, BODY_R, BLUE_RGB)])
    tracker = body_tracker()
    r = tracker.process(frame, 'colour', 0.0)
    assert r.found  # the head pose is not affected
    assert r.joint_angles is None and 'not ordered' in r.body_state and 'marker 4' in r.body_state
    assert tracker.body_unordered == 1 and tracker.body_measured == 0


def test_without_body_markers_nothing_changes():
    x, y, yaw = 1.2, 0.9, 0.7
    frame = draw_frame(markers(x, y, yaw) + body_discs(chain(x, y, yaw, np.full(5, 0.2))))
    plain, with_body = (
        Tracker().process(frame, 'colour', 0.0),
        body_tracker().process(frame, 'colour', 0.0),
    )
    assert plain.joint_angles is None and plain.body_state == '' and plain.midline is None
    assert (plain.x, plain.y, plain.yaw) == (with_body.x, with_body.y, with_body.yaw)


def test_mono_frames_and_a_lost_head_give_no_body():
    x, y, yaw = 1.2, 0.9, 0.7
    frame = draw_frame(body_discs(chain(x, y, yaw, np.zeros(5))))  # no head markers
    r = body_tracker().process(frame, 'colour', 0.0)
    assert not r.found and r.joint_angles is None and r.body_state == 'no head pose'
    r = body_tracker().process(frame[..., 0], 'mono', 0.0)
    assert r.joint_angles is None and 'mono' in r.body_state


# --- the ordering core on exact points --------------------------------------------------


def _plausible(pts, alphas, shortest):
    """A body that does not fold back past a U-turn nor come back beside itself."""
    if np.max(np.abs(np.cumsum(alphas))) > 0.95 * math.pi:
        return False
    d = np.hypot(*(pts[:, None] - pts[None]).transpose(2, 0, 1))
    return all(d[i, j] > 0.85 * shortest for i in range(len(pts)) for j in range(i + 2, len(pts)))


def _check_never_wrong(config, links, rng, trials, distractors, max_angle):
    placed = wrong = refused = bodies = 0
    for _ in range(trials):
        x, y, yaw = rng.uniform(-1, 1), rng.uniform(-1, 1), rng.uniform(-math.pi, math.pi)
        alphas = rng.uniform(-max_angle, max_angle, len(links))
        pts = chain(x, y, yaw, alphas, head=2 * config.first_offset_m, links=links)
        if not _plausible(pts, alphas, min(links)):
            continue
        bodies += 1
        # blobs of the body colour elsewhere on a complete body (a distractor where a marker
        # is missing would stand in for it unseen, as it would for a person)
        keep = (
            (rng.random(len(pts)) > rng.uniform(0, 0.5))
            if not distractors
            else (np.ones(len(pts), dtype=bool))
        )
        extra = [
            pts[rng.integers(len(pts))] + rng.uniform(-0.2, 0.2, 2)
            for _ in range(rng.integers(0, distractors + 1))
        ]
        cand = np.vstack([pts[keep]] + ([np.array(extra)] if extra else []))
        truth = np.flatnonzero(keep)  # candidate index c < keep.sum() is marker truth[c]
        perm = rng.permutation(len(cand))
        try:
            order = order_markers(cand[perm], x, y, yaw, config)
        except OrderError:
            refused += 1
            continue
        for marker, c in enumerate(order):
            if c < 0:
                continue
            c = perm[c]
            placed += 1
            wrong += not (c < len(truth) and truth[c] == marker)
    return placed / (bodies * (len(links) + 1)), wrong, refused / bodies


# Joints up to the servos' +-1.2 rad, on the prototype and on a nine-link eel; bodies that
# fold back past a U-turn or come back beside themselves are left out (the gates refuse
# their markers, and a blob there could then stand in for one: see README, body markers).
@pytest.mark.parametrize('links', [LINKS_M, (0.07,) * 8 + (0.08,)])
def test_random_bodies_missing_and_extra_blobs_never_give_a_wrong_order(links):
    config = BodyConfig(
        count=len(links) + 1,
        spacings_m=links,
        first_offset_m=0.05,
        joint_names=tuple(f'joint_{i + 1}' for i in range(len(links))),
    )
    rng = np.random.default_rng(5)
    placed, wrong, refused = _check_never_wrong(config, links, rng, 3000, 0, 1.2)
    # refused: a step over a missing marker that also fits a later one (a bent body)
    assert wrong == 0 and placed > 0.4 and refused < 0.1
    placed, wrong, refused = _check_never_wrong(config, links, rng, 3000, 3, 1.2)
    assert wrong == 0 and placed > 0.5


def test_two_missing_markers_in_a_row_on_equal_links_are_not_shifted():
    links = (0.07,) * 8 + (0.08,)
    config = BodyConfig(
        count=9 + 1,
        spacings_m=links,
        first_offset_m=0.05,
        joint_names=tuple(f'joint_{i + 1}' for i in range(9)),
    )
    # bent 50 degrees at joints 3 and 4: marker 5 lies where the two-link step from marker 2
    # looks for marker 4 (three links of 70 mm span 160 mm, within 82..168 mm), and alone
    alphas = np.zeros(9)
    alphas[2:4] = math.radians(50)
    pts = chain(0.0, 0.0, 0.0, alphas, head=0.1, links=links)
    keep = [i for i in range(10) if i not in (2, 3)]
    order = order_markers(pts[keep], 0.0, 0.0, 0.0, config)
    for marker, c in enumerate(order):
        assert c < 0 or keep[c] == marker
    assert list(order) == [0, 1] + [-1] * 8  # nothing behind the doubtful step


# --- bad settings ------------------------------------------------------------------------


def test_a_body_colour_equal_to_a_head_marker_s_is_refused():
    green = MarkerColour(85.0, 165.0)
    with pytest.raises(TrackerError, match='overlaps the rear head marker'):
        Tracker(TrackerConfig(body=BodyConfig(colour=green)))
    with pytest.raises(TrackerError, match='overlaps the front head marker'):
        Tracker(TrackerConfig(body=BodyConfig(colour=MarkerColour(350.0, 10.0))))


@pytest.mark.parametrize('count', [1, 4, 7])
def test_a_marker_count_that_does_not_fit_the_robot_is_refused(count):
    with pytest.raises(
        TrackerError,
        match=f'body_markers = {count} does not fit the robot prototype: its 5 joints carry 6',
    ):
        BodyConfig.from_robot(PROTOTYPE, count)
    assert BodyConfig.from_robot(PROTOTYPE, 0) is None
    assert BodyConfig.from_robot(PROTOTYPE).count == 6


def test_a_count_beyond_the_joints_is_refused_by_the_core():
    with pytest.raises(TrackerError, match='7 do not fit a robot of 5 joints'):
        BodyConfig(count=7).check()


def test_virtual_camera_frames_with_body_markers_give_the_joint_angles_within_1_degree():
    from fish_dynamics_sim.camera import CameraConfig, VirtualCamera

    cam = VirtualCamera(
        CameraConfig(
            width=W,
            height=H,
            body_points=PROTOTYPE.body_markers.points,
            noise_sigma=4.0,
            blur_sigma_px=0.8,
        ),
        rng=2,
    )
    rng = np.random.default_rng(9)
    tracker = body_tracker()
    for i in range(15):
        x, y, yaw, alphas = random_fish(rng)
        r = tracker.process(cam.render(x, y, yaw, alphas), 'colour', i / 30)
        assert r.body_state == 'measured', r.body_state
        assert np.all(
            np.degrees([angle_error(a, b) for a, b in zip(r.joint_angles, alphas, strict=True)])
            <= 1.0
        )
