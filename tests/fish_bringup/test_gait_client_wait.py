"""`fish gait` waits for the cpg's parameter services by looking often, both at once (no
ROS graph: fake clients, the test's own clock and sleep)."""

from fish_bringup.gait_client import POLL_S, wait_for_services


class FakeClient:
    """A client whose service is ready from the ``ready_at``-th look on."""

    def __init__(self, ready_at):
        self.ready_at, self.looks = ready_at, 0

    def service_is_ready(self):
        self.looks += 1
        return self.looks >= self.ready_at


class FakeTime:
    def __init__(self):
        self.now, self.sleeps = 0.0, []

    def clock(self):
        return self.now

    def sleep(self, seconds):
        self.sleeps.append(seconds)
        self.now += seconds


def test_the_wait_ends_at_the_first_look_that_finds_both_services_ready():
    t = FakeTime()
    clients = [FakeClient(ready_at=3), FakeClient(ready_at=1)]
    assert wait_for_services(clients, 10.0, clock=t.clock, sleep=t.sleep)
    # two looks found the first not ready: two short sleeps, and the third look succeeded
    assert t.sleeps == [POLL_S, POLL_S]
    assert POLL_S <= 0.01


def test_the_wait_gives_up_after_its_timeout_or_when_the_context_ends():
    t = FakeTime()
    assert not wait_for_services([FakeClient(ready_at=10**9)], 1.0, clock=t.clock, sleep=t.sleep)
    assert 1.0 <= t.now <= 1.0 + POLL_S
    looks = iter([True, True, False])
    t = FakeTime()
    assert not wait_for_services(
        [FakeClient(ready_at=10**9)], 10.0, ok=lambda: next(looks), clock=t.clock, sleep=t.sleep
    )
    assert len(t.sleeps) == 2
