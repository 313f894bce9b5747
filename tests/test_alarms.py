"""The agent's timers on the node clock (gpg_ros.alarms): each due alarm runs once per poll however late the
poll comes, periodic alarms skip the periods they missed, one-shots and cancelled alarms stay quiet."""
from gpg_ros.alarms import Alarms


class Clock:
    def __init__(self):
        self.t = 0.0

    def __call__(self) -> float:
        return self.t


def test_a_late_poll_runs_each_due_alarm_once_and_skips_missed_periods():
    clock, fired = Clock(), []
    alarms = Alarms(clock)
    alarms.create(0.01, lambda: fired.append("deadline"))
    alarms.create(1.0, lambda: fired.append("diagnostics"))
    clock.t = 0.005
    alarms.poll(clock.t)
    assert fired == []
    clock.t = 2.5  # the process stood still for 2.5 s: 250 deadline periods and 2 diagnostics periods passed
    alarms.poll(clock.t)
    assert fired == ["deadline", "diagnostics"]  # once each, earliest due first
    alarms.poll(clock.t + 0.009)  # next due a period after the late poll, not at the missed periods
    assert fired == ["deadline", "diagnostics"]
    alarms.poll(clock.t + 0.0101)
    assert fired == ["deadline", "diagnostics", "deadline"]


def test_one_shot_reset_and_cancel():
    clock, fired = Clock(), []
    alarms = Alarms(clock)
    stale = alarms.create(0.1, lambda: fired.append(clock.t), autostart=False, periodic=False)
    alarms.poll(5.0)
    assert fired == [] and stale.is_canceled()
    clock.t = 1.0
    stale.reset(0.075)  # a one-shot 75 ms ahead
    assert not stale.is_canceled()
    clock.t = 1.07
    alarms.poll(clock.t)
    assert fired == []
    clock.t = 1.08
    alarms.poll(clock.t)
    alarms.poll(clock.t + 1.0)
    assert fired == [1.08] and stale.is_canceled()  # once
    stale.reset()
    stale.cancel()
    alarms.poll(clock.t + 10.0)
    assert fired == [1.08]


def test_an_alarm_cancelled_by_an_earlier_one_in_the_same_poll_does_not_run():
    clock, fired = Clock(), []
    alarms = Alarms(clock)
    second = alarms.create(0.2, lambda: fired.append("second"))
    alarms.create(0.1, lambda: (fired.append("first"), second.cancel()))
    alarms.poll(0.5)
    assert fired == ["first"]


def test_alarms_armed_before_the_clock_jumped_back_are_rearmed_from_the_new_time():
    clock, fired = Clock(), []
    clock.t = 1.8e9  # the node clock on system time, before the first /clock message
    alarms = Alarms(clock)
    alarms.create(1.0, lambda: fired.append(clock.t))
    clock.t = 0.0  # simulated time from now on
    alarms.poll(0.5)  # notices the jump: due a period from now
    assert fired == []
    alarms.poll(1.4)
    clock.t = 1.5
    alarms.poll(clock.t)
    assert fired == [1.5]
