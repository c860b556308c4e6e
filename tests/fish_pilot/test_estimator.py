"""The per-cycle pose filter against a synthetic swimming head with a known centre line."""

import math

import pytest
from synthetic_fish import straight_head, turning_head

from fish_pilot.estimator import PoseFilter
from fish_pilot.geometry import wrap

RATE = 30.0  # camera frames per second


def fed(poses, **kwargs):
    f = PoseFilter(**kwargs)
    results = [f.add(*p) for p in poses]
    return f, results


def straight_poses(duration, **kwargs):
    n = int(round(duration * RATE))
    return [(k / RATE, *straight_head(k / RATE, **kwargs)[0]) for k in range(n + 1)]


# f = 1 and 1.5 Hz: a period is a whole number of frames; 0.7 Hz: it is not (the window's
# start falls between frames, where the filter interpolates linearly: the error of a linear
# interpolant of A sin(2 pi f t) is below A (2 pi f / RATE)^2 / 8, 0.3 % of A at 0.7 Hz).
@pytest.mark.parametrize('frequency', [1.0, 1.5, 0.7])
@pytest.mark.parametrize(
    'wobble_m, wobble_rad, phase, yaw_phase',
    [(0.01, 0.1, 0.0, 0.0), (0.03, 0.3, 1.1, 2.0), (0.02, 0.2, 2.5, -0.7)],
)
@pytest.mark.parametrize('heading', [0.3, -2.0])
def test_a_one_period_average_removes_the_wobble_of_a_straight_swimmer(
    frequency, wobble_m, wobble_rad, phase, yaw_phase, heading
):
    v = 0.2
    kw = dict(
        v=v,
        heading=heading,
        wobble_m=wobble_m,
        wobble_rad=wobble_rad,
        frequency=frequency,
        phase=phase,
        yaw_phase=yaw_phase,
    )
    f, ok = fed(straight_poses(3.0, **kw))
    assert all(ok)
    for age in (0.0, 0.1):
        t1 = 3.0
        est = f.estimate(1.0 / frequency, now=t1 + age)
        _, centre = straight_head(t1 + age, **kw)
        assert est.full
        assert est.age == pytest.approx(age)
        # the centre line where the fish is now, not the swinging head
        assert math.dist(est.position, centre) < 0.01 * wobble_m
        assert abs(wrap(est.heading - heading)) < 0.01 * wobble_rad
        assert est.vx == pytest.approx(v * math.cos(heading), abs=1e-3 * v)
        assert est.vy == pytest.approx(v * math.sin(heading), abs=1e-3 * v)
        assert est.speed == pytest.approx(v, rel=1e-3)
        assert est.yaw_rate == pytest.approx(0.0, abs=1e-2 * wobble_rad)
    # the raw pose does swing by much more: the test could see a filter that did nothing
    raw = [straight_head(k / RATE, **kw)[0][2] - heading for k in range(int(RATE))]
    assert max(abs(r) for r in raw) > 0.9 * wobble_rad


def test_a_window_of_the_wrong_length_leaves_the_wobble_in():
    # the contrast to the test above: averaging half a period does not cancel the swing
    kw = dict(v=0.2, heading=0.0, wobble_m=0.02, wobble_rad=0.3, frequency=1.0, yaw_phase=0.0)
    f, _ = fed(straight_poses(3.0, **kw))
    est = f.estimate(0.5)
    assert abs(est.heading) > 0.05


