"""The one discovery rule before a publisher's first message: settled, then all matched.

DDS delivers a message only to the subscriptions matched when it is sent. A new process
discovers the others one after another (participants first, then their endpoints), and a
subscription it has not discovered cannot be waited for: "every subscription the graph
knows has matched" holds trivially (0 of 0) before discovery has happened. So a publisher
that must not lose its first messages waits for two things (:class:`MatchingWait`):

1. **discovery has settled**: at least :data:`DISCOVERY_WINDOW` since we started, and no
   new participant (node) or endpoint on our topics for :data:`SETTLE`;
2. **every subscription it then knows has matched** our publisher
   (``Publisher.get_subscription_count()``, kept by the middleware's matched events,
   against the graph's subscriptions on that topic), at least ``minimum`` each.

:func:`wait_for_matching` bounds this by a timeout and says in one line what is missing.
The times come from measurements under load (docs/bags.md, "Before the first message");
what DDS cannot promise is that a process which has not announced itself yet exists: a
subscriber that starts after the window is not waited for (``minimum`` demands a count).
The graph and the clock are injected, so the rule is tested with fakes.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any, Final, Protocol

#: Seconds the graph must stay unchanged (no new node, no new subscription on our topics).
SETTLE: Final = 0.5
#: Seconds after the start before discovery can count as settled: Fast DDS announces a new
#: participant 5 times in its first 0.5 s, then every 3 s; a running participant that missed
#: those announcements is found at its own next periodic one, up to 3 s later (measured at
#: load 10 on 2 cores: up to 2.8 s; bench/bench_discovery.py).
DISCOVERY_WINDOW: Final = 3.5


class Graph(Protocol):
    """What the rule reads of the ROS graph (an ``rclpy.node.Node`` is one)."""

    def get_node_names_and_namespaces(self) -> list[tuple[str, str]]:
        """Return ``(name, namespace)`` of every node discovered."""

    def get_subscriptions_info_by_topic(self, topic_name: str) -> list[Any]:
        """Return the subscriptions of ``topic_name`` (``node_name``, ``endpoint_gid``...)."""


class CountedPublisher(Protocol):
    """What the rule reads of a publisher (an ``rclpy.publisher.Publisher`` is one)."""

    @property
    def topic_name(self) -> str:
        """The resolved topic name."""

    def get_subscription_count(self) -> int:
        """Return how many subscriptions have matched this publisher."""


@dataclass(frozen=True)
class MatchingStatus:
    """Per topic: subscriptions matched with our publisher, and those the graph shows."""

    matched: dict[str, int]
    known: dict[str, int]
    #: The graph's subscribers per topic (``/ns/node`` names), for the warning.
    subscribers: dict[str, tuple[str, ...]]
    #: Whether discovery had settled (:class:`MatchingWait`).
    settled: bool = True

    def complete(self, minimum: int = 1) -> bool:
        """Tell whether discovery settled and every topic has all its known, >= ``minimum``."""
        return self.settled and all(m >= max(self.known[t], minimum)
                                    for t, m in self.matched.items())

    def has_minimum(self, minimum: int) -> bool:
        """Tell whether every topic has at least ``minimum`` subscriptions matched."""
        return all(m >= minimum for m in self.matched.values())

    def describe(self) -> str:
        """Return ``'/hip/voltage 1 of 2, ...'`` (matched of known subscriptions)."""
        return ', '.join(f'{t} {m} of {self.known[t]}' for t, m in self.matched.items())

    def missing(self, minimum: int = 1) -> str:
        """Return what keeps the rule from holding, in a few words (``''``: nothing)."""
        parts = [] if self.settled else ['discovery not settled']
        for topic, matched in self.matched.items():
            wanted = max(self.known[topic], minimum)
            if matched < wanted:
                seen = ', '.join(self.subscribers[topic]) or 'none seen'
                parts.append(f'{topic} {matched} of {wanted} matched (subscribers: {seen})')
        return '; '.join(parts)


class MatchingWait:
    """The rule of the module docstring, polled: :meth:`done` is asked repeatedly."""

    def __init__(self, graph: Graph, publishers: Sequence[CountedPublisher], *,
                 minimum: int = 1, settle: float = SETTLE, window: float = DISCOVERY_WINDOW,
                 minimum_is_all: bool = False,
                 clock: Callable[[], float] = time.monotonic) -> None:
        """Watch ``publishers`` (created by ``graph``'s node); each topic needs ``minimum``.

        The discovery window starts now.

        :param minimum_is_all: the caller knows how many subscriptions there are (``-w N``):
            the window ends as soon as every topic has ``minimum`` matched.
        """
        self._graph = graph
        self._publishers = list(publishers)
        self._minimum = minimum
        self._minimum_is_all = minimum_is_all
        self._settle = settle
        self._clock = clock
        self._start = clock()
        self._window_end = self._start + window
        self._seen: frozenset[tuple[str, ...]] = frozenset()
        self._changed = self._start

    @property
    def minimum(self) -> int:
        """Matched subscriptions each topic needs at least."""
        return self._minimum

    def elapsed(self) -> float:
        """Seconds since the wait started."""
        return self._clock() - self._start

    def status(self) -> MatchingStatus:
        """Look at the graph now and return the status (notes any new node or endpoint)."""
        now = self._clock()
        entities = {('node', ns, name) for name, ns in self._graph.get_node_names_and_namespaces()}
        subscribers: dict[str, tuple[str, ...]] = {}
        for publisher in self._publishers:
            infos = self._graph.get_subscriptions_info_by_topic(publisher.topic_name)
            names = [f'{info.node_namespace.rstrip("/")}/{info.node_name}' for info in infos]
            entities.update(('endpoint', publisher.topic_name, str(bytes(info.endpoint_gid)))
                            for info in infos)
            subscribers[publisher.topic_name] = tuple(sorted(names))
        seen = frozenset(entities)
        if not seen <= self._seen:  # something new (a node or endpoint that left is no news)
            self._changed = now
        self._seen = seen
        matched = {p.topic_name: p.get_subscription_count() for p in self._publishers}
        window_over = now >= self._window_end or (
            self._minimum_is_all and all(m >= self._minimum for m in matched.values()))
        settled = window_over and now - self._changed >= self._settle
        return MatchingStatus(matched, {t: len(s) for t, s in subscribers.items()},
                              subscribers, settled)

    def done(self) -> bool:
        """Tell whether the rule holds now."""
        return self.status().complete(self._minimum)


def wait_for_matching(wait: MatchingWait, timeout: float, pause: Callable[[], None], *,
                      stop: Callable[[], bool] = lambda: False,
                      minimum_forever: bool = False) -> MatchingStatus:
    """Poll ``wait`` (calling ``pause()`` between polls) until it holds or ``timeout`` passes.

    ``pause`` spins the caller's executor (or sleeps while another thread spins it).

    :param minimum_forever: the ``minimum`` count has no timeout (only ``stop()`` ends the
        wait before it is reached); the rest is still bounded by ``timeout``.
    :return: the last status: ``status.complete(wait.minimum)`` is False after a timeout,
        ``status.has_minimum(wait.minimum)`` tells whether the minimum was reached, and
        ``status.missing(wait.minimum)`` says what was missing.
    """
    while True:
        status = wait.status()
        if status.complete(wait.minimum) or stop():
            return status
        if wait.elapsed() >= timeout and (not minimum_forever
                                          or status.has_minimum(wait.minimum)):
            return status
        pause()
