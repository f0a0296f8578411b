"""Benchmark of the plant node at 1 kHz against a bare rclpy 1 kHz timer, in one run.

    python bench/bench_ros_plant_node.py [--duration 60] [--dds-profile config/fastdds_1khz.xml]

Each target runs as its own process, one after the other, on the caller's ROS_DOMAIN_ID
(LOCALHOST):
1. ``bare``: a node whose 1 kHz timer publishes a JointState stamped ``ticks * 1 ms`` and
   echoes the last hip command in ``effort[0]``;
2. ``echo``: the floor of any reaction, a node (EventsExecutor, like the plant) that on each
   hip command at once publishes a JointState echoing it (no timer, no physics; the plant's
   QoS). It publishes only when commanded, so it has latency numbers and no rate. Row
   ``echo + step wait`` adds to each of its latencies a wait in [0, 1 ms) at evenly spread
   phases: the best a plant that publishes whole 1 ms steps can do with that delivery;
3. ``plant``: ``llrr-plant`` with integration_step 1 ms, publish_rate 1000 Hz, rtf 1, once
   with each executor (``--executor events``, the default, and ``single``);
4. with ``--before SRC`` (a source tree holding ``llrr_sim/`` and ``llrr_msgs_py/`` package
   folders, e.g. ``git archive <commit> src``), the same plant runs from that tree too, in
   the same run, so that a refactoring is judged against the code before it;
5. with ``--dds-profile XML``, the echo and each plant run once more with
   ``FASTRTPS_DEFAULT_PROFILES_FILE=XML`` (rows ``+ profile``). Every other target, and this
   process, run without any profile file, whatever the caller's environment holds.
This process subscribes to their joint_states and measures over ``--duration``: achieved
rate (received), drift of the stamps (simulated time) against the publisher's wall clock
(DDS source timestamps, median over the first and the last second), publish-period jitter
(source timestamps), and the target's CPU use from /proc. Then, reading one topic only, the
latency of ``--commands`` hip voltage commands (default 1000, one every 20 ms, each sent
right after a state came in; 0 and 3 V in turn, command i plus i uV so that each is unique;
the p99 of 100 was their second worst) to the first state reflecting them (plant:
``telemetry`` row ``voltage``; bare and echo: ``effort[0]``), twice: ``published`` is that
state's DDS source timestamp minus the wall-clock time the command was sent (the target's
reaction: command delivery, the wait for the next step boundary, the step, the write),
``received`` the time this process's callback got it (adds the delivery to this process
and its executor's wake-up). Not a test.
"""

from __future__ import annotations

import argparse
import os
import signal
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
COMMAND_PERIOD = 0.02
PROFILE_VARIABLE = 'FASTRTPS_DEFAULT_PROFILES_FILE'
VOLTS = (0.0, 3.0)
#: Added to command i's voltage, i times: no two commands are equal, so a late state that
#: reflects an earlier command is never taken for this one's reaction.
VOLTS_TAG = 1e-6


def run_bare() -> None:
    """The baseline node: 1 kHz timer, one JointState per tick."""
    import rclpy
    from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
    from rclpy.signals import SignalHandlerOptions
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64

    from llrr_msgs_py.qos import COMMAND_QOS, STATE_QOS
    from llrr_sim.processes import StopRequest

    rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
    stop = StopRequest()
    node = rclpy.create_node('bare_timer')
    publisher = node.create_publisher(JointState, 'joint_states', STATE_QOS)
    state = {'ticks': 0, 'command': 0.0}
    node.create_subscription(Float64, 'hip/voltage',
                             lambda m: state.update(command=m.data), COMMAND_QOS)

    def tick() -> None:
        state['ticks'] += 1
        msg = JointState(name=['hip', 'knee', 'ankle'], position=[0.0] * 3,
                         velocity=[0.0] * 3, effort=[state['command'], 0.0, 0.0])
        msg.header.stamp.sec, ns = divmod(state['ticks'] * 1_000_000, 1_000_000_000)
        msg.header.stamp.nanosec = ns
        publisher.publish(msg)

    node.create_timer(0.001, tick)
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    try:
        while not stop():
            executor.spin_once(timeout_sec=0.1)
    except ExternalShutdownException:
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()


