"""The recorder node ``llrr-recorder``: every message of the chosen topics into a rosbag2 bag.

A chosen topic is subscribed as soon as the ROS graph shows its type from any endpoint (a
subscriber's will do), so the recorder is in the graph before a publisher starts; the topic
enters the bag with its first message, logged as ``first message on <topic>``.
Subscriptions are raw (``raw=True``): the CDR bytes the middleware delivered are written as
they are. Log time is the middleware's reception
time, publish time the publisher's source timestamp, both from the ``MessageInfo`` rclpy
hands to two-argument callbacks.

Speed: a callback takes one message through the executor, then drains the subscription's
queue directly (``take_message``) up to :data:`DRAIN_LIMIT` messages, so executor overhead is
paid per wake-up, not per message. The ``EventsExecutor`` is not used: it crashed on
callbacks taking ``MessageInfo`` (shared/PLATFORM.md) and would lose the publish time.

Order: the queues are taken one after another, and at load one may wait long while another
is drained. Each flush therefore first empties every queue; the bag writer then writes
only messages received before that began (less ``LIVE_REORDER_WINDOW``), so every file is in
log-time order however late a queue was taken.

Shutdown: SIGINT and SIGTERM only set a flag; the node logs ``finishing bag ...``, takes what
the middleware still holds, finishes the bag and writes ``metadata.yaml``, so nothing
received is lost. The bag is flushed every ``flush_interval`` seconds, which bounds the loss
after SIGKILL (``llrr bag recover`` repairs the remains).
"""

from __future__ import annotations

import sys
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any, Final

from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import QoSProfile

from llrr_msgs_py import names
from llrr_sim.bag import msgdefs
from llrr_sim.bag.errors import BagError, UnknownMessageTypeError
from llrr_sim.bag.qos import RECORD_DEPTH, profile_to_dict, subscription_qos
from llrr_sim.bag.writer import LIVE_REORDER_WINDOW, BagWriter
from llrr_sim.nodes.bag_settings import (
    RECORDER_SPECS,
    RecorderConfig,
    default_bag_path,
    recorder_config,
)
from llrr_sim.nodes.declare import DeclaredParameters, NodeHelp, command_line
from llrr_sim.nodes.shutdown import start_node
from llrr_sim.nodes.startup import start_parameter_services
from llrr_sim.processes import first_message_line

PROG: Final = 'llrr-recorder'
#: Messages one callback takes from its queue before letting timers and other topics run.
DRAIN_LIMIT: Final = 2000
#: Messages a flush takes from one queue to empty it (a queue holds at most RECORD_DEPTH).
SWEEP_LIMIT: Final = RECORD_DEPTH
#: Topics left out when recording everything (ROS infrastructure, not experiment data).
INFRASTRUCTURE_TOPICS: Final = frozenset({names.ROSOUT, names.PARAMETER_EVENTS})
#: The QoS a topic is subscribed with before any publisher shows its offer: reliable, as our
#: publishers and ``ros2 topic pub`` are (a best-effort publisher makes us subscribe again).
AHEAD_QOS: Final = QoSProfile(depth=RECORD_DEPTH)  # type: ignore[no-untyped-call]
_DISCOVERY_PERIOD: Final = 0.2
_FINAL_DRAIN_QUIET: Final = 0.3
_FINAL_DRAIN_MAX: Final = 5.0

HELP: Final = NodeHelp(
    prog=PROG,
    summary='Record ROS 2 topics into a rosbag2 MCAP bag (the CDR bytes as received). '
    'SIGINT/SIGTERM finish the bag with nothing received lost; after SIGKILL, '
    'llrr bag recover repairs what was flushed.',
    specs=RECORDER_SPECS,
    examples=(
        f'{PROG} --ros-args -p bag_path:=bags/run1',
        f'{PROG} --ros-args -p bag_path:=bags/run1 '
        '-p "topics:=[\'joint_states\', \'hip/voltage\']" -p compression:=zstd',
        f'{PROG} --ros-args -p max_duration:=10.0 -p max_bag_duration:=2.0',
    ),
    docs='docs/bags.md (llrr-recorder)')


class _Recorded:
    """One subscribed topic: its subscription, and its bag channel once a message came."""

    def __init__(self, type_name: str, msg_class: Any) -> None:
        self.type_name = type_name
        self.msg_class = msg_class
        self.subscription: Any = None
        self.qos_key: tuple[int, int] | None = None
        self.index: int | None = None
        self.keep: Callable[[bytes, dict[str, Any]], None] | None = None


