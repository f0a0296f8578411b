"""``llrr excite --play``: play the excitation's voltages through the running system into a bag.

Open loop: the voltage profile of :func:`~llrr_sim.identify.excite.profile` goes out as
``llrr pub --profile`` sends it (:func:`llrr_sim.cli.actions.publish`: every row, re-sent
at ``--rate``, 0 V at the end and on Ctrl-C) to whatever subscribes the voltage topics: the
user's running plant or the robot's driver; no plant is started here. ``llrr-recorder`` runs
as a subprocess (as ``llrr demo`` runs it) from before the first command until after the
0 V, and is stopped with SIGINT so the bag is complete. The first command goes out once the
recorder has recorded a joint state: the bag holds the state the excitation starts from. The
recorder runs in its own process group: a Ctrl-C at the terminal reaches only us, and we
stop it after the 0 V went out.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path
from typing import Final, TextIO

from llrr_msgs_py import names
from llrr_sim.cli.actions import publish
from llrr_sim.cli.children import (
    LINE_BUFFERED_LOG,
    ChildError,
    Children,
    Process,
    RecorderLog,
    script,
    stop,
)
from llrr_sim.client import ClientError, PlantClient, Session
from llrr_sim.identify.errors import IdentifyError

#: Seconds (beyond ``--timeout``) the recorder may take to start and record a joint state.
RECORDER_ALLOWANCE: Final = 30.0
RATE: Final = 'publish_rate'


def play(profile_csv: Path, bag: Path, args: argparse.Namespace, out: TextIO) -> None:
    """Record ``bag`` while the profile in ``profile_csv`` plays on the running plant.

    :raises ClientError: if no plant subscribes the voltage topics within ``--timeout``.
    :raises IdentifyError: if the bag exists or the recorder fails.
    """
    if bag.exists():
        raise IdentifyError(f'{bag} exists already; choose another --bag')
    recorder_script = script('llrr-recorder', IdentifyError)
    with Session('llrr_excite') as session:  # fail before starting anything
        client = PlantClient(session.node, session.executor, plant=args.node,
                             namespace=args.namespace, timeout=args.timeout)
        client.wait_for_command_subscribers()
        restore = _raise_rate(client, args.minimum_rate, out)
    bag.parent.mkdir(parents=True, exist_ok=True)
    log_path = bag.with_name(bag.name + '.log')
    argv = [recorder_script, '--ros-args', '-p', f'bag_path:={bag}']
    if args.namespace != '/':
        argv += ['-r', f'__ns:={args.namespace}']
    print(f'llrr excite: recording into {bag} (recorder log: {log_path})', file=out, flush=True)
    with log_path.open('wb') as log, Children() as children:
        recorder = children.start(argv, log, own_session=True, env=LINE_BUFFERED_LOG)
        try:
            _wait_for_recorder(recorder, log_path, args)
            publish(argparse.Namespace(
                profile=profile_csv, joint=None, volts=None, rate=args.rate, duration=None,
                wait_matching=2, end='zero', node=args.node, namespace=args.namespace,
                timeout=args.timeout), out)
        finally:  # also on Ctrl-C: publish sent 0 V in its own finally
            status = stop(recorder)
            if restore is not None:
                with Session('llrr_excite') as session:
                    PlantClient(session.node, session.executor, plant=args.node,
                                namespace=args.namespace,
                                timeout=args.timeout).set_parameters({RATE: restore})
    if status != 0:
        raise ChildError(f'the recorder failed (exit status {status}; log: {log_path})')
    print(f'llrr excite: bag {bag} (llrr identify {bag} --params ...)', file=out)


def _raise_rate(client: PlantClient, minimum: float, out: TextIO) -> float | None:
    """Raise the plant's ``publish_rate`` to ``minimum`` or more; return the old rate if raised.

    A driver without the twin's ``publish_rate`` and ``integration_step`` keeps its own rate.

    :raises IdentifyError: when the plant cannot sample that fast (one line).
    """
    try:
        values = client.get_parameters([RATE, 'integration_step'])
    except ClientError:
        return None
    rate, step = float(values[RATE]), float(values['integration_step'])
    if rate >= minimum:
        return None
    if 1.0 / step < minimum:
        raise IdentifyError(f'the plant samples at most every integration step '
                            f'({1.0 / step:g} Hz): the excitation needs {minimum:.0f} Hz')
    client.set_parameters({RATE: 1.0 / step})
    print(f'llrr excite: {RATE} raised from {rate:g} to {1.0 / step:g} Hz for the recording '
          f'(the currents settle within L/R: at least {minimum:.0f} Hz to see them), put back '
          'after', file=out, flush=True)
    return rate


def _wait_for_recorder(recorder: Process, log_path: Path, args: argparse.Namespace) -> None:
    """Wait until the recorder has recorded a joint state and subscribes every voltage topic.

    The bag must hold the state the excitation starts from before its first command, so a
    subscribed ``joint_states`` is not enough: on a loaded machine the recorder's
    subscription matched the plant's publisher up to 2 s after the first command went out.
    The recorder's log (``log_path``) says when the first message is in its bag
    (:class:`~llrr_sim.cli.children.RecorderLog`). It subscribes a topic once an endpoint
    shows its type, so by then it has found the plant.
    """
    deadline = time.monotonic() + args.timeout + RECORDER_ALLOWANCE
    with Session('llrr_excite') as session, log_path.open(encoding='utf-8',
                                                          errors='replace') as log:
        client = PlantClient(session.node, session.executor, plant=args.node,
                             namespace=args.namespace, timeout=args.timeout)
        state_topic = client.topic(names.JOINT_STATES)
        recorded = RecorderLog(log, [state_topic])
        voltage_topics = list(client.voltage_topics().values())

        def subscribed(topic: str) -> bool:
            return any(info.node_name == names.RECORDER_NODE
                       for info in session.node.get_subscriptions_info_by_topic(topic))

        while recorded.missing() or not all(map(subscribed, voltage_topics)):
            if recorder.poll() is not None:
                raise ChildError(f'llrr-recorder exited early (status {recorder.returncode};'
                                    f' log: {log_path})')
            if time.monotonic() > deadline:
                raise ClientError('timed out waiting for llrr-recorder to ' + (
                    f'record a joint state on {state_topic} (log: {log_path})'
                    if recorded.missing() else f'subscribe {", ".join(voltage_topics)}'))
            session.executor.spin_once(timeout_sec=0.05)

