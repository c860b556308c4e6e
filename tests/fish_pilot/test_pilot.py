"""The pilot core on an injected clock, driven by synthetic poses and a kinematic fish."""

import math

import pytest
from synthetic_fish import KinematicFish, run

from fish_msgs_py.gait import PRESETS, GaitCommand
from fish_pilot.config import PilotConfig
from fish_pilot.errors import PilotError
from fish_pilot.geometry import wrap
from fish_pilot.pilot import Pilot, turn_command

STEP = 1 / 30  # s: the pilot stepped at the camera rate
CENTRE = (1.5, 1.0)  # of the default 3.0 x 2.0 m tank


def gait_of(text):
    return GaitCommand.parse(text).resolve()


def feed_straight(pilot, t0, t1, start=(1.0, 1.0), v=0.1, heading=0.0):
    """Poses of a fish swimming straight (no wobble), stepping the pilot; returns the sent
    commands [(t, text)]."""
    sent = []
    for k in range(int(round(t0 / STEP)), int(round(t1 / STEP)) + 1):
        t = k * STEP
        pilot.add_pose(
            t, start[0] + v * t * math.cos(heading), start[1] + v * t * math.sin(heading), heading
        )
        text = pilot.step(t)
        if text is not None:
            sent.append((t, text))
    return sent


# --- requests ---------------------------------------------------------------------------
@pytest.mark.parametrize(
    'text, mode, check',
    [
        ('goto 2 1', 'goto', lambda s: s['goal'] == [2.0, 1.0]),
        ('goto 2 1 hold', 'goto', lambda s: s['goal'] == [2.0, 1.0]),
        ('heading 90', 'heading', lambda s: s['heading_goal_deg'] == 90.0),
        ('heading -270', 'heading', lambda s: s['heading_goal_deg'] == 90.0),
        ('path 1 1 2 1 loop', 'path', lambda s: s['waypoints'] == 2 and s['loop']),
        ('path 1 1 2 1', 'path', lambda s: s['waypoints'] == 2 and not s['loop']),
        ('stop', 'stop', lambda s: s['status'] == 'stopped'),
        ('idle', 'idle', lambda s: s['status'] == 'idle'),
        ('GOTO 2 1', 'goto', lambda s: s['goal'] == [2.0, 1.0]),
    ],
)
def test_every_request_is_accepted_and_recorded_in_the_state(text, mode, check):
    p = Pilot()
    p.request('heading 0', 0.0)
    p.request(text, 1.0)
    s = p.state(1.0)
    assert s['mode'] == mode
    assert check(s)
    assert s['request'] == {'count': 2, 'text': text, 'result': 'accepted', 'reason': ''}


def test_the_request_count_rises_by_one_per_request():
    p = Pilot()
    texts = ['goto 2 1', 'heading 90', 'path 1 1 2 1 loop', 'stop', 'idle', 'goto 2.5 1.5']
    for i, text in enumerate(texts, 1):
        p.request(text, float(i))
        assert p.state(float(i))['request']['count'] == i


BAD = [
    ('goto 5 1', 'outside the tank'),
    ('goto 2 -0.5', 'outside the tank'),
    ('goto 0.1 1', 'within the 0.5 m margin'),
    ('goto 1.5 1.8', 'within the 0.5 m margin'),
    ('goto nan 1', 'must be finite'),
    ('goto 1 inf', 'must be finite'),
    ('goto a b', 'must be a number'),
    ('goto 1', 'goto takes X Y'),
    ('goto 1 2 3', 'goto takes X Y'),
    ('goto 1 1 park', 'goto takes X Y'),
    ('heading', 'heading takes one angle'),
    ('heading 1 2', 'heading takes one angle'),
    ('heading north', 'must be a number'),
    ('heading nan', 'must be finite'),
    ('path', 'at least one waypoint'),
    ('path loop', 'at least one waypoint'),
    ('path 1 1 2', 'pairs X Y'),
    ('path 1 1 nan 1', 'must be finite'),
    ('path 1 1 x 1', 'must be a number'),
    ('path 1 1 2.9 1', 'waypoint 2'),
    ('stop now', 'stop takes no arguments'),
    ('idle 1', 'idle takes no arguments'),
    ('fly 1 2', "unknown pilot command 'fly'"),
    ('', 'empty pilot command'),
    ('   ', 'empty pilot command'),
]


