"""fish teleop's keys, without a terminal: decoding, the commands, the 10 Hz hold."""

import pytest

from fish_bringup.teleop_keys import TeleopKeys, decode


def test_the_terminal_bytes_decode_to_keys_with_the_arrows_in_both_cursor_modes():
    assert decode('i\x1b[A\x1bOD ,q') == ['i', 'up', 'left', ' ', ',', 'q']
    # an unknown sequence (F5, a mouse report's start) is dropped whole; capitals fold
    assert decode('\x1b[15~I\x1b[1;5Cj') == ['i', 'j']


@pytest.mark.parametrize(
    'key, expected',
    [
        ('i', (0.15, 0.0)),
        ('up', (0.15, 0.0)),
        ('u', (0.15, 0.2)),  # forward and left: counter-clockwise is positive
        ('o', (0.15, -0.2)),
        ('j', (0.0, 0.2)),
        ('left', (0.0, 0.2)),
        ('l', (0.0, -0.2)),
        ('right', (0.0, -0.2)),
        (',', (-0.15, 0.0)),
        ('down', (-0.15, 0.0)),
        ('m', (-0.15, -0.2)),
        ('.', (-0.15, 0.2)),
    ],
)
def test_each_move_key_gives_teleop_twist_keyboards_command(key, expected):
    keys = TeleopKeys(speed=0.15, turn=0.2)
    keys.press(key, 0.0)
    tick = keys.tick(0.0)
    assert (tick.speed, tick.yaw_rate) == pytest.approx(expected)


def test_a_held_key_publishes_at_10_hz_then_one_zero_after_the_key_timeout():
    keys = TeleopKeys(speed=0.15, turn=0.2, rate=10.0, key_timeout=0.65)
    sent = []
    # a terminal's key repeat: 0.5 s to the first repeat, then 30 a second, for 2 s
    presses = [0.0] + [0.5 + k / 30 for k in range(46)]  # last at 2.0 s
    for step in range(300):  # ticks every 10 ms for 3 s
        now = step / 100
        while presses and presses[0] <= now + 1e-9:
            keys.press('i', presses.pop(0))
        tick = keys.tick(now)
        if tick is not None:
            sent.append((now, tick.speed))
    moving = [t for t, v in sent if v == 0.15]
    # at 0.0, 0.1, ..., 2.6: held until 0.65 s after the last repeat (2.0 s), 10 a second
    assert moving == pytest.approx([k / 10 for k in range(27)])
    assert [v for _, v in sent[len(moving) :]] == [0.0]  # then one zero, and silence
    assert 2.65 < sent[-1][0] <= 2.66


def test_step_keys_scale_by_ten_percent_and_stop_and_quit_send_a_zero_at_once():
    keys = TeleopKeys(speed=0.1, turn=0.2)
    for key in 'www':
        keys.press(key, 0.0)
    keys.press('c', 0.0)
    assert keys.speed == pytest.approx(0.1 * 1.1**3) and keys.turn == pytest.approx(0.18)
    keys.press('u', 0.0)
    assert (keys.tick(0.0).speed, keys.tick(0.1).yaw_rate) == pytest.approx((0.1331, 0.18))
    keys.press(' ', 0.15)
    assert (keys.tick(0.15).speed, keys.quit) == (0.0, False)
    assert keys.tick(0.2) is None  # stopped: nothing more
    keys.press('i', 0.3)
    keys.press('q', 0.35)
    assert keys.tick(0.35).speed == 0.0 and keys.quit


def test_bad_settings_are_refused_naming_them():
    with pytest.raises(ValueError, match='key_timeout must be > 0'):
        TeleopKeys(key_timeout=0)
