"""Start-up and orderly SIGINT/SIGTERM shutdown of a node process."""

from __future__ import annotations

import signal
import sys
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from types import FrameType
from typing import TYPE_CHECKING, Generic, TypeVar

import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.signals import SignalHandlerOptions

if TYPE_CHECKING:
    from rclpy.node import Node


class StopRequest:
    """Set by SIGINT/SIGTERM; a node's spin loop ends at its next turn, so shutdown is orderly.

    Nodes call ``rclpy.init(..., signal_handler_options=SignalHandlerOptions.NO)`` and use
    this instead: rclpy's own handler shuts the context down while the executor may be
    building a wait set, which raised RCLError instead of ExternalShutdownException, and a
    recorder must still drain and finish its bag after the signal.
    """

    def __init__(self) -> None:
        self.requested = False
        for number in (signal.SIGINT, signal.SIGTERM):
            signal.signal(number, self._set)

    def _set(self, _number: int, _frame: FrameType | None) -> None:
        self.requested = True

    def __call__(self) -> bool:
        """Return whether a stop was requested."""
        return self.requested


NodeT = TypeVar('NodeT', bound='Node')


@dataclass
class NodeProcess(Generic[NodeT]):
    """A node in a context of its own, its executor and the stop request of its process."""

    context: Context
    node: NodeT
    executor: SingleThreadedExecutor
    stop: StopRequest

    def close(self) -> None:
        """Shut executor, node and context down."""
        self.executor.shutdown()
        self.node.destroy_node()
        self.context.try_shutdown()


def start_node(factory: Callable[[Context], NodeT], prog: str,
               args: Sequence[str] | None,
               errors: tuple[type[Exception], ...]) -> NodeProcess[NodeT] | None:
    """Init a context with our signal handling and build a node with ``factory``.

    A construction error in ``errors`` (a bad parameter, an unusable bag) is printed as one
    line ``<prog>: error: ...`` and gives None: the caller exits with status 1.
    """
    context = Context()
    rclpy.init(args=None if args is None else list(args), context=context,
               signal_handler_options=SignalHandlerOptions.NO)
    stop = StopRequest()
    try:
        node = factory(context)
    except errors as error:
        print(f'{prog}: error: {error}', file=sys.stderr)
        context.try_shutdown()
        return None
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    return NodeProcess(context, node, executor, stop)
