"""Start-up and orderly SIGINT/SIGTERM shutdown of a node process."""

from __future__ import annotations

import ctypes
import gc
import sys
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Generic, TypeVar

import rclpy
from rclpy.context import Context
from rclpy.exceptions import ParameterException
from rclpy.executors import Executor, ExternalShutdownException, SingleThreadedExecutor
from rclpy.impl.implementation_singleton import rclpy_implementation
from rclpy.signals import SignalHandlerOptions

from llrr_sim.model.errors import ParameterError
from llrr_sim.nodes.declare import usage_error
from llrr_sim.parameters import UnknownParameterError
from llrr_sim.processes import StopRequest

RCLError = rclpy_implementation.RCLError
#: Longest wait in the executor, s: how soon a stop request is seen.
_IDLE_WAIT = 0.1
UnknownROSArgsError = rclpy_implementation.UnknownROSArgsError
_PR_SET_TIMERSLACK = 29
#: Timer slack of a paced loop, ns: Linux lets a timed wait end up to 50 us late by default,
#: which every sample of a 1 kHz plant waited out.
_PACED_TIMER_SLACK_NS = 1_000

if TYPE_CHECKING:
    from rclpy.node import Node


NodeT = TypeVar('NodeT', bound='Node')


@dataclass
class NodeProcess(Generic[NodeT]):
    """A node in a context of its own, its executor and the stop request of its process."""

    context: Context
    node: NodeT
    executor: Executor
    stop: StopRequest

    def close(self) -> None:
        """Shut executor, node and context down."""
        self.executor.shutdown()
        self.node.destroy_node()
        self.context.try_shutdown()

    def spin_until_stopped(self, work: Callable[[], float] | None = None) -> int:
        """Spin until SIGINT/SIGTERM or the context's shutdown, then close; return status 0.

        ``work``, if given, runs before every turn of the executor and returns how long it
        has nothing to do, s: the executor waits at most that long for a callback (a node
        paced by its own deadlines instead of a timer, like the plant). Its thread's timer
        slack is then 1 us, so that those waits end on time.

        ``spin_once`` with a timeout, never ``spin()``: the EventsExecutor's ``spin()`` never
        ran timers with this rclpy, and ``spin_once()`` without one once stalled for 15 s
        (shared/PLATFORM.md).
        """
        # What start-up built lives as long as the process: frozen, the collector never walks
        # it again, so a full collection stays short (a pause of a 1 kHz loop otherwise).
        gc.freeze()
        if work is not None:
            _tighten_timer_slack()
        try:
            while not self.stop() and self.context.ok():
                wait = _IDLE_WAIT if work is None else min(work(), _IDLE_WAIT)
                self.executor.spin_once(timeout_sec=wait)
        except ExternalShutdownException:
            pass
        finally:
            self.close()
        return 0


def _tighten_timer_slack() -> None:
    if sys.platform == 'linux':
        ctypes.CDLL(None).prctl(_PR_SET_TIMERSLACK, _PACED_TIMER_SLACK_NS, 0, 0, 0)


def events_executor(context: Context) -> Executor:
    """Return rclpy's (experimental) EventsExecutor on ``context``.

    Its ``spin_once`` runs timers at a fraction of the SingleThreadedExecutor's CPU per
    wake-up (about half at 1 kHz; docs/interface.md).
    """
    from rclpy.experimental import EventsExecutor

    return EventsExecutor(context=context)


def start_node(factory: Callable[[Context], NodeT], prog: str,
               args: Sequence[str] | None,
               errors: tuple[type[Exception], ...],
               executor: Callable[[Context], Executor] | None = None
               ) -> NodeProcess[NodeT] | None:
    """Init a context with our signal handling and build a node with ``factory``.

    Arguments rcl refuses, unknown parameters and invalid parameter values are a bad
    invocation: one line ``<prog>: error: ...`` and exit status 2 (``SystemExit``). An rcl
    that cannot start (its environment: ``ROS_DOMAIN_ID=abc``) and any construction error in
    ``errors`` (an unusable bag) are printed the same way and give None: the caller exits
    with status 1. ``executor`` builds the executor
    (default: a ``SingleThreadedExecutor``).
    """
    context = Context()
    try:
        rclpy.init(args=None if args is None else list(args), context=context,
                   signal_handler_options=SignalHandlerOptions.NO)
    except UnknownROSArgsError as error:
        usage_error(prog, _first_line(error))
    except RCLError as error:  # the environment (ROS_DOMAIN_ID=abc): a runtime failure
        print(f'{prog}: error: {_first_line(error)}', file=sys.stderr)
        return None
    stop = StopRequest()
    try:
        node = factory(context)
    except (UnknownParameterError, ParameterError, ParameterException) as error:
        context.try_shutdown()
        usage_error(prog, error)
    except errors as error:
        print(f'{prog}: error: {error}', file=sys.stderr)
        context.try_shutdown()
        return None
    spinner = SingleThreadedExecutor(context=context) if executor is None else executor(context)
    spinner.add_node(node)
    return NodeProcess(context, node, spinner, stop)


def _first_line(error: Exception) -> str:
    # rcl appends the C source locations (', at /project/src/...') to its messages.
    text = str(error).splitlines()[0] if str(error) else type(error).__name__
    return text.split(', at /')[0].removeprefix('failed to initialize rcl: ')
