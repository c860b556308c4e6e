"""Trajectory metrics of tracks with known geometry."""

import math

import numpy as np
import pytest

from fish_tracker.errors import TrackerError
from fish_tracker.trajectory import analyze, read_track_csv, write_track_csv


def circle_track(radius=0.4, omega=0.5, wobble=0.01, f=1.0, duration=12.0, rate=30.0):
    """A head on a circle (CCW), wobbling sideways at the tail-beat frequency."""
    t = np.arange(0, duration, 1 / rate)
    phase = omega * t
    lateral = wobble * np.sin(2 * math.pi * f * t)  # zero at every cycle boundary
    x = 1.5 + (radius + lateral) * np.cos(phase)
    y = 1.0 + (radius + lateral) * np.sin(phase)
    yaw = phase + math.pi / 2 + 0.1 * np.sin(2 * math.pi * f * t)
    return t, x, y, yaw


def test_a_circle_gives_its_radius_yaw_rate_and_chord_speed_every_cycle():
    R, omega = 0.4, 0.5
    t, x, y, yaw = circle_track(R, omega)
    out = analyze(t, x, y, yaw, period=1.0)
    assert len(out['cycles']) == 11
    chord_speed = 2 * R * math.sin(omega / 2)  # per 1 s cycle
    for c in out['cycles']:
        assert c['speed_m_s'] == pytest.approx(chord_speed, rel=1e-3)
        assert c['yaw_rate_deg_s'] == pytest.approx(math.degrees(omega), rel=1e-3)
        assert c['turning_radius_m'] == pytest.approx(R, rel=1e-3)
    o = out['overall']
    assert o['turning_radius_m'] == pytest.approx(R, rel=1e-3)
    assert o['mean_yaw_rate_deg_s'] == pytest.approx(math.degrees(omega), rel=1e-3)


def test_a_straight_run_has_no_radius():
    t = np.arange(0, 6, 1 / 30)
    out = analyze(t, 0.2 + 0.15 * t, np.full_like(t, 1.0), np.zeros_like(t), period=1.0)
    assert all(c['turning_radius_m'] is None for c in out['cycles'])
    assert out['overall']['turning_radius_m'] is None
    assert out['overall']['mean_speed_m_s'] == pytest.approx(0.15, rel=1e-9)


def test_lost_rows_and_gaps_are_left_out(tmp_path):
    t, x, y, yaw = circle_track()
    rows = [
        {
            't': a,
            'found': i % 7 != 0,
            'x': b if i % 7 else math.nan,
            'y': c,
            'yaw': d,
            'vx': 0,
            'vy': 0,
            'yaw_rate': 0,
            'confidence': 1,
        }
        for i, (a, b, c, d) in enumerate(zip(t, x, y, yaw, strict=True))
    ]
    path = tmp_path / 'track.csv'
    write_track_csv(path, rows)
    data = read_track_csv(path)
    assert data['t'].size == sum(r['found'] for r in rows)
    out = analyze(data['t'], data['x'], data['y'], data['yaw'], period=1.0)
    assert out['overall']['turning_radius_m'] == pytest.approx(0.4, rel=5e-3)


def test_tracks_too_short_or_badly_formed_say_so(tmp_path):
    with pytest.raises(TrackerError, match='no whole cycle of 2 s'):
        analyze([0.1, 0.5, 1.2], [0, 0, 0], [0, 0, 0], [0, 0, 0], period=2.0)
    bad = tmp_path / 'bad.csv'
    bad.write_text('time,x,y\n0,1,2\n')
    with pytest.raises(TrackerError, match="missing \\['t', 'yaw'\\]"):
        read_track_csv(bad)


def test_a_gap_longer_than_a_period_splits_the_analysis_and_is_reported():
    # a fish swimming straight at 0.15 m/s, out of view from 8 s to 181 s (173 s, as in the
    # issue), then back: no cycle may bridge the gap, where it "swam" a few mm/s
    t = np.concatenate([np.arange(0, 8, 1 / 30), np.arange(181, 189, 1 / 30)])
    x = np.where(t < 100, 0.2 + 0.15 * t, 0.2 + 0.15 * 8 + 0.15 * (t - 181))
    out = analyze(t, x, np.full_like(t, 1.0), np.zeros_like(t), period=1.0)
    assert out['gaps'] == [pytest.approx([8 - 1 / 30, 181.0])]
    assert all(c['t1'] <= 8.0 or c['t0'] >= 181.0 for c in out['cycles'])
    assert len(out['cycles']) == 7 + 7
    assert all(c['speed_m_s'] == pytest.approx(0.15, rel=1e-6) for c in out['cycles'])
    assert out['overall']['mean_speed_m_s'] == pytest.approx(0.15, rel=1e-6)
    assert out['overall']['cycles'] == 14
    assert out['coverage'] == pytest.approx(2 * (8 - 1 / 30) / (189 - 1 / 30 - 0), rel=1e-6)


def test_a_gap_shorter_than_a_period_is_bridged_as_before():
    t, x, y, yaw = circle_track()
    keep = (t < 5.0) | (t > 5.5)  # half a period lost
    out = analyze(t[keep], x[keep], y[keep], yaw[keep], period=1.0)
    assert out['gaps'] == [] and len(out['cycles']) == 11
    assert out['overall']['turning_radius_m'] == pytest.approx(0.4, rel=5e-3)
