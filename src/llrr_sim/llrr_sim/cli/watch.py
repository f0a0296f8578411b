"""``llrr echo`` (any topic, its type from the ROS graph) and ``llrr diagnostics``.

The plant's own topics keep their compact lines (joint states, telemetry rows); any other
topic is subscribed with the type and QoS its publishers show in the graph, its class
imported by name (``sensor_msgs/msg/JointState`` -> ``sensor_msgs.msg.JointState``), and
each message printed on one line as a flow mapping. ``llrr diagnostics`` prints a status
(its level, name and message) whenever its level or message changes.
"""

from __future__ import annotations

import argparse
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from typing import Any, Final, TextIO

import numpy as np

from llrr_msgs_py import names
from llrr_sim.argtypes import count
from llrr_sim.client import ClientError, PlantClient, Session

#: The plant's topics: their types are known without the graph (it may not show them yet).
KNOWN_TYPES: Final = {names.JOINT_STATES: 'sensor_msgs/msg/JointState',
                      names.MOTOR_STATES: 'sensor_msgs/msg/JointState',
                      names.TELEMETRY: 'std_msgs/msg/Float64MultiArray'}
#: ``diagnostic_msgs/DiagnosticStatus`` levels by value.
LEVELS: Final = {0: 'OK', 1: 'WARN', 2: 'ERROR', 3: 'STALE'}
#: The longest array printed in full; longer ones show their start and length.
_ARRAY_SHOWN: Final = 12