def run_echo() -> None:
    """The reaction floor: each hip command is echoed at once in a JointState's effort[0]."""
    from rclpy.context import Context
    from rclpy.node import Node
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64

    from llrr_msgs_py.qos import COMMAND_QOS, STATE_QOS
    from llrr_sim.nodes.shutdown import events_executor, start_node

    def echo_node(context: Context) -> Node:
        node = Node('echo', context=context)
        publisher = node.create_publisher(JointState, 'joint_states', STATE_QOS)

        def echo(command: Float64) -> None:
            publisher.publish(JointState(
                name=['hip', 'knee', 'ankle'], position=[0.0] * 3, velocity=[0.0] * 3,
                effort=[command.data, 0.0, 0.0]))

        node.create_subscription(Float64, 'hip/voltage', echo, COMMAND_QOS)
        return node

    started = start_node(echo_node, 'echo', None, (), executor=events_executor)
    if started is not None:
        started.spin_until_stopped()


@dataclass
class Measurement:
    """What the bench process saw of one target."""

    receive: list[float] = field(default_factory=list)
    published: list[float] = field(default_factory=list)
    stamps: list[float] = field(default_factory=list)
    reacted: list[float] = field(default_factory=list)
    published_after: list[float] = field(default_factory=list)
    cpu_seconds: float = 0.0
    wall_seconds: float = 0.0


def with_step_wait(m: Measurement, period: float = 0.001) -> Measurement:
    """Return ``m``'s reactions as a plant that publishes whole steps would give them at best.

    Such a plant publishes a command's effect at the first step boundary after it arrived:
    each latency plus a wait in [0, ``period``), here at evenly spread phases (golden-ratio
    sequence, deterministic), as for commands that come at any time of a step.
    """
    waits = (np.arange(len(m.reacted)) * 0.6180339887498949 % 1.0) * period
    return Measurement(reacted=list(np.add(m.reacted, waits)),
                       published_after=list(np.add(m.published_after, waits)))


def _cpu_seconds(pid: int) -> float:
    fields = Path(f'/proc/{pid}/stat').read_text().rsplit(')', 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf('SC_CLK_TCK')


def measure(argv: list[str], duration: float, commands: int, reacts_on_telemetry: bool,
            **extra_env: str) -> Measurement:
    """Run ``argv`` on the caller's domain: ``duration`` s of states (0: none), then commands."""
    domain = int(os.environ.get('ROS_DOMAIN_ID', '0'))
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST', ROS_DOMAIN_ID=str(domain),
               **extra_env)
    proc = subprocess.Popen(argv, env=env, stdout=subprocess.DEVNULL)
    try:
        return _observe(proc, domain, duration, commands, reacts_on_telemetry)
    finally:
        proc.send_signal(signal.SIGINT)
        proc.wait(timeout=20)


