"""Benchmark: replays and ``llrr pub`` pulses into running listeners, counting what arrives.

    python bench/bench_lossless.py [--replays 20] [--pulses 20]

On the caller's ROS_DOMAIN_ID (LOCALHOST). Part 1: a bag of 2000 JointStates at 1 kHz is
replayed ``--replays`` times with ``llrr-replay``'s defaults into a listener (this process)
that subscribed before each replayer started; per replay: messages received, in order or
not, and the span of their receive times and of their send times over the bag's 1.999 s.
Part 2: a plant and a recorder (``/hip/voltage``) run; ``--pulses`` ``llrr pub hip V
--duration 0.2`` processes run one after another with default options; the bag must hold
each pulse whole (its commands, then 0 V). Run it with a CPU hog on every core to see the
discovery rule at load (docs/bags.md). Not a test.
"""

from __future__ import annotations

import argparse
import re
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

BIN = Path(sys.executable).parent
COUNT = 2000


def replays(runs: int, scratch: Path) -> None:
    """Part 1: replay a 2000-message bag into this process, ``runs`` times."""
    import rclpy
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.qos import QoSProfile
    from rclpy.serialization import serialize_message
    from sensor_msgs.msg import JointState

    from llrr_msgs_py.conversions import joint_state
    from llrr_msgs_py.qos import STATE_QOS
    from llrr_sim.bag.qos import profile_to_dict
    from llrr_sim.bag.writer import BagWriter

    bag = scratch / 'count'
    start = 1_700_000_000_000_000_000
    with BagWriter(bag) as writer:
        topic = writer.add_topic('/count', 'sensor_msgs/msg/JointState',
                                 [profile_to_dict(STATE_QOS)])
        for i in range(COUNT):
            writer.write(topic, serialize_message(joint_state(i * 1e-3, [i, 0.0, 0.0],
                                                              [0.0] * 3, [0.0] * 3)),
                         start + i * 10**6)
    lost_total = 0
    for run in range(runs):
        context = Context()
        rclpy.init(context=context)
        node = rclpy.create_node('listener', context=context)
        executor = SingleThreadedExecutor(context=context)
        executor.add_node(node)
        got: list[tuple[float, int, int]] = []
        node.create_subscription(
            JointState, '/count', lambda m, info, got=got: got.append(
                (time.monotonic(), info['source_timestamp'], round(m.position[0]))),
            QoSProfile(depth=COUNT))
        end = time.monotonic() + 1.0  # the listener is running before the replayer starts
        while time.monotonic() < end:
            executor.spin_once(timeout_sec=0.05)
        log = scratch / f'replay{run}.log'
        with log.open('wb') as out:
            player = subprocess.Popen([BIN / 'llrr-replay', '--ros-args', '-p',
                                       f'bag_path:={bag}'], stdout=out,
                                      stderr=subprocess.STDOUT)
        while player.poll() is None:
            executor.spin_once(timeout_sec=0.05)
        end = time.monotonic() + 2.0
        while len(got) < COUNT and time.monotonic() < end:
            executor.spin_once(timeout_sec=0.05)
        node.destroy_node()
        context.try_shutdown()
        indices = [i for _, _, i in got]
        lost_total += COUNT - len(got)
        span = (got[-1][0] - got[0][0]) / 1.999 if got else float('nan')
        sent = (got[-1][1] - got[0][1]) / 1e9 / 1.999 if got else float('nan')
        matched = re.search(r'(matched: .*|after .* playing anyway)', log.read_text())
        print(f'replay {run}: {len(got)} of {COUNT}, in order {indices == sorted(indices)}, '
              f'span received {span:.4f}x, sent {sent:.4f}x the bag; replayer: '
              f'{matched.group(1) if matched else "?"}', flush=True)
    print(f'replays: {lost_total} messages lost in {runs} replays')


def pulses(count: int, scratch: Path) -> None:
    """Part 2: ``count`` ``llrr pub`` pulses into a running plant and recorder."""
    bag = scratch / 'pulses'
    plant = subprocess.Popen([BIN / 'llrr-plant', '--ros-args', '-p', 'publish_rate:=100.0'],
                             stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    recorder = subprocess.Popen([BIN / 'llrr-recorder', '--ros-args', '-p',
                                 f'bag_path:={bag}', '-p', "topics:=['/hip/voltage']"],
                                stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    sent = []
    try:
        time.sleep(8.0)  # both up
        for i in range(count):
            volts = 1.0 + 0.25 * i
            began = time.monotonic()
            out = subprocess.run([BIN / 'llrr', 'pub', 'hip', str(volts), '--duration', '0.2'],
                                 capture_output=True, text=True).stdout
            match = re.search(r'sent (\d+) commands and 0 V', out)
            matched = re.search(r'matched: ([^)]*)', out)
            sent.append((volts, int(match.group(1)) if match else 0))
            print(f'pulse {i}: {volts:g} V, {sent[-1][1]} commands, '
                  f'{matched.group(1) if matched else "?"}, '
                  f'{time.monotonic() - began:.1f} s', flush=True)
    finally:
        recorder.send_signal(signal.SIGINT)
        recorder.wait(timeout=30)
        plant.send_signal(signal.SIGINT)
        plant.wait(timeout=30)
    from rclpy.serialization import deserialize_message
    from std_msgs.msg import Float64

    from llrr_sim.bag.reader import BagReader

    with BagReader(bag) as reader:
        recorded = [deserialize_message(m.data, Float64).data
                    for m in reader.messages(['/hip/voltage'])]
    expected = [v for volts, n in sent for v in [volts] * n + [0.0]]
    whole = sum(1 for volts, n in sent if recorded.count(volts) == n)
    print(f'pulses: {whole} of {count} whole in the bag; bag == sent: {recorded == expected} '
          f'({len(recorded)} recorded, {len(expected)} sent)')


def main() -> None:
    """Run both parts."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--replays', type=int, default=20)
    parser.add_argument('--pulses', type=int, default=20)
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as scratch:
        if args.replays:
            replays(args.replays, Path(scratch))
        if args.pulses:
            pulses(args.pulses, Path(scratch))


if __name__ == '__main__':
    main()
