"""The replayer's player without ROS: a bag's messages out at their recorded times.

Message ``i`` goes out when :class:`PlaybackClock` says (bag time over ``rate`` on the
player's clock); the player sleeps to that instant in short slices, so a rate change or a
stop applies within one. ``/clock`` ticks (bag time on a fixed grid) go out between the
messages. The clock is injected (:class:`PlayerClock`): ``llrr-replay`` gives it the
monotonic clock and ``time.sleep`` (which wakes within about 0.1 ms on Linux, so no busy
wait), the tests a fake one. What is published where is the caller's callbacks.
"""

from __future__ import annotations

import itertools
import queue
import sys
import threading
import time
from collections.abc import Callable, Iterator
from functools import partial
from typing import Final, Protocol

from llrr_sim.bag.errors import BagError
from llrr_sim.bag.reader import BagMessage

#: Messages the background reader may decode ahead of the playing thread.
READ_AHEAD: Final = 100_000
#: GIL switch interval of the replayer in seconds (Python's default 5 ms is a timing error).
SWITCH_INTERVAL: Final = 0.0002
#: Longest sleep of the player, s: a rate change or a stop takes effect within this.
SLICE: Final = 0.02


class PlayerClock(Protocol):
    """Seconds on a monotonic clock, and a sleep on the same clock."""

    def now(self) -> float:
        """Return the time, s."""

    def sleep(self, seconds: float) -> None:
        """Return ``seconds`` later."""


class MonotonicClock:
    """``time.monotonic`` and ``time.sleep``."""

    def now(self) -> float:
        """Return ``time.monotonic()``."""
        return time.monotonic()

    def sleep(self, seconds: float) -> None:
        """Sleep ``seconds``."""
        time.sleep(seconds)


class PlaybackClock:
    """Maps bag time (ns) to clock instants at a rate that may change during playback.

    A rate change keeps the bag time playing at that moment where it is and plays the rest
    at the new rate. The anchor is one tuple, so a reader in another thread never sees half
    of a change.
    """

    def __init__(self, bag_start: int, rate: float, now: float) -> None:
        """Play ``bag_start`` (ns) at ``now`` and the rest at ``rate``."""
        self._anchor = (bag_start, now, rate)

    @property
    def rate(self) -> float:
        """The rate in force."""
        return self._anchor[2]

    def due(self, bag_time: int) -> float:
        """Return the instant at which ``bag_time`` (ns) plays."""
        bag_start, start, rate = self._anchor
        return start + (bag_time - bag_start) / 1e9 / rate

    def set_rate(self, rate: float, now: float) -> None:
        """Play at ``rate`` from ``now`` on."""
        bag_start, start, old_rate = self._anchor
        self._anchor = (bag_start + round((now - start) * 1e9 * old_rate), now, rate)


def read_ahead(messages: Iterator[BagMessage], stop: Callable[[], bool],
               depth: int = READ_AHEAD) -> Iterator[BagMessage]:
    """Yield ``messages``, read by a background thread up to ``depth`` messages ahead.

    Decoding an MCAP chunk takes tens of milliseconds; in the playing thread that would delay
    the messages behind it. The first message is yielded once the buffer is full (or holds
    the whole selection), so a bag of up to ``depth`` messages plays without the reader
    competing for the GIL; for longer bags the switch interval is shortened so the playing
    thread gets the GIL back quickly.
    """
    sys.setswitchinterval(SWITCH_INTERVAL)
    buffer: queue.Queue[BagMessage | BaseException | None] = queue.Queue(maxsize=depth)
    ready = threading.Event()

    def put(item: BagMessage | BaseException | None) -> bool:
        while not stop():
            try:
                buffer.put(item, timeout=0.1)
            except queue.Full:
                ready.set()
                continue
            return True
        return False

    def fill() -> None:
        try:
            for message in messages:
                if not put(message):
                    return
            put(None)
        except BagError as error:
            put(error)
        finally:
            ready.set()

    threading.Thread(target=fill, daemon=True, name='bag-read-ahead').start()
    while not stop() and not ready.wait(timeout=0.1):
        pass
    while not stop():
        try:
            item = buffer.get(timeout=0.1)
        except queue.Empty:
            continue
        if item is None:
            return
        if isinstance(item, BaseException):
            raise item
        yield item


class Player:
    """Plays a selection of a bag once, or again and again while :attr:`loop` is set.

    :param messages: the selection from a bag time (ns) on, in log-time order (a new
        iterator per pass).
    :param first: bag time (ns) each pass starts from.
    :param publish: sends one message (called in the player's thread).
    :param clock_period: ``/clock`` tick period in bag ns (0: no ticks).
    :param publish_clock: sends one ``/clock`` tick of the bag time given (ns).
    :param stop: asked between slices; true ends the playback.
    """

    def __init__(self, messages: Callable[[int], Iterator[BagMessage]], first: int,
                 publish: Callable[[BagMessage], None], *, rate: float = 1.0,
                 loop: bool = False, clock_period: int = 0,
                 publish_clock: Callable[[int], None] = lambda _t: None,
                 stop: Callable[[], bool] = lambda: False,
                 clock: PlayerClock | None = None) -> None:
        """Set up; nothing plays before :meth:`play`."""
        if not rate > 0.0:
            raise ValueError(f'rate must be > 0, got {rate}')
        self._messages = messages
        self._first = first
        self._publish = publish
        self._clock_period = clock_period
        self._publish_clock = publish_clock
        self._stop = stop
        self._clock: PlayerClock = clock or MonotonicClock()
        self._rate = rate
        self._playback: PlaybackClock | None = None
        self.loop = loop
        #: Messages published so far (all passes).
        self.published = 0

    @property
    def rate(self) -> float:
        """The playback speed factor in force."""
        return self._rate

    def set_rate(self, rate: float) -> None:
        """Play at ``rate`` from now on (the bag time playing now stays where it is)."""
        self._rate = rate
        playback = self._playback
        if playback is not None:
            playback.set_rate(rate, self._clock.now())

    def wait(self, seconds: float) -> None:
        """Sleep ``seconds`` on the player's clock, or until :attr:`stop` is true."""
        end = self._clock.now() + seconds
        self._sleep_until(lambda: end)

    def play(self) -> None:
        """Play once, then again from the start while :attr:`loop` is set, until stopped."""
        while not self._stop():
            self.play_once()
            if not self.loop:
                return

    def play_once(self) -> None:
        """Play the selection once with the recorded timing (until stopped)."""
        next_tick = self._first
        messages = self._messages(self._first)
        pending = next(messages, None)  # e.g. the first chunk, decoded before the clock starts
        self._playback = playback = PlaybackClock(self._first, self._rate, self._clock.now())
        for message in itertools.chain([pending] if pending else [], messages):
            while self._clock_period and next_tick <= message.log_time:
                self._sleep_until(partial(playback.due, next_tick))
                if self._stop():
                    return
                self._publish_clock(next_tick)
                next_tick += self._clock_period
            self._sleep_until(partial(playback.due, message.log_time))
            if self._stop():
                return
            self._publish(message)
            self.published += 1

    def _sleep_until(self, deadline: Callable[[], float]) -> None:
        """Return at ``deadline()`` (asked again after every slice) or once stopped."""
        while not self._stop():
            remaining = deadline() - self._clock.now()
            if remaining <= 0:
                return
            self._clock.sleep(min(remaining, SLICE))