def _observe(proc: subprocess.Popen[bytes], domain: int, duration: float, commands: int,
             reacts_on_telemetry: bool) -> Measurement:
    """Phase 1: states only (rate, drift, jitter, CPU). Phase 2: command latency."""
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64MultiArray

    from llrr_msgs_py.conversions import TELEMETRY_FIELDS, seconds
    from llrr_msgs_py.qos import STATE_QOS
    from llrr_sim.client import PlantClient, Session

    result = Measurement()
    recording = {'on': False}
    pending: dict[str, float | None] = {'volts': None, 'sent': None, 'sent_wall': None}

    def reacted(value: float, info: Any) -> None:
        sent, sent_wall = pending['sent'], pending['sent_wall']
        if sent is not None and sent_wall is not None and value == pending['volts']:
            result.reacted.append(time.monotonic() - sent)
            result.published_after.append(info['source_timestamp'] * 1e-9 - sent_wall)
            pending['sent'] = None

    def on_state(msg: JointState, info: Any) -> None:
        if recording['on']:
            result.receive.append(time.monotonic())
            result.published.append(info['source_timestamp'] * 1e-9)
            result.stamps.append(seconds(msg.header.stamp))
        if not reacts_on_telemetry:
            reacted(msg.effort[0], info)

    with Session('bench', domain=domain) as session:
        node = session.node
        states = node.create_subscription(JointState, 'joint_states', on_state, STATE_QOS)
        client = PlantClient(node, session.executor, timeout=30.0)
        client.spin_until(lambda: node.count_publishers('joint_states') > 0, what='target')
        client.wait_for_command_subscribers() if reacts_on_telemetry else client.spin_until(
            lambda: node.count_subscribers('hip/voltage') > 0, what='target commands')
        _spin_for(session, 2.0)  # warm-up: discovery, JIT, caches
        recording['on'] = True
        cpu0, wall0 = _cpu_seconds(proc.pid), time.monotonic()
        _spin_for(session, duration)
        result.cpu_seconds = _cpu_seconds(proc.pid) - cpu0
        result.wall_seconds = time.monotonic() - wall0
        recording['on'] = False
        if reacts_on_telemetry:  # one topic to read at a time, as for the bare timer
            # The hip's voltage by position: a --before tree may publish fewer rows after it.
            hip_voltage = TELEMETRY_FIELDS.index('voltage') * 3
            node.destroy_subscription(states)
            node.create_subscription(
                Float64MultiArray, 'telemetry',
                lambda m, info: reacted(float(m.data[hip_voltage]), info), STATE_QOS)
            _spin_for(session, 1.0)
        for index in range(commands):
            volts = VOLTS[index % 2] + index * VOLTS_TAG
            pending.update(volts=volts, sent=time.monotonic(), sent_wall=time.time())
            client.publish_voltages({'hip': volts, 'knee': 0.0, 'ankle': 0.0})
            _spin_for(session, COMMAND_PERIOD)
    return result


def _spin_for(session: Any, seconds: float) -> None:
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        session.executor.spin_once(timeout_sec=0.005)


