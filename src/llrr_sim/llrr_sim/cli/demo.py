"""``llrr demo``: the paper's voltage-step experiment through the twin's topics.

Loads the model kernels from numba's cache (compiling them first, with a note, when the
cache is cold, so that the plant does not compile them silently), starts ``llrr-plant``
(paused at its initial state) and ``llrr-recorder`` as subprocesses, holds 10 V on the hip
and 0 V on knee and ankle, resumes the plant, lets it run paced to the wall clock for
``--duration`` simulated seconds, pauses it, stops both processes, plots the bag and prints
where bag and plot are. Every wait says what it waits for. It refuses to start when a
plant, a recorder or a commander is already on its names (``_refuse_if_occupied``).

Before the first command the recorder's bag holds the plant's first sample on each of
:data:`RECORDED_FIRST` (its log says so: :class:`~llrr_sim.cli.children.RecorderLog`), and
every voltage subscription, the recorder's too, has matched our publishers
(:meth:`~llrr_sim.client.PlantClient.wait_for_command_subscribers`); the plant resumes once
its telemetry shows it holds the command.
"""

from __future__ import annotations

import argparse
import os
import random
import time
from collections.abc import Callable, MutableMapping
from contextlib import ExitStack
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path
from typing import TYPE_CHECKING, Any, Final, TextIO

from llrr_sim.argtypes import UsageError
from llrr_sim.cli.children import LINE_BUFFERED_LOG, Children, RecorderLog, script, stop
from llrr_sim.client import ClientError, PlantClient, Session

if TYPE_CHECKING:
    from llrr_msgs_py.conversions import JointArrays

DEFAULT_PARAMS: Final = ('config/llrr.yaml', 'config/paper_fig5.yaml')
#: Domain ids the demo picks from when ROS_DOMAIN_ID is unset.
DOMAIN_RANGE: Final = (150, 230)
#: Added to --timeout until the plant publishes (it does once it can step in real time): room
#: for a compile of the kernels in the plant should its numba cache differ from ours (another
#: interpreter), about 40 s on 2 cores, more on a busy machine.
START_ALLOWANCE: Final = 120.0
#: A wait longer than this says again what it is waiting for.
_REMIND_EVERY: Final = 10.0
#: The plant's sample topics whose first message the bag holds before the first command.
RECORDED_FIRST: Final = ('/joint_states', '/motor_states', '/telemetry')


class DemoError(RuntimeError):
    """The demo could not run; the message says which step failed."""


@dataclass(frozen=True)
class DemoResult:
    """Where the demo left its output."""

    bag: Path
    plot: Path
    final_time: float


def network_defaults(environ: MutableMapping[str, str]) -> int:
    """Keep DDS on this machine and on a domain of our own unless the caller chose; return it."""
    environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    if 'ROS_DOMAIN_ID' not in environ:
        environ['ROS_DOMAIN_ID'] = str(random.randint(*DOMAIN_RANGE))
    try:
        return int(environ['ROS_DOMAIN_ID'])
    except ValueError:
        raise DemoError(f'ROS_DOMAIN_ID={environ["ROS_DOMAIN_ID"]!r} is not a number') from None


def run_demo(args: argparse.Namespace, out: TextIO) -> DemoResult:
    """Run the experiment; return where the bag and the plot are.

    :raises UsageError: if a params file is missing or the bag exists.
    :raises DemoError: if a process dies or the plant does not answer.
    """
    params = [Path(p) for p in args.params]
    missing = [str(p) for p in params if not p.is_file()]
    if missing:
        raise UsageError(f'params file(s) not found: {", ".join(missing)} (run from the '
                        'repository root or pass --params)')
    stamp = datetime.now(UTC).strftime('%Y%m%d-%H%M%S')
    bag = Path(args.bag) if args.bag else Path('bags') / f'demo-{stamp}'
    if bag.exists():
        raise UsageError(f'{bag} exists already; choose another --bag')
    bag.parent.mkdir(parents=True, exist_ok=True)
    domain = network_defaults(os.environ)
    print(f'llrr demo: ROS_DOMAIN_ID={domain}, '
          f'ROS_AUTOMATIC_DISCOVERY_RANGE={os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"]}',
          file=out)
    _refuse_if_occupied(domain, args.timeout)
    from llrr_sim.twin.runtime import ensure_compiled  # what the plant will load

    warm = ensure_compiled(lambda note: print(f'llrr demo: {note} ...', file=out, flush=True))
    if warm.compiled:
        print(f'llrr demo: compiled in {warm.seconds:.0f} s', file=out)
    plant_argv = [script('llrr-plant', DemoError), '--ros-args',
                  *(a for p in params for a in ('--params-file', str(p))),
                  '-p', 'start_paused:=true']
    recorder_argv = [script('llrr-recorder', DemoError), '--ros-args', '-p', f'bag_path:={bag}']
    log_path = bag.with_name(bag.name + '.log')
    print(f'llrr demo: starting llrr-plant and llrr-recorder (log: {log_path})', file=out)
    with ExitStack() as stack:
        log = stack.enter_context(log_path.open('wb'))
        children = stack.enter_context(Children())
        children.start(plant_argv, log)
        recorder = children.start(recorder_argv, log, env=LINE_BUFFERED_LOG)
        recorded = RecorderLog(stack.enter_context(log_path.open(encoding='utf-8',
                                                                 errors='replace')),
                               RECORDED_FIRST)
        try:
            final_time = _experiment(args, out, children, recorded)
        except ClientError as error:
            raise DemoError(f'{error} (logs: {log_path})') from None
        if stop(recorder) != 0:
            raise DemoError(f'the recorder failed (logs: {log_path})')
    from llrr_sim.analysis.plot import plot_bag

    plot = plot_bag(bag, bag / 'plot.png')
    return DemoResult(bag, plot, final_time)


