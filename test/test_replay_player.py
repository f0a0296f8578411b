"""The replayer's player without ROS, on a fake clock: when each message goes out.

The fake clock only moves when the player sleeps, so the times the player published at are
exact: message ``i`` recorded at bag time ``t_i`` goes out at ``start + (t_i - t_0) / rate``,
and nothing here depends on the machine's speed.
"""

from __future__ import annotations

import pytest
from bag_helpers import START

from llrr_sim.bag.player import SLICE, PlaybackClock, Player
from llrr_sim.bag.reader import BagMessage

MS = 10**6


class FakeClock:
    """Monotonic seconds that advance only by the sleeps asked for."""

    def __init__(self, now: float = 100.0) -> None:
        self.t = now
        self.sleeps: list[float] = []

    def now(self) -> float:
        return self.t

    def sleep(self, seconds: float) -> None:
        assert seconds > 0.0
        self.sleeps.append(seconds)
        self.t += seconds


def messages(log_times_ms, topic='/x'):
    return [BagMessage(topic, 'std_msgs/msg/Float64', bytes([i % 256]), START + t * MS,
                       START + t * MS) for i, t in enumerate(log_times_ms)]


def player(selection, clock, sent, **options):
    def from_time(first):
        return iter([m for m in selection if m.log_time >= first])

    return Player(from_time, options.pop('first', START),
                  lambda m: sent.append((clock.now(), m.log_time)), clock=clock, **options)


def test_each_message_goes_out_at_its_recorded_offset_over_the_rate():
    clock, sent = FakeClock(), []
    selection = messages([0, 1, 3, 3, 250, 1000])
    player(selection, clock, sent, rate=2.0).play()
    assert [t for _, t in sent] == [m.log_time for m in selection]  # all, in order
    assert [round(now - 100.0, 9) for now, _ in sent] == [0.0, 0.0005, 0.0015, 0.0015,
                                                         0.125, 0.5]
    assert max(clock.sleeps) <= SLICE  # a stop or a rate change is looked at in slices


def test_a_rate_change_keeps_the_bag_time_playing_and_plays_the_rest_at_the_new_rate():
    clock, sent = FakeClock(), []
    selection = messages(range(0, 2001, 100))  # every 100 ms for 2 s

    def publish(message):
        sent.append((clock.now(), message.log_time))
        if message.log_time == START + 1000 * MS:
            play.set_rate(4.0)

    play = Player(lambda _first: iter(selection), START, publish, clock=clock)
    play.play()
    times = {t: round(now - 100.0, 9) for now, t in sent}
    assert times[START + 1000 * MS] == 1.0 and times[START + 1100 * MS] == 1.025
    assert times[START + 2000 * MS] == 1.25 and play.rate == 4.0


def test_start_offset_loop_and_stop():
    clock, sent = FakeClock(), []
    selection = messages([0, 500, 900, 950])
    passes = []

    def from_time(first):
        passes.append(first)
        return iter([m for m in selection if m.log_time >= first])

    stop_after = 7
    play = Player(from_time, START + 900 * MS,
                  lambda m: sent.append(m.log_time), clock=clock, loop=True,
                  stop=lambda: len(sent) >= stop_after)
    play.play()
    assert sent == [START + 900 * MS, START + 950 * MS] * 3 + [START + 900 * MS]
    assert passes == [START + 900 * MS] * 4 and play.published == stop_after


def test_clock_ticks_on_their_grid_between_the_messages():
    clock, events = FakeClock(), []
    selection = messages([5, 27])
    play = Player(lambda _first: iter(selection), START,
                  lambda m: events.append(('msg', m.log_time - START, clock.now())),
                  clock=clock, clock_period=10 * MS,
                  publish_clock=lambda t: events.append(('clock', t - START, clock.now())))
    play.play()
    assert [(kind, t // MS) for kind, t, _ in events] == [
        ('clock', 0), ('msg', 5), ('clock', 10), ('clock', 20), ('msg', 27)]
    assert all(now == pytest.approx(100.0 + t / 1e9) for _, t, now in events)


def test_a_stop_during_a_long_wait_ends_within_a_slice():
    clock, sent = FakeClock(), []
    stop_at = 100.0 + 3.0
    play = player(messages([0, 3600_000]), clock, sent, stop=lambda: clock.t >= stop_at)
    play.play()
    assert len(sent) == 1 and stop_at <= clock.t <= stop_at + SLICE


def test_wait_sleeps_on_the_players_clock():
    clock, sent = FakeClock(), []
    play = player(messages([0]), clock, sent)
    play.wait(0.25)
    play.play()
    assert sent == [(pytest.approx(100.25), START)]


def test_playback_clock_keeps_the_bag_time_playing_at_a_rate_change():
    clock = PlaybackClock(bag_start=START, rate=1.0, now=10.0)
    assert clock.due(START + 2 * 10**9) == pytest.approx(12.0)
    clock.set_rate(4.0, now=11.0)  # bag time 1 s is playing now
    assert clock.due(START + 10**9) == pytest.approx(11.0)
    assert clock.due(START + 3 * 10**9) == pytest.approx(11.5)  # 2 s of bag in 0.5 s
    assert clock.rate == 4.0