class RecorderNode(Node):
    """Subscribes to the chosen topics as soon as the graph shows their type; writes one bag.

    A configured topic is subscribed once any endpoint (a subscriber such as the plant's
    ``hip/voltage`` will do) shows its type, so the recorder is in the graph before a
    publisher starts and a publisher waiting for every known subscription waits for it.
    """

    def __init__(self, *, argv: Sequence[str] = (), **kwargs: Any) -> None:
        """Declare and validate the parameters, create the bag and the timers.

        :raises ParameterError: if a parameter breaks its rule.
        :raises BagError: if the bag cannot be created.
        """
        super().__init__(names.RECORDER_NODE, start_parameter_services=False, **kwargs)
        self.parameters = DeclaredParameters(self, RECORDER_SPECS, recorder_config,
                                             self._apply, argv=argv)
        config = self.config
        self.bag_path = Path(config.bag_path) if config.bag_path else default_bag_path()
        self._complete_ns = 0  # every message received before this was taken (ns, epoch)
        self.writer = BagWriter(
            self.bag_path, compression=config.compression, chunk_size=config.chunk_size,
            max_file_size=config.max_bag_size,
            max_file_duration=int(config.max_bag_duration * 1e9),
            reorder_window=LIVE_REORDER_WINDOW, complete_until=lambda: self._complete_ns)
        self.finished = False
        self._topics: dict[str, _Recorded] = {}
        self._skipped: set[str] = set()
        self._first_ns: int | None = None
        self._stop_ns = sys.maxsize
        self.create_timer(_DISCOVERY_PERIOD, self._discover)
        self._flush_timer = self.create_timer(config.flush_interval, self.flush)
        self.get_logger().info(f'recording into {self.bag_path} ({self._what()})')
        start_parameter_services(self)  # last: the sign that every service is up

    @property
    def config(self) -> RecorderConfig:
        """The parameters in force."""
        return self.parameters.config

    @property
    def message_count(self) -> int:
        """Messages received and kept so far."""
        return self.writer.message_count

    def _what(self) -> str:
        return ', '.join(self._wanted()) or 'all topics'

    def _wanted(self) -> list[str]:
        return sorted({self.resolve_topic_name(t) for t in self.config.topics})

    def _apply(self, old: RecorderConfig, new: RecorderConfig, changed: tuple[str, ...]) -> None:
        if 'flush_interval' in changed:
            self.destroy_timer(self._flush_timer)
            self._flush_timer = self.create_timer(new.flush_interval, self.flush)
        if 'max_duration' in changed:
            self._set_stop_time()
        if 'topics' in changed:
            wanted = set(self._wanted())
            for topic in [t for t in self._topics if wanted and t not in wanted]:
                self.destroy_subscription(self._topics.pop(topic).subscription)
            self._skipped.clear()
        self.get_logger().info(', '.join(f'{n} = {getattr(new, n)}' for n in changed))

    def flush(self) -> None:
        """Take every message the middleware holds, then write what is complete and fsync."""
        started = time.time_ns()
        emptied = [_take_queued(recorded, SWEEP_LIMIT) for recorded in list(self._topics.values())]
        if all(emptied):  # else a publisher outpaces us: hold on to the last promise
            self._complete_ns = started
        self.writer.flush()

    def stop_at(self, stop_ns: int) -> None:
        """Keep no message received at or after ``stop_ns`` (ns since the epoch)."""
        self._stop_ns = min(self._stop_ns, stop_ns)

    def _set_stop_time(self) -> None:
        limit = self.config.max_duration
        if limit and self._first_ns is not None:
            self._stop_ns = self._first_ns + round(limit * 1e9)
        else:
            self._stop_ns = sys.maxsize

    def _discover(self) -> None:
        wanted = set(self._wanted())
        for topic, types in self.get_topic_names_and_types():
            if topic in self._skipped or (wanted and topic not in wanted) or (
                    not wanted and topic in INFRASTRUCTURE_TOPICS):
                continue
            self._subscribe(topic, types)

    def _subscribe(self, topic: str, types: list[str]) -> None:
        """Subscribe ``topic``, or subscribe again once its publishers need another QoS."""
        recorded = self._topics.get(topic)
        offered = [profile_to_dict(p.qos_profile) for p in self.get_publishers_info_by_topic(topic)
                   if recorded is None or p.topic_type == recorded.type_name]
        qos = subscription_qos(offered) if offered else AHEAD_QOS
        key = (int(qos.reliability), int(qos.durability))
        if recorded is not None and (not offered or recorded.qos_key == key):
            return
        if recorded is None:
            if len(types) > 1:
                self.get_logger().warning(
                    f'{topic} has several types {types}; recording {types[0]}')
            try:
                recorded = _Recorded(types[0], msgdefs.message_class(types[0]))
            except UnknownMessageTypeError as error:
                if topic in self._wanted():
                    raise
                self.get_logger().warning(f'not recording {topic}: {error}')
                self._skipped.add(topic)
                return
            self._topics[topic] = recorded
        else:
            self.destroy_subscription(recorded.subscription)
        recorded.qos_key = key
        recorded.subscription = self.create_subscription(
            recorded.msg_class, topic, self._receiver(topic, recorded), qos, raw=True)
        self.get_logger().info(f'recording {topic} [{recorded.type_name}]'
                               + ('' if offered else ' (no publisher yet)'))

    def _channel(self, topic: str, recorded: _Recorded) -> int:
        """Add ``topic`` to the bag at its first message, with its publishers' QoS then."""
        publishers = [p for p in self.get_publishers_info_by_topic(topic)
                      if p.topic_type == recorded.type_name]
        type_hash = str(publishers[0].topic_type_hash) if publishers else ''
        if not type_hash.startswith('RIHS01_'):
            type_hash = msgdefs.type_hash(recorded.type_name)
        index = self.writer.add_topic(topic, recorded.type_name,
                                      [profile_to_dict(p.qos_profile) for p in publishers],
                                      type_hash=type_hash)
        self.get_logger().info(first_message_line(topic))
        return index

    def _receiver(self, topic: str, recorded: _Recorded
                  ) -> Callable[[bytes, dict[str, Any]], None]:
        write = self.writer.write

        def keep(data: bytes, info: dict[str, Any]) -> None:
            log_time = info['received_timestamp'] or time.time_ns()
            if self._first_ns is None:
                self._first_ns = log_time
                self._set_stop_time()
            if log_time >= self._stop_ns:
                self.finished = True
                return
            if recorded.index is None:
                recorded.index = self._channel(topic, recorded)
            write(recorded.index, data, log_time, info['source_timestamp'],
                  info['publication_sequence_number'] or 0)

        def receive(data: bytes, info: dict[str, Any]) -> None:
            keep(data, info)
            _take_queued(recorded, DRAIN_LIMIT)

        recorded.keep = keep
        return receive

    def close(self) -> None:
        """Finish the bag and write its metadata."""
        info = self.writer.close()
        self.get_logger().info(
            f'wrote {info.message_count} messages on {len(info.topics)} topics '
            f'into {self.bag_path}')


