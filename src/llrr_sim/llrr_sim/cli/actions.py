"""The everyday ``llrr`` actions on a running plant: publish, echo, parameters, services."""

from __future__ import annotations

import argparse
import math
import time
from collections.abc import Callable
from typing import Any, TextIO

import numpy as np

from llrr_sim.cli.client import ClientError, PlantClient, Session


def _client(session: Session, args: argparse.Namespace) -> PlantClient:
    return PlantClient(session.node, session.executor, plant=args.node,
                       namespace=args.namespace, timeout=args.timeout)


def _spin_for(session: Session, seconds: float) -> None:
    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline:
        session.executor.spin_once(timeout_sec=min(0.01, max(deadline - time.monotonic(), 0)))


def publish(args: argparse.Namespace, out: TextIO) -> None:
    """``llrr pub``: hold a voltage step on one joint, or play a CSV profile on all three.

    Commands are re-sent at ``--rate`` so the plant's watchdog keeps them alive.
    """
    volts_at = _voltage_source(args)
    with Session('llrr_pub') as session:
        client = _client(session, args)
        client.wait_for_command_subscribers()
        start = time.monotonic()
        print(f'publishing on {client.topic("<joint>/voltage")} at {args.rate:g} Hz'
              + (f' for {args.duration:g} s' if args.duration else ' until Ctrl-C'), file=out)
        while args.duration is None or time.monotonic() - start < args.duration:
            client.publish_voltages(volts_at(time.monotonic() - start))
            _spin_for(session, 1.0 / args.rate)


def _voltage_source(args: argparse.Namespace) -> Callable[[float], dict[str, float]]:
    if args.profile is not None:
        if args.joint is not None:
            raise ClientError('give either JOINT VOLTS or --profile FILE, not both')
        from llrr_sim.model.params import JOINT_NAMES
        from llrr_sim.simulate.profile import read_profile

        profile = read_profile(args.profile)
        if args.duration is None:
            args.duration = float(profile.times[-1]) + 1.0 / args.rate
        return lambda t: dict(zip(JOINT_NAMES, (float(v) for v in profile(t)), strict=True))
    if args.joint is None or args.volts is None:
        raise ClientError('give JOINT VOLTS (llrr pub hip 10) or --profile FILE')
    if not math.isfinite(args.volts):
        raise ClientError(f'voltage must be finite, got {args.volts}')
    step = {args.joint: args.volts}
    return lambda _t: step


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
        client.spin_until(lambda: printed > 0, what=f'a message on {topic}')
        while args.count is None or printed < args.count:
            session.executor.spin_once(timeout_sec=0.1)


def _vector(values: Any) -> str:
    return '[' + ' '.join(f'{v:+.6f}' for v in np.asarray(values)) + ']'


def param_set(args: argparse.Namespace, out: TextIO) -> None:
    """``llrr param set NAME VALUE``: typed like the declared parameter (5 -> 5.0)."""
    from rcl_interfaces.msg import ParameterType

    from llrr_sim.simulate.settings import parse_assignment

    name, value = parse_assignment(f'{args.name}={args.value}')
    with Session('llrr_param') as session:
        client = _client(session, args)
        kind = client.parameter_types([name]).get(name, ParameterType.PARAMETER_NOT_SET)
        if kind == ParameterType.PARAMETER_NOT_SET:
            raise ClientError(f'{args.node} has no parameter {name!r}')
        if kind == ParameterType.PARAMETER_DOUBLE and type(value) is int:
            value = float(value)
        elif kind == ParameterType.PARAMETER_DOUBLE_ARRAY and isinstance(value, list):
            value = [float(v) if type(v) is int else v for v in value]
        client.set_parameters({name: value})
        print(f'{name} = {value!r}', file=out)


def param_get(args: argparse.Namespace, out: TextIO) -> None:
    """``llrr param get NAME...``."""
    with Session('llrr_param') as session:
        for name, value in _client(session, args).get_parameters(args.names).items():
            print(f'{name} = {value!r}', file=out)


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
