"""The everyday ``llrr`` actions on a running plant: publish, parameters, services, step."""

from __future__ import annotations

import argparse
import itertools
import math
import sys
import time
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Final, TextIO

import numpy as np

from llrr_msgs_py import names
from llrr_msgs_py.names import JOINT_NAMES
from llrr_sim.argtypes import UsageError, count, positive
from llrr_sim.client import ClientError, PlantClient, Session
from llrr_sim.client.matching import DISCOVERY_WINDOW

#: The plant parameter commands are clamped to (+-), in volts.
SUPPLY_VOLTAGE: Final = 'supply_voltage'
#: Send times closer than this (s) are one time.
SAME_TIME: Final = 1e-9


def register(commands: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    """Add ``pub``, ``param``, ``reset``, ``pause``, ``resume`` and ``step`` to ``llrr``."""
    pub = commands.add_parser('pub', help='hold a voltage on one joint, or play a CSV profile')
    pub.add_argument('joint', nargs='?', choices=JOINT_NAMES)
    pub.add_argument('volts', nargs='?', type=float)
    pub.add_argument('--profile', type=Path, help='CSV time,hip,knee,ankle (as llrr-simulate)')
    pub.add_argument('--rate', type=positive, default=20.0,
                     help='re-send rate in Hz, keeps the watchdog fed (default %(default)s)')
    pub.add_argument('--duration', type=positive,
                     help='seconds to publish (default: until Ctrl-C; profile: its length)')
    pub.add_argument('--wait-matching', '-w', type=count, default=1, metavar='N',
                     help='before the first command, wait until discovery has settled and '
                     'every subscription of the voltage topics seen then has matched; N: '
                     'demand at least N each (an error after --timeout) '
                     '(default %(default)s: the plant; docs/bags.md)')
    pub.add_argument('--end', choices=('zero', 'watchdog'), default='zero',
                     help="at the end and on Ctrl-C: 'zero' sends 0 V (the pulse lasts "
                     "--duration), 'watchdog' sends nothing (the plant zeroes the joint "
                     "after its command_timeout) (default %(default)s)")
    pub.set_defaults(func=publish)

    param = commands.add_parser('param', help='set, get or list parameters of the plant (or '
                                'of the node --node names: llrr --node llrr_replay param ...)')
    param_commands = param.add_subparsers(dest='param_command', required=True,
                                          metavar='ACTION')
    param_set_parser = param_commands.add_parser(
        'set', help='NAME VALUE (YAML: 5, true, [0, 0, 0])')
    param_set_parser.add_argument('name')
    param_set_parser.add_argument('value')
    param_set_parser.set_defaults(func=param_set)
    param_get_parser = param_commands.add_parser('get', help='NAME...')
    param_get_parser.add_argument('names', nargs='+')
    param_get_parser.set_defaults(func=param_get)
    param_commands.add_parser('list', help='the names of every parameter').set_defaults(
        func=param_list)

    for command, service, text in (
            ('reset', names.RESET_SERVICE, 'back to the initial state, t = 0'),
            ('pause', names.PAUSE_SERVICE, 'stop simulated time'),
            ('resume', names.RESUME_SERVICE, 'run paced again')):
        commands.add_parser(command, help=text).set_defaults(func=trigger(service))
    step_parser = commands.add_parser('step', help='advance the paused plant by N integration '
                                      'steps')
    step_parser.add_argument('count', type=count)
    step_parser.set_defaults(func=step)


def plant_client(session: Session, args: argparse.Namespace, node: str = '') -> PlantClient:
    """Return the client of node ``node`` (default ``--node``) in ``--namespace``."""
    return PlantClient(session.node, session.executor, plant=node or args.node,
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


def send_rate(rate: float, duration: float | None, changes: Sequence[float]) -> float:
    """Return the rate :func:`send_times` sends at: ``rate``, or a profile's faster rows.

    A profile's rows go out besides the re-sends (``llrr excite --play``: rows at 100 Hz
    with ``--rate 20`` send 100 a second), so ``llrr pub`` says the rate it actually sends
    at (the typical interval, the median), not the re-send rate.
    """
    if duration is None or not changes:
        return rate
    intervals = np.diff(list(send_times(rate, duration, changes)))
    return rate if not len(intervals) else float(1.0 / np.median(intervals))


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
    from rcl_interfaces.srv import GetParameters

    with Session('llrr_pub') as session:
        client = plant_client(session, args)
        # Its discovery overlaps the wait for the subscribers (the supply check below).
        client.prepare(GetParameters, client.service(names.GET_PARAMETERS_SERVICE))
        if sys.stderr.isatty():  # the wait is seconds long: say why, where a person reads
            print(f'llrr pub: waiting until DDS discovery has settled (at least '
                  f'{DISCOVERY_WINDOW:g} s; docs/bags.md) ...', file=sys.stderr, flush=True)
        status = client.wait_for_command_subscribers(args.wait_matching, source.joints)
        if not status.complete(args.wait_matching):
            print(f'llrr pub: warning: after {args.timeout:g} s: {status.missing()}; '
                  'publishing anyway', file=sys.stderr)
        _warn_if_clamped(client, source)
        topics = client.voltage_topics()
        print(f'publishing on {", ".join(topics[j] for j in source.joints)} at '
              f'{send_rate(args.rate, args.duration, source.changes):.4g} Hz'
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
            raise UsageError('give either JOINT VOLTS or --profile FILE, not both')
        from llrr_sim.simulate.profile import read_profile

        profile = read_profile(args.profile)
        if args.duration is None:
            args.duration = float(profile.times[-1]) + 1.0 / args.rate
        return VoltageSource(
            JOINT_NAMES, lambda t: dict(zip(JOINT_NAMES, map(float, profile(t)), strict=True)),
            tuple(map(float, profile.times)), float(np.abs(profile.volts).max()))
    if args.joint is None or args.volts is None:
        raise UsageError('give JOINT VOLTS (llrr pub hip 10) or --profile FILE')
    if not math.isfinite(args.volts):
        raise UsageError(f'voltage must be finite, got {args.volts}')
    step = {args.joint: args.volts}
    return VoltageSource((args.joint,), lambda _t: step, (), abs(args.volts))


def param_set(args: argparse.Namespace, out: TextIO) -> None:
    """``llrr param set NAME VALUE``: typed like the declared parameter (5 -> 5.0).

    The value is checked against the declared type before it is sent, so a mistyped one gets
    the words ``llrr-simulate`` uses (``must be a number``). The set service's client is made
    first, so that its discovery overlaps the describe call.
    """
    from rcl_interfaces.srv import SetParameters

    from llrr_sim.client.plant import typed_value
    from llrr_sim.parameters import InputError, parse_value

    name = args.name
    try:
        value = parse_value(args.value, name)
    except InputError as error:
        raise UsageError(str(error)) from None
    with Session('llrr_param') as session:
        client = plant_client(session, args)
        client.prepare(SetParameters, client.service(names.SET_PARAMETERS_SERVICE))
        value = typed_value(name, value, client.describe([name])[name].type)
        client.set_parameters({name: value})
        print(f'{name} = {value!r}', file=out)


def param_get(args: argparse.Namespace, out: TextIO) -> None:
    """``llrr param get NAME...``."""
    with Session('llrr_param') as session:
        for name, value in plant_client(session, args).get_parameters(args.names).items():
            print(f'{name} = {value!r}', file=out)


def param_list(args: argparse.Namespace, out: TextIO) -> None:
    """``llrr param list``: every parameter name, one a line."""
    with Session('llrr_param') as session:
        print('\n'.join(plant_client(session, args).parameter_names()), file=out)


def trigger(service: str, node_option: str = 'node'
            ) -> Callable[[argparse.Namespace, TextIO], None]:
    """Return the action calling the Trigger service ``service`` (``'~/reset'``).

    Of the node the option ``node_option`` names: the plant's ``--node`` or the
    controller's ``--controller``.
    """
    def action(args: argparse.Namespace, out: TextIO) -> None:
        with Session('llrr_call') as session:
            client = plant_client(session, args, getattr(args, node_option))
            print(client.trigger(service), file=out)
    return action


def step(args: argparse.Namespace, out: TextIO) -> None:
    """``llrr step N``: advance the paused plant by N integration steps."""
    with Session('llrr_call') as session:
        print(plant_client(session, args).step(args.count), file=out)
