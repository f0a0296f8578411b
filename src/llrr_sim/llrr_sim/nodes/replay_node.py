"""The replay node ``llrr-replay``: plays a rosbag2 MCAP bag back onto its topics.

Each topic is published with its recorded type and a QoS offer built from the recorded
publishers' profiles (:func:`llrr_sim.bag.qos.publisher_qos`), as serialized bytes straight
from the bag. The timing is :class:`~llrr_sim.bag.player.Player`'s (ROS-free, on the
monotonic clock), which keeps the recorded timing to a fraction of a millisecond. Topics
are renamed with the usual ROS remapping (``--ros-args -r /joint_states:=/old/joint_states``).

Playback runs in a thread of its own; the main thread spins the executor, so the node's
parameter services answer during playback. ``rate`` and ``loop`` apply at run time; the
other parameters are read-only. Before the first message the player waits for the
discovery rule of :mod:`llrr_sim.client.matching`: discovery settled and every
subscription then known on the played topics matched (``match_timeout``).
"""

from __future__ import annotations

import sys
import threading
import time
from collections.abc import Callable, Sequence
from typing import Any, Final

import rclpy
import rclpy.duration
from rclpy.node import Node

from llrr_msgs_py import names
from llrr_sim.bag import msgdefs
from llrr_sim.bag.errors import BagError, UnknownMessageTypeError
from llrr_sim.bag.player import SLICE, Player, read_ahead
from llrr_sim.bag.qos import publisher_qos
from llrr_sim.bag.reader import BagMessage, BagReader
from llrr_sim.client.matching import MatchingWait, wait_for_matching
from llrr_sim.nodes.bag_settings import REPLAY_SPECS, ReplayConfig, replay_config
from llrr_sim.nodes.declare import DeclaredParameters, NodeHelp, command_line
from llrr_sim.nodes.shutdown import start_node
from llrr_sim.nodes.startup import start_parameter_services

PROG: Final = 'llrr-replay'
#: Seconds to wait at the end for reliable subscribers to acknowledge the last messages.
ACK_TIMEOUT: Final = 2.0

HELP: Final = NodeHelp(
    prog=PROG,
    summary='Play a rosbag2 MCAP bag back onto its topics with the recorded types, QoS and '
    'timing (as serialized bytes). Waits until discovery has settled and every subscription '
    'then known on the played topics has matched; rate and loop can be changed during '
    'playback (llrr --node llrr_replay param set rate 2.0).',
    specs=REPLAY_SPECS,
    examples=(
        f'{PROG} --ros-args -p bag_path:=bags/run1',
        f'{PROG} --ros-args -p bag_path:=bags/run1 -p rate:=2.0 -p start_offset:=5.0 '
        '-p clock_rate:=100.0',
        f'{PROG} --ros-args -p bag_path:=bags/run1 '
        '-p "topics:=[\'/hip/voltage\', \'/knee/voltage\', \'/ankle/voltage\']" '
        '-p wait_for_subscribers:=1 -r /hip/voltage:=/twin/hip/voltage',
    ),
    docs='docs/bags.md (llrr-replay)')


