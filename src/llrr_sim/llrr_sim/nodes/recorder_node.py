"""The recorder node ``llrr-recorder``: every message of the chosen topics into a rosbag2 bag.

Subscriptions are raw (``raw=True``): the CDR bytes the middleware delivered are written as
they are. Log time is the middleware's reception time, publish time the publisher's source
timestamp, both from the ``MessageInfo`` rclpy hands to two-argument callbacks.

Speed: a callback takes one message through the executor, then drains the subscription's
queue directly (``take_message``) up to :data:`DRAIN_LIMIT` messages, so executor overhead is
paid per wake-up, not per message. The ``EventsExecutor`` is not used: it crashed on
callbacks taking ``MessageInfo`` (shared/PLATFORM.md) and would lose the publish time.

Shutdown: SIGINT and SIGTERM only set a flag; the node then takes what the middleware still
holds, finishes the bag and writes ``metadata.yaml``, so nothing received is lost. The bag
is flushed every ``flush_interval`` seconds, which bounds the loss after SIGKILL
(``llrr bag recover`` repairs the remains).
"""

from __future__ import annotations

import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from datetime import datetime
from pathlib import Path
from typing import Any, Final

from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node

from llrr_sim.bag import msgdefs
from llrr_sim.bag.errors import BagError, UnknownMessageTypeError
from llrr_sim.bag.nodeparams import declare
from llrr_sim.bag.qos import profile_to_dict, subscription_qos
from llrr_sim.bag.writer import COMPRESSIONS, DEFAULT_CHUNK_SIZE, BagWriter
from llrr_sim.nodes.shutdown import start_node

#: Messages one callback takes from its queue before letting timers and other topics run.
DRAIN_LIMIT: Final = 2000
#: Topics left out when recording everything (ROS infrastructure, not experiment data).
INFRASTRUCTURE_TOPICS: Final = frozenset({'/rosout', '/parameter_events'})
_DISCOVERY_PERIOD: Final = 0.2
_FINAL_DRAIN_QUIET: Final = 0.3
_FINAL_DRAIN_MAX: Final = 5.0


@dataclass(frozen=True)
class RecorderConfig:
    """The recorder's parameters, validated."""

    bag_path: Path
    topics: tuple[str, ...]
    compression: str
    chunk_size: int
    flush_interval: float
    max_bag_size: int
    max_bag_duration: float
    max_duration: float


def default_bag_path(now: datetime | None = None) -> Path:
    """Return ``bags/rosbag2_YYYY_MM_DD-HH_MM_SS`` (rosbag2's naming) for ``now``."""
    return Path('bags') / (now or datetime.now()).strftime('rosbag2_%Y_%m_%d-%H_%M_%S')


_PARAMETERS: Final = (
    ('bag_path', '', 'bag directory to create; empty: bags/rosbag2_<date>-<time>'),
    ('topics', [''], 'topics to record; empty: every topic, also ones appearing later'),
    ('compression', 'none', 'MCAP chunk compression: none, zstd or lz4'),
    ('chunk_size', DEFAULT_CHUNK_SIZE, 'bytes of messages per MCAP chunk'),
    ('flush_interval', 1.0, 'seconds between flushes to disk (bounds loss on SIGKILL)'),
    ('max_bag_size', 0, 'split into a new file at this many bytes; 0: never'),
    ('max_bag_duration', 0.0, 'split into a new file after this many seconds; 0: never'),
    ('max_duration', 0.0, 'stop recording after this many seconds; 0: never'),
)