def _take_queued(recorded: _Recorded, limit: int) -> bool:
    """Keep the messages waiting in ``recorded``'s queue, up to ``limit``.

    :return: whether the queue was emptied.
    """
    if recorded.subscription is None or recorded.keep is None:
        return True
    handle = recorded.subscription.handle
    with handle:
        for _ in range(limit):
            message = handle.take_message(recorded.msg_class, True)
            if message is None:
                return True
            recorded.keep(*message)
    return False


def _take_remaining(executor: SingleThreadedExecutor, node: RecorderNode) -> None:
    """Take what the middleware still holds from before the stop, until quiet for a while.

    Messages received after the stop (:meth:`RecorderNode.stop_at`) are not kept, so they
    do not count as activity: a plant publishing on ends the wait :data:`_FINAL_DRAIN_QUIET`
    after the last message of before the stop (it waited the full :data:`_FINAL_DRAIN_MAX`,
    5 s, before).
    """
    deadline = time.monotonic() + _FINAL_DRAIN_MAX
    quiet_since, count = time.monotonic(), node.message_count
    while time.monotonic() < deadline and time.monotonic() - quiet_since < _FINAL_DRAIN_QUIET:
        executor.spin_once(timeout_sec=0.05)
        if node.message_count != count:
            quiet_since, count = time.monotonic(), node.message_count


def main(args: Sequence[str] | None = None) -> int:
    """Record until SIGINT/SIGTERM or ``max_duration``; errors exit with status 1.

    ``--help`` prints the parameters and exits without starting a node; a bad invocation
    (unknown or invalid parameter, unreadable params file) exits with status 2.
    """
    _, argv = command_line(HELP, args)
    started = start_node(lambda context: RecorderNode(context=context, argv=argv), PROG,
                         argv, (BagError, UnknownMessageTypeError))
    if started is None:
        return 1
    node, executor, stop = started.node, started.executor, started.stop
    status = 0
    try:
        while not stop() and not node.finished:
            executor.spin_once(timeout_sec=0.1)
        if not node.finished:
            node.stop_at(time.time_ns())  # before this line's stamp: tests compare the two
        node.get_logger().info(f'finishing bag {node.bag_path} ...')
        if not node.finished:
            _take_remaining(executor, node)
    except (BagError, UnknownMessageTypeError) as error:
        print(f'{PROG}: error: {error}', file=sys.stderr)
        status = 1
    try:
        node.close()
    except BagError as error:  # e.g. the disk is still full: what was flushed is recoverable
        if not status:
            print(f'{PROG}: error: {error}', file=sys.stderr)
        print(f'{PROG}: the bag is not finished; run: llrr bag recover {node.bag_path}',
              file=sys.stderr)
        status = 1
    finally:
        started.close()
    return status


if __name__ == '__main__':
    sys.exit(main())