@pytest.mark.parametrize('yaw_rate', [0.5, -0.8])
@pytest.mark.parametrize('age', [0.0, 0.15])
def test_a_turning_fish_is_predicted_half_a_period_plus_the_age_ahead(yaw_rate, age):
    v, frequency, period = 0.15, 1.0, 1.0
    kw = dict(
        v=v, yaw_rate=yaw_rate, heading0=0.4, wobble_m=0.015, wobble_rad=0.2, frequency=frequency
    )
    n = int(round(4.0 * RATE))
    poses = [(k / RATE, *turning_head(k / RATE, **kw)[0]) for k in range(n + 1)]
    f, ok = fed(poses)
    assert all(ok)
    t1 = n / RATE
    est = f.estimate(period, now=t1 + age)
    _, centre, heading = turning_head(t1 + age, **kw)
    # the mean of a linear ramp over [t1 - T, t1] is its value at t1 - T/2; the per-cycle
    # rate is the ramp's slope; so the heading moved T/2 + age ahead is exact
    assert est.yaw_rate == pytest.approx(yaw_rate, abs=1e-9)
    assert est.heading == pytest.approx(heading, abs=1e-6)
    # the position: the mean of an arc of angle r T lies rho (r T)^2 / 24 inside it, and
    # moving along a tangent for tau = T/2 + age misses the circle by about v r tau^2 / 2
    tau = period / 2 + age
    bound = v * abs(yaw_rate) * (tau**2 / 2 + period**2 / 24) * 1.2
    assert math.dist(est.position, centre) < bound
    # and that bound is tight enough to matter: the plain average (where the fish was T/2
    # ago) is more than twice as far
    lagging = turning_head(t1 - period / 2, **kw)[1]
    assert math.dist(lagging, centre) > 2 * bound


def test_an_early_estimate_averages_what_there_is_and_says_it_is_not_full():
    f, _ = fed(straight_poses(0.5, v=0.2, heading=0.0))
    est = f.estimate(1.0)
    assert not est.full
    assert est.speed == pytest.approx(0.2, rel=1e-9)
    assert PoseFilter().estimate(1.0) is None
    g, _ = fed(straight_poses(0.0, v=0.2, heading=0.0))
    assert g.estimate(1.0) is None  # one pose
    assert f.estimate(0.0) is None


def test_yaw_is_unwrapped_across_plus_minus_pi():
    # heading pi with a 0.3 rad swing: the raw yaw (as atan2 gives it) flips between +pi and
    # -pi every half period; the average of the raw values would be near 0
    kw = dict(v=0.2, heading=math.pi, wobble_rad=0.3, frequency=1.0, yaw_phase=0.4)
    poses = [(t, x, y, wrap(yaw)) for t, x, y, yaw in straight_poses(3.0, **kw)]
    assert min(p[3] for p in poses) < -2.8 and max(p[3] for p in poses) > 2.8
    f, ok = fed(poses)
    assert all(ok)
    est = f.estimate(1.0)
    assert abs(wrap(est.heading - math.pi)) < 1e-3
    assert est.yaw_rate == pytest.approx(0.0, abs=1e-6)


def test_a_fish_turning_round_and_round_has_an_unwrapped_heading():
    kw = dict(v=0.1, yaw_rate=1.2, heading0=0.0, wobble_rad=0.1)
    n = int(round(10.0 * RATE))
    poses = [
        (k / RATE, x, y, wrap(yaw))
        for k in range(n + 1)
        for (x, y, yaw) in [turning_head(k / RATE, **kw)[0]]
    ]
    f, ok = fed(poses)
    assert all(ok)
    est = f.estimate(1.0)
    # 12 rad in 10 s: nearly two turns, not folded back into [-pi, pi)
    assert est.heading == pytest.approx(12.0, abs=1e-6)
    assert est.yaw_rate == pytest.approx(1.2, abs=1e-9)


def swim(f, t0, t1, start=(1.0, 1.0), v=0.2):
    """Straight poses along +x; returns the add() results."""
    out = []
    for k in range(int(round(t0 * RATE)), int(round(t1 * RATE)) + 1):
        t = k / RATE
        out.append(f.add(t, start[0] + v * t, start[1], 0.0))
    return out


@pytest.mark.parametrize(
    'gap_frames, fraction, kept',
    [(1, 0.9, True), (1, 1.1, False), (15, 0.9, True), (15, 1.1, False), (1, 5.0, False)],
)
def test_a_pose_beyond_max_speed_dt_plus_the_tolerance_is_dropped(gap_frames, fraction, kept):
    f = PoseFilter(max_speed=0.6, jump_tolerance=0.05)
    swim(f, 0.0, 2.0, v=0.0)
    t0, x0, y0, _ = f.samples[-1]
    dt = gap_frames / RATE
    reach = 0.6 * dt + 0.05
    # sideways, so the swimming does not add to the step
    assert f.add(t0 + dt, x0, y0 + fraction * reach, 0.0) is kept
    assert f.dropped == (0 if kept else 1)
    assert len(f.samples) == 2 * RATE + 1 + kept