@pytest.mark.parametrize('text, words', BAD)
def test_bad_input_is_refused_with_the_reason_and_changes_nothing(text, words):
    p = Pilot()
    p.request('goto 2 1.2', 0.0)
    feed_straight(p, 0.0, 2.0)
    before = p.state(2.0)
    with pytest.raises(PilotError, match=words):
        p.request(text, 2.0)
    after = p.state(2.0)
    assert after['request']['result'] == 'refused'
    assert words in after['request']['reason']
    assert after['request']['text'] == text
    for key in ('mode', 'status', 'goal', 'heading_goal_deg', 'waypoints', 'loop'):
        assert after[key] == before[key], key
    assert p.goal == (2.0, 1.2)


def test_a_refused_request_counts_once():
    # `fish pilot` waits for the count to move past the one it saw; one request, one count
    twice = []
    for text, _ in BAD:
        p = Pilot()
        p.request('goto 2 1.2', 0.0)
        with pytest.raises(PilotError):
            p.request(text, 1.0)
        if p.state(1.0)['request']['count'] != 2:
            twice.append((text, p.state(1.0)['request']['count']))
    assert twice == []


def test_a_margin_that_leaves_no_room_is_refused_as_a_pilot_error():
    # the node's start-up reports PilotError as a bad parameter (fish_pilot.node.main), and
    # the house's rule is one exception type per package
    with pytest.raises(PilotError, match='margin'):
        Pilot(PilotConfig(margin=1.0))


# --- idle and stop ----------------------------------------------------------------------
def test_idle_publishes_nothing():
    p = Pilot()
    assert feed_straight(p, 0.0, 5.0) == []
    p.request('heading 90', 5.0)
    assert feed_straight(p, 5.0 + STEP, 8.0)  # heading mode sends
    p.request('idle', 8.0)
    assert feed_straight(p, 8.0 + STEP, 20.0) == []
    assert p.state(20.0)['status'] == 'idle'


@pytest.mark.parametrize('poses', [True, False])
def test_stop_sends_the_stationary_gait_once(poses):
    p = Pilot()
    p.request('stop', 0.0)
    sent = []
    for k in range(0, 300):
        t = k * STEP
        if poses:
            p.add_pose(t, 1.0 + 0.1 * t, 1.0, 0.0)
        text = p.step(t)
        if text is not None:
            sent.append(text)
    assert len(sent) == 1
    gait = gait_of(sent[0])
    assert gait.M == 0.0
    assert gait.B == 0.0
    assert p.state(10.0)['status'] == 'stopped'


# --- the command rate -------------------------------------------------------------------
@pytest.mark.parametrize('rate', [1.0, 4.0, 10.0])
def test_gait_commands_never_come_faster_than_command_rate(rate):
    p = Pilot(PilotConfig(command_rate=rate))
    fish = KinematicFish(0.6, 0.6, 0.5, wobble_m=0.02, wobble_rad=0.25)
    p.request('heading 30', 0.0)
    out, _ = run(p, fish, 0.0, 20.0)
    times = [t for t, text, _ in out if text is not None]
    gaps = [b - a for a, b in zip(times[:-1], times[1:], strict=True)]
    assert len(times) >= 5
    assert min(gaps) >= 1.0 / rate - 1e-9
    assert len(times) <= 20.0 * rate + 1


def test_a_stream_of_requests_does_not_raise_the_command_rate():
    # a script or a joystick sending headings at 10 Hz: the gait commands still come at most
    # command_rate times a second (the cpg cannot blend them faster)
    p = Pilot(PilotConfig(command_rate=4.0))
    fish = KinematicFish(0.8, 1.0, 0.0)
    out, t = run(p, fish, 0.0, 2.0)
    times = []
    for k in range(1, 91):
        now = t + k * STEP
        fish.advance(STEP)
        p.add_pose(now, *fish.head())
        if k % 3 == 0:
            p.request(f'heading {(-1) ** (k // 3) * 5}', now)
        text = p.step(now)
        if text is not None:
            fish.apply(text, now)
            times.append(now)
    assert len(times) <= 3 * 4.0 + 1


