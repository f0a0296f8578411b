"""The readiness rule before a first command (client/matching.py): matched, not in the graph.

A subscription the ROS graph shows is not yet matched with our publisher (discovery is
asymmetric): a message sent then is not for it. The rule counts the subscriptions matched
with each publisher (``get_subscription_count``, kept by the middleware's matched events)
and asks that they reach both the graph's count and a minimum, for a settling time.
"""

from __future__ import annotations

import pytest
from rosharness import Harness, fresh_domain

from llrr_sim.client.matching import MatchingWait


class FakeGraph:
    """A node's view of the graph (``count_subscribers``) and of its publishers' matches."""

    def __init__(self) -> None:
        self.known: dict[str, int] = {}
        self.matched: dict[str, int] = {}

    def count_subscribers(self, topic: str) -> int:
        return self.known[topic]

    def publisher(self, topic: str) -> FakePublisher:
        self.known[topic] = self.matched[topic] = 0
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


def _wait(minimum: int = 1) -> tuple[FakeGraph, FakeClock, MatchingWait]:
    graph, clock = FakeGraph(), FakeClock()
    publishers = [graph.publisher('/hip/voltage'), graph.publisher('/knee/voltage')]
    return graph, clock, MatchingWait(graph, publishers, minimum=minimum,
                                      settle=0.15, clock=clock)


def _done_after(clock: FakeClock, wait: MatchingWait, seconds: float) -> bool:
    """Poll ``wait`` every 10 ms for ``seconds``; return its last answer."""
    done = wait.done()
    for _ in range(round(seconds / 0.01)):
        clock.now += 0.01
        done = wait.done()
    return done


def test_subscriptions_in_the_graph_but_not_matched_are_waited_for():
    graph, clock, wait = _wait()
    graph.known.update({'/hip/voltage': 2, '/knee/voltage': 2})  # plant and recorder in graph
    graph.matched.update({'/hip/voltage': 1, '/knee/voltage': 2})  # hip: the recorder not yet
    assert not _done_after(clock, wait, 5.0)
    assert wait.status().describe() == '/hip/voltage 1 of 2, /knee/voltage 2 of 2'
    graph.matched['/hip/voltage'] = 2
    assert not wait.done()  # the settling time starts now
    assert not _done_after(clock, wait, 0.1)
    assert _done_after(clock, wait, 0.06)


def test_a_match_lost_while_settling_starts_the_settling_time_again():
    graph, clock, wait = _wait()
    graph.known.update({'/hip/voltage': 1, '/knee/voltage': 1})
    graph.matched.update({'/hip/voltage': 1, '/knee/voltage': 1})
    assert not _done_after(clock, wait, 0.1)
    graph.known['/knee/voltage'] = 2  # a second subscription discovered meanwhile
    assert not _done_after(clock, wait, 0.1)
    graph.matched['/knee/voltage'] = 2
    assert not _done_after(clock, wait, 0.1)
    assert _done_after(clock, wait, 0.06)


def test_the_minimum_counts_subscriptions_not_discovered_yet():
    graph, clock, wait = _wait(minimum=2)
    graph.known.update({'/hip/voltage': 1, '/knee/voltage': 1})  # the recorder not discovered
    graph.matched.update({'/hip/voltage': 1, '/knee/voltage': 1})
    assert not _done_after(clock, wait, 5.0)
    graph.known.update({'/hip/voltage': 2, '/knee/voltage': 2})
    graph.matched.update({'/hip/voltage': 2, '/knee/voltage': 2})
    assert _done_after(clock, wait, 0.2)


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
        client = PlantClient(session.node, session.executor, timeout=3.0)
        client.spin_until(lambda: session.node.count_subscribers('/hip/voltage') == 2,
                          timeout=30.0)
        status = client.wait_for_command_subscribers(joints=['hip'])
        assert status.describe() == '/hip/voltage 1 of 2' and not status.complete()
        with pytest.raises(ClientError, match=r'^timed out waiting for every subscription of '
                           r'the voltage topics to match \(/hip/voltage 1 of 2\)$'):
            client.wait_for_command_subscribers(joints=['hip'], required=True)
