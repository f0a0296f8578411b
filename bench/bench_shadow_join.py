"""Benchmark: ``llrr-shadow`` joining a running replay, and on a bag with lost states.

    python bench/bench_shadow_join.py [--rate 1000] [--duration 40]

On the caller's ROS_DOMAIN_ID (LOCALHOST). A nominal robot bag (``identify.synthetic``:
closed-loop excitation, encoders, noisy currents) and thresholds from another nominal run,
as ``llrr identify`` derives them. Case 1: the bag is replayed and the shadow is started
10 s into it. Case 2: the same bag with 5 % of its joint_states removed at random (their
motor_states kept, so each such sample is a mark) is replayed into a shadow started before.
Printed per case: the highest level the shadow's diagnostics showed, its phase and its
counts of gaps, resets, unknown commands, lost states and unplaced losses at the end.
Expected: no alarm (level 0) in either case. Not a test.
"""

from __future__ import annotations

import argparse
import os
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

BIN = Path(sys.executable).parent


def main() -> None:
    """Write the bags, run both cases, print what the shadow reported."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--rate', type=float, default=1000.0)
    parser.add_argument('--duration', type=float, default=40.0)
    args = parser.parse_args()
    from llrr_sim.bag.reader import BagReader
    from llrr_sim.bag.writer import BagWriter
    from llrr_sim.identify.excite import ExcitationSpec, design, run_excitation
    from llrr_sim.identify.recording import Recording
    from llrr_sim.identify.shadow import thresholds
    from llrr_sim.identify.synthetic import Sensors, measured, write_robot_bag
    from llrr_sim.model.params import PlantParams

    nominal = PlantParams()
    sensors = Sensors(stamp_jitter=0.0, seed=3)

    def run(seed: int):  # noqa: ANN202
        spec = ExcitationSpec(duration=args.duration, seed=seed)
        return run_excitation(nominal, nominal, design(nominal, spec), rate=args.rate,
                              step=1e-3)

    training = run(1)
    _, position, velocity, current = measured(training, sensors)
    limits = thresholds([Recording('training', training.time, position, velocity, current,
                                   training.voltage)], nominal, 1e-3, 1.0, 0.5)
    with tempfile.TemporaryDirectory() as scratch:
        bag = write_robot_bag(Path(scratch) / 'robot', run(5), sensors)
        dropped = Path(scratch) / 'dropped'
        rng = np.random.default_rng(9)
        with BagReader(bag) as reader, BagWriter(dropped) as writer:
            topics = {name: writer.add_topic(name, info.type, info.offered_qos_profiles)
                      for name, info in reader.topics.items()}
            lost: set[int] = set()
            for message in reader.messages():
                if message.topic == '/joint_states' and rng.random() < 0.05:
                    lost.add(message.log_time)
                    continue
                writer.write(topics[message.topic], message.data, message.log_time)
        print(f'dropped {len(lost)} joint_states of {round(args.duration * args.rate)}')
        triple = lambda v: '[' + ', '.join(repr(float(x)) for x in v) + ']'  # noqa: E731
        # The synthetic robot has no watchdog, and its bag has a command only when it changes.
        shadow_argv = [BIN / 'llrr-shadow', '--ros-args', '-p', 'command_timeout:=0.0',
                       '-p', f'warn_position:={triple(limits.warn_position)}',
                       '-p', f'error_position:={triple(limits.error_position)}',
                       '-p', f'warn_current:={triple(limits.warn_current)}',
                       '-p', f'error_current:={triple(limits.error_current)}']
        for name, path, join_after in (('joined 10 s into the replay', bag, 10.0),
                                       ('5 % of the states dropped', dropped, None)):
            case(name, path, join_after, shadow_argv)


def case(name: str, bag: Path, join_after: float | None, shadow_argv: list) -> None:
    """Replay ``bag`` with a shadow beside it; print the worst level it showed."""
    import rclpy
    from diagnostic_msgs.msg import DiagnosticArray
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor

    from llrr_msgs_py.qos import DIAGNOSTICS_QOS

    context = Context()
    rclpy.init(context=context)
    node = rclpy.create_node('watch', context=context)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    seen: list[tuple[int, dict[str, str]]] = []
    node.create_subscription(DiagnosticArray, '/diagnostics', lambda m: seen.extend(
        (s.level[0], {kv.key: kv.value for kv in s.values}) for s in m.status
        if s.name.startswith('llrr_shadow')), DIAGNOSTICS_QOS)
    env = dict(os.environ)

    def spin(seconds: float) -> None:
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            executor.spin_once(timeout_sec=0.05)

    shadow = None
    if join_after is None:
        shadow = subprocess.Popen(shadow_argv, env=env, stdout=subprocess.DEVNULL,
                                  stderr=subprocess.DEVNULL)
        while not seen:
            spin(0.2)
    player = subprocess.Popen([BIN / 'llrr-replay', '--ros-args', '-p', f'bag_path:={bag}'],
                              env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    if join_after is not None:
        spin(join_after)
        shadow = subprocess.Popen(shadow_argv, env=env, stdout=subprocess.DEVNULL,
                                  stderr=subprocess.DEVNULL)
    while player.poll() is None:
        spin(0.2)
    spin(1.0)
    assert shadow is not None
    shadow.send_signal(signal.SIGINT)
    shadow.wait(timeout=30)
    node.destroy_node()
    context.try_shutdown()
    worst = max((level for level, _ in seen), default=-1)
    last = seen[-1][1] if seen else {}
    monitored = sum(1 for _, v in seen if v.get('phase') == 'monitoring')
    print(f'{name}: worst level {worst} in {len(seen)} statuses ({monitored} monitoring); '
          f'at the end: {last.get("phase")}, gaps {last.get("gaps")}, resets '
          f'{last.get("resets")}, unknown commands {last.get("unknown commands")}, '
          f'lost states {last.get("lost states")}, unplaced {last.get("unplaced")}, '
          f'time {last.get("time")}', flush=True)


if __name__ == '__main__':
    main()
