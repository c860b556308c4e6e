"""Keep-in-tank over five minutes of the real simulator in the loop: goto after goto to
random points of the tank (seeded), and between them a random heading held for 15 s (which
swims the fish at a wall unless the fence turns it), with a camera's noise and delay; no
link ever touches a wall. The gotos over DDS: `make pilot-tank` (benchmarks/pilot_tank.py).
"""

import math

import numpy as np

from fish_msgs_py.gait import PRESETS
from fish_pilot.offline import Camera, default_pilot, flight_metrics, fly

MINUTES = 5.0


def random_goals(rng, n, tank=(3.0, 2.0), margin=0.5):
    return [
        (rng.uniform(margin, tank[0] - margin), rng.uniform(margin, tank[1] - margin))
        for _ in range(n)
    ]


def test_five_minutes_of_random_gotos_never_touch_a_wall():
    rng = np.random.default_rng(12)
    pilot = default_pilot()
    goals = random_goals(rng, 200, margin=pilot.tank.margin)
    state = {'next': 0, 'reached': 0, 'given': 0}

    def next_goal(p, now):
        state['next'] += 1
        if state['next'] % 2:
            x, y = goals[state['next'] % len(goals)]
            state['given'] += 1
            p.request(f'goto {x:.3f} {y:.3f}', now)
        else:
            p.request(f'heading {rng.uniform(-180, 180):.1f}', now)

    # a new goal every 20 s, or as soon as the last is reached; a heading for 15 s
    requests = [(0.0, next_goal)]
    last = {'t': 0.0}

    def maybe_next(p, now):
        due = 15.0 if p.mode == 'heading' else 20.0
        if p.status in ('reached', 'holding') or now - last['t'] >= due:
            state['reached'] += p.status in ('reached', 'holding')
            last['t'] = now
            next_goal(p, now)

    requests += [(float(t), maybe_next) for t in range(1, int(MINUTES * 60))]
    result = fly(
        pilot,
        requests,
        MINUTES * 60.0,
        pose=(1.5, 1.0, 0.0),
        camera=Camera(noise_m=0.002, noise_rad=0.05, delay_s=0.05, seed=3),
        gait=PRESETS['cruising_straight'].replace(M=0.0),
    )
    metrics = flight_metrics(result)
    assert result.t[-1] >= MINUTES * 60.0 - 0.1
    assert metrics['wall_contacts'] == 0, metrics
    assert metrics['min_link_clearance_m'] > 0.0, metrics
    assert metrics['fence_events'] >= 3, metrics  # the headings did lead at the walls
    # it did swim round the tank: most goals were reached, far apart
    assert state['given'] >= 6 and state['reached'] >= 0.7 * (state['given'] - 1), state
    head = result.trajectory.head_pose()[0]
    assert np.ptp(head[:, 0]) > 1.5 and np.ptp(head[:, 1]) > 0.9
    assert not math.isnan(head[-1, 0])