def register(commands: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    """Add ``echo`` and ``diagnostics`` to the ``llrr`` parser."""
    echo_parser = commands.add_parser(
        'echo', help='print the messages of a topic, one line each (default joint_states)',
        description='Print each message of TOPIC on one line: joint states and telemetry '
        'in columns, any other topic as a flow mapping of its fields, its type and QoS '
        'taken from the ROS graph. A relative TOPIC is in the plant\'s namespace (-n).',
        epilog='examples: llrr echo | llrr echo telemetry --count 5 | '
        'llrr echo shadow/residuals | llrr echo /llrr_controller/safety')
    echo_parser.add_argument('topic_name', nargs='?', metavar='TOPIC',
                             help=f'topic (default {names.JOINT_STATES})')
    echo_parser.add_argument('--topic', help='the same as TOPIC')
    echo_parser.add_argument('--count', type=count, help='stop after N messages')
    echo_parser.set_defaults(func=echo)
    view = commands.add_parser(
        'diagnostics', help='show each /diagnostics status (level, message) as it changes',
        description='Print one line per status of /diagnostics when it first appears and '
        'whenever its level or message changes: LEVEL name: message.')
    view.add_argument('--count', type=count, help='stop after N lines')
    view.set_defaults(func=diagnostics)


def echo(args: argparse.Namespace, out: TextIO) -> None:
    """``llrr echo [TOPIC]``: print each message of a topic on one line.

    :raises ClientError: if the topic does not show up in time, or its type is not
        installed for Python.
    """
    if args.topic and args.topic_name:
        raise ClientError('give the topic once: TOPIC or --topic')
    relative = args.topic or args.topic_name or names.JOINT_STATES
    with Session('llrr_echo') as session:
        client = PlantClient(session.node, session.executor, plant=args.node,
                             namespace=args.namespace, timeout=args.timeout)
        topic = client.topic(relative)
        type_name = KNOWN_TYPES.get(relative) or client.spin_until(
            lambda: _graph_type(session.node, topic),
            what=lambda: f'topic {topic} in the ROS graph' + _near_topics(session.node, topic))
        show = _formatter(relative, type_name)
        printed = 0

        def receive(msg: Any) -> None:
            nonlocal printed
            print(show(msg), file=out, flush=True)
            printed += 1

        session.node.create_subscription(_message_class(type_name), topic, receive,
                                         _qos(session.node, topic))
        client.spin_until(lambda: printed > 0, what=lambda: f'a message on {topic} (' + ((
            client.plants_hint() or 'no plant seen; one in a namespace needs -n NAMESPACE')
            if relative in KNOWN_TYPES else
            f'{session.node.count_publishers(topic)} publishers in the graph') + ')')
        while args.count is None or printed < args.count:
            session.executor.spin_once(timeout_sec=0.1)


def diagnostics(args: argparse.Namespace, out: TextIO) -> None:
    """``llrr diagnostics``: each status's level and message, printed as it changes."""
    from diagnostic_msgs.msg import DiagnosticArray

    from llrr_msgs_py.qos import DIAGNOSTICS_QOS

    view = DiagnosticsView()
    printed = 0

    def receive(msg: DiagnosticArray) -> None:
        nonlocal printed
        for line in view.update((s.name, _level(s.level), s.message) for s in msg.status):
            if args.count is None or printed < args.count:
                print(line, file=out, flush=True)
                printed += 1

    with Session('llrr_diagnostics') as session:
        session.node.create_subscription(DiagnosticArray, names.DIAGNOSTICS, receive,
                                         DIAGNOSTICS_QOS)
        while args.count is None or printed < args.count:
            session.executor.spin_once(timeout_sec=0.1)


@dataclass
class DiagnosticsView:
    """The last level and message of each status; says which changed (ROS-free)."""

    shown: dict[str, tuple[int, str]] = field(default_factory=dict)

    def update(self, statuses: Iterable[tuple[str, int, str]]) -> list[str]:
        """Take ``(name, level, message)`` of one array; return a line per new or changed."""
        lines = []
        for name, level, message in statuses:
            if self.shown.get(name) != (level, message):
                self.shown[name] = (level, message)
                lines.append(f'{LEVELS.get(level, str(level)):<5} {name}: {message}')
        return lines


def _level(value: bytes | int) -> int:
    return value[0] if isinstance(value, bytes) else int(value)


def _graph_type(node: Any, topic: str) -> str | None:
    return next((types[0] for name, types in node.get_topic_names_and_types()
                 if name == topic and types), None)


def _near_topics(node: Any, topic: str) -> str:
    from llrr_sim.schema import did_you_mean

    return did_you_mean(topic, [name for name, _ in node.get_topic_names_and_types()])


def _message_class(type_name: str) -> Any:
    from llrr_sim.bag.errors import UnknownMessageTypeError
    from llrr_sim.bag.msgdefs import message_class

    try:
        return message_class(type_name)
    except UnknownMessageTypeError as error:
        raise ClientError(str(error)) from None


def _qos(node: Any, topic: str) -> Any:
    """Subscribe as the recorder does: what every publisher of ``topic`` can serve."""
    from llrr_msgs_py.qos import STATE_QOS
    from llrr_sim.bag.qos import profile_to_dict, subscription_qos

    offered = [profile_to_dict(p.qos_profile) for p in node.get_publishers_info_by_topic(topic)]
    return subscription_qos(offered) if offered else STATE_QOS


def _formatter(relative: str, type_name: str) -> Callable[[Any], str]:
    from llrr_msgs_py.conversions import joint_arrays, telemetry_rows

    if type_name == 'sensor_msgs/msg/JointState':
        def joint_state(msg: Any) -> str:
            arrays = joint_arrays(msg)
            return f't={arrays.time:.6f}  ' + '  '.join(
                f'{label}={_vector(values)}' for label, values in
                (('position', arrays.position), ('velocity', arrays.velocity),
                 ('effort', arrays.effort)) if values is not None)
        return joint_state
    if relative.rsplit('/', 1)[-1] == names.TELEMETRY:
        return lambda msg: '  '.join(f'{k}={_vector(v)}' for k, v in telemetry_rows(msg).items())
    return flow


def _vector(values: Any) -> str:
    return '[' + ' '.join(f'{v:+.6f}' for v in np.asarray(values)) + ']'


def flow(msg: Any) -> str:
    """Return a message as one line: ``{field: value, ...}``, nested messages likewise."""
    if hasattr(msg, 'get_fields_and_field_types'):
        return '{' + ', '.join(f'{name}: {flow(getattr(msg, name))}'
                               for name in msg.get_fields_and_field_types()) + '}'
    if isinstance(msg, (list, tuple, np.ndarray)) or type(msg).__name__ == 'array':
        items = list(msg)
        shown = ', '.join(flow(item) for item in items[:_ARRAY_SHOWN])
        more = f', ... ({len(items)} items)' if len(items) > _ARRAY_SHOWN else ''
        return f'[{shown}{more}]'
    if isinstance(msg, str):
        return repr(msg)
    if isinstance(msg, bytes):
        return str(msg[0]) if len(msg) == 1 else repr(msg)
    if isinstance(msg, (float, np.floating)):
        return f'{float(msg):.9g}'
    return str(msg)