def test_a_dropped_pose_does_not_move_the_estimate():
    f = PoseFilter()
    swim(f, 0.0, 2.0)
    before = f.estimate(1.0, now=2.0 + 1 / RATE)
    assert f.add(2.0 + 1 / RATE, 2.5, 0.2, 0.0) is False
    after = f.estimate(1.0, now=2.0 + 1 / RATE)
    assert after == before


@pytest.mark.parametrize(
    'yaw_step, kept',
    [(math.pi, False), (-math.pi + 0.01, False), (1.6, False), (1.4, True), (-1.4, True)],
)
def test_a_marker_swap_flipping_the_yaw_is_dropped(yaw_step, kept):
    f = PoseFilter(max_yaw_jump=1.5)
    swim(f, 0.0, 1.0)
    t0, x0, y0, yaw0 = f.samples[-1]
    assert f.add(t0 + 1 / RATE, x0 + 0.2 / RATE, y0, wrap(yaw0 + yaw_step)) is kept
    assert f.dropped == (0 if kept else 1)


def test_after_reacquire_after_consistent_jumps_the_filter_restarts_there():
    f = PoseFilter(reacquire_after=5)
    swim(f, 0.0, 2.0)
    t = 2.0
    results = []
    for k in range(1, 6):  # the fish was carried 1 m away: five poses there in a row
        results.append(f.add(t + k / RATE, 1.4 + 0.2 * k / RATE, 1.9, 0.0))
    assert results == [False, False, False, False, True]
    assert f.restarts == 1
    assert [s[1:3] for s in f.samples] == [(1.4 + 0.2 * 5 / RATE, 1.9)]
    # it swims on from there and the estimate follows it
    for k in range(6, 6 + int(RATE) + 1):
        assert f.add(t + k / RATE, 1.4 + 0.2 * k / RATE, 1.9, 0.0)
    est = f.estimate(1.0)
    assert est.full
    assert est.y == pytest.approx(1.9)
    assert est.speed == pytest.approx(0.2)


def test_mistracked_frames_between_good_ones_never_restart_the_filter():
    # every other frame mis-tracked: never reacquire_after bad ones in a row
    g = PoseFilter(reacquire_after=3)
    swim(g, 0.0, 1.0)
    for k in range(1, 61):
        t = 1.0 + k / RATE
        if k % 2:
            assert g.add(t, 1.0 + 0.2 * t, 1.0, 0.0)
        else:
            assert not g.add(t, 2.5, 0.3, 0.0)
    assert g.restarts == 0
    assert g.dropped == 30


def test_poses_dropped_counts_exactly_the_poses_add_refused():
    # the count the pilot publishes (state poses_dropped) is the filter's `dropped`: it should
    # be the number of poses not used; the pose that restarts the filter is used
    f = PoseFilter(reacquire_after=5)
    results = swim(f, 0.0, 1.0)
    for k in range(1, 11):
        results.append(f.add(1.0 + k / RATE, 2.5, 0.3, 0.0))
    assert f.restarts == 1
    assert f.dropped == results.count(False)


@pytest.mark.parametrize('dt', [0.0, -1 / RATE, -1.0])
def test_repeated_and_out_of_order_stamps_are_dropped_and_do_not_restart(dt):
    f = PoseFilter(reacquire_after=2)
    swim(f, 0.0, 1.0)
    n = len(f.samples)
    t0, x0, y0, yaw0 = f.samples[-1]
    for _ in range(5):
        assert f.add(t0 + dt, x0, y0, yaw0) is False
    assert f.dropped == 5
    assert f.restarts == 0
    assert len(f.samples) == n
    assert f.add(t0 + 1 / RATE, x0 + 0.2 / RATE, y0, yaw0)


@pytest.mark.parametrize('bad', [0, 1, 2, 3])
@pytest.mark.parametrize('value', [math.nan, math.inf, -math.inf])
def test_a_non_finite_pose_is_dropped(bad, value):
    f = PoseFilter()
    swim(f, 0.0, 1.0)
    n = len(f.samples)
    pose = [1.0 + 1 / RATE, 1.2, 1.0, 0.0]
    pose[bad] = value
    assert f.add(*pose) is False
    assert f.dropped == 1
    assert len(f.samples) == n
    assert all(math.isfinite(v) for s in f.samples for v in s)


