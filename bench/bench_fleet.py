"""Benchmark of ``llrr fleet``: N twins at 1 kHz physics and joint_states on one machine.

    python bench/bench_fleet.py [--twins 4] [--duration 60]

Starts ``llrr fleet N`` (1 ms integration step, publish_rate 1000 Hz, rtf 1, no watchdog) on
the caller's ROS_DOMAIN_ID (LOCALHOST), subscribes to every ``/llrr_<i>/joint_states`` in
this process (raw CDR, only the stamp is read; each callback drains its subscription's queue
like the recorder, so that one observer keeps up with N kHz cheaply) and reports per twin,
on the twin's own clock (DDS source timestamps, so a late observer does not count against
the twin): the published rate (samples of simulated time per publisher second; a twin
publishes every sample, late ones caught up) and the drift of the stamps against the
publisher's clock (median over the first and the last second, as bench_ros_plant_node.py).
A median moves with the load too: a sample published late is late by the wake-up latency
of a busy machine, not by a slower clock. So it also gives the lateness of each sample
behind the twin's schedule (publish time minus stamp, less the smallest over the run;
p50 / p99 / max, ms, and the share of samples over 10 ms late) and the rate and drift of
the schedule's edge: in the first and the last 5 s, the sample published soonest after its
stamp (no sample goes out early, so a slower clock moves that edge and a stall does not).
Then the rate this observer received, and the CPU of all twins together and of the
observer, which runs at nice 10 so that it yields to the twins (from /proc, in percent of
one core and in CPU seconds per simulated second). Not a test.
"""

from __future__ import annotations

import argparse
import os
import signal
import struct
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

from bench_ros_plant_node import _cpu_seconds, _spin_for

ROOT = Path(__file__).resolve().parents[1]
_STAMP = struct.Struct('<iI')
SETTINGS = ('integration_step:=0.001', 'publish_rate:=1000.0', 'command_timeout:=0.0',
            'real_time_factor:=1.0')


#: Messages one callback takes from its subscription's queue after its own.
DRAIN_LIMIT = 100
#: Samples at each end of the run in which the on-time edge is looked for (5 s at 1 kHz).
EDGE_WINDOW = 5000
#: The observer yields to the twins it measures (it costs a third of a core at 4 kHz).
OBSERVER_NICE = 10


def _summary(receive: list[float], published: list[float], stamps: list[float]) -> str:
    """Return one twin's line: rate, drift (median and edge), lateness, received."""
    import numpy as np

    if len(receive) < 2 * EDGE_WINDOW:
        return f'{len(receive)} messages only'
    order = np.argsort(published)
    source, stamp = np.array(published)[order], np.array(stamps)[order]
    offset = stamp - source
    drift = (np.median(offset[-1000:]) - np.median(offset[:1000])) * 1e3
    rate = (stamp[-1] - stamp[0]) / (source[-1] - source[0]) * 100
    # The on-time edge: in each end window, the sample published soonest after its stamp.
    first, last = (int(np.argmax(offset[part])) + start for part, start in (
        (slice(0, EDGE_WINDOW), 0), (slice(-EDGE_WINDOW, None), len(offset) - EDGE_WINDOW)))
    edge_drift = (offset[last] - offset[first]) * 1e3
    edge_rate = (stamp[last] - stamp[first]) / (source[last] - source[first]) * 100
    late = (offset.max() - offset) * 1e3
    received = (len(receive) - 1) / (receive[-1] - receive[0]) / 1000.0 * 100
    return (f'rate {rate:.3f} % (edge {edge_rate:.3f} %), drift {drift:+.3f} ms (medians '
            f'of 1 s; edge {edge_drift:+.3f} ms); late p50 {np.percentile(late, 50):.2f} / '
            f'p99 {np.percentile(late, 99):.2f} / max {late.max():.1f} ms, '
            f'{100 * np.mean(late > 10.0):.2f} % of samples > 10 ms; received here '
            f'{received:.2f} % of 1 kHz')


def _children(pid: int) -> list[int]:
    return [int(p) for p in Path(f'/proc/{pid}/task/{pid}/children').read_text().split()]


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    parser.add_argument('--twins', type=int, default=4, help='number of twins')
    parser.add_argument('--duration', type=float, default=60.0, help='seconds measured')
    args = parser.parse_args()
    os.environ.setdefault('AMENT_PREFIX_PATH', sys.prefix)
    from sensor_msgs.msg import JointState

    from llrr_msgs_py.qos import STATE_QOS
    from llrr_sim.client import Session

    fleet = subprocess.Popen(
        [sys.executable, '-m', 'llrr_sim.cli.main', 'fleet', str(args.twins),
         '--params', str(ROOT / 'config' / 'llrr.yaml'), '--set', *SETTINGS],
        stdout=subprocess.DEVNULL)
    os.nice(OBSERVER_NICE)  # after the fork: the twins keep the caller's priority
    seen: dict[int, tuple[list[float], list[float], list[float]]] = {
        i: ([], [], []) for i in range(args.twins)}
    recording = {'on': False}

    subscriptions: dict[int, Any] = {}

    def on_state(index: int) -> Any:
        receive, published, stamps = seen[index]

        def keep(data: bytes, info: Any) -> None:
            if recording['on']:
                receive.append(time.monotonic())
                published.append(info['source_timestamp'] * 1e-9)
                sec, nanosec = _STAMP.unpack_from(data, 4)  # after the CDR encapsulation
                stamps.append(sec + nanosec * 1e-9)

        def record(data: bytes, info: Any) -> None:
            keep(data, info)
            handle = subscriptions[index].handle
            with handle:
                for _ in range(DRAIN_LIMIT):
                    taken = handle.take_message(JointState, True)
                    if taken is None:
                        break
                    keep(*taken)
        return record

    try:
        with Session('bench_fleet') as session:
            for index in range(args.twins):
                subscriptions[index] = session.node.create_subscription(
                    JointState, f'/llrr_{index}/joint_states', on_state(index), STATE_QOS,
                    raw=True)
            deadline = time.monotonic() + 180.0
            while time.monotonic() < deadline and not all(
                    session.node.count_publishers(f'/llrr_{i}/joint_states')
                    for i in range(args.twins)):
                _spin_for(session, 0.5)
            _spin_for(session, 3.0)  # warm-up: discovery, caches
            pids = _children(fleet.pid)
            cpu0, wall0 = sum(map(_cpu_seconds, pids)), time.monotonic()
            own0 = time.process_time()
            recording['on'] = True
            _spin_for(session, args.duration)
            recording['on'] = False
            cpu, wall = sum(map(_cpu_seconds, pids)) - cpu0, time.monotonic() - wall0
            own = time.process_time() - own0
    finally:
        fleet.send_signal(signal.SIGINT)
        status = fleet.wait(timeout=60)

    print(f'{args.twins} twins, {args.duration:g} s, load average {os.getloadavg()[0]:.1f}, '
          f'fleet exit status {status}')
    for index, (receive, published, stamps) in seen.items():
        print(f'/llrr_{index}: ' + _summary(receive, published, stamps))
    print(f'all twins: CPU {100 * cpu / wall:.1f} % of one core, '
          f'{cpu / (wall * args.twins):.3f} CPU s per simulated s per twin; this observer '
          f'{100 * own / wall:.1f} % (at nice {OBSERVER_NICE})')
    return 0


if __name__ == '__main__':
    sys.exit(main())