def _refuse_if_occupied(domain: int, timeout: float) -> None:
    """Refuse to start beside a plant (or its commander) already on the demo's names.

    Two plants on one domain and namespace interleave their states in the bag. The demo
    refuses rather than moving to a namespace of its own: its bag is the reference
    experiment, replayed and compared later under the contract's topic names.

    :raises DemoError: naming the nodes found.
    """
    with Session('llrr_demo') as session:
        found = PlantClient(session.node, session.executor, timeout=timeout).occupants()
    if found:
        raise DemoError(f'{", ".join(found)} already on ROS_DOMAIN_ID={domain} (another '
                        'plant?): stop it, or run the demo on another ROS_DOMAIN_ID')


def _experiment(args: argparse.Namespace, out: TextIO, children: Children,
                recorded: RecorderLog) -> float:
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64MultiArray

    from llrr_msgs_py import names
    from llrr_msgs_py.conversions import joint_arrays, telemetry_rows
    from llrr_msgs_py.qos import STATE_QOS

    volts = {'hip': args.volts, 'knee': 0.0, 'ankle': 0.0}
    latest = _Latest()
    with Session('llrr_demo') as session:
        node = session.node
        node.create_subscription(JointState, names.JOINT_STATES,
                                 lambda m: setattr(latest, 'state', joint_arrays(m)), STATE_QOS)
        node.create_subscription(Float64MultiArray, names.TELEMETRY,
                                 lambda m: setattr(latest, 'telemetry', telemetry_rows(m)),
                                 STATE_QOS)
        client = PlantClient(node, session.executor, timeout=args.timeout)

        def until(predicate: Callable[[], bool], what: str, timeout: float | None = None,
                  announce: bool = True) -> None:
            if announce:
                print(f'llrr demo: waiting for {what} ...', file=out, flush=True)
            start = time.monotonic()
            reminded = start

            def check() -> bool:
                nonlocal reminded
                gone = children.exited()
                if gone is not None:
                    raise ClientError(f'{Path(str(gone.args[0])).name} exited early')
                now = time.monotonic()
                if now - reminded >= _REMIND_EVERY:
                    reminded = now
                    print(f'llrr demo: still waiting for {what} ({now - start:.0f} s) ...',
                          file=out, flush=True)
                return predicate()
            client.spin_until(check, timeout, what)

        until(lambda: not recorded.missing(),
              "the plant and the recorder to come up (the bag to hold the plant's first states)",
              timeout=args.timeout + START_ALLOWANCE)
        client.wait_for_command_subscribers(minimum=2, required=True)  # plant and recorder
        node.create_timer(0.02, lambda: client.publish_voltages(volts))
        until(lambda: latest.commanded(list(volts.values())), 'the plant to hold the command',
              timeout=args.timeout + START_ALLOWANCE)
        print(f'llrr demo: {args.volts:g} V on the hip, 0 V on knee and ankle, '
              f'{args.duration:g} s ...', file=out, flush=True)
        client.trigger(names.RESUME_SERVICE)
        until(lambda: latest.time() >= args.duration - 1e-9, f'simulated time {args.duration} s',
              timeout=args.duration * 3 + args.timeout, announce=False)
        client.trigger(names.PAUSE_SERVICE)
        final = latest.state
        if final is None or final.position is None:
            raise ClientError('the plant published no joint positions')
        print(f'llrr demo: t = {final.time:.3f} s, q = ' + ', '.join(
            f'{j} {q:+.4f}' for j, q in zip(names.JOINT_NAMES, final.position, strict=True))
              + ' rad', file=out)
        return final.time


class _Latest:
    """The newest joint state and telemetry the demo received."""

    def __init__(self) -> None:
        self.state: JointArrays | None = None
        self.telemetry: dict[str, Any] | None = None

    def commanded(self, volts: list[float]) -> bool:
        return self.telemetry is not None and list(self.telemetry['command']) == volts

    def time(self) -> float:
        return -1.0 if self.state is None else float(self.state.time)