# --- lost pose --------------------------------------------------------------------------
LAST_POSE, BACK, END = 4.0, 6.0, 9.0  # s: the camera loses the fish, sees it again


def lost_pose_run(lost_action, last_pose=LAST_POSE, back=BACK, end=END):
    p = Pilot(PilotConfig(lost_action=lost_action))
    fish = KinematicFish(0.5, 1.0, 0.0)  # swims along the tank, clear of the walls
    p.request('heading 0', 0.0)
    out, _ = run(p, fish, 0.0, end, poses=lambda t: t <= last_pose + 1e-9 or t >= back - 1e-9)
    return p, out


@pytest.mark.parametrize('lost_action', ['stop', 'hold'])
def test_a_lost_pose_is_said_within_pose_timeout_plus_one_step(lost_action):
    p, out = lost_pose_run(lost_action)
    timeout = p.config.pose_timeout
    lost = [t for t, _, s in out if s['status'] == 'lost_pose']
    assert lost
    assert LAST_POSE + timeout < lost[0] <= LAST_POSE + timeout + STEP + 1e-9
    # lost until the poses come back
    assert all(s['status'] == 'lost_pose' for t, _, s in out if lost[0] <= t < BACK)
    state = next(s for t, _, s in out if t >= lost[0])
    assert state['pose'] == 'lost'
    assert 'pose_timeout' in state['reason']


def test_a_lost_pose_sends_the_stop_gait_with_lost_action_stop():
    p, out = lost_pose_run('stop')
    timeout = p.config.pose_timeout
    during = [(t, text) for t, text, _ in out if LAST_POSE < t < BACK and text is not None]
    assert len(during) >= 1
    stops = [(t, text) for t, text in during if gait_of(text).M == 0.0]
    assert stops == during[-1:]  # the stop gait, once, and nothing after it
    # safe within pose_timeout plus one step: going safe does not wait for the rate limit
    assert stops[0][0] <= LAST_POSE + timeout + STEP + 1e-9


def test_a_lost_pose_sends_nothing_new_with_lost_action_hold():
    _, out = lost_pose_run('hold')
    lost_at = next(t for t, _, s in out if s['status'] == 'lost_pose')
    assert [t for t, text, _ in out if lost_at <= t < BACK and text is not None] == []


@pytest.mark.parametrize('lost_action', ['stop', 'hold'])
def test_the_pilot_resumes_after_one_period_of_returned_poses(lost_action):
    p, out = lost_pose_run(lost_action)
    period = 1.0 / p.config.cruise_frequency
    swimming = [t for t, _, s in out if t >= BACK and s['status'] == 'swimming']
    assert swimming
    assert BACK + period - STEP - 1e-9 <= swimming[0] <= BACK + period + 2 * STEP + 1e-9
    assert all(s['status'] == 'swimming' for t, _, s in out if t >= swimming[0])
    # and it swims again: with stop, a cruising command follows the return; with hold, the
    # last command (cruising) still stands
    after = [gait_of(text) for t, text, _ in out if t >= BACK and text is not None]
    if lost_action == 'stop':
        assert after and after[-1].M > 0
    else:
        assert p.last_command['M'] > 0
    assert p.state(END)['pose'] == 'ok'


# --- steering ---------------------------------------------------------------------------
def test_goto_takes_a_kinematic_fish_to_the_goal_and_reports_reached():
    p = Pilot()
    fish = KinematicFish(1.0, 1.0, math.pi)  # facing away from the goal
    p.request('goto 2 1.2', 0.0)
    out, _ = run(p, fish, 0.0, 40.0)
    reached = [t for t, _, s in out if s['status'] == 'reached']
    assert reached and reached[0] < 30.0
    assert math.dist((fish.x, fish.y), (2.0, 1.2)) < p.config.goal_tolerance + 0.03
    final = p.state(40.0)
    assert final['status'] == 'reached' and final['progress'] == 1.0
    assert gait_of(next(text for _, text, _ in reversed(out) if text)).M == 0.0


