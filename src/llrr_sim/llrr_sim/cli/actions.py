"""The everyday ``llrr`` actions on a running plant: publish, echo, parameters, services."""

from __future__ import annotations

import argparse
import itertools
import math
import sys
import time
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from typing import Any, Final, TextIO

import numpy as np

from llrr_msgs_py.names import JOINT_NAMES
from llrr_sim.client import ClientError, PlantClient, Session

#: The plant parameter commands are clamped to (+-), in volts.
SUPPLY_VOLTAGE: Final = 'supply_voltage'
#: Send times closer than this (s) are one time.
SAME_TIME: Final = 1e-9


def _client(session: Session, args: argparse.Namespace) -> PlantClient:
    return PlantClient(session.node, session.executor, plant=args.node,
                       namespace=args.namespace, timeout=args.timeout)


def _spin_until(session: Session, deadline: float) -> None:
    while (remaining := deadline - time.monotonic()) > 0:
        session.executor.spin_once(timeout_sec=min(0.01, remaining))


@dataclass(frozen=True)
class VoltageSource:
    """What ``llrr pub`` sends: volts per joint at each time, and when the values change."""

    joints: tuple[str, ...]
    volts_at: Callable[[float], dict[str, float]]
    changes: tuple[float, ...]
    peak: float


def send_times(rate: float, duration: float | None, changes: Sequence[float]) -> Iterator[float]:
    """Yield the send times (s from the start): every ``1/rate``, and at every change.

    Times at or after ``duration`` are not sent; the end itself is handled by the caller.
    Times closer than :data:`SAME_TIME` count as one (``3 / 10`` and a row at 0.3 s).
    """
    extra = sorted(t for t in changes if duration is None or t < duration)
    for k in itertools.count():
        tick = k / rate
        while extra and extra[0] < tick - SAME_TIME:
            yield extra.pop(0)
        if extra and abs(extra[0] - tick) <= SAME_TIME:
            extra.pop(0)
        if duration is not None and tick >= duration - SAME_TIME:
            yield from extra
            return
        yield tick


def publish(args: argparse.Namespace, out: TextIO) -> None:
    """``llrr pub``: hold a voltage step on one joint, or play a CSV profile on all three.

    Waits until discovery has settled and every subscription on the voltage topics has
    matched (the plant's, a recorder's), at least ``--wait-matching`` each, so nobody misses
    the first command (:mod:`llrr_sim.client.matching`). Commands are re-sent at ``--rate``
    so the plant's watchdog keeps them alive, and
    at each row of a profile. At the end of ``--duration`` and on Ctrl-C 0 V is sent
    (``--end watchdog``: nothing; the plant's ``command_timeout`` then ends the pulse).
    """
    source = _voltage_source(args)
    with Session('llrr_pub') as session:
        client = _client(session, args)
        status = client.wait_for_command_subscribers(args.wait_matching, source.joints)
        if not status.complete(args.wait_matching):
            print(f'llrr pub: warning: after {args.timeout:g} s: {status.missing()}; '
                  'publishing anyway', file=sys.stderr)
        _warn_if_clamped(client, source)
        topics = client.voltage_topics()
        print(f'publishing on {", ".join(topics[j] for j in source.joints)} at {args.rate:g} Hz'
              + (f' for {args.duration:g} s' if args.duration else ' until Ctrl-C')
              + (', then 0 V' if args.end == 'zero' else '') + f' (matched: {status.describe()})',
              file=out, flush=True)
        start, sent = time.monotonic(), 0
        try:
            for due in send_times(args.rate, args.duration, source.changes):
                _spin_until(session, start + due)
                client.publish_voltages(source.volts_at(due))
                sent += 1
            _spin_until(session, start + args.duration)
        finally:  # also on Ctrl-C
            if args.end == 'zero':
                client.publish_voltages(dict.fromkeys(source.joints, 0.0))
            client.wait_for_delivery()
        print(f'sent {sent} commands' + (' and 0 V' if args.end == 'zero' else ''), file=out)


def _warn_if_clamped(client: PlantClient, source: VoltageSource) -> None:
    try:
        supply = float(client.get_parameters([SUPPLY_VOLTAGE])[SUPPLY_VOLTAGE])
    except ClientError:  # not our plant (a real driver): it says what it does
        return
    if source.peak > supply:
        print(f'llrr pub: warning: {source.peak:g} V is beyond the plant\'s supply_voltage; '
              f'it applies at most +-{supply:g} V', file=sys.stderr)


