"""Subscriptions no executor dispatches: the node takes their messages when it needs them.

A node paced by its own deadlines (the plant) reads its inputs once per turn of its loop:
one take on an empty queue costs about a microsecond, one executor dispatch a wake-up of
the process (tens of microseconds here) for every message.
"""

from __future__ import annotations

from collections.abc import Callable
from functools import partial
from operator import itemgetter
from typing import Any

from rclpy.impl.implementation_singleton import rclpy_implementation
from rclpy.node import Node
from rclpy.qos import QoSProfile
from rclpy.type_support import check_is_valid_msg_type


class PolledSubscription:
    """The node's own rcl subscription (remapped, listed with the node) minus the executor.

    Only the thread that spins the node may take from it; :meth:`destroy` it before its node.
    """

    def __init__(self, node: Node, msg_type: type, topic: str, qos: QoSProfile) -> None:
        """Subscribe ``node`` to ``topic`` with messages of ``msg_type``."""
        check_is_valid_msg_type(msg_type)  # loads the type support
        with node.handle:
            self._handle = rclpy_implementation.Subscription(
                node.handle, msg_type, topic, qos.get_c_qos_profile())
        #: Take the oldest waiting message: ``(message, info)``, or None if none waits.
        self.take: Callable[[], tuple[Any, dict[str, int]] | None] = partial(
            self._handle.take_message, msg_type, False)

    def destroy(self) -> None:
        """Destroy the subscription (before its node)."""
        self._handle.destroy_when_not_in_use()


class PolledInputs:
    """Polled subscriptions, each with the handler of its messages."""

    def __init__(self) -> None:
        self._inputs: list[tuple[PolledSubscription, Callable[[Any], None]]] = []

    def add(self, subscription: PolledSubscription, handle: Callable[[Any], None]) -> None:
        """Hand every message of ``subscription`` to ``handle`` when :meth:`take` runs."""
        self._inputs.append((subscription, handle))

    def take(self) -> None:
        """Hand every waiting message to its handler, in the order they were received."""
        taken: list[tuple[int, Callable[[Any], None], Any]] = []
        for subscription, handle in self._inputs:
            while (message := subscription.take()) is not None:
                taken.append((message[1]['received_timestamp'], handle, message[0]))
        if len(taken) > 1:
            taken.sort(key=itemgetter(0))  # across topics; stable within one
        for _, handle, msg in taken:
            handle(msg)

    def destroy(self) -> None:
        """Destroy every subscription (before their node)."""
        for subscription, _ in self._inputs:
            subscription.destroy()