def test_the_history_keeps_only_the_last_seconds():
    f = PoseFilter(history=2.0)
    swim(f, 0.0, 10.0)
    assert f.span() == pytest.approx(2.0, abs=1 / RATE)
    f.reset()
    assert f.newest_time is None and f.span() == 0.0


def _window_over_every_sample(samples, t0, t1):
    """The window's integrals as the filter took them before it skipped the old samples:
    every sample visited, the segment into the window interpolated (the reference)."""
    sums, start, previous = [0.0, 0.0, 0.0], None, None
    for sample in samples:
        if previous is not None and sample[0] > t0:
            ta, tb = previous[0], sample[0]
            lo = max(ta, t0)
            u = (lo - ta) / (tb - ta)
            va = [previous[i] + u * (sample[i] - previous[i]) for i in (1, 2, 3)]
            if start is None:
                start = va
            for i in range(3):
                sums[i] += 0.5 * (va[i] + sample[i + 1]) * (tb - lo)
        previous = sample
    if start is None:
        start = list(samples[-1][1:])
    return sums, start


def test_the_window_equals_the_sum_over_every_sample_to_the_last_digit():
    import random
    from collections import deque

    from fish_pilot.estimator import _window

    rng = random.Random(4)
    for _ in range(300):
        n = rng.randint(2, 150)
        t = sorted({rng.uniform(0.0, 5.0) for _ in range(n)})
        if len(t) < 2:
            continue
        samples = deque((ti, rng.gauss(1, 1), rng.gauss(1, 1), rng.gauss(0, 3)) for ti in t)
        span = t[-1] - t[0]
        # inside, at a sample's own stamp, the whole span, and a zero window
        for t0 in (t[-1] - rng.uniform(0, span), rng.choice(t), t[-1] - span, t[-1]):
            assert _window(samples, t0, t[-1]) == _window_over_every_sample(samples, t0, t[-1])


def test_the_filters_areas_sum_the_window_as_every_sample_would_through_drops_and_restarts():
    import random

    from fish_pilot.estimator import _window

    rng = random.Random(9)
    f = PoseFilter(history=2.0)
    t, x, checked = 0.0, 1.0, 0
    for k in range(2000):
        t += rng.choice([1 / RATE, 0.5 / RATE, 2 / RATE])
        x += 0.005 if k % 300 < 290 else 0.5  # runs of jumps: dropped, then a restart
        f.add(t, x, 1.0 + 0.01 * math.sin(t), rng.gauss(0.0, 0.3))
        if len(f.samples) >= 2 and k % 7 == 0:
            t1 = f.samples[-1][0]
            for t0 in (t1 - rng.uniform(0.0, f.span()), f.samples[0][0], t1):
                reference = _window_over_every_sample(f.samples, t0, t1)
                assert _window(f.samples, t0, t1, f.areas) == reference
                assert _window(f.samples, t0, t1, f.areas, f.times) == reference
                checked += 1
    assert f.restarts >= 3 and f.dropped > 10 and checked > 500
    assert all(len(column) == len(f.samples) for column in (*f.areas, f.times))
    assert list(f.times) == [s[0] for s in f.samples]


class _Untouchable(tuple):
    """A pose the window must not read."""

    def __getitem__(self, i):
        raise AssertionError('a pose before the window was read')


def test_the_window_reads_no_pose_older_than_the_one_at_its_start():
    from collections import deque

    from fish_pilot.estimator import _window

    old = [_Untouchable((k / RATE, 0.0, 0.0, 0.0)) for k in range(100)]
    recent = [(k / RATE, k * 0.01, 0.0, 0.0) for k in range(100, 131)]
    sums, start = _window(deque(old + recent), 100.5 / RATE, 130 / RATE)
    # x = 0.3 t (m, t in s) is linear: its integral over [t0, t1] is exact
    t0, t1 = 100.5 / RATE, 130 / RATE
    assert sums[0] == pytest.approx(0.15 * (t1**2 - t0**2), rel=1e-12)
    assert start[0] == pytest.approx(0.3 * t0, rel=1e-12)