def _voltage_source(args: argparse.Namespace) -> VoltageSource:
    if args.profile is not None:
        if args.joint is not None:
            raise ClientError('give either JOINT VOLTS or --profile FILE, not both')
        from llrr_sim.simulate.profile import read_profile

        profile = read_profile(args.profile)
        if args.duration is None:
            args.duration = float(profile.times[-1]) + 1.0 / args.rate
        return VoltageSource(
            JOINT_NAMES, lambda t: dict(zip(JOINT_NAMES, map(float, profile(t)), strict=True)),
            tuple(map(float, profile.times)), float(np.abs(profile.volts).max()))
    if args.joint is None or args.volts is None:
        raise ClientError('give JOINT VOLTS (llrr pub hip 10) or --profile FILE')
    if not math.isfinite(args.volts):
        raise ClientError(f'voltage must be finite, got {args.volts}')
    step = {args.joint: args.volts}
    return VoltageSource((args.joint,), lambda _t: step, (), abs(args.volts))


def echo(args: argparse.Namespace, out: TextIO) -> None:
    """``llrr echo``: print joint states (or motor states, telemetry) one line each."""
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64MultiArray

    from llrr_msgs_py import names
    from llrr_msgs_py.conversions import joint_arrays, telemetry_rows
    from llrr_msgs_py.qos import STATE_QOS

    printed = 0

    def show(line: str) -> None:
        nonlocal printed
        print(line, file=out, flush=True)
        printed += 1

    def on_joint_state(msg: JointState) -> None:
        arrays = joint_arrays(msg)
        show(f't={arrays.time:.6f}  ' + '  '.join(
            f'{label}={_vector(values)}' for label, values in
            (('position', arrays.position), ('velocity', arrays.velocity),
             ('effort', arrays.effort)) if values is not None))

    def on_telemetry(msg: Float64MultiArray) -> None:
        show('  '.join(f'{k}={_vector(v)}' for k, v in telemetry_rows(msg).items()))

    with Session('llrr_echo') as session:
        client = _client(session, args)
        topic = client.topic(args.topic)
        if args.topic == names.TELEMETRY:
            session.node.create_subscription(Float64MultiArray, topic, on_telemetry, STATE_QOS)
        else:
            session.node.create_subscription(JointState, topic, on_joint_state, STATE_QOS)
        client.spin_until(lambda: printed > 0, what=lambda: f'a message on {topic} (' + (
            client.plants_hint() or 'no plant seen; one in a namespace needs -n NAMESPACE')
            + ')')
        while args.count is None or printed < args.count:
            session.executor.spin_once(timeout_sec=0.1)


def _vector(values: Any) -> str:
    return '[' + ' '.join(f'{v:+.6f}' for v in np.asarray(values)) + ']'


def param_set(args: argparse.Namespace, out: TextIO) -> None:
    """``llrr param set NAME VALUE``: typed like the declared parameter (5 -> 5.0).

    The value is checked against the declared type before it is sent, so a mistyped one gets
    the words ``llrr-simulate`` uses (``must be a number``).
    """
    from llrr_sim.client.plant import typed_value
    from llrr_sim.loader import parse_assignment

    name, value = parse_assignment(f'{args.name}={args.value}')
    with Session('llrr_param') as session:
        client = _client(session, args)
        value = typed_value(name, value, client.describe([name])[name].type)
        client.set_parameters({name: value})
        print(f'{name} = {value!r}', file=out)


def param_get(args: argparse.Namespace, out: TextIO) -> None:
    """``llrr param get NAME...``."""
    with Session('llrr_param') as session:
        for name, value in _client(session, args).get_parameters(args.names).items():
            print(f'{name} = {value!r}', file=out)


def param_list(args: argparse.Namespace, out: TextIO) -> None:
    """``llrr param list``: every parameter name, one a line."""
    with Session('llrr_param') as session:
        print('\n'.join(_client(session, args).parameter_names()), file=out)


def trigger(service: str) -> Callable[[argparse.Namespace, TextIO], None]:
    """Return the action calling the plant's Trigger service ``service`` (``'~/reset'``)."""
    def action(args: argparse.Namespace, out: TextIO) -> None:
        with Session('llrr_call') as session:
            print(_client(session, args).trigger(service), file=out)
    return action


def step(args: argparse.Namespace, out: TextIO) -> None:
    """``llrr step N``: advance the paused plant by N integration steps."""
    with Session('llrr_call') as session:
        print(_client(session, args).step(args.count), file=out)
