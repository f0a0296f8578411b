"""Benchmark: how long a new process takes to discover the processes already running.

    python bench/bench_discovery.py [--runs 20] [--nodes llrr_plant llrr_recorder]

On the caller's ROS_DOMAIN_ID (LOCALHOST), with the named nodes already running (start a
plant and a recorder first). Each run is a new process (a new DDS participant, as ``llrr
pub`` is) that creates a publisher on ``/hip/voltage`` and notes, from its start, when each
node appeared in its graph, when the last new node or subscription appeared, and when every
subscription it knew had matched. Printed: per run and as quantiles, in seconds; these set
:data:`llrr_sim.client.matching.DISCOVERY_WINDOW` and ``SETTLE`` (docs/bags.md). Not a test.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys

import numpy as np

PROBE = r'''
import json, sys, time
start = time.monotonic()
import rclpy
from rclpy.context import Context
from std_msgs.msg import Float64
from llrr_msgs_py.qos import COMMAND_QOS
wanted = sys.argv[1:]
ctx = Context(); rclpy.init(context=ctx)
node = rclpy.create_node('probe', context=ctx)
created = time.monotonic() - start
pub = node.create_publisher(Float64, '/hip/voltage', COMMAND_QOS)
from rclpy.executors import SingleThreadedExecutor
ex = SingleThreadedExecutor(context=ctx); ex.add_node(node)
seen, last_new, matched = {}, 0.0, None
entities = set()
while time.monotonic() - start < created + 6.0:
    ex.spin_once(timeout_sec=0.01)
    now = time.monotonic() - start
    names = {n for n, _ in node.get_node_names_and_namespaces()}
    subs = node.get_subscriptions_info_by_topic('/hip/voltage')
    new = {('n', n) for n in names} | {('s', bytes(s.endpoint_gid)) for s in subs}
    if not new <= entities:
        last_new = now
    entities |= new
    for n in wanted:
        if n in names and n not in seen:
            seen[n] = now
    if matched is None and len(subs) >= len(wanted) and pub.get_subscription_count() >= len(subs):
        matched = now
print(json.dumps({'created': created, 'seen': seen, 'last_new': last_new, 'matched': matched}))
'''


def main() -> None:
    """Run the probes; print what each saw and the quantiles."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--runs', type=int, default=20)
    parser.add_argument('--nodes', nargs='+', default=['llrr_plant', 'llrr_recorder'])
    args = parser.parse_args()
    rows = []
    for run in range(args.runs):
        out = subprocess.run([sys.executable, '-c', PROBE, *args.nodes], capture_output=True,
                             text=True, check=True).stdout
        row = json.loads(out.strip().splitlines()[-1])
        rows.append(row)
        after = {n: round(t - row['created'], 3) for n, t in row['seen'].items()}
        print(f'run {run}: node created at {row["created"]:.2f} s; seen after it: {after}; '
              f'last new entity {row["last_new"] - row["created"]:.3f} s; all matched '
              + ('never' if row['matched'] is None else
                 f'{row["matched"] - row["created"]:.3f} s'), flush=True)
    for name in args.nodes:
        times = [r['seen'][name] - r['created'] for r in rows if name in r['seen']]
        missing = args.runs - len(times)
        if times:
            print(f'{name}: seen after {np.quantile(times, 0.5):.3f} s median, '
                  f'{np.quantile(times, 0.9):.3f} s p90, {max(times):.3f} s max'
                  + (f'; not seen in 6 s in {missing} runs' if missing else ''))
    last = [r['last_new'] - r['created'] for r in rows]
    print(f'last new entity: {np.median(last):.3f} s median, {max(last):.3f} s max')


if __name__ == '__main__':
    main()
