"""The controller's clock and its periods (llrr_sim.control.runtime), on a fake steady clock."""

import math

import pytest

from llrr_sim.control.runtime import PeriodClock

PERIOD = 0.001
TIMEOUT = 0.05


class FakeClock:
    """Steady seconds the test sets."""

    def __init__(self) -> None:
        self.now = 100.0

    def __call__(self) -> float:
        return self.now


@pytest.fixture
def clock():
    return FakeClock()


def test_a_period_runs_per_fresh_state_a_period_after_the_last_controlled(clock):
    timing = PeriodClock(clock)
    assert timing.measured(0.0, PERIOD) is True
    assert timing.measured(0.0, PERIOD) is None          # a paused plant's repeat: not fresh
    assert timing.measured(-1.0, PERIOD) is None         # older: not fresh either
    assert timing.measured(0.0005, PERIOD) is False      # fresh, but half a period on
    assert timing.measured(0.001 - 1e-10, PERIOD) is True  # a period on, up to rounding
    assert timing.measured(0.0015, PERIOD) is False
    assert timing.measured(0.002, PERIOD) is True


def test_the_clock_is_the_newest_stamp_plus_the_steady_time_since(clock):
    timing = PeriodClock(clock)
    timing.measured(2.0, PERIOD)
    clock.now += 0.25
    assert timing.now() == pytest.approx(2.25, abs=1e-12)
    timing.measured(2.001, PERIOD)                       # a new state restarts the count
    assert timing.now() == pytest.approx(2.001, abs=1e-12)


def test_nothing_goes_stale_before_a_measurement(clock):
    timing = PeriodClock(clock)
    clock.now += 10.0
    assert timing.watch(False, TIMEOUT, PERIOD) == (False, math.inf)


def test_stale_states_run_one_period_per_period_after_one_more_look(clock):
    timing = PeriodClock(clock)
    timing.measured(0.0, PERIOD)
    run, wait = timing.watch(True, TIMEOUT, PERIOD)
    assert not run and wait == pytest.approx(TIMEOUT)
    clock.now += TIMEOUT
    assert timing.watch(True, TIMEOUT, PERIOD) == (False, 0.0)   # look once more first
    assert timing.watch(True, TIMEOUT, PERIOD) == (True, PERIOD)
    run, wait = timing.watch(True, TIMEOUT, PERIOD)               # not again at once
    assert not run and wait == pytest.approx(PERIOD)
    clock.now += PERIOD
    assert timing.watch(True, TIMEOUT, PERIOD) == (False, 0.0)
    assert timing.watch(True, TIMEOUT, PERIOD) == (True, PERIOD)


def test_a_fresh_state_found_on_the_last_look_is_not_stale(clock):
    timing = PeriodClock(clock)
    timing.measured(0.0, PERIOD)
    clock.now += TIMEOUT
    assert timing.watch(True, TIMEOUT, PERIOD) == (False, 0.0)
    timing.measured(0.001, PERIOD)                       # the look found one queued
    run, wait = timing.watch(True, TIMEOUT, PERIOD)
    assert not run and wait == pytest.approx(TIMEOUT)
