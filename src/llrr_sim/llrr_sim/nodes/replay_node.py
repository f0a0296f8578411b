"""The replay node ``llrr-replay``: plays a rosbag2 MCAP bag back onto its topics.

Each topic is published with its recorded type and a QoS offer built from the recorded
publishers' profiles (:func:`llrr_sim.bag.qos.publisher_qos`), as serialized bytes straight
from the bag. Message ``i`` goes out at ``t0 + (log_time_i - log_time_first) / rate`` on the
monotonic clock (``time.sleep`` to that instant), which keeps the recorded timing to a
fraction of a millisecond. Topics are renamed with the usual ROS remapping
(``--ros-args -r /joint_states:=/old/joint_states``).

Parameters: ``bag_path``, ``rate``, ``loop``, ``start_offset`` (seconds into the bag),
``topics`` (empty: all), ``clock_rate`` (Hz of ``/clock`` in bag time; 0: none),
``wait_for_subscribers`` (play once every topic has that many subscribers) and
``start_delay`` (seconds more for the subscribers to match before the first message).
"""

from __future__ import annotations

import itertools
import queue
import sys
import threading
import time
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Final

import rclpy
import rclpy.duration
from rclpy.node import Node

from llrr_sim.bag import msgdefs
from llrr_sim.bag.errors import BagError, UnknownMessageTypeError
from llrr_sim.bag.nodeparams import declare
from llrr_sim.bag.qos import publisher_qos
from llrr_sim.bag.reader import BagMessage, BagReader
from llrr_sim.nodes.shutdown import start_node

#: Messages the background reader may decode ahead of the playing thread.
READ_AHEAD: Final = 100_000
#: GIL switch interval of the replayer in seconds (Python's default 5 ms is a timing error).
SWITCH_INTERVAL: Final = 0.0002
#: Seconds to wait at the end for reliable subscribers to acknowledge the last messages.
ACK_TIMEOUT: Final = 2.0
_PARAMETERS: Final = (
    ('bag_path', '', 'bag directory to play (required)'),
    ('rate', 1.0, 'playback speed factor (2.0: twice as fast)'),
    ('loop', False, 'start again at the end'),
    ('start_offset', 0.0, 'seconds into the bag to start from'),
    ('topics', [''], 'topics to play; empty: all'),
    ('clock_rate', 0.0, 'publish /clock in bag time at this rate in Hz; 0: no /clock'),
    ('start_delay', 0.5, 'seconds between creating the publishers and the first message'),
    ('wait_for_subscribers', 0, 'before playing, wait until every played topic has this '
     'many subscribers (0: do not wait)'),
)


@dataclass(frozen=True)
class ReplayConfig:
    """The replayer's parameters, validated."""

    bag_path: Path
    rate: float
    loop: bool
    start_offset: float
    topics: tuple[str, ...]
    clock_rate: float
    start_delay: float
    wait_for_subscribers: int


def wait_until(deadline: float, stop: Callable[[], bool]) -> None:
    """Return at ``deadline`` (``time.monotonic``) or, within 50 ms, once ``stop()`` is true.

    ``time.sleep`` on Linux wakes within about 0.1 ms of the requested time, so no busy wait.
    """
    while not stop():
        remaining = deadline - time.monotonic()
        if remaining <= 0:
            return
        time.sleep(min(remaining, 0.05))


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