class RecorderNode(Node):
    """Subscribes to the chosen topics as they appear and writes them into one bag."""

    def __init__(self, **kwargs: Any) -> None:
        """Declare and validate the parameters, create the bag and the timers.

        :raises BagError: if a parameter is invalid or the bag cannot be created.
        """
        super().__init__('llrr_recorder', **kwargs)
        self.config = self._read_config()
        self.writer = BagWriter(
            self.config.bag_path, compression=self.config.compression,
            chunk_size=self.config.chunk_size, max_file_size=self.config.max_bag_size,
            max_file_duration=int(self.config.max_bag_duration * 1e9))
        self.failure: BaseException | None = None
        self.finished = False
        self._wanted = {self.resolve_topic_name(t) for t in self.config.topics}
        self._subscribed: dict[str, Any] = {}
        self._skipped: set[str] = set()
        self._started = time.monotonic()
        self.create_timer(_DISCOVERY_PERIOD, self._discover)
        self.create_timer(self.config.flush_interval, self._flush)
        self.get_logger().info(f'recording into {self.config.bag_path} '
                               f'({", ".join(sorted(self._wanted)) or "all topics"})')

    def _read_config(self) -> RecorderConfig:
        value = declare(self, _PARAMETERS)
        topics = tuple(value['topics'])
        if value['compression'] not in COMPRESSIONS:
            raise BagError(f'parameter compression = {value["compression"]!r}: '
                           f'expected one of {", ".join(COMPRESSIONS)}')
        for name in ('chunk_size', 'flush_interval'):
            if value[name] <= 0:
                raise BagError(f'parameter {name} = {value[name]!r}: must be positive')
        for name in ('max_bag_size', 'max_bag_duration', 'max_duration'):
            if value[name] < 0:
                raise BagError(f'parameter {name} = {value[name]!r}: must be 0 or positive')
        return RecorderConfig(
            bag_path=Path(value['bag_path']) if value['bag_path'] else default_bag_path(),
            topics=topics, compression=value['compression'], chunk_size=value['chunk_size'],
            flush_interval=float(value['flush_interval']), max_bag_size=value['max_bag_size'],
            max_bag_duration=float(value['max_bag_duration']),
            max_duration=float(value['max_duration']))

    @property
    def message_count(self) -> int:
        """Messages written so far."""
        return self.writer.message_count

    def _discover(self) -> None:
        if self.config.max_duration and (
                time.monotonic() - self._started >= self.config.max_duration):
            self.finished = True
        for topic, types in self.get_topic_names_and_types():
            if topic in self._subscribed or topic in self._skipped:
                continue
            if self._wanted and topic not in self._wanted:
                continue
            if not self._wanted and topic in INFRASTRUCTURE_TOPICS:
                continue
            self._subscribe(topic, types)

    def _subscribe(self, topic: str, types: list[str]) -> None:
        publishers = [p for p in self.get_publishers_info_by_topic(topic)
                      if p.topic_type == types[0]]
        if not publishers:
            return  # only subscribers so far: wait for a publisher to learn its QoS
        if len(types) > 1:
            self.get_logger().warning(f'{topic} has several types {types}; recording {types[0]}')
        try:
            msg_class = msgdefs.message_class(types[0])
            offered = [profile_to_dict(p.qos_profile) for p in publishers]
            type_hash = str(publishers[0].topic_type_hash)
            if not type_hash.startswith('RIHS01_'):
                type_hash = msgdefs.type_hash(types[0])
            index = self.writer.add_topic(topic, types[0], offered, type_hash=type_hash)
        except UnknownMessageTypeError as error:
            if topic in self._wanted:
                raise
            self.get_logger().warning(f'not recording {topic}: {error}')
            self._skipped.add(topic)
            return
        holder: list[Any] = []
        subscription = self.create_subscription(
            msg_class, topic, self._receiver(index, msg_class, holder),
            subscription_qos(offered), raw=True)
        holder.append(subscription)
        self._subscribed[topic] = subscription
        self.get_logger().info(f'recording {topic} [{types[0]}]')

    def _receiver(self, index: int, msg_class: Any,
                  holder: list[Any]) -> Callable[[bytes, dict[str, Any]], None]:
        write = self.writer.write

        def receive(data: bytes, info: dict[str, Any]) -> None:
            write(index, data, info['received_timestamp'] or time.time_ns(),
                  info['source_timestamp'], info['publication_sequence_number'] or 0)
            handle = holder[0].handle
            with handle:
                for _ in range(DRAIN_LIMIT):
                    taken = handle.take_message(msg_class, True)
                    if taken is None:
                        break
                    data, info = taken
                    write(index, data, info['received_timestamp'] or time.time_ns(),
                          info['source_timestamp'], info['publication_sequence_number'] or 0)

        return receive

    def _flush(self) -> None:
        self.writer.flush()

    def close(self) -> None:
        """Finish the bag and write its metadata."""
        info = self.writer.close()
        self.get_logger().info(
            f'wrote {info.message_count} messages on {len(info.topics)} topics '
            f'into {self.config.bag_path}')


def _take_remaining(executor: SingleThreadedExecutor, node: RecorderNode) -> None:
    """Spin until the middleware has handed over everything it holds (quiet for a while)."""
    deadline = time.monotonic() + _FINAL_DRAIN_MAX
    quiet_since, count = time.monotonic(), node.message_count
    while time.monotonic() < deadline and time.monotonic() - quiet_since < _FINAL_DRAIN_QUIET:
        executor.spin_once(timeout_sec=0.05)
        if node.message_count != count:
            quiet_since, count = time.monotonic(), node.message_count


def main(args: Sequence[str] | None = None) -> int:
    """Record until SIGINT/SIGTERM or ``max_duration``; errors exit with status 1."""
    started = start_node(lambda context: RecorderNode(context=context), 'llrr-recorder',
                         args, (BagError, UnknownMessageTypeError))
    if started is None:
        return 1
    node, executor, stop = started.node, started.executor, started.stop
    status = 0
    try:
        while not stop() and not node.finished:
            executor.spin_once(timeout_sec=0.1)
        _take_remaining(executor, node)
    except (BagError, UnknownMessageTypeError) as error:
        print(f'llrr-recorder: error: {error}', file=sys.stderr)
        status = 1
    try:
        node.close()
    except BagError as error:  # e.g. the disk is still full: what was flushed is recoverable
        if not status:
            print(f'llrr-recorder: error: {error}', file=sys.stderr)
        print(f'llrr-recorder: the bag is not finished; run: llrr bag recover '
              f'{node.config.bag_path}', file=sys.stderr)
        status = 1
    finally:
        started.close()
    return status


if __name__ == '__main__':
    sys.exit(main())
