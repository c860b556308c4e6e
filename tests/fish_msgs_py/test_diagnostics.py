"""How long a refusal shows on /diagnostics (fish_msgs_py.diagnostics), on a made-up clock."""

from fish_msgs_py.diagnostics import REFUSAL_WARN_S, Refusals


def test_a_refusal_shows_for_its_time_then_clears_and_the_count_stays():
    now = [100.0]
    refusals = Refusals(clock=lambda: now[0])
    assert refusals.recent() == '' and refusals.count == 0
    refusals.note(ValueError("field 'R' must be > 0"))
    now[0] += REFUSAL_WARN_S - 0.01
    assert refusals.recent() == "field 'R' must be > 0"
    now[0] += 0.02
    assert refusals.recent() == ''
    assert refusals.count == 1 and refusals.last == "field 'R' must be > 0"


def test_each_new_refusal_restarts_the_time_and_names_the_newest():
    now = [0.0]
    refusals = Refusals(clock=lambda: now[0], warn_s=2.0)
    refusals.note('first')
    now[0] = 1.5
    refusals.note('second')
    now[0] = 3.0  # 3 s after the first, 1.5 s after the second
    assert refusals.recent() == 'second' and refusals.count == 2
    now[0] = 3.5
    assert refusals.recent() == ''