class ReplayNode(Node):
    """Holds the open bag and one publisher per played topic."""

    def __init__(self, **kwargs: Any) -> None:
        """Declare and validate the parameters, open the bag, create the publishers.

        :raises BagError: if a parameter is invalid or the bag cannot be read.
        :raises UnknownMessageTypeError: if a played topic's type is not installed.
        """
        super().__init__('llrr_replay', **kwargs)
        self.config = self._read_config()
        self.reader = BagReader(self.config.bag_path)
        try:
            if self.config.start_offset * 1e9 > self.reader.info.duration:
                raise BagError(f'start_offset {self.config.start_offset} s is beyond the end '
                               f'of the bag ({self.reader.info.duration / 1e9:.3f} s)')
            self.topics = self._select_topics()
            self.publishers_by_topic = {
                name: self.create_publisher(
                    msgdefs.message_class(info.type), name,
                    publisher_qos(info.offered_qos_profiles))
                for name, info in self.topics.items()}
        except BaseException:
            self.reader.close()
            raise
        self.clock_publisher = None
        if self.config.clock_rate:
            from rosgraph_msgs.msg import Clock

            from llrr_msgs_py.qos import CLOCK_QOS

            self.clock_publisher = self.create_publisher(Clock, '/clock', CLOCK_QOS)
        self.published = 0

    def _read_config(self) -> ReplayConfig:
        value = declare(self, _PARAMETERS)
        if not value['bag_path']:
            raise BagError('parameter bag_path is required (-p bag_path:=<bag directory>)')
        if not value['rate'] > 0:
            raise BagError(f'parameter rate = {value["rate"]!r}: must be positive')
        for name in ('start_offset', 'clock_rate', 'start_delay', 'wait_for_subscribers'):
            if value[name] < 0:
                raise BagError(f'parameter {name} = {value[name]!r}: must be 0 or positive')
        return ReplayConfig(
            bag_path=Path(value['bag_path']), rate=float(value['rate']), loop=value['loop'],
            start_offset=float(value['start_offset']),
            topics=tuple(value['topics']),
            clock_rate=float(value['clock_rate']), start_delay=float(value['start_delay']),
            wait_for_subscribers=int(value['wait_for_subscribers']))

    def subscribers_ready(self) -> bool:
        """Tell whether every played topic has ``wait_for_subscribers`` subscribers."""
        return all(p.get_subscription_count() >= self.config.wait_for_subscribers
                   for p in self.publishers_by_topic.values())

    def _select_topics(self) -> dict[str, Any]:
        available = self.reader.topics
        if not self.config.topics:
            return dict(available)
        wanted = {t if t.startswith('/') else '/' + t for t in self.config.topics}
        missing = sorted(wanted - set(available))
        if missing:
            raise BagError(f'topics not in {self.config.bag_path}: {", ".join(missing)} '
                           f'(it has {", ".join(sorted(available))})')
        return {t: available[t] for t in sorted(wanted)}

    def _messages(self) -> Iterator[BagMessage]:
        start = self.reader.info.starting_time + int(self.config.start_offset * 1e9)
        return self.reader.messages(list(self.topics), start_time=start)

    def play_once(self, stop: Callable[[], bool]) -> None:
        """Play the selected messages once with the recorded timing (until ``stop()``)."""
        rate = self.config.rate
        first = self.reader.info.starting_time + int(self.config.start_offset * 1e9)
        clock_period = round(1e9 / self.config.clock_rate) if self.config.clock_rate else 0
        next_clock = first
        messages = read_ahead(self._messages(), stop)
        pending = next(messages, None)  # the first chunk is decoded before the clock starts
        t0 = time.monotonic()
        for message in itertools.chain([pending] if pending else [], messages):
            while self.clock_publisher is not None and next_clock <= message.log_time:
                wait_until(t0 + (next_clock - first) / 1e9 / rate, stop)
                self._publish_clock(next_clock)
                next_clock += clock_period
            wait_until(t0 + (message.log_time - first) / 1e9 / rate, stop)
            if stop():
                return
            self.publishers_by_topic[message.topic].publish(message.data)
            self.published += 1

    def _publish_clock(self, nanoseconds: int) -> None:
        from rosgraph_msgs.msg import Clock

        assert self.clock_publisher is not None
        clock = Clock()
        clock.clock.sec, clock.clock.nanosec = divmod(nanoseconds, 10**9)
        self.clock_publisher.publish(clock)

    def close(self) -> None:
        """Close the bag."""
        self.reader.close()


def main(args: Sequence[str] | None = None) -> int:
    """Play the bag (again and again with ``loop``); errors exit with status 1."""
    started = start_node(lambda context: ReplayNode(context=context), 'llrr-replay', args,
                         (BagError, UnknownMessageTypeError))
    if started is None:
        return 1
    node, executor, stop = started.node, started.executor, started.stop
    status = 0
    try:
        while not node.subscribers_ready() and not stop():
            executor.spin_once(timeout_sec=0.02)
        deadline = time.monotonic() + node.config.start_delay
        while time.monotonic() < deadline and not stop():
            executor.spin_once(timeout_sec=0.02)
        while not stop():
            node.play_once(stop)
            if not node.config.loop:
                break
        node.get_logger().info(f'published {node.published} messages')
        for publisher in node.publishers_by_topic.values():
            publisher.wait_for_all_acked(rclpy.duration.Duration(seconds=ACK_TIMEOUT))
    except BagError as error:
        print(f'llrr-replay: error: {error}', file=sys.stderr)
        status = 1
    finally:
        node.close()
        started.close()
    return status


if __name__ == '__main__':
    sys.exit(main())