class ReplayNode(Node):
    """Holds the open bag and one publisher per played topic; :meth:`play` plays them."""

    def __init__(self, *, argv: Sequence[str] = (), **kwargs: Any) -> None:
        """Declare and validate the parameters, open the bag, create the publishers.

        :raises ParameterError: if a parameter breaks its rule.
        :raises BagError: if the bag cannot be read.
        :raises UnknownMessageTypeError: if a played topic's type is not installed.
        """
        super().__init__(names.REPLAY_NODE, start_parameter_services=False, **kwargs)
        self.parameters = DeclaredParameters(self, REPLAY_SPECS, replay_config, self._apply,
                                             argv=argv)
        config = self.config
        self.reader = BagReader(config.bag_path)
        try:
            if config.start_offset * 1e9 > self.reader.info.duration:
                raise BagError(f'start_offset {config.start_offset} s is beyond the end '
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
        if config.clock_rate:
            from rosgraph_msgs.msg import Clock

            from llrr_msgs_py.qos import CLOCK_QOS

            self.clock_publisher = self.create_publisher(Clock, names.CLOCK, CLOCK_QOS)
        self.failure: BaseException | None = None
        self.player: Player | None = None
        start_parameter_services(self)  # last: the sign that every service is up

    @property
    def config(self) -> ReplayConfig:
        """The parameters in force."""
        return self.parameters.config

    @property
    def published(self) -> int:
        """Messages published so far."""
        return 0 if self.player is None else self.player.published

    def _apply(self, old: ReplayConfig, new: ReplayConfig, changed: tuple[str, ...]) -> None:
        player = self.player
        if player is not None:
            player.loop = new.loop
            if 'rate' in changed:
                player.set_rate(new.rate)
        self.get_logger().info(', '.join(f'{n} = {getattr(new, n)}' for n in changed))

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

    def wait_for_subscriptions(self, stop: Callable[[], bool]) -> None:
        """Wait for the discovery rule on the played topics (:mod:`llrr_sim.client.matching`).

        At least ``wait_for_subscribers`` each (no timeout for those; once they have matched
        the discovery window ends); the rest gets ``match_timeout``, then playback starts
        with a warning naming what is missing.
        Runs in the player thread while the main thread spins.
        """
        config = self.config
        wait = MatchingWait(self, list(self.publishers_by_topic.values()),
                            minimum=config.wait_for_subscribers,
                            minimum_is_all=config.wait_for_subscribers > 0)
        status = wait_for_matching(wait, config.match_timeout, lambda: time.sleep(SLICE),
                                   stop=stop, minimum_forever=True)
        if not stop() and not status.complete(wait.minimum):
            self.get_logger().warning(f'after {config.match_timeout:g} s: '
                                      f'{status.missing(wait.minimum)}; playing anyway')
        self.get_logger().info(f'matched: {status.describe() or "no topics"}')

    def play(self, stop: Callable[[], bool]) -> None:
        """Wait for the subscriptions, then play (with ``loop`` again) until ``stop()``.

        Runs in the player thread; a failure is kept in :attr:`failure` for the main thread.
        """
        try:
            self.wait_for_subscriptions(stop)
            config = self.config  # rate or loop may have changed meanwhile
            player = Player(
                lambda first: read_ahead(self.reader.messages(list(self.topics),
                                                              start_time=first), stop),
                self.reader.info.starting_time + int(config.start_offset * 1e9), self._send,
                rate=config.rate, loop=config.loop,
                clock_period=round(1e9 / config.clock_rate) if config.clock_rate else 0,
                publish_clock=self._publish_clock, stop=stop)
            self.player = player
            player.wait(config.start_delay)
            player.play()
        except BaseException as error:  # reported by main() in the main thread
            self.failure = error

    def _send(self, message: BagMessage) -> None:
        self.publishers_by_topic[message.topic].publish(message.data)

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
    """Play the bag (again and again with ``loop``); errors exit with status 1.

    ``--help`` prints the parameters and exits without starting a node; a bad invocation
    (unknown or invalid parameter, no ``bag_path``) exits with status 2.
    """
    _, argv = command_line(HELP, args)
    started = start_node(lambda context: ReplayNode(context=context, argv=argv), PROG, argv,
                         (BagError, UnknownMessageTypeError))
    if started is None:
        return 1
    node, executor, stop = started.node, started.executor, started.stop
    player = threading.Thread(target=node.play, args=(stop,), name='bag-player')
    player.start()
    status = 0
    try:
        while player.is_alive():
            executor.spin_once(timeout_sec=0.05)
        if isinstance(node.failure, BagError):
            print(f'{PROG}: error: {node.failure}', file=sys.stderr)
            status = 1
        elif node.failure is not None:
            raise node.failure
        node.get_logger().info(f'published {node.published} messages')
        for publisher in node.publishers_by_topic.values():
            publisher.wait_for_all_acked(rclpy.duration.Duration(seconds=ACK_TIMEOUT))
    finally:
        stop.requested = True
        player.join()
        node.close()
        started.close()
    return status


if __name__ == '__main__':
    sys.exit(main())