def test_heading_mode_holds_the_heading():
    p = Pilot()
    fish = KinematicFish(0.5, 0.5, 0.0)
    p.request('heading 30', 0.0)
    run(p, fish, 0.0, 12.0)
    assert abs(math.degrees(wrap(fish.heading - math.radians(30)))) < 5.0


def test_a_path_takes_the_fish_past_every_waypoint():
    p = Pilot()
    fish = KinematicFish(0.6, 0.6, 0.0)
    points = [(1.6, 0.6), (1.6, 1.4), (0.8, 1.4)]
    p.request('path ' + ' '.join(f'{x} {y}' for x, y in points), 0.0)
    closest = [math.inf] * len(points)

    def watch(t, text, state, f):
        for i, q in enumerate(points):
            closest[i] = min(closest[i], math.dist((f.x, f.y), q))

    run(p, fish, 0.0, 60.0, on_step=watch)
    assert max(closest) < 0.15
    s = p.state(60.0)
    assert s['waypoints_passed'] >= len(points)
    assert s['status'] == 'reached'


@pytest.mark.parametrize('motion', ['c_turn', 'small_radius_turn'])
def test_the_left_turn_is_the_mirror_of_the_preset(motion):
    preset = PRESETS[motion]
    assert preset.B > 0  # the paper's presets turn right (clockwise)
    left = turn_command(motion, +1, 2.0)
    right = turn_command(motion, -1, 2.0)
    assert left['B'] == -preset.B
    assert left['R'] == pytest.approx(1.0 / preset.R)
    assert right['B'] == preset.B and right['R'] == pytest.approx(preset.R)
    for command in (left, right):
        gait = gait_of(str(command).replace("'", ''))
        assert gait.frequency == 2.0 and gait.driven_joints == preset.driven_joints


@pytest.mark.parametrize('goal_deg, b_sign', [(90.0, -1), (-90.0, +1)])
def test_a_large_heading_error_turns_in_place_towards_the_goal(goal_deg, b_sign):
    p = Pilot()
    fish = KinematicFish(1.5, 1.0, 0.0)
    p.request(f'heading {goal_deg:g}', 0.0)
    out, _ = run(p, fish, 0.0, 1.5)
    first = gait_of(next(text for _, text, _ in out if text))
    assert first.driven_joints == PRESETS['c_turn'].driven_joints
    assert math.copysign(1, first.B) == b_sign
    # a counter-clockwise (left) turn needs R < 1 (the mirror), a clockwise one R > 1
    assert (first.R < 1) == (b_sign < 0)


@pytest.mark.parametrize('y', [0.8, 1.2])
def test_keep_in_tank_turns_a_fish_heading_at_a_wall_towards_the_centre(y):
    cfg = PilotConfig()
    p = Pilot(cfg)
    fish = KinematicFish(1.5, y, 0.0)
    p.request('heading 0', 0.0)  # straight at the wall x = 3
    trips, clearances, ends = [], [], []

    def watch(t, text, s, f):
        clearances.append(min(f.x, 3.0 - f.x, f.y, 2.0 - f.y))
        if s['fence'] and not trips:
            trips.append((t, (f.x, f.y), text, s))
        if trips and s['fence'] and text and gait_of(text).driven_joints == 0 and not ends:
            ends.append(s)  # the turn in place is over, still fenced: swimming to the centre

    run(p, fish, 0.0, 30.0, on_step=watch)
    assert trips
    t, (x, _), text, s = trips[0]
    # turned away before the position entered the margin (prediction 1.5 s ahead)
    assert 3.0 - x > cfg.margin
    assert s['status'] == 'fence'
    assert 'margin' in s['reason']
    # the bearing of the tank centre, from the fish: below the centre line it turns left
    # (counter-clockwise, B < 0), above it turns right
    bearing = math.atan2(CENTRE[1] - s['position'][1], CENTRE[0] - s['position'][0])
    turn = wrap(bearing - math.radians(s['heading_deg']))
    assert math.copysign(1, turn) == (1 if y < 1.0 else -1)
    assert math.copysign(1, gait_of(text).B) == -math.copysign(1, turn)
    # when it swims on, it swims towards the centre
    assert ends
    e = ends[0]
    bearing = math.atan2(CENTRE[1] - e['position'][1], CENTRE[0] - e['position'][0])
    assert abs(math.degrees(wrap(bearing - math.radians(e['heading_deg'])))) < cfg.turn_exit
    # and it never reached the wall
    assert min(clearances) > 0.5 * cfg.margin


