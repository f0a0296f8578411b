"""The discovery rule before a first message (client/matching.py), on a fake graph and clock.

A publisher that must not lose its first messages waits until discovery has settled (a
minimum window since its start, and no new node or subscription for a settle time), then
until every subscription the graph shows on its topics has matched it
(``get_subscription_count``, kept by the middleware's matched events; a subscription the
graph shows is not yet matched, discovery is asymmetric), at least a minimum each.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import pytest
from rosharness import Harness, fresh_domain

from llrr_sim.client.matching import MatchingWait, wait_for_matching

SETTLE, WINDOW = 0.5, 1.0
_gids = itertools.count()


@dataclass
class Endpoint:
    node_name: str
    node_namespace: str
    endpoint_gid: list[int]


class FakeGraph:
    """A node's view of the graph and of its publishers' matches."""

    def __init__(self) -> None:
        self.nodes: list[tuple[str, str]] = [('us', '/')]
        self.subscriptions: dict[str, list[Endpoint]] = {}
        self.matched: dict[str, int] = {}

    def get_node_names_and_namespaces(self) -> list[tuple[str, str]]:
        return list(self.nodes)

    def get_subscriptions_info_by_topic(self, topic: str) -> list[Endpoint]:
        return list(self.subscriptions[topic])

    def subscribe(self, topic: str, node: str, matched: bool = False) -> None:
        """``node`` (discovered with it, if new) subscribes ``topic``."""
        if (node, '/') not in self.nodes:
            self.nodes.append((node, '/'))
        self.subscriptions[topic].append(Endpoint(node, '/', [next(_gids)]))
        self.matched[topic] += matched

    def publisher(self, topic: str) -> FakePublisher:
        self.subscriptions[topic], self.matched[topic] = [], 0
        return FakePublisher(self, topic)


class FakePublisher:
    def __init__(self, graph: FakeGraph, topic: str) -> None:
        self.graph, self.topic_name = graph, topic

    def get_subscription_count(self) -> int:
        return self.graph.matched[self.topic_name]


class FakeClock:
    def __init__(self) -> None:
        self.now = 0.0

    def __call__(self) -> float:
        return self.now


TOPICS = ('/hip/voltage', '/knee/voltage')


def _wait(minimum: int = 1) -> tuple[FakeGraph, FakeClock, MatchingWait]:
    graph, clock = FakeGraph(), FakeClock()
    publishers = [graph.publisher(t) for t in TOPICS]
    return graph, clock, MatchingWait(graph, publishers, minimum=minimum, settle=SETTLE,
                                      window=WINDOW, clock=clock)


def _done_after(clock: FakeClock, wait: MatchingWait, seconds: float) -> bool:
    """Poll ``wait`` every 10 ms for ``seconds``; return its last answer."""
    done = wait.done()
    for _ in range(round(seconds / 0.01)):
        clock.now += 0.01
        done = wait.done()
    return done


def _plant(graph: FakeGraph, matched: bool = True) -> None:
    for topic in TOPICS:
        graph.subscribe(topic, 'llrr_plant', matched)


def test_all_matched_at_once_still_waits_out_the_discovery_window():
    """The bug of 0 of 0: nothing discovered yet is not "all matched"; nor is the first
    subscription found when another process may still be announcing itself."""
    graph, clock, wait = _wait(minimum=0)
    assert wait.status().describe() == '/hip/voltage 0 of 0, /knee/voltage 0 of 0'
    assert not wait.done()
    assert not _done_after(clock, wait, WINDOW - 0.02)
    assert _done_after(clock, wait, 0.03)  # an empty graph that stayed empty: settled


def test_a_subscription_discovered_late_in_the_window_is_waited_for_and_restarts_settling():
    graph, clock, wait = _wait()
    _plant(graph)
    assert not _done_after(clock, wait, 0.8)
    graph.subscribe('/hip/voltage', 'llrr_recorder')  # discovered, not matched yet
    graph.subscribe('/knee/voltage', 'llrr_recorder')
    assert not _done_after(clock, wait, 2.0)
    assert 'llrr_recorder' in wait.status().missing()
    graph.matched.update({'/hip/voltage': 2, '/knee/voltage': 2})
    assert wait.done()  # matched after the graph settled: nothing more to wait for


def test_settling_restarts_at_each_new_node_or_endpoint():
    graph, clock, wait = _wait()
    _plant(graph)
    assert not _done_after(clock, wait, 0.8)
    graph.nodes.append(('llrr_recorder', '/'))  # a participant, its endpoints not yet known
    assert not _done_after(clock, wait, SETTLE - 0.05)
    graph.subscribe('/hip/voltage', 'llrr_recorder', matched=True)
    assert not _done_after(clock, wait, SETTLE - 0.05)
    assert not wait.status().settled
    assert _done_after(clock, wait, 0.1)


def test_a_node_that_leaves_is_no_news():
    graph, clock, wait = _wait()
    _plant(graph)
    assert not _done_after(clock, wait, 0.8)
    graph.nodes.append(('llrr_echo', '/'))  # new at 0.8 s: settled at 1.3 s at the earliest
    assert not _done_after(clock, wait, 0.2)
    graph.nodes.remove(('llrr_echo', '/'))
    assert not _done_after(clock, wait, 0.2)
    assert _done_after(clock, wait, 0.15)


def test_the_minimum_counts_subscriptions_not_discovered_yet():
    graph, clock, wait = _wait(minimum=2)
    _plant(graph)
    assert not _done_after(clock, wait, 5.0)
    assert wait.status().missing(2) == ('/hip/voltage 1 of 2 matched (subscribers: /llrr_plant); '
                                        '/knee/voltage 1 of 2 matched (subscribers: /llrr_plant)')
    for topic in TOPICS:
        graph.subscribe(topic, 'llrr_recorder', matched=True)
    assert not _done_after(clock, wait, SETTLE - 0.05)
    assert _done_after(clock, wait, 0.1)


def _wait_for(wait: MatchingWait, clock: FakeClock, timeout: float, **options: bool):
    def pause() -> None:
        clock.now += 0.01
    return wait_for_matching(wait, timeout, pause, **options)


def test_the_timeout_bounds_everything_but_a_demanded_minimum():
    graph, clock, wait = _wait()
    _plant(graph)
    graph.subscribe('/hip/voltage', 'llrr_recorder')  # never matches
    status = _wait_for(wait, clock, timeout=3.0)
    assert 3.0 <= clock.now < 3.02 and not status.complete() and status.has_minimum(1)
    assert status.missing() == ('/hip/voltage 1 of 2 matched '
                                '(subscribers: /llrr_plant, /llrr_recorder)')

    graph, clock, wait = _wait(minimum=2)
    _plant(graph)
    stop_at = 10.0
    status = _wait_for(wait, clock, timeout=3.0, minimum_forever=True,
                       stop=lambda: clock.now >= stop_at)  # type: ignore[arg-type]
    assert clock.now >= stop_at and not status.has_minimum(2)


def test_a_complete_status_ends_the_wait_before_the_timeout():
    graph, clock, wait = _wait()
    _plant(graph)
    status = _wait_for(wait, clock, timeout=30.0)
    assert status.complete() and clock.now == pytest.approx(WINDOW, abs=0.02)


@pytest.mark.ros
def test_a_subscription_that_cannot_match_keeps_the_wait_from_ending():
    """Real DDS: a subscription asking for more than the publisher offers is in the graph and
    never matches (incompatible QoS). A graph-only rule would send now; this one times out
    with the plant-like subscription matched and says which one is missing."""
    from rclpy.qos import DurabilityPolicy, QoSProfile
    from std_msgs.msg import Float64

    from llrr_msgs_py.qos import COMMAND_QOS
    from llrr_sim.client import ClientError, PlantClient, Session

    domain = fresh_domain()
    durable = QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL)
    with Harness(domain) as other, Session('test_pub', domain=domain) as session:
        other.node.create_subscription(Float64, '/hip/voltage', lambda _m: None, COMMAND_QOS)
        other.node.create_subscription(Float64, '/hip/voltage', lambda _m: None, durable)
        client = PlantClient(session.node, session.executor, timeout=5.0)
        client.spin_until(lambda: session.node.count_subscribers('/hip/voltage') == 2,
                          timeout=30.0)
        status = client.wait_for_command_subscribers(joints=['hip'])
        assert status.describe() == '/hip/voltage 1 of 2' and not status.complete()
        with pytest.raises(ClientError, match=r'^timed out waiting for every subscription of '
                           r'the voltage topics to match: /hip/voltage 1 of 2 matched '
                           r'\(subscribers: /\w+, /\w+\)$'):
            client.wait_for_command_subscribers(joints=['hip'], required=True)


def test_a_demanded_count_that_is_all_ends_the_window_once_matched():
    graph, clock = FakeGraph(), FakeClock()
    publishers = [graph.publisher(t) for t in TOPICS]
    wait = MatchingWait(graph, publishers, minimum=2, minimum_is_all=True, settle=SETTLE,
                        window=WINDOW, clock=clock)
    _plant(graph)
    for topic in TOPICS:
        graph.subscribe(topic, 'llrr_recorder', matched=True)
    assert not _done_after(clock, wait, SETTLE - 0.05)
    assert _done_after(clock, wait, 0.1) and clock.now < WINDOW