def summarize(m: Measurement, nominal: float) -> dict[str, float]:
    """Return the numbers of one target (rate, drift and periods NaN without states)."""
    receive, published, stamps = np.array(m.receive), np.array(m.published), np.array(m.stamps)
    periods = np.diff(published) * 1e3
    # Stamps (simulated time) against the publisher's wall clock, one second at each end.
    offset = stamps - published
    window = max(1, int(nominal))
    latency, published_after = np.array(m.reacted) * 1e3, np.array(m.published_after) * 1e3

    def percentile(values: np.ndarray, q: float) -> float:
        return float(np.percentile(values, q)) if len(values) else float('nan')

    paced = len(receive) > 1
    rate = (len(receive) - 1) / (receive[-1] - receive[0]) if paced else float('nan')
    return {
        'rate_hz': rate,
        'rate_pct': 100 * rate / nominal,
        'drift_ms': float(np.median(offset[-window:]) - np.median(offset[:window])) * 1e3
        if paced else float('nan'),
        'period_p50_ms': percentile(periods, 50),
        'period_p99_ms': percentile(periods, 99),
        'period_max_ms': percentile(periods, 100),
        'published_p50_ms': percentile(published_after, 50),
        'published_p99_ms': percentile(published_after, 99),
        'published_max_ms': percentile(published_after, 100),
        'received_p50_ms': percentile(latency, 50),
        'received_p99_ms': percentile(latency, 99),
        'received_max_ms': percentile(latency, 100),
        'commands_reacted': float(len(latency)),
        'cpu_pct': 100 * m.cpu_seconds / m.wall_seconds if paced else float('nan'),
    }


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    parser.add_argument('--duration', type=float, default=60.0, help='seconds per target')
    parser.add_argument('--before', type=Path, metavar='SRC',
                        help='also run the plant from this source tree (see above)')
    parser.add_argument('--commands', type=int, default=1000, metavar='N',
                        help='commands per target for the latency (default 1000)')
    parser.add_argument('--executors', nargs='+', choices=('events', 'single'),
                        default=['events', 'single'], help='plant executors to run')
    parser.add_argument('--dds-profile', type=Path, metavar='XML',
                        help='also run the echo and each plant with this Fast DDS profile')
    parser.add_argument('--role', choices=('bench', 'bare', 'echo'), default='bench',
                        help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.role != 'bench':
        {'bare': run_bare, 'echo': run_echo}[args.role]()
        return 0
    os.environ.setdefault('AMENT_PREFIX_PATH', sys.prefix)
    os.environ.pop(PROFILE_VARIABLE, None)  # a caller's profile would blur the comparison
    profiles: dict[str, dict[str, str]] = {'': {}}
    if args.dds_profile:
        profiles[' + profile'] = {PROFILE_VARIABLE: str(args.dds_profile.resolve())}
    load = os.getloadavg()[0]
    bare = measure([sys.executable, __file__, '--role', 'bare'], args.duration, args.commands,
                   False)
    rows = {'bare 1 kHz timer': summarize(bare, 1000.0)}
    for suffix, env in profiles.items():
        echo = measure([sys.executable, __file__, '--role', 'echo'], 0.0, args.commands, False,
                       **env)
        rows[f'echo{suffix}'] = summarize(echo, 1000.0)
        rows[f'echo{suffix} + step wait'] = summarize(with_step_wait(echo), 1000.0)
    trees = {'': {}}
    if args.before:
        source = args.before.resolve()
        trees['before '] = {'PYTHONPATH': os.pathsep.join(
            str(source / package) for package in ('llrr_sim', 'llrr_msgs_py'))}
    for executor in args.executors:
        plant_argv = [sys.executable, '-c', 'import sys; from llrr_sim.nodes.plant_node '
                      'import main; sys.exit(main())', '--executor', executor,
                      '--ros-args', '--params-file', str(ROOT / 'config' / 'llrr.yaml'),
                      '-p', 'integration_step:=0.001', '-p', 'publish_rate:=1000.0',
                      '-p', 'command_timeout:=0.0', '-p', 'real_time_factor:=1.0']
        for label, tree_env in trees.items():
            for suffix, env in profiles.items():
                rows[f'{label}plant ({executor}){suffix}'] = summarize(measure(
                    plant_argv, args.duration, args.commands, True, **tree_env, **env),
                    1000.0)
    keys = list(rows['bare 1 kHz timer'])
    print(f'{"":34}' + ''.join(f'{k:>17}' for k in keys))
    for name, row in rows.items():
        print(f'{name:34}' + ''.join(f'{row[k]:17.3f}' for k in keys))
    bare_row = rows['bare 1 kHz timer']
    for name, row in list(rows.items())[1:]:
        print(f'{name + " / bare":34}' + ''.join(
            f'{row[k] / bare_row[k]:17.3f}' if bare_row[k] else f'{"-":>17}' for k in keys))
        if name.startswith('echo'):
            continue
        print(f'  targets: rate >= 99.5 %: {row["rate_pct"] >= 99.5}; |drift| < 1 ms over '
              f'{args.duration:g} s: {abs(row["drift_ms"]) < 1.0}; CPU <= 25 % of a core: '
              f'{row["cpu_pct"] <= 25.0}; CPU <= 0.5x bare: '
              f'{row["cpu_pct"] <= 0.5 * bare_row["cpu_pct"]}; command->state p99 <= 1.5 ms '
              f'(of {row["commands_reacted"]:.0f} commands): published '
              f'{row["published_p99_ms"] <= 1.5}, received {row["received_p99_ms"] <= 1.5}')
    print(f'load average {load:.1f} at the start, {os.getloadavg()[0]:.1f} at the end '
          '(2 cores)')
    return 0


if __name__ == '__main__':
    sys.exit(main())