def test_a_dropped_jump_pose_is_counted_in_the_state():
    p = Pilot()
    p.request('heading 0', 0.0)
    feed_straight(p, 0.0, 2.0)
    assert p.state(2.0)['poses_dropped'] == 0
    assert p.add_pose(2.0 + STEP, 2.8, 0.2, 0.0) is False
    assert p.add_pose(2.0 + 2 * STEP, 1.2, 1.0, math.pi) is False  # markers swapped
    assert p.state(2.0 + 2 * STEP)['poses_dropped'] == 2


def test_a_slow_cruise_frequency_still_steers():
    # cruise_frequency may be set down to 0.05 Hz (a 20 s period); the filter averages one
    # period, so it must keep at least that much history
    cfg = PilotConfig(cruise_frequency=0.2, slow_frequency=0.2)
    p = Pilot(cfg)
    fish = KinematicFish(0.6, 0.6, 0.0)
    p.request('heading 20', 0.0)
    out, _ = run(p, fish, 0.0, 15.0)
    assert [text for _, text, _ in out if text], 'no gait command in three periods'


# --- found in review ----------------------------------------------------------------------
def test_a_looped_path_of_one_distinct_point_is_refused():
    p = Pilot()
    with pytest.raises(PilotError, match='two distinct waypoints'):
        p.request('path 1 1 1 1 loop', 0.0)
    assert p.mode == 'idle' and p.state(0.0)['request']['result'] == 'refused'


def test_the_first_command_after_idle_is_sent_even_if_it_equals_the_last():
    p = Pilot()
    feed_straight(p, 0.0, 2.0)
    p.request('stop', 2.0)
    assert gait_of(p.step(2.0)).M == 0.0
    p.request('idle', 3.0)
    assert p.step(3.0) is None
    p.request('stop', 10.0)  # the user ran a gait of their own meanwhile
    text = p.step(10.0)
    assert text is not None and gait_of(text).M == 0.0


def test_goal_timeout_gives_up_a_goal_but_not_a_heading():
    p = Pilot(PilotConfig(goal_timeout=5.0))
    p.request('heading 0', 0.0)
    feed_straight(p, 0.0, 8.0)
    p.step(8.0)
    assert p.status != 'failed'
    p.request('goto 2.4 1.4', 8.0)
    feed_straight(p, 8.0, 14.0, start=(1.8, 1.0), heading=math.pi)  # swims away from it
    p.step(14.0)
    assert p.status == 'failed' and 'goal_timeout' in p.reason


@pytest.mark.parametrize(
    'request_text, mode, status',
    [
        ('idle', 'idle', 'idle'),
        ('stop', 'stop', 'stopped'),
        ('heading 90', 'heading', 'swimming'),
        ('goto 1.0 0.5', 'goto', 'swimming'),
        ('path 0.5 0.5 1.0 0.5', 'path', 'swimming'),
    ],
)
def test_the_state_names_each_mode_and_status_as_plain_yaml_text(request_text, mode, status):
    import yaml

    pilot = Pilot()
    pilot.request(request_text, 1.0)
    text = yaml.safe_dump(pilot.state(1.0), sort_keys=False)  # as the node publishes it
    state = yaml.safe_load(text)
    assert (state['mode'], state['status']) == (mode, status)
    assert type(state['mode']) is str and type(state['status']) is str
    assert f'{pilot.mode}: {pilot.status}' == f'{mode}: {status}'  # the diagnostics' text
